"""``onset simulate PROBLEM.toml --out DIR [--restart] [--no-progress] [--max-steps N]
[--max-snapshots N] [--pixel-size M]``: run the [dynamics] of a problem (dynamics.simulate),
writing snapshots, the run log, summary.json, tables, plots, flow.gpkg and, on a site, GeoTIFFs
(dynamics.output, dynamics.flow_vectors).

- ``--restart`` continues from the last state in DIR. It is refused (exit 2, one line naming the
  key) if the problem changed in anything but ``dynamics.fingerprint.RESTART_MAY_CHANGE``.
- Before anything is written the run is checked against ``dynamics.guards``: at most
  ``--max-snapshots`` (1000) snapshots and, by the estimate from the initial state, at most
  ``--max-steps`` (100 000) steps; the run also stops ("stopped", stop reason "step limit") if it
  reaches that many steps, and ``--restart --max-steps M`` continues it.
- summary.json says "status": "incomplete" from the start of the run (so a killed run is
  labelled), then "complete", "stopped" (step limit) or "failed" (the solver failed: exit 3; the
  snapshots up to the last output stay, and --restart continues from there).
- The run itself is ``dynamics.driver`` (the same for the examples and the tests); on a terminal a
  progress bar, otherwise one line per output time (``dynamics.progress``).
"""

from __future__ import annotations

import math
from pathlib import Path

from .options import (
    add_max_cells_option,
    add_out_option,
    add_pixel_size_option,
    check_pixel_size,
    output_path,
    with_max_cells,
)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="shallow flow in time (upwind FV, velocity step) to t_end or arrest")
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
    """Everything checked before a file is written: the run's plan (``dynamics.driver.plan_run``)."""
    from dynamics.driver import plan_run
    from onset.model import ProblemError, load_problem

    max_steps = _positive_int("--max-steps", args.max_steps)
    max_snapshots = _positive_int("--max-snapshots", args.max_snapshots)
    problem = with_max_cells(load_problem(args.problem), args.max_cells)
    if problem.dynamics is None:
        raise ProblemError(f"{args.problem}: no [dynamics] section (needed by 'onset simulate')")
    default = Path("out") / (Path(args.problem).stem + "-flow")
    # a restart reads its state first, so that a damaged state file is named as such
    out = output_path(args, default) if not args.restart else Path(args.out) if args.out else default
    plan = plan_run(problem, out, args.restart, max_steps, max_snapshots, pixel_size=args.pixel_size)
    check_pixel_size(problem, plan.setup.mesh, args.pixel_size)
    if args.restart:
        output_path(args, default)
    return plan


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

    plan = prepare(args)
    streaming, scratch = run_files()
    # refuses a folder holding anything but onset's own output; replaces that output unless restarting
    folder = OutputFolder(plan.out, "simulate", keep=plan.restart, streaming=streaming, scratch=scratch)
    try:
        return _run(args, plan)
    finally:
        folder.close()


def _run(args, plan) -> int:
    from dynamics.driver import run_flow
    from dynamics.progress import progress_display
    from onset.reports.flow_figures import plot_run

    run = run_flow(plan, progress_display(enabled=not args.no_progress))
    plot_run(run.result, plan.out, recorder=run.recorder, rows=list(run.rows), report=run.report)
    print_summary(run.summary, plan.out)
    return 0


def print_summary(s: dict, out: Path) -> None:
    at, why = s["arrest_time"], s["stop_reason"]
    print(f"stop reason   : {why}" + (f" at t = {at:.4g} s" if why == "arrested" else f" (t = {s['t_final']:.4g} s)"))
    print(
        f"steps         : {s['steps']} (velocity solver iterations {s['velocity_iterations_total']}, "
        f"{s['velocity_iterations_per_step']:.1f} per step)"
    )
    print(final_factor_line(s))
    dim = s.get("dim", 2)
    print_runout(s["front"], s.get("runout"), dim)
    e = s["envelopes"]
    print(
        f"envelopes     : max thickness {e['max_thickness_m']:.4g} m, max speed {e['max_speed_m_s']:.4g} m/s, "
        f"max dynamic pressure {e['max_dynamic_pressure_Pa'] / 1e3:.4g} kPa"
    )
    for w in s.get("walls", {}).get("per_wall", []):
        print(f"wall {w['wall']:<9}: " + describe_wall(w, dim))
        if "overtopping" in w:
            print(" " * 14 + "  " + describe_overtopping(w["overtopping"], dim))
    line = outflow_line(s["outflow"])
    if line:
        print(line)
    print(
        f"mass          : initial {s['mass_initial']:.6g} kg, final {s['mass_final']:.6g} kg, "
        f"outflow {s['mass_outflow']:.4g} kg, inflow {s['mass_inflow']:.4g} kg"
    )
    print(f"wall time     : {s['wall_seconds']:.3g} s")
    print(f"output        : {out}/summary.json, {out}/flow.pvd")


