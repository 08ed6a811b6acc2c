"""Methods "p1" and "p1-discontinuous": the finite-element upper bounds (onset.bounds.kinematic)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from onset.bounds.kinematic import OPERATORS, solve_kinematic
from onset.fem import discretise
from onset.fem.thickness import cell_thickness_range
from onset.mesh import max_edge_length

from .registry import Method, register
from .result import SafetyFactor


@dataclass(frozen=True)
class KinematicOptions:
    """solver_settings: conic solver settings (``onset.conic``; e.g. {"solver": "SCS", ...})."""

    solver_settings: dict | None = None


MIN_CELLS_ACROSS = 8  # fewer cells than this across the domain: too coarse for one factor
MAX_CELL_THICKNESS_CHANGE = 0.25  # largest change of h within one cell, relative to max h


def resolution_warnings(disc) -> tuple[str, ...]:
    """Warnings for a single upper bound on a mesh too coarse to resolve the layer: few cells across
    the domain, or a thickness that changes by more than MAX_CELL_THICKNESS_CHANGE of its maximum
    within one cell. (An upper bound stays an upper bound; a coarse one can be far above lambda_c.)"""
    mesh = disc.mesh
    extent = np.ptp(mesh.p, axis=1)
    across = float(extent.min()) / max_edge_length(mesh) if mesh.p.shape[0] == 2 else mesh.t.shape[1]
    out = []
    if across < MIN_CELLS_ACROSS:
        out.append(
            f"coarse mesh: only {across:.3g} cells across the domain; this upper bound may lie far above "
            "lambda_c (refine, or use --method bracket to get a certified bracket)"
        )
    hlo, hhi = cell_thickness_range(mesh, disc.thickness)
    top = float(hhi.max(initial=0.0))
    if top > 0:
        change = float(np.max(hhi - hlo)) / top
        if change > MAX_CELL_THICKNESS_CHANGE:
            out.append(
                f"coarse mesh: the thickness changes by up to {100 * change:.0f} % of its maximum within "
                "one cell; this upper bound may lie far above lambda_c (refine the mesh)"
            )
    return tuple(out)


def unconverged_warning(status) -> tuple[str, ...]:
    """The warning of a rigorous bound whose solve stopped short of the discrete optimum."""
    if status is None or status.converged:
        return ()
    return (f"solver: {status.note}",)


def kinematic_safety_factor(
    problem, options: KinematicOptions, *, method: str, mesh=None, thickness=None, discretisation=None
) -> SafetyFactor:
    t0 = time.perf_counter()
    disc = discretisation or discretise(problem, mesh, thickness, skip_dry_walls=True)
    res = solve_kinematic(OPERATORS[method](disc.mesh, disc.layer, disc.walls), options.solver_settings)
    return kinematic_result(disc, res, method, time.perf_counter() - t0)


def kinematic_result(disc, res, method: str, seconds: float) -> SafetyFactor:
    """The SafetyFactor of a kinematic solve ``res`` on ``disc``, with its warnings (the one place
    that builds it: ``onset report`` and ``onset sweep`` print the same)."""
    return SafetyFactor(
        safety_factor=res.factor,
        method=method,
        status=res.status,
        n_cells=int(disc.mesh.t.shape[1]),
        n_dofs=res.n_dofs,
        solve_seconds=seconds,
        upper=None if res.no_load else res.factor,
        lower=None,
        no_load=res.no_load,
        mechanism=res.mechanism,
        discretisation=disc,
        warnings=unconverged_warning(res.status) + resolution_warnings(disc),
    )


def _p1(problem, options, **kw):
    return kinematic_safety_factor(problem, options, method="p1", **kw)


def _p1_discontinuous(problem, options, **kw):
    return kinematic_safety_factor(problem, options, method="p1-discontinuous", **kw)


register(Method("p1", _p1, KinematicOptions, "continuous P1 velocities (the dynamics' space)", "upper"))
register(
    Method(
        "p1-discontinuous",
        _p1_discontinuous,
        KinematicOptions,
        "discontinuous P1 velocities with jumps on the facets",
        "upper",
    )
)
