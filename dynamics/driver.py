"""One driver for a flow run: the checks, the snapshots, the restart, the stop reason and the
summary, used by ``onset simulate``, the flow examples and the tests.

``plan_run(problem, out, restart, max_steps, max_snapshots)`` does everything that must be
checked before a file is written (the resource guards of ``dynamics.guards``; on a restart the
last state of ``out``, that it fits the mesh and that the problem changed only in what
``dynamics.fingerprint.RESTART_MAY_CHANGE`` allows) and returns a ``RunPlan``.
``run_flow(plan, progress)`` then runs it:

- with an output folder: snapshots, run log and restart states (``dynamics.output``), a summary
  that says "incomplete" from the start (a killed run is labelled), and at the end the tables,
  the envelopes and the map rasters, and the summary with its status: "complete", "stopped"
  (the step limit: restartable) or, when a velocity step fails or the run is interrupted,
  "failed" / "interrupted" with the reason and the state to restart from (then the exception
  goes on);
- without one (``out=None``): the same run and records in memory (the examples, the tests).

The stop reason is the scheme's (``SimulationResult.stop_reason``, ``dynamics.simulate.STOP_REASONS``),
never re-derived here. Every step goes to a ``dynamics.recorder.FlowRecorder`` and to the
progress display (``dynamics.progress``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from onset.conic import SolverError
from onset.model import Problem, ProblemError

from .fingerprint import check_restart, run_fingerprint
from .flow_vectors import release_geometry, runout_point, write_flow_geopackage
from .guards import MAX_SNAPSHOTS, MAX_STEPS, check_snapshots, check_steps
from .output import (
    SnapshotWriter,
    last_state_record,
    state_files,
    step_rows,
    write_envelopes_vtu,
    write_map_rasters,
    write_summary,
    write_tables,
)
from .progress import NoProgress
from .recorder import FlowRecorder
from .simulate import FlowSetup, FlowState, SimulationResult, initial_state, setup_flow, simulate
from .travel_path import runout_path

INCOMPLETE = (
    "the run has not finished (it is still running, or it was killed); "
    "`onset simulate PROBLEM --out DIR --restart` continues from the last state_NNNN.npz"
)
RESTART_HINT = (
    "fix the setting and run again with --restart (only dynamics.t_end, dynamics.stop_at_arrest "
    "and dynamics.velocity.max_iterations may change)"
)


@dataclass(frozen=True)
class RunPlan:
    """A run checked and ready: nothing is written yet."""

    problem: Problem
    setup: FlowSetup
    out: Path | None  # the output folder (None: in memory)
    state: FlowState  # where the run starts (t = 0, or the restart state)
    restart: bool = False
    fingerprint: dict | None = None
    restored: dict = field(default_factory=dict)  # the recorder's arrays of the restart state
    max_steps: int = MAX_STEPS
    pixel_size: float | None = None  # the map rasters' pixel (m; None: from the mesh)


@dataclass(frozen=True)
class FlowRun:
    """A finished run and what its figures and summary need."""

    plan: RunPlan
    result: SimulationResult
    recorder: FlowRecorder
    rows: tuple  # one dict per step of this run (``dynamics.recorder``)
    report: dict  # front, envelopes, walls, outflow sections (``FlowRecorder.report``)
    summary: dict  # the summary (as written to summary.json with a folder)
    snapshots: tuple  # ((t, h), ...) at the output times of this run

    @property
    def setup(self) -> FlowSetup:
        return self.result.setup


def plan_run(
    problem: Problem,
    out: Path | None = None,
    restart: bool = False,
    max_steps: int = MAX_STEPS,
    max_snapshots: int = MAX_SNAPSHOTS,
    h0=None,
    mesh=None,
    pixel_size: float | None = None,
) -> RunPlan:
    """The checks made before anything is written (module docstring); h0: initial cell values;
    pixel_size: the map rasters' pixel (m)."""
    if problem.dynamics is None:
        raise ProblemError(f"{problem.source or 'the problem'}: no [dynamics] section (needed for a flow run)")
    setup = setup_flow(problem, mesh)
    fingerprint = run_fingerprint(problem, setup.mesh) if out is not None else None
    restored: dict = {}
    if restart:
        state, meta, restored = last_state_record(out)
        if state.h.shape != (setup.ops.n_cells,) or state.u.shape != (setup.ops.n_nodes, setup.ops.dim):
            raise ProblemError(
                f"--restart: the state in {out} ({state.h.size} cells, {len(state.u)} nodes) "
                f"does not fit the mesh of the problem ({setup.ops.n_cells} cells, {setup.ops.n_nodes} nodes)"
            )
        check_restart(meta.get("fingerprint"), fingerprint, str(out))
    else:
        state = initial_state(setup, h0)
    if out is not None:
        check_snapshots(setup, max_snapshots)
    check_steps(setup, state, max_steps)
    return RunPlan(problem, setup, out, state, restart, fingerprint, restored, max_steps, pixel_size)


