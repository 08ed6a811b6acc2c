"""One point of a sweep, solved where it runs (this process, or a Dask worker): a row.

Each process (each thread) keeps its meshes by domain and its compiled kinematic programs by
mesh (``onset.sweeps.programs``), so the points of a sweep that share a mesh cost one mesh
and, for the kinematic methods "p1" and "p1-discontinuous", one compilation. Every other
method goes through ``onset.safety_factor`` on the cached mesh.

The row (docs/sweep.md lists the columns) keeps the inputs, the bounds, the verdict, the
solver status and the time. A point whose solver gives no usable answer (SolverError) is a row
with verdict "not decided" and the message in ``error``, and so does a point whose layer stands
above the crest of a wall with a height (``onset.fem.wall_heights``: its factor would take the wall
as full); other bad input (ProblemError) and programming errors are raised.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

from onset.bounds.kinematic import OPERATORS
from onset.conic import SolverError
from onset.fem import discretise
from onset.fem.wall_heights import WallBelowLayer, check_wall_heights
from onset.methods import SafetyFactor, safety_factor
from onset.methods.basal_cap import basal_cap_note
from onset.methods.kinematic import kinematic_result
from onset.model import Problem

from .points import SweepPoint
from .programs import ProgramCache, solve_with_cache

MESH_METHODS = ("p1", "p1-discontinuous", "static", "bracket", "dvds")  # methods on the problem's own mesh
MESHES_KEPT = 4
_OUTCOME_ORDER = ("exact", "optimal", "inaccurate", "unbounded", "infeasible", "failed")


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to solve one point."""

    point: SweepPoint
    keys: tuple[str, ...]
    problem: Problem  # the point's problem
    method: str
    options: dict
    parametric: bool = True  # reuse compiled programs (False: compile every point, the baseline)


class _Local(threading.local):
    def __init__(self):
        self.meshes: OrderedDict = OrderedDict()
        self.programs = {True: ProgramCache(True), False: ProgramCache(False)}


_LOCAL = _Local()


def mesh_key(problem: Problem):
    """What a mesh depends on: the domain, the walls, the folder of a mesh file, and the thickness
    (the walls on dry ground are left out of the mesh, as ``onset.safety_factor`` does)."""
    source = problem.source if problem.domain.shape == "mesh" else None
    return (problem.domain, problem.walls, source, repr(problem.thickness), repr(problem.bed))


def cached_mesh(problem: Problem):
    key = mesh_key(problem)
    meshes = _LOCAL.meshes
    if key not in meshes:
        meshes[key] = discretise(problem, skip_dry_walls=True).mesh
        while len(meshes) > MESHES_KEPT:
            meshes.popitem(last=False)
    meshes.move_to_end(key)
    return meshes[key]


def _kinematic(task: PointTask, mesh) -> tuple[SafetyFactor, bool]:
    """A kinematic point through the compiled programs, with the result and the warnings that
    ``onset.safety_factor`` gives for it (``kinematic_result``, ``basal_cap_note``)."""
    problem, method = task.problem, task.method
    t0 = time.perf_counter()
    disc = discretise(problem, mesh, skip_dry_walls=True)
    cache = _LOCAL.programs[task.parametric]
    settings = task.options.get("solver_settings")
    res, compiled = solve_with_cache(cache, (method, mesh_key(problem)), disc, method, disc.walls, settings)
    result = basal_cap_note(problem, kinematic_result(disc, res, method, time.perf_counter() - t0))
    return result, compiled


def compute(task: PointTask) -> tuple[SafetyFactor, bool]:
    """(the point's SafetyFactor, whether a conic program was compiled for it)."""
    mesh = cached_mesh(task.problem) if task.method in MESH_METHODS else None
    if any(w.height is not None for w in task.problem.walls):  # a point may thicken the layer above a crest
        check_wall_heights(task.problem, mesh)
    if task.method in OPERATORS:
        return _kinematic(task, mesh)
    options = dict(task.options)
    if task.method == "dvds":  # the sweep is parallel over points; a Dask worker may not start processes
        options.setdefault("workers", 1)
    result = safety_factor(task.problem, task.method, mesh=mesh, **options)
    return result, result.status is not None


def solve_point(task: PointTask) -> dict:
    """The row of one point (module docstring)."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        result, compiled = compute(task)
        error = ""
    except (SolverError, WallBelowLayer) as exc:
        result, compiled, error = None, False, str(exc)
    return _row(task, result, compiled, (time.perf_counter() - t0, time.process_time() - c0), error)


def _number(v) -> float:
    return float("nan") if v is None else float(v)


def _statuses(result: SafetyFactor) -> list[dict]:
    """Every solver status behind the result (a bracket has the static one in its details)."""
    out = [result.status.to_dict()] if result.status is not None else []
    static = (result.details or {}).get("static") if result.method == "bracket" else None
    if static and static.get("status"):
        out.append(static["status"])
    return out


def refinement_columns(result: SafetyFactor) -> dict:
    """``refinement``: for a bracket, "target reached", "target not reached" (refined, but the
    gap stayed above the target: the cell budget, or a failed level) or "off" (not refined); ""
    for the other methods. ``levels``: the meshes solved (1 without refinement)."""
    det = result.details or {}
    if result.method not in ("bracket", "static") or "history" not in det:
        return {"refinement": "", "levels": 1}
    levels = len(det["history"])
    if det.get("refine") is None:
        return {"refinement": "off", "levels": levels}
    reached = det.get("reached_target", False)
    return {"refinement": "target reached" if reached else "target not reached", "levels": levels}


def _worker_name() -> str:
    if "distributed" not in sys.modules:  # the serial run: do not import Dask for a name
        return "local"
    from distributed import get_worker

    try:
        return get_worker().address
    except ValueError:  # not in a worker
        return "local"


def _row(task: PointTask, result: SafetyFactor | None, compiled: bool, seconds: tuple, error: str = "") -> dict:
    row = {"point_id": task.point.point_id, "index": task.point.index}
    row.update({k: float(v) for k, v in zip(task.keys, task.point.values)})
    row["method"] = task.method
    if result is None:
        row.update(factor=math.nan, lower=math.nan, upper=math.nan, verdict="not decided", no_load=False)
        row.update(outcome="failed", converged=False, certified=False, bracket_gap=math.nan, iterations=-1)
        row.update(n_cells=-1, n_dofs=-1, warnings="", refinement="", levels=-1)
    else:
        sts = _statuses(result)
        outcomes = [s["outcome"] for s in sts] or ["exact"]
        row.update(
            factor=float(result.safety_factor),
            lower=_number(result.lower),
            upper=_number(result.upper),
            verdict=result.verdict,
            no_load=bool(result.no_load),
            outcome=max(
                outcomes, key=lambda o: _OUTCOME_ORDER.index(o) if o in _OUTCOME_ORDER else len(_OUTCOME_ORDER)
            ),
            converged=all(bool(s.get("converged")) for s in sts),
            certified=all(bool(s.get("certified")) for s in sts),
            bracket_gap=_number(result.relative_gap),
            iterations=int(sum(s.get("iterations") or 0 for s in sts)),
            n_cells=int(result.n_cells),
            n_dofs=int(result.n_dofs),
            warnings="; ".join(result.warnings),
        )
        row.update(refinement_columns(result))
    row.update(seconds=float(seconds[0]), cpu_seconds=float(seconds[1]), compiled=bool(compiled))
    row.update(worker=_worker_name(), error=error)
    return row
