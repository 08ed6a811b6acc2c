"""The pressure-weighted element: S = N' - lambda pbar(h) I = pbar(h(x)) Q(x), Q a polynomial per cell.

A cohesionless layer (kappa0 = 0) has kbar = mu pbar: its admissible stress vanishes like h^2 at a
dry rim, and a polynomial S, which must vanish on every cell that touches a dry point, cannot follow
it (the bound is capped at about 2 mu there). Written as S = pbar(h) Q with the true h, the field
vanishes exactly where the layer does, and the conditions become conditions on Q
(docs/static_bound.md, section 4), with Q in Bernstein form of ``degree`` (z = Q, dimensionless):

* yield: |M (S + lambda pbar I)| <= kbar  <=>  |M (Q + lambda I)| <= rho(h) = kbar(h) / pbar(h)
  = mu + 2 kappa0 / (rho g cos(theta) h). rho is convex and decreasing in h; with h <= h_up (affine)
  and u0 = max h_up, the tangent l(x) = rho(u0) - rho'(u0) (u0 - h_up(x)) is an affine minorant of
  rho(h(x)) on the wet part, so |M (Q_a + lambda I)| <= l_a at the control points certifies the cell
  (l = mu exactly for kappa0 = 0);
* friction: div S = pbar(h) div Q + c h Q grad h (c = rho g cos(theta)), and |tau_b| <= tf(h) reads,
  divided by c h > 0,

      | (h / 2) div Q + Q grad h + lambda (a / c) e1 | <= tf(h) / (c h)        (a = rho g sin(theta))

  With h = q + r, grad h = grad q + e (``wet``): the polynomial P = (q / 2) div Q + Q grad q
  + lambda (a / c) e1 has degree deg + 1 (Bernstein coefficients P_g, linear in Q and lambda), the
  remainder adds (r / 2) div Q + Q e, and |Q(x)|_op <= |Q + lambda I|_op + lambda <= 2 l_max + lambda
  (the yield cones; |X|_op <= 2 |M X|). tf(h) / h is non-increasing for a concave tf with tf(0) >= 0,
  so beta = tf(h_max) / (c h_max) bounds it below, and

      | P_g + (r_k / 2) D_g | + eps lambda <= beta - 2 eps l_max      (D = div Q, raised to deg + 1)

  at every control point g and r_k in {r_min, r_max} certifies the cell;
* traction: S n = pbar(h) Q n: Q n continuous at the facet's control points where the facet is wet.

Dry cells (h = 0 on the whole cell) carry no condition: their coefficients are pinned to zero.
Cells where the gradient model fails (a kink of h inside the cell, a gradient that blows up at a
rim: 2 eps l_max > UNRESOLVED beta) get S = 0 too, admissible up to a cap on lambda
(``stress_free_cap``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from onset.fem.p1 import barycentric_gradients
from onset.mesh import mesh_facets
from onset.model import ShallowLaw
from onset.model.constitutive import membrane_yield_map

from . import bernstein
from .field import StressField, field_integrals, thickness_at
from .operators import (
    IDENTITY,
    Layout,
    cell_rows,
    divergence_weights,
    point_weights,
    tensor_vector,
    times_scalar,
    times_vector,
)
from .rows import ConeRows, Constraints, degenerate_to_equalities
from .traction import edge_frames, traction_rows
from .wet import WetModel, facet_side_weights, wet_model

UNRESOLVED = 0.5  # share of the friction budget the gradient-error term may take before S = 0 is used


@dataclass(frozen=True)
class WeightedSystem:
    layout: Layout
    constraints: Constraints
    degree: int
    model: WetModel
    yield_bound: np.ndarray  # l at the vertices (m, nv)


def normal_weights(law: ShallowLaw, loads=None):
    """rho g_n: the law's (a number) on the plane, (m,) per facet on a bed (N/m3)."""
    return law.normal_weight if loads is None or not loads.on_bed else law.weight(loads.gn(slice(None)))


