"""Methods "static" (certified lower bound) and "bracket" (lower <= lambda_c <= upper), with optional
adaptive or uniform refinement (onset.bounds.static, onset.bounds.bracket)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from onset.bounds.bracket import BracketRun, bracket_factor, relative_gap
from onset.bounds.static import StaticResult, default_weight, solve_static_with_fallback
from onset.conic import SolverError
from onset.fem import discretise
from onset.fem.thickness import as_function
from onset.model import MeshThickness

from .kinematic import unconverged_warning
from .registry import Method, register
from .result import SafetyFactor


@dataclass(frozen=True)
class BracketOptions:
    """refine: None, "adaptive" or "uniform" (refine until the relative gap <= target_gap or the
    next mesh would exceed max_cells); upper_method: "p1" or "p1-discontinuous"; static_degree:
    1 (linear per cell) or 2 (quadratic; the default with refine and on intervals);
    static_weight: "auto" (S = pbar(h) Q with refine and for a cohesionless layer, a polynomial S
    otherwise), "none" or "pressure" (``onset.bounds.static``); solver_settings: conic solver
    settings (``onset.conic``); on_step: called with every level's ``BracketStep`` (progress)."""

    refine: str | None = None
    target_gap: float = 0.02
    max_cells: int = 20000
    upper_method: str = "p1"
    static_degree: int | None = None
    static_weight: str = "auto"
    solver_settings: dict | None = None
    on_step: Callable | None = field(default=None, compare=False, repr=False)

    def degree(self, dim: int = 2) -> int:
        """Quadratic where the meshes stay small (refinement, intervals), linear otherwise."""
        return self.static_degree or (2 if self.refine is not None or dim == 1 else 1)

    def weight(self, disc) -> str:
        """S = pbar(h) Q under refinement (it reached every measured target gap on fewer cells) and
        for a cohesionless law; else the law's default (``onset.bounds.static.default_weight``). A
        uniform layer gets the polynomial S: with pbar constant it is the same field, cheaper. So
        does a thickness interpolating survey data (with cohesion): S = pbar(h) Q models grad h by a
        polynomial per cell, which fails on the cells that a kink of the data crosses, and those
        cells cap lambda (the site example: 0.34 <= lambda <= 0.70 on 2 x 10^4 cells in 11 min,
        against 0.690 <= lambda <= 0.703 on 5295 cells in 10 s with the polynomial S)."""
        if self.static_weight != "auto":
            return self.static_weight
        h = disc.layer.h_nodes
        uniform = h.size > 0 and float(h.max() - h.min()) <= 1e-12 * float(h.max())
        data = getattr(disc.thickness, "interpolates_data", False)
        smooth_field = self.refine is not None and not uniform and not data
        return "pressure" if smooth_field else default_weight(disc.law)


def static_details(st: StaticResult) -> dict:
    return {
        "status": st.status.to_dict() if st.status else None,
        "raw_factor": st.raw_factor,
        "degree": st.stress.degree if st.stress is not None else None,
        "weight": st.stress.weight if st.stress is not None else None,
        "equality_residual": st.equality_residual,
        "n_dofs": st.n_dofs,
    }


def _static_field(disc, options: BracketOptions, weight: str):
    """The certified static field of ``weight`` on ``disc`` at the options' degree (with the
    solver's fallbacks, ``onset.bounds.static.solve_static_with_fallback``)."""
    return solve_static_with_fallback(
        disc.mesh,
        disc.thickness,
        disc.law,
        disc.walls,
        options.solver_settings,
        degree=options.degree(disc.mesh.p.shape[0]),
        weight=weight,
        bed=disc.layer.bed,
    )


def _static_only(problem, disc, options: BracketOptions, t0: float) -> SafetyFactor:
    st = _static_field(disc, options, options.weight(disc))
    return SafetyFactor(
        safety_factor=st.factor,
        method="static",
        status=st.status,
        n_cells=int(disc.mesh.t.shape[1]),
        n_dofs=st.n_dofs,
        solve_seconds=time.perf_counter() - t0,
        upper=None,
        lower=None if st.no_load else st.factor,
        no_load=st.no_load,
        discretisation=disc,
        details=static_details(st),
        stress=st.stress,
        warnings=unconverged_warning(st.status),
    )


def _bracket_details(run: BracketRun, options: BracketOptions, lower: float, upper: float) -> dict:
    st, kin = run.static, run.kinematic
    gap = relative_gap(lower, upper)
    details = {
        "relative_gap": gap,
        "upper_method": options.upper_method,
        "lower_method": "static",
        "refine": options.refine,
        "static": static_details(st),
        "upper_status": kin.status.to_dict() if kin.status else None,
        "history": [h.to_dict() for h in run.history],
        "failure": run.failure,
    }
    if run.on_bed:
        details["bracket_of"] = bed_note(run)
    if options.refine is not None:
        details.update(
            target_gap=options.target_gap, max_cells=options.max_cells, reached_target=bool(gap <= options.target_gap)
        )
    return details


