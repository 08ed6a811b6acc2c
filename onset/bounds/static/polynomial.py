"""The polynomial elements: S = N' - lambda pbar(h) I linear (degree 1) or quadratic (degree 2) per cell.

S(x) = sum_a B_a(x) C_a in Bernstein form; z = C / sigma0 (sigma0 the stress scale). The cones
(docs/static_bound.md, section 3):

* yield, at points (T, a, s = h^2):  |M (sigma0 C_a + lambda pbar(h) I)| <= kbar(h)
  (M = onset.model.constitutive.membrane_yield_map). G(S, s) = |M (S + lambda (rho g cos(theta) s / 2) I)|
  - kbar(sqrt s) is jointly convex in (S, s), so the points only need to span a polytope containing
  {(S(x), h(x)^2)}: degree 1, C_i x {h_min^2, h_max^2}; degree 2, (C_a, sigma_a + rho_k) with
  sigma_a the Bernstein coefficients of h_I^2 (sigma_(i,j) = h_i h_j) and rho_k the range of
  h^2 - h_I^2, or the product hull where those would be negative;
* friction, at points (T, b, h):  |sigma0 (div S)_b + lambda rho g sin(theta) h e1| <= tf(h), convex in
  (div S, h) for a concave tf: degree 1, div S constant, h in {h_min, h_max}; degree 2, the control
  net (x_b, eta_b + r_k) of the quadratic interpolant of h (or the product hull).

Where the yield limit and the pressure both vanish at a point (a dry vertex) the stress is set to
zero there (pinned); its cone still reads lambda |M pbar I| <= kbar, a cap on lambda.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onset.mesh import mesh_facets
from onset.model import ShallowLaw
from onset.model.constitutive import membrane_yield_map

from . import bernstein
from .enclosure import interpolation_remainders, quadratic_net
from .field import StressField, field_integrals, membrane_at_vertices
from .operators import IDENTITY, Layout, cell_rows, divergence_weights, point_weights
from .rows import ZERO_RHS, ConeRows, Constraints, degenerate_to_equalities
from .traction import edge_frames, traction_rows


@dataclass(frozen=True)
class CellPoints:
    """Points where a cone is imposed: cell, control point (Bernstein index), thickness (m)."""

    cells: np.ndarray
    ctrl: np.ndarray
    h: np.ndarray

    @classmethod
    def join(cls, parts) -> CellPoints:
        return cls(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("cells", "ctrl", "h")))


def _at(cells: np.ndarray, n_ctrl: int, values_per_cell: np.ndarray) -> CellPoints:
    """Every control point of the given cells, with thickness values (n_cells_selected, n_ctrl)."""
    return CellPoints(np.repeat(cells, n_ctrl), np.tile(np.arange(n_ctrl), len(cells)), values_per_cell.ravel())


def _two_sided(cells_lo, cells_hi, n_ctrl, h_lo, h_hi) -> list[CellPoints]:
    """The control points of cells_lo at h_lo and of cells_hi at h_hi ((m, n_ctrl) arrays)."""
    return [_at(cells_lo, n_ctrl, h_lo[cells_lo]), _at(cells_hi, n_ctrl, h_hi[cells_hi])]


def yield_points(mesh, thickness, hv, h_range, degree: int) -> CellPoints:
    """(cell, control point, h) of the yield cones; h = sqrt(s) with s spanning {h(x)^2} as above."""
    hlo, hhi = h_range
    m, nv = hv.shape
    nc = len(bernstein.multi_indices(nv, degree))
    every, varies = np.arange(m), np.flatnonzero(_varies(hlo, hhi))
    if degree == 1:
        return CellPoints.join(_two_sided(every, varies, nc, _cols(hlo, nc), _cols(hhi, nc)))
    _, _, rho_lo, rho_hi = interpolation_remainders(mesh, thickness, hv, h_range)
    idx = np.array(bernstein.multi_indices(nv, 2))
    sigma = np.prod(hv[:, None, :] ** idx[None], axis=2)  # Bernstein coefficients of h_I^2
    tol = 1e-12 * max(float(hhi.max(initial=0.0)), 1e-300) ** 2
    correlated = np.all(sigma + rho_lo[:, None] >= -tol, axis=1)
    s_lo, s_hi = np.maximum(sigma + rho_lo[:, None], 0.0), np.maximum(sigma + rho_hi[:, None], 0.0)
    corr_hi = np.flatnonzero(correlated & ((rho_hi - rho_lo) > tol))
    prod, prod_hi = np.flatnonzero(~correlated), np.flatnonzero(~correlated & _varies(hlo, hhi))
    parts = _two_sided(np.flatnonzero(correlated), corr_hi, nc, np.sqrt(s_lo), np.sqrt(s_hi))
    parts += _two_sided(prod, prod_hi, nc, _cols(hlo, nc), _cols(hhi, nc))
    return CellPoints.join(parts)


def friction_points(mesh, thickness, hv, h_range, degree: int) -> CellPoints:
    """(cell, point of div S, h) of the friction cones: the point indexes the Bernstein coefficients
    of div S raised to degree 0 (degree 1: constant) or 2 (degree 2: the quadratic control net)."""
    hlo, hhi = h_range
    m, nv = hv.shape
    every, varies = np.arange(m), np.flatnonzero(_varies(hlo, hhi))
    if degree == 1:
        return CellPoints.join(_two_sided(every, varies, 1, hlo[:, None], hhi[:, None]))
    eta, r_lo, r_hi = quadratic_net(mesh, thickness, hv)
    hscale = max(float(hhi.max(initial=0.0)), 1e-300)
    correlated = np.all(eta + r_lo[:, None] >= -1e-12 * hscale, axis=1)
    corr_hi = np.flatnonzero(correlated & ((r_hi - r_lo) > 1e-12 * hscale))
    nc = eta.shape[1]
    parts = _two_sided(
        np.flatnonzero(correlated), corr_hi, nc, np.maximum(eta + r_lo[:, None], 0), np.maximum(eta + r_hi[:, None], 0)
    )
    prod, prod_hi = np.flatnonzero(~correlated), np.flatnonzero(~correlated & _varies(hlo, hhi))
    parts += _two_sided(prod, prod_hi, nv, _cols(hlo, nv), _cols(hhi, nv))  # the vertices: div S is linear
    return CellPoints.join(parts)


def _varies(hlo, hhi):
    return (hhi - hlo) > 1e-12 * np.maximum(hhi, 1e-300)


def _cols(h, n):
    return np.repeat(h[:, None], n, axis=1)


def yield_constraints(
    layout: Layout, pts: CellPoints, law: ShallowLaw, dim: int, sigma0: float, row_floor: float, loads=None
) -> Constraints:
    """|M (sigma0 C_a + lambda pbar(h) I)| <= kbar(h) at the points (pbar, kbar with each facet's g_n on
    a bed: ``loads``, a ``FacetLoads``); S = 0 where kbar and pbar vanish."""
    M = membrane_yield_map(dim)
    gn = None if loads is None else loads.gn(pts.cells)
    p, rhs = law.depth_integrated_pressure(pts.h, gn), law.shallow_yield_limit(pts.h, gn)
    mats = tuple(cell_rows(layout, pts.cells, sigma0 * W) for W in point_weights(layout.n_ctrl, pts.ctrl, M))
    lamc = tuple(p * v for v in M @ IDENTITY[dim])
    rows = ConeRows("yield", mats, lamc, rhs, pts.cells)
    pin = (rhs <= ZERO_RHS * sigma0) & (p <= ZERO_RHS * sigma0)
    cols = np.concatenate([layout.col(c, pts.cells[pin], pts.ctrl[pin]) for c in range(layout.n_comp)])
    # with S = 0 there the cone still reads lambda |M pbar I| <= kbar: a cap on lambda (it binds when
    # kbar / pbar stays bounded as h -> 0, e.g. kappa0 = 0)
    lam_norm = np.linalg.norm(np.stack([c[pin] for c in lamc]), axis=0)
    loaded = lam_norm > 0
    cap = float(np.min(rhs[pin][loaded] / lam_norm[loaded])) if loaded.any() else np.inf
    rest = degenerate_to_equalities(rows, sigma0, row_floor, keep_zero=~pin)
    return rest + Constraints(pinned=cols.astype(int), lam_cap=cap)


def friction_constraints(
    layout: Layout,
    pts: CellPoints,
    law: ShallowLaw,
    grads: np.ndarray,
    degree: int,
    sigma0: float,
    hhi,
    row_floor,
    stress_free=None,
    loads=None,
) -> Constraints:
    """|sigma0 (div S)_b + lambda rho g sin(theta) h e1| <= tf(h) at the points (a dry cell's S is zero);
    on a bed (``loads``) |sigma0 (div_eta S)_b + lambda rho h g_t| <= tf(h) with the facet's g_t and g_n
    (``grads`` are then the facet's, ``loads.grads``).

    ``stress_free`` (n_cells,) bool: cells whose every coefficient is pinned to 0 (S = 0, so div S = 0):
    there a friction point of (near-)zero radius is the exact cap lambda f(h) <= tf(h), not the
    equality div S + lambda f(h) e1 = 0, which would force lambda = 0 next to a tiny positive h (a
    thickness interpolated from a survey near its zero contour)."""
    dim = grads.shape[2]
    W = divergence_weights(grads, degree, to_degree=0 if degree == 1 else 2)  # (dim, m, n_b, nc, ncomp)
    mats = tuple(cell_rows(layout, pts.cells, sigma0 * W[o, pts.cells, pts.ctrl]) for o in range(dim))
    if loads is None or not loads.on_bed:
        lamc = (law.driving_force(pts.h),) + tuple(np.zeros(len(pts.h)) for _ in range(dim - 1))
        gn, gn_cells, drive = None, None, lamc[0]
    else:
        lamc = loads.driving(law, pts.h, pts.cells)
        gn, gn_cells = loads.gn(pts.cells), loads.gn(slice(None))
        drive = np.linalg.norm(np.stack(lamc), axis=0)
    rows = ConeRows("friction", mats, lamc, law.basal_friction_threshold(pts.h, gn), pts.cells)
    fscale = max(float(np.max(law.basal_friction_threshold(hhi, gn_cells), initial=0.0)), 1e-300)
    wet = hhi[pts.cells] > 0
    free = stress_free[pts.cells] if stress_free is not None else np.zeros(len(pts.h), dtype=bool)
    out = degenerate_to_equalities(
        rows, fscale, row_floor * drive_scale(drive, fscale), keep_zero=wet & ~free, eq_scale=sigma0
    )
    capped = wet & free & (rows.rhs <= ZERO_RHS * fscale) & (drive > 0)
    if capped.any():
        out += Constraints(lam_cap=float(np.min(rows.rhs[capped] / drive[capped])))
    return out


# friction rows whose lambda coefficients f(h) / tf_max exceed this are divided by max f(h) instead
DRIVE_RESCALE = 2.0


def drive_scale(drive: np.ndarray, fscale: float) -> float:
    """The factor (>= 1) by which the friction rows are divided beyond tf_max: max f(h) / tf_max where
    that exceeds DRIVE_RESCALE, else 1. Divided by tf_max alone, the rows' coefficients are
    sigma0 / (tf_max h_cell) and f(h) / tf_max; with the basal strength cap tf_max is kappa0 while
    sigma0 ~ pbar(h_max) and f grow with h (8x the yield rows' on the rough site), and Clarabel's
    first attempt failed from about 2800 cells. Without the cap f / tf = tan(theta) / mu_f stays near
    one and the rows are left as they were (a 1.27x rescale cost the plain rough site two retries at
    one level: the rows are left alone where they are not out of scale)."""
    ratio = float(np.max(drive, initial=0.0)) / fscale
    return ratio if ratio > DRIVE_RESCALE else 1.0


def stress_free_cells(layout: Layout, pinned: np.ndarray) -> np.ndarray:
    """(n_cells,) bool: the cells whose every coefficient (all control points, all components) is pinned."""
    count = np.bincount(
        (np.asarray(pinned) % (layout.n_cells * layout.n_ctrl)) // layout.n_ctrl, minlength=layout.n_cells
    )
    return count >= layout.n_ctrl * layout.n_comp


# ---------------------------------------------------------------------------
# the whole system, and the returned field
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class PolynomialSystem:
    layout: Layout
    constraints: Constraints
    sigma0: float  # S = sigma0 z (N/m)
    degree: int
    hv: np.ndarray  # h at the vertices of every cell (m, nv)
    h_range: tuple  # (h_min, h_max) per cell


def stress_scale(law: ShallowLaw, hhi: np.ndarray, gn=None) -> float:
    """sigma0 = max(kbar, pbar) over the layer (N/m; ``gn`` per cell on a bed): the solver sees
    stresses near one."""
    if not hhi.size:
        return 1e-300
    kb, pb = law.shallow_yield_limit(hhi, gn), law.depth_integrated_pressure(hhi, gn)
    return max(float(np.max(kb)), float(np.max(pb)), 1e-300)


def polynomial_system(
    mesh, thickness, law: ShallowLaw, walls, degree: int, h_range, hv, grads, row_floor: float, loads=None
) -> PolynomialSystem:
    """Yield and friction cones and traction rows of the polynomial element of ``degree`` (on a bed:
    ``loads`` a ``FacetLoads``, ``grads`` its facet gradients, the traction in the unfolded edge frames)."""
    dim, m, nv = mesh.p.shape[0], mesh.t.shape[1], mesh.t.shape[0]
    layout = Layout(m, len(bernstein.multi_indices(nv, degree)), 1 if dim == 1 else 3)
    bed = None if loads is None else loads.bed
    sigma0 = stress_scale(law, h_range[1], None if bed is None else loads.gn(slice(None)))
    ypts = yield_points(mesh, thickness, hv, h_range, degree)
    fpts = friction_points(mesh, thickness, hv, h_range, degree)
    cons = yield_constraints(layout, ypts, law, dim, sigma0, row_floor, loads)
    free = stress_free_cells(layout, np.unique(cons.pinned))
    cons += friction_constraints(layout, fpts, law, grads, degree, sigma0, h_range[1], row_floor, free, loads)
    Atr = traction_rows(layout, mesh, walls, degree, frames=edge_frames(mesh, mesh_facets(mesh), bed))
    cons += Constraints(equalities=((Atr, np.zeros(Atr.shape[0])),))
    return PolynomialSystem(layout, cons, sigma0, degree, hv, h_range)


def polynomial_field(
    mesh, law: ShallowLaw, grads, C, degree: int, hv, h_mid, factor, util, share, loads=None
) -> StressField:
    """The certified field with Bernstein coefficients C (m, nc, ncomp) (N/m) at the vertices, with
    its divergence, basal shear (at the mid thickness h_mid of the cell) and integrals; ``util``:
    the yield and friction utilisation per cell, ``share``: the resistance share per cell. On a bed
    (``loads``) everything is in the facets' frames (``grads`` the facets' gradients)."""
    nv, deg = grads.shape[1], degree
    W = divergence_weights(grads, deg, to_degree=max(deg - 1, 1))
    div_v = np.einsum("ombac,mac->mbo", W, C)[:, :nv]  # div S at the vertices (m, nv, dim)
    tau = -div_v.mean(axis=1)
    if loads is None or not loads.on_bed:
        tau[:, 0] -= factor * law.driving_force(h_mid)
        pv = law.depth_integrated_pressure(hv)
    else:
        tau -= factor * loads.driving_at(law, h_mid[:, None])[:, 0]
        pv = law.depth_integrated_pressure(hv, loads.gn_cols())
    integral, moment = field_integrals(
        mesh,
        grads,
        lambda bary: np.einsum("qa,mac->mqc", bernstein.basis(nv, deg, bary), C),
        None if loads is None else loads.area_factor(),
    )
    yu = util.get("yield", np.zeros(len(C)))
    fu = util.get("friction", np.zeros(len(C)))
    return StressField(
        total=C[:, :nv].copy(),
        membrane=membrane_at_vertices(C[:, :nv], pv, factor),
        basal_shear=tau,
        resistance_share=share,
        yield_utilisation=yu,
        friction_utilisation=fu,
        slack=1.0 - np.maximum(yu, fu),
        control=C,
        divergence=div_v,
        degree=deg,
        weight="none",
        integral=integral,
        divergence_moment=moment,
    )