def yield_bound(model: WetModel, law: ShallowLaw, c=None) -> np.ndarray:
    """Vertex values (m, nv) of the affine minorant l of rho(h(x)) = kbar / pbar on each wet cell
    (``c`` = rho g_n per cell on a bed, default the law's)."""
    mu, k0 = law.friction_coefficient, law.yield_stress
    c = law.normal_weight if c is None else np.reshape(c, (-1, 1))
    if k0 == 0.0:
        return np.full(model.hv.shape, mu)
    u0 = model.h_up.max(axis=1, keepdims=True)
    u0 = np.where(u0 > 0, u0, 1.0)  # dry cells: no cone uses it
    return mu + (2.0 * k0 / c) * (2.0 - model.h_up / u0) / u0


def weighted_yield(layout: Layout, cells, ell: np.ndarray, dim: int, degree: int, row_floor) -> Constraints:
    """|M (Q_a + lambda I)| <= l_a at every control point of the given cells."""
    nv, nc = ell.shape[1], layout.n_ctrl
    rhs = bernstein.elevate(ell[cells], nv, 1, degree - 1).ravel()
    T, a = np.repeat(cells, nc), np.tile(np.arange(nc), len(cells))
    M = membrane_yield_map(dim)
    mats = tuple(cell_rows(layout, T, W) for W in point_weights(nc, a, M))
    lamc = tuple(np.full(len(T), v) for v in M @ IDENTITY[dim])
    return degenerate_to_equalities(ConeRows("yield", mats, lamc, rhs, T), 1.0, row_floor)


def _friction_weights(model: WetModel, grads, degree: int, cells):
    """(P, D) weights (dim, n, n_g, nc, ncomp) of (q / 2) div Q + Q grad q and of div Q, degree + 1."""
    nv = grads.shape[1]
    g = grads[cells]
    P = 0.5 * times_scalar(model.q_net[cells], nv, 2, divergence_weights(g, degree), degree - 1)
    P += times_vector(model.q_grad[cells], degree)
    return P, divergence_weights(g, degree, to_degree=degree + 1)


def friction_budget(model: WetModel, law: ShallowLaw, loads=None) -> np.ndarray:
    """beta = tf(h_max) / (rho g_n h_max) per cell (0 on dry cells; g_n the facet's on a bed)."""
    h = np.where(model.h_max > 0, model.h_max, 1.0)
    gn = None if loads is None else loads.gn(slice(None))
    tf = law.basal_friction_threshold(h, gn)
    return np.where(model.h_max > 0, tf / (normal_weights(law, loads) * h), 0.0)


def unresolved(model: WetModel, ell: np.ndarray, law: ShallowLaw, loads=None) -> np.ndarray:
    """Wet cells where the model of grad h is too poor to use (its error term would take more than
    UNRESOLVED of the friction budget: a kink of h inside the cell, a gradient that blows up at a
    rim): there S = 0, which is admissible for lambda <= ``stress_free_cap``."""
    beta = friction_budget(model, law, loads)
    bad = ~np.isfinite(model.grad_error) | (2.0 * model.grad_error * ell.max(axis=1) > UNRESOLVED * beta)
    return model.wet & bad


def stress_free_cap(model: WetModel, law: ShallowLaw, dim: int, cells: np.ndarray, loads=None) -> float:
    """Largest lambda for which S = 0 is admissible on the cells: N' = lambda pbar I and
    tau_b = -lambda rho g sin(theta) h e1 need lambda |M I| <= kbar / pbar and lambda rho g sin(theta) h
    <= tf(h) at every h <= h_max, both smallest at h_max (kbar / pbar and tf / h do not increase).
    On a bed (``loads``) with each facet's g_n and |rho h g_t| for the driving force."""
    if not len(cells):
        return np.inf
    h = model.h_max[cells]
    gn = None if loads is None else loads.gn(cells)
    yield_cap = (
        law.shallow_yield_limit(h, gn)
        / law.depth_integrated_pressure(h, gn)
        / np.linalg.norm(membrane_yield_map(dim) @ IDENTITY[dim])
    )
    slide = law.downslope_weight * h if gn is None else loads.slope_weight(law, cells) * h
    tf = law.basal_friction_threshold(h, gn)
    friction_cap = np.where(slide > 0, tf / np.where(slide > 0, slide, 1.0), np.inf)
    return float(min(yield_cap.min(), friction_cap.min()))


