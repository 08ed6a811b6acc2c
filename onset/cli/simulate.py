"""``onset simulate PROBLEM.toml --out DIR [--restart] [--no-progress] [--max-steps N]
[--max-snapshots N] [--pixel-size M]``: run the [dynamics] of a problem (dynamics.simulate) with a
progress bar on a terminal (one plain line per output on stderr when it is not a terminal, so a
log holds no carriage returns), writing snapshots, the run log, summary.json, tables, plots,
flow.gpkg and, on a site, GeoTIFFs (dynamics.output, dynamics.flow_vectors).

- ``--restart`` continues from the last state in DIR. It is refused (exit 2, one line naming the
  key) if the problem changed in anything but ``dynamics.fingerprint.RESTART_MAY_CHANGE``.
- Before anything is written the run is checked against ``dynamics.guards``: at most
  ``--max-snapshots`` (1000) snapshots and, by the estimate from the initial state, at most
  ``--max-steps`` (100 000) steps; the run also stops ("stopped", stop reason "step limit") if it
  reaches that many steps, and ``--restart --max-steps M`` continues it.
- summary.json says "status": "incomplete" from the start of the run (so a killed run is
  labelled), then "complete", "stopped" (step limit) or "failed" (the solver failed: exit 3; the
  snapshots up to the last output stay, and --restart continues from there).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from .options import (
    add_max_cells_option,
    add_out_option,
    add_pixel_size_option,
    check_pixel_size,
    output_path,
    with_max_cells,
)

INCOMPLETE = (
    "the run has not finished (it is still running, or it was killed); "
    "`onset simulate PROBLEM --out DIR --restart` continues from the last state_NNNN.npz"
)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="shallow flow in time (ALG2 + upwind FV) to t_end or arrest")
    p.add_argument("problem", help="problem file (TOML) with a [dynamics] section")
    add_out_option(p, "out/<problem name>-flow")
    p.add_argument("--restart", action="store_true", help="continue from the last snapshot in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--max-steps", default="100000", help="refuse or stop a run above this many steps (100000)")
    p.add_argument("--max-snapshots", default="1000", help="refuse a run writing more snapshots (1000)")
    add_max_cells_option(p)
    add_pixel_size_option(p)
    p.set_defaults(func=run)


def _positive_int(name: str, text: str) -> int:
    from onset.model import ProblemError

    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise ProblemError(f"{name}: must be a positive integer, got {text!r}")
    return v


def prepare(args):
    """Everything checked before a file is written: (problem, out, setup, fingerprint, restart record)."""
    from dynamics.fingerprint import check_restart, run_fingerprint
    from dynamics.guards import check_snapshots, check_steps
    from dynamics.output import last_state_record
    from dynamics.simulate import initial_state, setup_flow
    from onset.model import ProblemError, load_problem

    max_steps = _positive_int("--max-steps", args.max_steps)
    max_snapshots = _positive_int("--max-snapshots", args.max_snapshots)
    problem = with_max_cells(load_problem(args.problem), args.max_cells)
    if problem.dynamics is None:
        raise ProblemError(f"{args.problem}: no [dynamics] section (needed by 'onset simulate')")
    default = Path("out") / (Path(args.problem).stem + "-flow")
    # a restart reads its state first, so that a damaged state file is named as such
    out = output_path(args, default) if not args.restart else Path(args.out) if args.out else default
    setup = setup_flow(problem)
    fingerprint = run_fingerprint(problem, setup.mesh)
    record = None
    if args.restart:
        record = last_state_record(out)
        state = record[0]
        if state.h.shape != (setup.ops.n_cells,) or state.u.shape != (setup.ops.n_nodes, setup.ops.dim):
            raise ProblemError(
                f"--restart: the state in {out} ({state.h.size} cells, {len(state.u)} nodes) "
                f"does not fit the mesh of {args.problem} ({setup.ops.n_cells} cells, "
                f"{setup.ops.n_nodes} nodes)"
            )
        check_restart(record[1].get("fingerprint"), fingerprint, str(out))
        out = output_path(args, default)
    check_pixel_size(problem, setup.mesh, args.pixel_size)
    check_snapshots(setup, max_snapshots)
    check_steps(setup, record[0] if record else initial_state(setup), max_steps)
    return problem, out, setup, fingerprint, record, max_steps


def run_files() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """What a run writes into its folder (for onset.outdir): its outputs (names and
    patterns), and the temporaries of its atomic writes (removed when the run ends or by the next)."""
    from dynamics.flow_vectors import GPKG
    from dynamics.output import MAP_RASTERS, RUN_FILES, SNAPSHOT_GLOB, STATE_GLOB
    from onset.reports.flow_figures import FIGURES

    names = (*RUN_FILES, GPKG, *FIGURES, *MAP_RASTERS, SNAPSHOT_GLOB, STATE_GLOB)
    return names, ("*.tmp.vtu", "*.tmp.npz", ".tmp-*")


def run(args) -> int:
    from onset.outdir import OutputFolder

    problem, out, setup, fingerprint, record, max_steps = prepare(args)
    streaming, scratch = run_files()
    # refuses a folder holding anything but onset's own output; replaces that output unless restarting
    folder = OutputFolder(out, "simulate", keep=record is not None, streaming=streaming, scratch=scratch)
    try:
        return _run(args, problem, out, setup, fingerprint, record, max_steps)
    finally:
        folder.close()


def _run(args, problem, out, setup, fingerprint, record, max_steps) -> int:
    from tqdm import tqdm

    from dynamics.output import SnapshotWriter, write_summary
    from dynamics.recorder import FlowRecorder
    from dynamics.simulate import initial_state, simulate
    from onset.conic import SolverError

    state = record[0] if record else None
    recorder = FlowRecorder(setup, state or initial_state(setup))
    if record:
        recorder.restore(record[2], state)
    writer = SnapshotWriter(out, keep_existing=record is not None, recorder=recorder, fingerprint=fingerprint)
    write_summary(None, out, {"status": "incomplete", "reason": INCOMPLETE})
    t_end = setup.settings.t_end
    plain = not args.no_progress and not sys.stderr.isatty()  # a log: one line per output, no bar
    bar = tqdm(
        total=t_end,
        unit="s",
        disable=args.no_progress or plain,
        bar_format="{l_bar}{bar}| t={n:.3g}/{total:.3g} s [{elapsed}<{remaining}{postfix}]",
    )
    bar.update(state.t if state is not None else 0.0)

    def on_step(st, status):
        recorder.on_step(st, status)
        bar.update(st.t - bar.n)
        bar.set_postfix(step=st.step, alg2=status.iterations, refresh=False)

    def on_output(st_setup, st):
        writer(st_setup, st)
        if plain:
            print(progress_line(st, t_end, len(writer.entries) - 1), file=sys.stderr, flush=True)

    try:
        result = simulate(problem, setup=setup, state=state, on_step=on_step, on_output=on_output, max_steps=max_steps)
    except (SolverError, KeyboardInterrupt) as exc:
        _write_partial(out, recorder, exc)
        raise
    finally:
        bar.close()
    summary = finish(result, out, recorder, max_steps, args.pixel_size)
    print_summary(summary, out)
    return 0


def _write_partial(out: Path, recorder, exc: BaseException) -> None:
    """summary.json of a run that failed or was interrupted: what happened and where to restart."""
    from dynamics.output import state_files, step_rows, write_summary, write_tables

    files = state_files(out)
    failed = not isinstance(exc, KeyboardInterrupt)
    write_summary(
        None,
        out,
        {
            "status": "failed" if failed else "interrupted",
            "reason": str(exc) if failed else "interrupted (Ctrl-C)",
            "stop_reason": "failed" if failed else "interrupted",
            "last_step_t_s": float(recorder.prev.t),
            "restart_from": files[-1].name if files else None,
            "restart_hint": "fix the setting and run again with --restart (only "
            "dynamics.t_end, dynamics.stop_at_arrest and dynamics.alg2.max_iterations may change)",
        },
    )
    write_tables(out, step_rows(out), len(recorder.setup.problem.walls))


def finish(result, out: Path, recorder, max_steps: int, pixel_size: float | None = None) -> dict:
    """The summary, tables, envelopes and figures of a finished run; returns the summary."""
    from dynamics.flow_vectors import release_geometry, runout_point, write_flow_geopackage
    from dynamics.output import step_rows, write_envelopes_vtu, write_map_rasters, write_summary, write_tables
    from dynamics.simulate import initial_state
    from onset.reports.flow_figures import plot_run

    setup = result.setup
    rows = step_rows(out) + recorder.pending
    s = result.summary
    h0 = initial_state(setup).h
    report = recorder.report(rows, initial_state(setup), s["mass_initial"] + s["mass_inflow"])
    runout = runout_point(report["front"], release_geometry(recorder, h0), setup.problem.site)
    reason = stop_reason(result, max_steps)
    extra = {
        "status": "stopped" if reason == "step limit" else "complete",
        "reason": None,
        "stop_reason": reason,
        "reaches_boundary": s.get("reaches_boundary", report["front"]["reaches_boundary"]),
        "runout": runout,
        "runout_furthest_wet_vertex": s.get("runout"),
        **report,
    }
    write_tables(out, rows, len(setup.problem.walls))
    write_envelopes_vtu(out / "envelopes.vtu", setup, recorder.envelopes)
    write_map_rasters(out, setup, result.state, recorder.envelopes, pixel_size)
    if setup.mesh.p.shape[0] == 2:
        write_flow_geopackage(out, recorder, h0, result.state, report, runout)
    summary = {**s, **extra}
    write_summary(None, out, summary)
    plot_run(result, out, recorder=recorder, rows=rows, report=report)
    return summary


def stop_reason(result, max_steps: int) -> str:
    """The scheme's summary["stop_reason"] if it gives one, else from the state: arrested,
    drained (no wet cell), t_end reached, step limit (this command's --max-steps)."""
    import numpy as np

    s, st, settings = result.summary, result.state, result.setup.settings
    if s.get("stop_reason"):
        return s["stop_reason"]
    if st.t >= settings.t_end * (1 - 1e-12):
        return "t_end reached"
    if not np.any(st.h > settings.dry_threshold):
        return "drained"
    if settings.stop_at_arrest and st.arrest_time is not None:
        return "arrested"
    return "step limit"


def print_summary(s: dict, out: Path) -> None:

    at, why = s["arrest_time"], s["stop_reason"]
    print(f"stop reason   : {why}" + (f" at t = {at:.4g} s" if why == "arrested" else f" (t = {s['t_final']:.4g} s)"))
    print(
        f"steps         : {s['steps']} (ALG2 iterations {s['alg2_iterations_total']}, "
        f"{s['alg2_iterations_per_step']:.1f} per step)"
    )
    fs = s["final_safety_factor"]
    if why == "drained":
        print("final factor  : - (no wet cell left)")
    else:
        print(f"final factor  : {fs if isinstance(fs, str) or fs is None else f'{fs:.4g}'}")
    print_runout(s["front"], s.get("runout"))
    e = s["envelopes"]
    print(
        f"envelopes     : max thickness {e['max_thickness_m']:.4g} m, max speed {e['max_speed_m_s']:.4g} m/s, "
        f"max dynamic pressure {e['max_dynamic_pressure_Pa'] / 1e3:.4g} kPa"
    )
    for w in s.get("walls", {}).get("per_wall", []):
        print(f"wall {w['wall']:<9}: " + describe_wall(w))
    line = outflow_line(s["outflow"])
    if line:
        print(line)
    print(
        f"mass          : initial {s['mass_initial']:.6g} kg, final {s['mass_final']:.6g} kg, "
        f"outflow {s['mass_outflow']:.4g} kg, inflow {s['mass_inflow']:.4g} kg"
    )
    print(f"wall time     : {s['wall_seconds']:.3g} s")
    print(f"output        : {out}/summary.json, {out}/flow.pvd")


def progress_line(state, t_end: float, output: int) -> str:
    """One line of progress for a log (stderr not a terminal): written at every output."""
    import numpy as np

    return (
        f"output {output:4d}: t = {state.t:.4g} / {t_end:.4g} s, step {state.step}, "
        f"max speed {float(np.linalg.norm(state.u, axis=1).max(initial=0.0)):.3g} m/s"
    )


def outflow_line(o: dict) -> str | None:
    """The outflow line: a WARNING above the threshold fraction of the mass, a plain number below."""
    from dynamics.outflow import describe_segment

    if not o["mass_left_domain"]:
        return None
    pct = 100 * o["fraction"] if o["fraction"] is not None else math.nan
    if not o.get("warning", True):
        return (
            f"outflow       : {o['mass_kg']:.3g} kg ({pct:.2g} % of the mass, below the warning threshold of "
            f"{100 * o['warning_threshold_fraction']:g} %)"
        )
    where = "; ".join(describe_segment(g) for g in o["segments"][:3])
    return (
        f"outflow       : WARNING {o['mass_kg']:.4g} kg ({pct:.3g} %) left the domain from "
        f"t = {o['first_time_s']:.4g} s, through {where}"
    )


def print_runout(fr: dict, rn: dict | None) -> None:
    """The run-out line: the travel distance from the release and the point (map coordinates on a site)."""
    level = f"front: contour h = {fr['front_thickness_m'] * 100:g} cm"
    if rn is None:
        print(f"runout        : - (no flow region; {level})")
        return
    where = f"x1 = {rn['x1_m']:.4g} m, x2 = {rn['x2_m']:.4g} m"
    if "east_m" in rn:
        crs = f" {rn['crs']}" if rn.get("crs") else ""
        where = f"E {rn['east_m']:.1f} m, N {rn['north_m']:.1f} m{crs} ({where})"
    travel = "-" if rn["travel_m"] is None else f"{rn['travel_m']:.4g} m"
    adv = "" if rn["downslope_travel_m"] is None else f", {rn['downslope_travel_m']:.4g} m downslope of the release"
    if rn["reaches_boundary"]:
        print(f"runout        : at least {travel} ({level} reaches the domain boundary at {where})")
    else:
        print(f"runout        : {travel} from the release{adv}, at {where} ({level})")


def describe_wall(w: dict) -> str:
    """One line of design values of a wall, or "not reached"."""
    if not w.get("reached", "peak_normal_N" in w):
        return "not reached by the flow"
    d = w.get("design") or {}
    text = f"peak normal force {w['peak_normal_N'] / 1e3:.4g} kN at t = {w['peak_normal_time_s']:.4g} s"
    if d.get("max_force_per_metre_N_m") is not None:
        text += (
            f", max {d['max_force_per_metre_N_m'] / 1e3:.4g} kN/m at s = {d['max_force_per_metre_at_s_m']:.3g} m "
            f"(t = {d['max_force_per_metre_time_s']:.4g} s)"
        )
    return text + f", impulse {w['impulse_normal_Ns'] / 1e3:.4g} kN s, final {w['final_normal_N'] / 1e3:.4g} kN"
