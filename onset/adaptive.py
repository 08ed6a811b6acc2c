"""Certified brackets lower <= lambda_c <= upper, and their adaptive refinement.

``bracket_factor`` solves the static (lower-bound) problem of ``onset.static``
and a kinematic (upper-bound) problem of ``onset.kinematic`` on the same
discretisation. With ``refine="adaptive"`` it then refines the cells that carry
the largest share of the gap and repeats until the relative gap
(upper - lower) / upper is below ``target_gap`` or the next mesh would exceed
``max_cells``; ``refine="uniform"`` refines every cell (the reference to beat).

The share of the gap (``gap_indicator``). For the p1 mechanism v (L(v) = 1) and the
static field (S, lambda_s), tau = div S + lambda_s f(h), N' = S + lambda_s pbar I:

    eta_T = 2 K_T ||d_T||_s + sum_i F_{T,i} |v_i|  -  [ d_T : int_T N' + int_T tau . v ]
          = 2 K_T ||d_T||_s + sum_i F_{T,i} |v_i|  -  [ d_T : (|T| mean_a C_a + lambda_s P_T I)
                                                        + |T| sum_ij M_ij div S(x_j) . v_i
                                                        + lambda_s sum_i G_{T,i} v_{i,1} ]

(C_a the control points of S: the vertex values for linear S, all Bernstein basis functions
having the same integral; M_ij = (1 + delta_ij) / (nv (nv + 1)) the P1 mass matrix over |T|.)

The traction conditions make the facet terms of int S : d(v) cancel, so
sum_T eta_T = j(v) - lambda_s L(v) = upper - lower exactly (tested). Cells are
marked by Doerfler's rule (the fewest cells holding a fraction ``bulk`` of
sum max(eta_T, 0), normalised, plus the normalised ``resistance_share`` of the static
field: the dual multipliers of the static cones times their right-hand sides, i.e. where
the lower bound spends its resistance) and refined with skfem's conforming ``refined(marked)``
(new nodes are edge midpoints, so walls and the polygonal boundary stay resolved;
on intervals the marked cells are bisected). For the p1-discontinuous upper
bound the indicator is the plastic dissipation of its mechanism per cell,
weighted by the yield utilisation of the static field (1/2 + utilisation/2).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from .constitutive import shallow_strain_norm
from .kinematic import OPERATORS, KinematicResult, SolverError, solve_kinematic
from .mesh import Mesh
from .problem import Problem, ProblemError
from .static import StaticResult, solve_static
from .thickness import MeshThickness

REFINE_MODES = (None, "adaptive", "uniform")
KINEMATIC_RETRIES = ({"tol_gap_rel": 1e-10, "tol_gap_abs": 1e-10}, {"equilibrate_enable": False})
UPPER_GAP_ACCEPTED = 1e-4  # dual gap of the kinematic solve accepted inside a bracket (see _solve_pair)


@dataclass(frozen=True)
class BracketStep:
    """One mesh of a refinement history."""

    n_cells: int
    lower: float
    upper: float
    gap: float
    seconds: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def relative_gap(lower: float, upper: float) -> float:
    """(upper - lower) / upper (0 when both are infinite: no load)."""
    if math.isinf(upper) and math.isinf(lower):
        return 0.0
    if not upper > 0 or math.isinf(upper):
        return math.inf
    return (upper - lower) / upper


def gap_indicator(disc, static: StaticResult, kin: KinematicResult) -> np.ndarray:
    """Share eta_T (W, for L(v) = 1) of the gap upper - lower carried by each cell (module docstring)."""
    mesh, layer = disc.mesh, disc.layer
    m, nv = mesh.t.shape[1], mesh.t.shape[0]
    dim = mesh.p.shape[0]
    if static.stress is None or kin.mechanism is None:
        return np.zeros(m)
    mech = kin.mechanism
    S = static.stress.total  # (m, nv, ncomp)
    lam = static.factor
    if mech.discontinuous:
        eta = np.array(mech.dissipation, dtype=float)
        util = 1.0 - np.clip(static.stress.slack, 0.0, 1.0)
        return eta * (0.5 + 0.5 * util) if eta.sum() > 0 else util
    v = mech.velocity  # (n_nodes, dim)
    vT = v[mesh.t]     # (nv, m, dim)
    d = mech.strain_rate  # (m, 3) or (m, 1)
    if dim == 1:
        dn = np.abs(d[:, 0])
    else:
        dn = shallow_strain_norm(d)
    speed = np.linalg.norm(vT, axis=2).T  # (m, nv)
    j_T = 2 * layer.K * dn + np.sum(layer.F * speed, axis=1)
    area = layer.area
    st = static.stress
    ctrl = st.control if st.control is not None else S
    Sbar = ctrl.mean(axis=1)  # (m, ncomp): every Bernstein basis function has the same integral
    if dim == 1:
        power_N = d[:, 0] * (area * Sbar[:, 0] + lam * layer.P)
    else:
        # N' : d with (N11, N22, N12) and d = (d11, d22, d12): N11 d11 + N22 d22 + 2 N12 d12
        N11 = area * Sbar[:, 0] + lam * layer.P
        N22 = area * Sbar[:, 1] + lam * layer.P
        N12 = area * Sbar[:, 2]
        power_N = N11 * d[:, 0] + N22 * d[:, 1] + 2 * N12 * d[:, 2]
    # int_T div S . v with div S and v linear: mass matrix |T| (1 + delta_ij) / ((nv)(nv + 1))
    div_v = st.divergence  # (m, nv, dim)
    M = (np.ones((nv, nv)) + np.eye(nv)) / (nv * (nv + 1))
    power_div = area * np.einsum("mjd,ji,imd->m", div_v, M, vT)
    power_tau = power_div + lam * np.sum(layer.G * vT[:, :, 0].T, axis=1)
    return j_T - power_N - power_tau


def refinement_indicator(disc, static: StaticResult, kin: KinematicResult) -> np.ndarray:
    """Normalised gap share (kinematic side) plus normalised resistance share of the static
    field (where the lower bound is limited): both halves of the gap get refined."""
    e = np.maximum(gap_indicator(disc, static, kin), 0.0)
    out = e / e.sum() if e.sum() > 0 else np.zeros_like(e)
    if static.stress is not None:
        w = np.maximum(static.stress.resistance_share, 0.0)
        if w.sum() > 0:
            out = out + w / w.sum()
    return out


def doerfler_marking(eta: np.ndarray, bulk: float = 0.5, max_marked: int | None = None,
                     min_marked: int = 1) -> np.ndarray:
    """Indices of the fewest cells whose positive indicators add up to ``bulk`` of the total
    (at least ``min_marked``, at most ``max_marked``, largest indicators first)."""
    e = np.maximum(np.asarray(eta, dtype=float), 0.0)
    if not e.sum() > 0:
        return np.arange(len(e))
    order = np.argsort(-e, kind="stable")
    csum = np.cumsum(e[order])
    k = max(int(np.searchsorted(csum, bulk * csum[-1]) + 1), min_marked)
    if max_marked is not None:
        k = max(1, min(k, max_marked))
    return np.sort(order[:k])


def refine_cells(mesh: Mesh, marked: np.ndarray) -> Mesh:
    """Conforming refinement of the marked cells (skfem: red-green-blue on triangles, bisection on lines)."""
    return mesh.refined(np.asarray(marked, dtype=np.int64))


def _solve_pair(disc, walls, upper_method, solver_options, static_degree=1):
    t0 = time.perf_counter()
    st = solve_static(disc.mesh, disc.thickness, disc.law, walls, solver_options, degree=static_degree)
    ops = OPERATORS[upper_method](disc.mesh, disc.layer, walls)
    kin = solve_kinematic(ops, solver_options)
    if kin.status is not None and not kin.status.converged and not solver_options:
        for retry in KINEMATIC_RETRIES:  # the same SOCP with other solver settings
            kin = solve_kinematic(ops, dict(retry))
            if kin.status.converged:
                break
    gap = kin.status.relative_gap if kin.status is not None else None
    if kin.status is not None and not kin.status.converged and gap is not None and gap <= UPPER_GAP_ACCEPTED \
            and str(kin.status.status) == "optimal":
        # j(v)/L(v) is recomputed from an admissible v: an upper bound whatever the solver's accuracy;
        # its distance to the discrete optimum (the dual gap) is small and reported with the bracket
        kin = replace(kin, status=replace(kin.status, converged=True,
                                          status=f"optimal (upper bound; dual gap {gap:.1e})"))
    if kin.status is not None and not kin.status.converged:
        raise SolverError(f"{kin.status.solver} did not converge on the {upper_method} problem "
                          f"(status {kin.status.status}, {kin.status.iterations} iterations, "
                          f"primal-dual gap {kin.status.relative_gap})")
    return st, kin, time.perf_counter() - t0


def bracket_factor(problem: Problem, disc, *, upper_method: str = "p1", refine: str | None = None,
                   target_gap: float = 0.02, max_cells: int = 20000, max_steps: int = 30,
                   bulk: float = 0.5, min_fraction: float = 0.05, solver_options: dict | None = None,
                   static_degree: int = 1):
    """Lower and upper bounds on ``disc`` (refined as asked). Returns (disc, static, kinematic, history).

    The returned pair is that of the last mesh; every step of the history is a valid bracket."""
    from .safety import discretise
    if refine not in REFINE_MODES:
        raise ValueError(f"unknown refine {refine!r} (expected one of {REFINE_MODES})")
    if upper_method not in OPERATORS:
        raise ValueError(f"unknown upper_method {upper_method!r} (expected one of {tuple(OPERATORS)})")
    if refine is not None and isinstance(disc.thickness, MeshThickness):
        raise ProblemError("refine: needs a thickness given as a function (uniform, dome, expression); "
                           "values attached to a mesh cannot follow a refinement")
    if not target_gap >= 0:
        raise ValueError(f"target_gap must be >= 0, got {target_gap}")
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    history: list[BracketStep] = []
    for step in range(max_steps):
        st, kin, secs = _solve_pair(disc, problem.walls, upper_method, solver_options, static_degree)
        gap = relative_gap(st.factor, kin.factor)
        history.append(BracketStep(int(disc.mesh.t.shape[1]), st.factor, kin.factor, gap, secs))
        last = (disc, st, kin)
        if refine is None or gap <= target_gap or kin.no_load:
            break
        m = disc.mesh.t.shape[1]
        growth = 4 if disc.mesh.p.shape[0] == 2 else 2   # children per refined cell (at most, red)
        room = (max_cells - m) // (growth - 1)
        if room < 1:
            break
        if refine == "uniform":
            if m * growth > max_cells:
                break
            mesh = disc.mesh.refined(1)
        else:
            eta = refinement_indicator(disc, st, kin)
            # green closure may refine neighbours too: keep a margin for it
            marked = doerfler_marking(eta, bulk, max_marked=max(1, room // 2),
                                      min_marked=int(math.ceil(min_fraction * m)))
            mesh = refine_cells(disc.mesh, marked)
            if mesh.t.shape[1] > max_cells:
                break
        disc = discretise(problem, mesh, disc.thickness)
    disc, st, kin = last
    return disc, st, kin, history


def plot_history(history, path, title: str = "") -> None:
    """Lower and upper bounds and the relative gap against the number of cells."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [h.n_cells for h in history]
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    axs[0].plot(n, [h.upper for h in history], "v-", color="tab:red", label="upper (kinematic)")
    axs[0].plot(n, [h.lower for h in history], "^-", color="tab:blue", label="lower (static)")
    axs[0].set_xscale("log")
    axs[0].set_xlabel("cells")
    axs[0].set_ylabel("safety factor")
    axs[0].legend(loc="best")
    gaps = [h.gap for h in history]
    axs[1].loglog(n, [max(g, 1e-16) for g in gaps], "o-", color="black")
    axs[1].set_xlabel("cells")
    axs[1].set_ylabel("relative gap (upper - lower) / upper")
    for ax in axs:
        ax.grid(True, which="both", alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_stress(result, problem, path) -> None:
    """The static field: yield utilisation ||A^{-1} N'||_s / kbar, mean pressure-like part and basal shear."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    stress = result.stress
    disc = result.discretisation
    if stress is None or disc is None:
        fig, ax = plt.subplots(figsize=(5, 3))
        ax.text(0.5, 0.5, "no static field (no load)", ha="center", va="center")
        ax.set_axis_off()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        return
    mesh = disc.mesh
    title = f"static field: lower bound {result.lower:.4g}" if result.lower is not None else "static field"
    if mesh.p.shape[0] == 1:
        x = mesh.p[0][mesh.t].T  # (m, 2)
        fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        order = np.argsort(x.mean(axis=1))
        xs = x[order].ravel()
        axs[0].plot(xs, stress.membrane[order, :, 0].ravel(), color="tab:blue", label="N'11")
        axs[0].plot(xs, stress.total[order, :, 0].ravel(), color="tab:gray", ls="--", label="S = N'11 - lambda pbar")
        axs[0].set_ylabel("N/m")
        axs[0].legend(loc="best")
        xc = x.mean(axis=1)
        axs[1].bar(xc, stress.yield_utilisation, width=np.abs(np.diff(x, axis=1)[:, 0]), color="tab:red")
        axs[1].set_ylabel("yield utilisation")
        axs[2].bar(xc, stress.basal_shear[:, 0], width=np.abs(np.diff(x, axis=1)[:, 0]), color="tab:green")
        axs[2].set_ylabel("basal shear tau_b (Pa)")
        axs[2].set_xlabel("x1, downslope (m)  →")
        axs[0].set_title(title)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return
    tri = Triangulation(mesh.p[0], mesh.p[1], mesh.t.T)
    N = stress.membrane.mean(axis=1)
    fig, axs = plt.subplots(1, 3, figsize=(16, 5))
    c0 = axs[0].tripcolor(tri, facecolors=stress.yield_utilisation, cmap="inferno", vmin=0, vmax=1)
    fig.colorbar(c0, ax=axs[0], label="yield utilisation (1 = at yield)")
    axs[0].set_title(title)
    c1 = axs[1].tripcolor(tri, facecolors=0.5 * (N[:, 0] + N[:, 1]), cmap="coolwarm")
    fig.colorbar(c1, ax=axs[1], label="(N'11 + N'22) / 2 (N/m)")
    axs[1].set_title("mean membrane stress")
    tb = np.linalg.norm(stress.basal_shear, axis=1)
    c2 = axs[2].tripcolor(tri, facecolors=tb, cmap="viridis")
    fig.colorbar(c2, ax=axs[2], label="|tau_b| (Pa)")
    axs[2].set_title("basal shear")
    from .plotting import plan_view_axes
    for ax in axs:
        plan_view_axes(ax, problem.walls)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bracket_safety_factor(problem: Problem, method: str = "bracket", *, mesh=None, thickness=None,
                          discretisation=None, refine: str | None = None, target_gap: float = 0.02,
                          max_cells: int = 20000, upper_method: str = "p1",
                          solver_options: dict | None = None, static_degree: int | None = None):
    """``safety_factor`` for method "static" / "bracket" (and any method with ``refine``).

    static: factor = lower bound, ``upper`` None (unless refined, where both are known);
    bracket: factor = upper, both bounds set, ``details["relative_gap"]``. The static
    field is in ``.stress``, the kinematic mechanism in ``.mechanism``.
    """
    from .safety import SafetyFactor, discretise
    t0 = time.perf_counter()
    if static_degree is None:  # quadratic stresses where the meshes stay small (refinement)
        static_degree = 2 if refine is not None else 1
    if problem.domain.dim not in (1, 2):
        raise ProblemError(f"domain: dimension {problem.domain.dim} not supported")
    disc = discretisation or discretise(problem, mesh, thickness)
    if method in OPERATORS:
        upper_method = method
        method = "bracket"
    if method == "static" and refine is None:
        st = solve_static(disc.mesh, disc.thickness, disc.law, problem.walls, solver_options,
                          degree=static_degree)
        elapsed = time.perf_counter() - t0
        return SafetyFactor(safety_factor=st.factor, method="static", status=st.status,
                            n_cells=int(disc.mesh.t.shape[1]), n_dofs=st.n_dofs, solve_seconds=elapsed,
                            upper=None, lower=None if st.no_load else st.factor, no_load=st.no_load,
                            mechanism=None, discretisation=disc, details=_static_details(st),
                            stress=st.stress)
    disc, st, kin, history = bracket_factor(problem, disc, upper_method=upper_method, refine=refine,
                                            target_gap=target_gap, max_cells=max_cells,
                                            solver_options=solver_options, static_degree=static_degree)
    elapsed = time.perf_counter() - t0
    no_load = bool(kin.no_load and st.no_load)
    if kin.no_load != st.no_load:
        raise SolverError(f"the bounds disagree on the load: static {'no load' if st.no_load else st.factor}, "
                          f"kinematic {'no load' if kin.no_load else kin.factor}")
    gap = relative_gap(st.factor, kin.factor)
    if gap < -1e-6:
        raise SolverError(f"lower bound {st.factor:.10g} exceeds upper bound {kin.factor:.10g}: "
                          "the discretisations are inconsistent")
    details = {"relative_gap": gap, "upper_method": upper_method, "lower_method": "static",
               "refine": refine, "static": _static_details(st),
               "upper_status": kin.status.to_dict() if kin.status else None,
               "history": [h.to_dict() for h in history]}
    if refine is not None:
        details.update(target_gap=target_gap, max_cells=max_cells,
                       reached_target=bool(gap <= target_gap))
    factor = st.factor if method == "static" else kin.factor
    return SafetyFactor(safety_factor=factor, method=method, status=st.status if method == "static" else kin.status,
                        n_cells=int(disc.mesh.t.shape[1]), n_dofs=st.n_dofs + kin.n_dofs, solve_seconds=elapsed,
                        upper=None if no_load else kin.factor, lower=None if no_load else st.factor,
                        no_load=no_load, mechanism=kin.mechanism, discretisation=disc, details=details,
                        stress=st.stress)


def _static_details(st: StaticResult) -> dict:
    return {"status": st.status.to_dict() if st.status else None, "raw_factor": st.raw_factor,
            "degree": st.stress.degree if st.stress is not None else None,
            "equality_residual": st.equality_residual, "n_dofs": st.n_dofs}


def report_figures(result, problem) -> dict:
    """Extra pictures for ``write_report``: the static field and, when refined, the history."""
    figs = {}
    if result.stress is not None or result.method in ("static", "bracket"):
        figs["stress.png"] = lambda path: plot_stress(result, problem, path)
    hist = result.details.get("history") if result.details else None
    if hist and len(hist) > 1:
        steps = [BracketStep(**h) for h in hist]
        figs["history.png"] = lambda path: plot_history(
            steps, path, title=f"{result.details.get('refine')} refinement: lower static, "
                               f"upper {result.details.get('upper_method')}")
    return figs