def _load_over_weight(law: ShallowLaw, loads, T: np.ndarray, dim: int) -> tuple:
    """The lambda coefficients of the friction rows: rho g_t / (rho g_n) per facet component
    ((g sin(theta) / (g cos(theta)), 0) on the plane)."""
    if loads is None or not loads.on_bed:
        return (np.full(len(T), law.downslope_weight / law.normal_weight),) + tuple(
            np.zeros(len(T)) for _ in range(dim - 1)
        )
    gn = loads.gn(T)
    return tuple(loads.tangential[T, o] / gn for o in range(dim))


def weighted_friction(
    layout: Layout, model: WetModel, cells, ell, law: ShallowLaw, grads, degree: int, row_floor, loads=None
) -> Constraints:
    """|P_g + (r_k / 2) D_g| + eps lambda <= beta - 2 eps l_max at the control points of the given
    cells (module docstring; on a bed the driving term is lambda g_t / g_n with the facet's loads,
    ``model.q_grad`` and ``grads`` in the facet's frame)."""
    dim = grads.shape[2]
    beta = friction_budget(model, law, loads)[cells]
    eps = model.grad_error[cells]
    P, D = _friction_weights(model, grads, degree, cells)
    ng = P.shape[2]
    parts = []
    for r, sel in (
        (model.r_lo[cells], np.ones(len(cells), bool)),
        (model.r_hi[cells], model.r_hi[cells] > model.r_lo[cells]),
    ):
        W = P[:, sel] + 0.5 * r[sel, None, None, None] * D[:, sel]  # (dim, n, ng, nc, ncomp)
        T = np.repeat(cells[sel], ng)
        mats = tuple(cell_rows(layout, T, W[o].reshape((-1,) + W.shape[3:])) for o in range(dim))
        lamc = _load_over_weight(law, loads, T, dim)
        rhs = np.repeat(beta[sel] - 2.0 * eps[sel] * ell[cells[sel]].max(axis=1), ng)
        slope = np.repeat(eps[sel], ng) if np.any(eps[sel] > 0) else None
        parts.append(ConeRows("friction", mats, lamc, rhs, T, slope))
    scale = max(float(beta.max(initial=0.0)), 1e-300)
    out = Constraints()
    for rows in parts:
        out += degenerate_to_equalities(rows, scale, row_floor)
    return out


def facet_model(mesh, thickness, loads) -> WetModel:
    """``wet_model`` with grad q in the facets' frames on a bed (grad_eta q = Q^-1 grad_x q). Its
    gradient error eps stays the projected one: |Q^-1 e| <= |e| (Q^-1 has eigenvalues 1 and 1 / J)."""
    model = wet_model(mesh, thickness, barycentric_gradients(mesh))
    return dataclasses.replace(model, q_grad=loads.to_facet(model.q_grad))


