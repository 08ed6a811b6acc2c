"""An a-posteriori check of the certified field at the true thickness on a fine lattice of every cell.

For values attached to the mesh the enclosures of ``enclosure`` and ``wet`` are exact and the
certificate is a proof; so they are for a thickness that knows its ranges (uniform, dome, raster,
points with the polynomial fields; uniform and dome with S = pbar(h) Q). For any other thickness
function they are sampled, so the returned field is checked again (for every function, as a
second line of defence), independently of how the cones were placed: at the points of a
barycentric lattice of order VERIFY_ORDER in every cell, with h(x) evaluated there (and grad h by
finite differences for S = pbar(h) Q),

    |M (S + lambda pbar(h) I)| <= kbar(h),     |div S + lambda rho g sin(theta) h e1| <= tf(h).

Both left-hand sides are positively homogeneous in (S, lambda), so a violation by a factor
t > 1 is repaired by scaling the field and the factor by 1 / t (``solve_static`` does it and says so).
"""

from __future__ import annotations

import numpy as np

from onset.fem.p1 import barycentric_gradients
from onset.fem.thickness import values_in_cells
from onset.mesh import Mesh
from onset.model import ShallowLaw
from onset.model.constitutive import membrane_yield_map

from . import bernstein
from .operators import IDENTITY, divergence_weights, tensor_vector
from .wet import finite_difference_gradient, lattice

VERIFY_ORDER = {2: 48, 3: 12}  # 49 points per interval, 91 per triangle
FLOOR = 1e-12  # right-hand sides below FLOOR x their scale count as this much (dry points)


def field_at(mesh: Mesh, thickness, law: ShallowLaw, grads, coef, degree: int, weight: str, bary, pts, h, loads=None):
    """(S, div S) at barycentric points bary (nq, nv) of every cell (positions pts, thickness h); on a
    bed (``loads``, ``grads`` the facets') in the facets' frames, with each facet's pbar."""
    nv = grads.shape[1]
    B = bernstein.basis(nv, degree, bary)
    D = np.einsum("ombac,mac->mbo", divergence_weights(grads, degree), coef)  # degree - 1 coefficients
    Bd = bernstein.basis(nv, max(degree - 1, 0), bary)
    val, div = np.einsum("qa,mac->mqc", B, coef), np.einsum("qb,mbo->mqo", Bd, D)
    if weight == "none":
        return val, div
    on_bed = loads is not None and loads.on_bed
    scale = 1.0 / np.linalg.norm(barycentric_gradients(mesh) if on_bed else grads, axis=2).max(axis=1)
    gh = finite_difference_gradient(thickness, pts, h, scale)  # projected
    if not on_bed:
        p = law.depth_integrated_pressure(h)[..., None]
        return p * val, p * div + law.normal_weight * h[..., None] * tensor_vector(val, gh)
    gcol = loads.gn_cols()
    p = law.depth_integrated_pressure(h, gcol)[..., None]
    c = law.weight(gcol)[..., None]
    return p * val, p * div + c * h[..., None] * tensor_vector(val, loads.to_facet(gh))


def lattice_violation(
    mesh: Mesh, thickness, law: ShallowLaw, grads, coef, degree: int, weight: str, factor: float, loads=None
):
    """Largest left / right of the yield and friction conditions on the lattice (<= 1: admissible);
    on a bed (``loads``) with each facet's loads, in its frame."""
    nv, dim = grads.shape[1], grads.shape[2]
    bary = lattice(nv, VERIFY_ORDER[nv])
    pts = np.einsum("qv,dvm->mqd", bary, mesh.p[:, mesh.t])
    h = values_in_cells(mesh, thickness, bary)
    S, div = field_at(mesh, thickness, law, grads, coef, degree, weight, bary, pts, h, loads)
    gn = None if loads is None else loads.gn_cols()
    p, kb = law.depth_integrated_pressure(h, gn), law.shallow_yield_limit(h, gn)
    tf = law.basal_friction_threshold(h, gn)
    N = S + factor * p[..., None] * IDENTITY[dim]
    y = np.linalg.norm(N @ membrane_yield_map(dim).T, axis=2) / np.maximum(kb, FLOOR * max(kb.max(), 1e-300))
    tau = div.copy()
    if loads is None or not loads.on_bed:
        tau[..., 0] += factor * law.driving_force(h)
    else:
        tau += factor * loads.driving_at(law, h)
    f = np.linalg.norm(tau, axis=2) / np.maximum(tf, FLOOR * max(tf.max(), 1e-300))
    return float(max(y.max(initial=0.0), f.max(initial=0.0)))