def final_factor_line(s: dict) -> str:
    """The last state's factor, and what it is: p1 on the run's own mesh and cell values (an upper
    bound of that layer's factor; ``onset report --state`` brackets it and refines)."""
    fs = s["final_safety_factor"]
    if s["stop_reason"] == "drained":
        return "final factor  : - (no wet cell left)"
    if fs is None:
        return "final factor  : - (not computed)"
    value = fs if isinstance(fs, str) else f"{fs:.4g}"
    return (
        f"final factor  : {value} (p1 on the run's mesh and last cell values, an upper bound; "
        "onset report --state brackets the deposit, refining the mesh)"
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


def print_runout(fr: dict, rn: dict | None, dim: int = 2) -> None:
    """The run-out line: the travel distance from the release and the point (map coordinates on a
    site; x1 alone on an interval)."""
    level = f"front: contour h = {fr['front_thickness_m'] * 100:g} cm"
    if rn is None:
        print(f"runout        : - (no flow region; {level})")
        return
    where = f"x1 = {rn['x1_m']:.4g} m" + (f", x2 = {rn['x2_m']:.4g} m" if dim == 2 else "")
    if "east_m" in rn:
        crs = f" {rn['crs']}" if rn.get("crs") else ""
        where = f"E {rn['east_m']:.1f} m, N {rn['north_m']:.1f} m{crs} ({where})"
    travel = "-" if rn["travel_m"] is None else f"{rn['travel_m']:.4g} m"
    if rn.get("travel_path_m") is not None:
        travel = f"{rn['travel_path_m']:.4g} m along the flow ({travel} straight)"
    adv = "" if rn["downslope_travel_m"] is None else f", {rn['downslope_travel_m']:.4g} m downslope of the release"
    if rn["reaches_boundary"]:
        print(f"runout        : at least {travel} ({level} reaches the domain boundary at {where})")
    else:
        print(f"runout        : {travel} from the release{adv}, at {where} ({level})")


def describe_wall(w: dict, dim: int = 2) -> str:
    """One line of design values of a wall, or "not reached". On an interval the wall is a point of
    a layer of unit width: every force is per metre of width, and the force along the wall is the
    force itself (no second maximum)."""
    if not w.get("reached", "peak_normal_N" in w):
        return "not reached by the flow"
    d = w.get("design") or {}
    if dim == 1:
        return (
            f"peak normal force {w['peak_normal_N'] / 1e3:.4g} kN per m of width at t = "
            f"{w['peak_normal_time_s']:.4g} s, impulse {w['impulse_normal_Ns'] / 1e3:.4g} kN s per m, "
            f"final {w['final_normal_N'] / 1e3:.4g} kN per m"
        )
    text = f"peak normal force {w['peak_normal_N'] / 1e3:.4g} kN at t = {w['peak_normal_time_s']:.4g} s"
    if d.get("max_force_per_metre_N_m") is not None:
        text += (
            f", max {d['max_force_per_metre_N_m'] / 1e3:.4g} kN/m at s = {d['max_force_per_metre_at_s_m']:.3g} m "
            f"(t = {d['max_force_per_metre_time_s']:.4g} s)"
        )
    return text + f", impulse {w['impulse_normal_Ns'] / 1e3:.4g} kN s, final {w['final_normal_N'] / 1e3:.4g} kN"


def describe_overtopping(o: dict, dim: int = 2) -> str:
    """One line on the overtopping of a wall with a height (``dynamics.overtopping``). On an interval
    the layer has unit width: the volumes and masses are per metre of width (m3/m, t/m)."""
    if not o["overtopped"]:
        return f"height {o['height_m']:.3g} m: not overtopped"
    per = " per m of width" if dim == 1 else ""
    text = (
        f"height {o['height_m']:.3g} m: overtopped from t = {o['first_time_s']:.4g} s, {o['volume_m3']:.4g} m3{per} "
        f"({o['mass_kg'] / 1e3:.4g} t{' per m' if per else ''}) over the crest, peak {o['peak_rate_m3_s']:.4g} "
        f"m3/s{' per m' if per else ''} at t = {o['peak_rate_time_s']:.4g} s"
    )
    if o["against_normal_m3"] > 0 and o["along_normal_m3"] > 0:
        text += f" ({o['along_normal_m3']:.4g} m3 along the normal, {o['against_normal_m3']:.4g} m3 against it)"
    if o.get("force_note"):
        text += "; " + o["force_note"]
    return text
