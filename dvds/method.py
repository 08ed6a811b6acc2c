"""DVDS as a safety-factor method: ``safety_factor(problem, "dvds", **DvdsOptions fields)``.

``dvds_safety_factor`` searches the default split families (or the given ones),
keeps the lowest factor (an upper bound of lambda_c), and returns an
``onset.methods.SafetyFactor`` whose ``details`` hold the best split (pieces as
coordinate rings, rigid motions a + w e3 x (x - x0) / ell of each piece), the
evaluations made, the time, the evaluations per second, the result of every
family and, for comparison, the P1 finite-element factor on the same mesh.
The best split is drawn over the thickness map with the rigid
velocities of the pieces (the picture: ``onset.reports.dvds_figures``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from onset.bounds.kinematic import OnsetMechanism
from onset.conic import SolverError
from onset.fem import discretise
from onset.methods.kinematic import unconverged_warning
from onset.methods.registry import Method, register, safety_factor
from onset.methods.result import SafetyFactor
from onset.model import ProblemError

from .geometry import Family, parse_family
from .search import available_cores, search_families

DEFAULT_FAMILIES_2D = ("line", "lines-2", "star-2", "voronoi-3")
DEFAULT_FAMILIES_1D = ("points-2",)


@dataclass(frozen=True)
class DvdsOptions:
    """The search of ``dvds_safety_factor``: families (e.g. ["line", "lines-2", "star-2",
    "voronoi-3"], 1D ["points-2"]), n_starts, n_polish, polish_iterations, seed, workers (None:
    all cores), progress (a bar), translation_only, compare_p1 (the P1 factor of the same mesh
    in the details), friction_cells (coarse friction rows during the search)."""

    families: tuple | list | None = None
    n_starts: int = 48
    n_polish: int = 2
    polish_iterations: int = 120
    seed: int = 0
    workers: int | None = None
    progress: bool = True
    translation_only: bool = False
    compare_p1: bool = True
    friction_cells: int | None = 12


def _families(families, dim: int) -> list[Family]:
    """The split families to search (the defaults of the dimension), checked against it."""
    fams = families or (DEFAULT_FAMILIES_1D if dim == 1 else DEFAULT_FAMILIES_2D)
    try:
        fams = [f if isinstance(f, Family) else parse_family(f) for f in fams]
    except ValueError as exc:
        raise ProblemError(f"dvds families: {exc}") from None
    for f in fams:
        if (f.name == "points") != (dim == 1):
            raise ProblemError(
                f"dvds families: {f.label()!r} does not split a "
                f"{'interval' if dim == 1 else 'plan-view domain'} "
                f"(use {'points-N' if dim == 1 else 'line, lines-N, spline-K, star-M, voronoi-N'})"
            )
    return fams


def _search(disc, options: DvdsOptions, fams: list[Family], workers: int):
    if options.friction_cells is not None and int(options.friction_cells) < 1:
        raise ProblemError(
            f"dvds friction_cells: must be >= 1 (or None: one row per mesh vertex), got {options.friction_cells}"
        )
    n_polish, iterations = options.n_polish, options.polish_iterations
    if disc.mesh.p.shape[0] == 1:  # evaluations cost about a millisecond: polish to round-off
        n_polish, iterations = max(n_polish, 4), max(iterations, 600)
    best, results = search_families(
        disc,
        fams,
        n_starts=options.n_starts,
        n_polish=n_polish,
        polish_iterations=iterations,
        seed=options.seed,
        workers=workers,
        progress=options.progress,
        translation_only=options.translation_only,
        friction_cells=options.friction_cells,
    )
    if not math.isfinite(best.factor) and not best.best.result.no_load:
        # every split failed (lost cuts, solver failures): that is not "no load"
        raise SolverError(
            f"dvds: no split of the families {[f.label() for f in fams]} could be evaluated "
            f"({sum(r.failures for r in results)} failed evaluations)"
        )
    return best, results


def _search_details(best, results, options: DvdsOptions, workers: int, dim: int) -> dict:
    ev = best.best
    search_seconds = sum(r.seconds for r in results)
    n_eval = sum(r.evaluations for r in results)
    details = {
        "family": best.family.label(),
        "params": ev.params.tolist(),
        "translation_only": bool(options.translation_only or dim == 1),
        "evaluations": n_eval,
        "failed_evaluations": sum(r.failures for r in results),
        "search_seconds": search_seconds,
        "evaluations_per_second": n_eval / search_seconds if search_seconds > 0 else None,
        "workers": workers,
        "seed": options.seed,
        "friction_cells": options.friction_cells,
        "families": [
            {
                "family": r.family.label(),
                "factor": r.factor,
                "evaluations": r.evaluations,
                "seconds": r.seconds,
                "params": r.best.params.tolist(),
            }
            for r in results
        ],
        "friction_dissipation": ev.result.friction_dissipation,
        "jump_dissipation": ev.result.jump_dissipation,
    }
    if ev.motion is not None:
        details["pieces"] = _pieces_json(ev, dim)
        details["ell"] = ev.motion.ell
    return details


def _p1_comparison(problem, disc, factor: float) -> dict:
    """The P1 finite-element factor of the same mesh, for comparison."""
    t1 = time.perf_counter()
    try:
        p1 = safety_factor(problem, "p1", discretisation=disc)
    except SolverError as exc:
        return {"p1_factor": None, "p1_error": str(exc)}
    return {
        "p1_factor": p1.safety_factor,
        "p1_seconds": time.perf_counter() - t1,
        "dvds_over_p1": factor / p1.safety_factor if p1.safety_factor > 0 else None,
    }


def dvds_safety_factor(
    problem, options: DvdsOptions | None = None, *, mesh=None, thickness=None, discretisation=None
) -> SafetyFactor:
    """The DVDS upper bound of lambda_c (docs/model.md, section 7) as a SafetyFactor.

    options.friction_cells: during the search the friction rows are collapsed onto a coarse
    grid (``dvds.quadrature.FrictionGrid``, a looser rigorous bound and a smaller SOCP); the best
    split is re-evaluated with one row per mesh vertex. None: always one row per mesh vertex.
    The factor is j / L of the best split's rigid motion: an upper bound whatever the accuracy of
    its SOCP (the status says whether it converged; a warning when it did not). On a ``[bed]`` each
    piece carries a rigid motion in space lifted to the facets (``dvds.bed_quadrature``; 1D: one speed
    along the bed), with every term of its dissipation counted; no coarse friction grid there.
    """
    options = options or DvdsOptions()
    t0 = time.perf_counter()
    disc = discretisation or discretise(problem, mesh, thickness)
    dim = disc.mesh.p.shape[0]
    workers = available_cores() if options.workers is None else options.workers
    best, results = _search(disc, options, _families(options.families, dim), workers)
    ev, f = best.best, best.factor
    details = _search_details(best, results, options, workers, dim)
    if options.compare_p1 and math.isfinite(f):
        details.update(_p1_comparison(problem, disc, f))
    no_load = not math.isfinite(f)
    return SafetyFactor(
        safety_factor=f,
        method="dvds",
        status=ev.result.status,
        n_cells=int(disc.mesh.t.shape[1]),
        n_dofs=0 if ev.motion is None else len(ev.motion.z),
        solve_seconds=time.perf_counter() - t0,
        upper=None if no_load else f,
        lower=None,
        no_load=no_load,
        mechanism=_mechanism(disc, ev) if ev.motion is not None else None,
        discretisation=disc,
        details=details,
        warnings=unconverged_warning(ev.result.status),
    )


def _pieces_json(ev, dim):
    out = []
    m = ev.motion
    for k, q in enumerate(ev.pieces):
        zk = m.z[k * m.dofs : (k + 1) * m.dofs]
        item = {"centroid": m.centroids[k].tolist(), "motion": zk.tolist()}
        if m.bed_motion is not None:  # the rigid motion in space (A, Omega); the plan-view a, w for the pictures
            A, W = m.bed_motion[k][:3], (m.bed_motion[k][3:] if m.dofs == 6 else np.zeros(3))
            item["motion_in_space"] = m.bed_motion[k].tolist()
            item["motion"] = [float(A[0]), float(A[1])] + ([float(W[2])] if m.dofs == 6 else [])
        if dim == 1:
            item["interval"] = list(q)
        else:
            import shapely

            item["rings"] = [
                np.asarray(r.coords).tolist() for g in shapely.get_parts(q) for r in [g.exterior, *g.interiors]
            ]
            item["area"] = float(q.area)
        out.append(item)
    return out


def _node_piece(disc, ev) -> np.ndarray:
    P = disc.mesh.p.T
    owner = np.full(len(P), -1)
    if P.shape[1] == 1:
        for k, (a, b) in enumerate(ev.pieces):
            owner[(owner < 0) & (P[:, 0] >= a - 1e-12) & (P[:, 0] <= b + 1e-12)] = k
        return owner
    import shapely

    for k, q in enumerate(ev.pieces):
        hit = shapely.intersects_xy(q.buffer(1e-9 * ev.motion.ell), P[:, 0], P[:, 1])
        owner[(owner < 0) & hit] = k
    return owner


def _mechanism(disc, ev) -> OnsetMechanism:
    """Nodal velocities of the rigid pieces (for the generic mechanism picture) and the
    basal friction dissipation per cell (vertex rule, W per unit load power)."""
    owner = _node_piece(disc, ev)
    P = disc.mesh.p.T
    dim = P.shape[1]
    v = np.zeros((len(P), dim))
    for k in range(len(ev.pieces)):
        sel = owner == k
        if np.any(sel):  # on a bed, the nodal (projected) velocity of the piece's lifted field
            nodal = ev.motion.node_velocity
            v[sel] = ev.motion.velocity(k, P[sel]) if nodal is None else nodal[k][sel]
    speed = np.linalg.norm(v, axis=1)
    fr = np.sum(disc.layer.F * speed[disc.mesh.t.T], axis=1)
    m = disc.mesh.t.shape[1]
    return OnsetMechanism(
        velocity=v,
        discontinuous=False,
        dissipation=fr,
        jump_dissipation=np.zeros(0),
        strain_rate=np.zeros((m, 3 if dim == 2 else 1)),
    )


def _dvds(problem, options: DvdsOptions, *, mesh=None, thickness=None, discretisation=None):
    return dvds_safety_factor(problem, options, mesh=mesh, thickness=thickness, discretisation=discretisation)


register(Method("dvds", _dvds, DvdsOptions, "rigid pieces on a searched split of the domain (DVDS)", "upper"))
