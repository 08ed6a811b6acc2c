"""The safety factor of a problem: one entry point for every method.

    safety_factor(problem, method="p1")                    continuous P1 upper bound
    safety_factor(problem, method="p1-discontinuous")      discontinuous P1 upper bound
    safety_factor(problem, method="sheet")                 exact 1D interval formula (intervals only)
    safety_factor(problem, method="dvds")                  rigid pieces on a searched split (package dvds;
                                                           solver_options = dvds_safety_factor keywords)
    safety_factor(problem, method="static")                certified lower bound (onset.static)
    safety_factor(problem, method="bracket", refine=...)   lower <= lambda_c <= upper (onset.adaptive)

Each returns a ``SafetyFactor`` with the factor, flows (factor < 1), the solver
status, the mesh sizes, the bounds and the onset mechanism. An unconverged
solve raises ``SolverError``; it is never reported as a result.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field


from .constitutive import ShallowLaw
from .discretization import LayerIntegrals, layer_integrals
from .kinematic import OPERATORS, KinematicResult, OnsetMechanism, SolverError, SolverStatus, solve_kinematic
from .mesh import Mesh, build_mesh
from .problem import Problem, ProblemError
from .thickness import sheet_thickness, thickness_from_spec

KINEMATIC_METHODS = tuple(OPERATORS)  # "p1", "p1-discontinuous"
BOUND_METHODS = ("static", "bracket")  # certified lower bound, and lower + upper (onset.static, onset.adaptive)
METHODS = KINEMATIC_METHODS + ("sheet", "dvds") + BOUND_METHODS


@dataclass(frozen=True)
class Discretisation:
    """A problem on its mesh: what every solver (onset, dvds, dynamics) shares."""

    problem: Problem
    mesh: Mesh
    thickness: object  # ThicknessFunction or MeshThickness
    law: ShallowLaw
    layer: LayerIntegrals


def discretise(problem: Problem, mesh: Mesh | None = None, thickness=None) -> Discretisation:
    """Mesh the problem (unless a mesh is given) and integrate the layer on it."""
    if mesh is None:
        mesh = build_mesh(problem.domain, problem.walls, resolve=problem.resolve)
    if thickness is None:
        thickness = thickness_from_spec(problem.thickness, problem.domain.dim, resolve=problem.resolve)
    law = ShallowLaw.from_problem(problem)
    layer = layer_integrals(mesh, thickness, law)
    return Discretisation(problem=problem, mesh=mesh, thickness=thickness, law=law, layer=layer)


@dataclass(frozen=True)
class SafetyFactor:
    """Result of a safety-factor computation (the factor is dimensionless)."""

    safety_factor: float          # inf when there is no load
    method: str
    status: SolverStatus | None
    n_cells: int
    n_dofs: int
    solve_seconds: float
    upper: float | None
    lower: float | None
    no_load: bool = False
    mechanism: OnsetMechanism | None = None
    discretisation: Discretisation | None = None
    details: dict = field(default_factory=dict)
    stress: object = None  # StressField of the static lower bound (onset.static), else None

    @property
    def flows(self) -> bool:
        return bool(self.safety_factor < 1.0)

    @property
    def converged(self) -> bool:
        return self.status is None or self.status.converged


def safety_factor(problem: Problem, method: str = "p1", mesh: Mesh | None = None,
                  thickness=None, solver_options: dict | None = None,
                  discretisation: Discretisation | None = None, refine: str | None = None,
                  target_gap: float = 0.02, max_cells: int = 20000,
                  upper_method: str = "p1", static_degree: int | None = None) -> SafetyFactor:
    """Safety factor lambda_c of the layer at rest (MODEL.md section 3).

    method "static": certified lower bound; "bracket": lower and upper (``upper_method``
    "p1" or "p1-discontinuous") on the same mesh, factor = upper. ``refine="adaptive"``
    (or "uniform") refines until the relative gap <= ``target_gap`` or ``max_cells``
    (onset.adaptive); with a kinematic method it brackets with that method as the upper bound.
    ``static_degree`` 1 (linear stress per cell) or 2 (quadratic, second order; onset.static);
    default 2 with ``refine`` (small meshes), 1 otherwise (fast on large meshes)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} (expected one of {METHODS})")
    t0 = time.perf_counter()
    if method == "sheet":
        return _sheet(problem, thickness, t0)
    if method == "dvds":  # rigid pieces on a searched split (package dvds, imported only here)
        import inspect
        from dvds.report import dvds_safety_factor
        allowed = set(inspect.signature(dvds_safety_factor).parameters) - {"problem", "mesh", "thickness",
                                                                          "discretisation"}
        unknown = sorted(set(solver_options or {}) - allowed)
        if unknown:
            raise ValueError(f"method 'dvds': unknown option(s) {unknown} (allowed: {sorted(allowed)})")
        return dvds_safety_factor(problem, mesh=mesh, thickness=thickness, discretisation=discretisation,
                                  **(solver_options or {}))
    if method in BOUND_METHODS or refine is not None:  # certified brackets (onset.adaptive)
        from .adaptive import bracket_safety_factor
        return bracket_safety_factor(problem, method, mesh=mesh, thickness=thickness,
                                     discretisation=discretisation, refine=refine, target_gap=target_gap,
                                     max_cells=max_cells, upper_method=upper_method,
                                     solver_options=solver_options, static_degree=static_degree)
    disc = discretisation or discretise(problem, mesh, thickness)
    res: KinematicResult = solve_kinematic(OPERATORS[method](disc.mesh, disc.layer, problem.walls), solver_options)
    if res.status is not None and not res.status.converged:
        raise SolverError(f"{res.status.solver} did not converge on the {method} problem "
                          f"(status {res.status.status}, {res.status.iterations} iterations, "
                          f"relative primal-dual gap {res.status.relative_gap})")
    elapsed = time.perf_counter() - t0
    return SafetyFactor(safety_factor=res.factor, method=method, status=res.status,
                        n_cells=int(disc.mesh.t.shape[1]), n_dofs=res.n_dofs, solve_seconds=elapsed,
                        upper=None if res.no_load else res.factor, lower=None, no_load=res.no_load,
                        mechanism=res.mechanism, discretisation=disc)


def _sheet(problem: Problem, thickness, t0) -> SafetyFactor:
    from .sheet import interval_factor
    dom = problem.domain
    if dom.shape != "interval":
        raise ProblemError("method 'sheet': needs domain.shape = 'interval'")
    h = sheet_thickness(problem, thickness)
    law = ShallowLaw.from_problem(problem)
    res = interval_factor(law, h, dom.length, dom.origin[0],
                          walls=tuple(w.start[0] for w in problem.walls))
    elapsed = time.perf_counter() - t0
    f = res.factor
    return SafetyFactor(safety_factor=f, method="sheet", status=None, n_cells=0, n_dofs=2,
                        solve_seconds=elapsed, upper=None if res.no_load else f,
                        lower=None if res.no_load else f, no_load=res.no_load,
                        details={"interval": [res.a, res.b], "sign": res.sign,
                                 "mechanism": res.mechanism, "n_samples": res.n_samples})