def run_flow(plan: RunPlan, progress=None, final_factor: bool = True) -> FlowRun:
    """Run the plan (module docstring); progress: a ``dynamics.progress`` display (default none)."""
    progress = progress or NoProgress()
    setup, out = plan.setup, plan.out
    recorder = FlowRecorder(setup, plan.state)
    if plan.restart:
        recorder.restore(plan.restored, plan.state)
    writer = None
    if out is not None:
        writer = SnapshotWriter(out, keep_existing=plan.restart, recorder=recorder, fingerprint=plan.fingerprint)
        write_summary(None, out, {"status": "incomplete", "reason": INCOMPLETE})
    snaps = []

    def on_step(st, status):
        recorder.on_step(st, status)
        progress.step(st, status)

    def on_output(s, st):
        snaps.append((float(st.t), st.h.copy()))
        if writer is not None:
            writer(s, st)
        progress.output(st)

    progress.start(plan.state.t, setup.settings.t_end)
    try:
        result = simulate(
            plan.problem,
            setup=setup,
            state=plan.state,
            on_step=on_step,
            on_output=on_output,
            max_steps=plan.max_steps,
            final_factor=final_factor,
            fresh=not plan.restart,
        )
    except (SolverError, KeyboardInterrupt) as exc:
        if out is not None:
            _write_partial(out, recorder, exc)
        raise
    finally:
        progress.close()
    return _finish(plan, result, recorder, tuple(snaps))


def _finish(plan: RunPlan, result: SimulationResult, recorder: FlowRecorder, snaps: tuple) -> FlowRun:
    """The report of the whole run, and with a folder its tables, envelopes, rasters and summary."""
    setup, out = plan.setup, plan.out
    mine = tuple(recorder.take_pending()) if out is None else tuple(recorder.pending)
    rows = step_rows(out) + list(mine) if out is not None else list(mine)
    s = result.summary
    first = initial_state(setup) if plan.restart else plan.state
    report = recorder.report(rows, first, s["mass_initial"] + s["mass_inflow"])
    h0 = first.h  # the release: the run's own initial thickness (a given h0 included)
    release = release_geometry(recorder, h0)
    runout = runout_point(report["front"], release, setup.problem.site)
    if runout is not None:  # along the flow: around the walls and holes, in the region reached
        runout["travel_path_m"] = runout_path(recorder, release, report, runout)
    reason = result.stop_reason
    summary = {
        **s,
        "status": "stopped" if reason == "step limit" else "complete",
        "reason": None,
        "stop_reason": reason,
        "reaches_boundary": s.get("reaches_boundary", report["front"]["reaches_boundary"]),
        "runout": runout,
        "runout_furthest_wet_vertex": s.get("runout"),
        **report,
    }
    if out is not None:
        write_tables(out, rows, len(setup.problem.walls))
        write_envelopes_vtu(out / "envelopes.vtu", setup, recorder.envelopes)
        write_map_rasters(out, setup, result.state, recorder.envelopes, plan.pixel_size)
        if setup.mesh.p.shape[0] == 2:
            write_flow_geopackage(out, recorder, h0, result.state, report, runout)
        write_summary(None, out, summary)
    return FlowRun(plan, result, recorder, tuple(rows), report, summary, snaps)


def _write_partial(out: Path, recorder: FlowRecorder, exc: BaseException) -> None:
    """summary.json of a run that failed or was interrupted: what happened and where to restart."""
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
            "restart_hint": RESTART_HINT,
        },
    )
    write_tables(out, step_rows(out), len(recorder.setup.problem.walls))