def bed_note(run: BracketRun) -> str:
    """What a bracket on a bed is of: the layer on the piecewise-flat bed of the reported mesh."""
    n = int(run.discretisation.mesh.t.shape[1])
    note = f"the bracket is of the layer on the piecewise-flat bed of its mesh ({n} cells; the bed at its nodes)"
    if len(run.history) > 1:
        note += (
            "; every refinement level interpolates the bed anew, so each level bounds its own bed's factor "
            "and the bounds of different levels are not combined (the last level's pair is reported)"
        )
    return note


def bracket_safety_factor(
    problem, options: BracketOptions, *, method: str = "bracket", mesh=None, thickness=None, discretisation=None
) -> SafetyFactor:
    """``safety_factor`` for "static" / "bracket": factor = lower bound ("static") or upper bound
    ("bracket"); both bounds set once both were computed (always with refine). The static field
    is in ``.stress``, the kinematic mechanism in ``.mechanism``."""
    t0 = time.perf_counter()
    disc = discretisation or discretise(problem, mesh, thickness, skip_dry_walls=True)
    if options.refine is not None and isinstance(disc.thickness, MeshThickness):  # a function, to refine on
        disc = discretise(problem, disc.mesh, as_function(disc.mesh, disc.thickness), skip_dry_walls=True)
    if method == "static" and options.refine is None:
        return _static_only(problem, disc, options, t0)
    run = bracket_factor(
        problem,
        disc,
        upper_method=options.upper_method,
        refine=options.refine,
        target_gap=options.target_gap,
        max_cells=options.max_cells,
        solver_settings=options.solver_settings,
        static_degree=options.degree(disc.mesh.p.shape[0]),
        static_weight=options.weight(disc),
        on_step=options.on_step,
    )
    run = _other_field(run, options)
    st, kin = run.static, run.kinematic
    if kin.no_load != st.no_load:
        raise SolverError(
            f"the bounds disagree on the load: static {'no load' if st.no_load else st.factor}, "
            f"kinematic {'no load' if kin.no_load else kin.factor}"
        )
    no_load = bool(kin.no_load and st.no_load)
    lower, upper = run.best_bounds
    if relative_gap(lower, upper) < -1e-6:
        raise SolverError(
            f"lower bound {lower:.10g} exceeds upper bound {upper:.10g}: the discretisations are inconsistent"
        )
    warnings = unconverged_warning(st.status) + unconverged_warning(kin.status)
    if run.failure:
        warnings += (run.failure + "; the bracket is the best one reached before it",)
    if run.on_bed and len(run.history) > 1:
        warnings += (bed_note(run),)
    return SafetyFactor(
        safety_factor=lower if method == "static" else upper,
        method=method,
        status=st.status if method == "static" else kin.status,
        n_cells=int(run.discretisation.mesh.t.shape[1]),
        n_dofs=st.n_dofs + kin.n_dofs,
        solve_seconds=time.perf_counter() - t0,
        upper=None if no_load else upper,
        lower=None if no_load else lower,
        no_load=no_load,
        mechanism=kin.mechanism,
        discretisation=run.discretisation,
        details=_bracket_details(run, options, lower, upper),
        stress=st.stress,
        warnings=warnings,
    )


def _other_field(run: BracketRun, options: BracketOptions) -> BracketRun:
    """Without refinement and with the automatic field, a bracket that does not decide
    (lower < 1 <= upper) gets the other static field on the same mesh too (S = pbar(h) Q after a
    polynomial S, or the reverse), and keeps the larger lower bound: both certify the same
    lambda_c. The automatic choice is not the better one everywhere (a dome in a bowl: 0.233 with
    the polynomial S, 2.12 with pbar(h) Q on 404 cells, degree 1). A uniform layer has one field."""
    disc, st = run.discretisation, run.static
    lower, upper = run.best_bounds
    h = disc.layer.h_nodes
    uniform = h.size == 0 or float(h.max() - h.min()) <= 1e-12 * float(h.max())
    if options.refine is not None or options.static_weight != "auto" or uniform or not lower < 1.0 <= upper:
        return run
    first = st.stress.weight if st.stress is not None else options.weight(disc)
    try:
        other = _static_field(disc, options, "none" if first == "pressure" else "pressure")
    except SolverError:
        return run
    if other.no_load or not other.factor > st.factor:
        return run
    last = run.history[-1]
    gap = None if last.upper is None else relative_gap(other.factor, last.upper)
    step = replace(last, lower=other.factor, gap=gap, static_solved=True)
    return replace(run, static=other, history=(*run.history[:-1], step))


def _static(problem, options, **kw):
    return bracket_safety_factor(problem, options, method="static", **kw)


register(Method("static", _static, BracketOptions, "certified lower bound (equilibrium elements)", "lower"))
register(
    Method(
        "bracket",
        bracket_safety_factor,
        BracketOptions,
        "certified lower bound and kinematic upper bound on the same mesh",
        "bracket",
    )
)