def weighted_system(
    mesh, thickness, law: ShallowLaw, walls, degree: int, grads, row_floor: float, loads=None
) -> WeightedSystem:
    """Yield, friction and traction rows of S = pbar(h) Q; the coefficients of dry cells pinned. On a
    bed (``loads``, ``grads`` = loads.grads) pbar carries each facet's g_n, the traction is matched in
    the unfolded edge frames with the two sides' pbar."""
    dim, m, nv = mesh.p.shape[0], mesh.t.shape[1], mesh.t.shape[0]
    layout = Layout(m, len(bernstein.multi_indices(nv, degree)), 1 if dim == 1 else 3)
    bed = None if loads is None else loads.bed
    model = wet_model(mesh, thickness, grads) if bed is None else facet_model(mesh, thickness, loads)
    ell = yield_bound(model, law, None if bed is None else normal_weights(law, loads))
    free = unresolved(model, ell, law, loads)  # S = 0 there, with its cap on lambda
    cells = np.flatnonzero(model.wet & ~free)
    cons = weighted_yield(layout, cells, ell, dim, degree, row_floor)
    cons += weighted_friction(layout, model, cells, ell, law, grads, degree, row_floor, loads)
    keep, w0, w1 = facet_side_weights(mesh, thickness, law, None if bed is None else bed.normal_gravity)
    frames = edge_frames(mesh, mesh_facets(mesh), bed)
    Atr = traction_rows(layout, mesh, walls, degree, keep=keep, side_weights=(w0, w1), frames=frames)
    dry = np.flatnonzero(~model.wet | free)
    cap = stress_free_cap(model, law, dim, np.flatnonzero(free), loads)
    pinned = np.concatenate(
        [
            layout.col(comp, np.repeat(dry, layout.n_ctrl), np.tile(np.arange(layout.n_ctrl), len(dry)))
            for comp in range(layout.n_comp)
        ]
    )
    cons += Constraints(equalities=((Atr, np.zeros(Atr.shape[0])),), pinned=pinned.astype(int), lam_cap=cap)
    return WeightedSystem(layout, cons, degree, model, ell)


def weighted_field(
    mesh, thickness, law, grads, Q, degree: int, model: WetModel, factor, util, share, loads=None
) -> StressField:
    """S = pbar(h) Q (Bernstein coefficients Q (m, nc, ncomp)) at the vertices (div S and tau_b
    through the model's grad q), with its integrals; ``util``, ``share`` as in ``polynomial_field``.
    On a bed (``loads``; ``grads`` and the model's grad q in the facets' frames) with each facet's
    pbar and driving force."""
    m, nv, dim = grads.shape
    on_bed = loads is not None and loads.on_bed
    gcol = loads.gn_cols() if on_bed else None
    deg, c = degree, (law.normal_weight if not on_bed else law.weight(gcol))
    pv = law.depth_integrated_pressure(model.hv, gcol)
    divQ = np.einsum("ombac,mac->mbo", divergence_weights(grads, deg, to_degree=max(deg - 1, 1)), Q)[:, :nv]
    Qv = Q[:, :nv]
    cv = c if not on_bed else c[:, :, None]
    div_v = pv[..., None] * divQ + cv * model.hv[..., None] * tensor_vector(Qv, model.q_grad)
    centre = np.full((1, nv), 1.0 / nv)
    hc = thickness_at(mesh, thickness, centre)[:, 0]
    Qc = np.einsum("qa,mac->mc", bernstein.basis(nv, deg, centre), Q)
    gc = None if gcol is None else gcol[:, 0]
    tau = -(law.depth_integrated_pressure(hc, gc)[:, None] * divQ.mean(axis=1))
    tau -= (c if not on_bed else c[:, :1]) * hc[:, None] * tensor_vector(Qc, model.q_grad.mean(axis=1))
    if on_bed:
        tau -= factor * loads.driving_at(law, hc[:, None])[:, 0]
    else:
        tau[:, 0] -= factor * law.driving_force(hc)

    def stress_at(bary):
        p = law.depth_integrated_pressure(thickness_at(mesh, thickness, bary), gcol)
        return p[..., None] * np.einsum("qa,mac->mqc", bernstein.basis(nv, deg, bary), Q)

    integral, moment = field_integrals(mesh, grads, stress_at, loads.area_factor() if on_bed else None)
    yu = util.get("yield", np.zeros(m))
    fu = util.get("friction", np.zeros(m))
    S = pv[..., None] * Qv
    return StressField(
        total=S,
        membrane=pv[..., None] * (Qv + factor * IDENTITY[dim]),
        basal_shear=tau,
        resistance_share=share,
        yield_utilisation=yu,
        friction_utilisation=fu,
        slack=1.0 - np.maximum(yu, fu),
        divergence=div_v,
        degree=deg,
        weight="pressure",
        multiplier=Q,
        integral=integral,
        divergence_moment=moment,
    )
