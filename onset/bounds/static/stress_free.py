"""The stress-free field: a certified lower bound of every layer without a solve, walls or not.

With S = N' - lambda pbar(h) I = 0 and tau_b = -lambda f (f = rho h g_t: rho g sin(theta) h e1 on
the plane, N/m^2), the equilibrium div S + tau_b + lambda f = 0 holds, S n = 0 on every free edge,
and the cones read lambda |M pbar(h) I| <= kbar(h), lambda |f(h)| <= tf(h) at every point. |M I| =
1 / sqrt(3) in 2D and 1 / 2 in 1D (docs/static_bound.md, section 1), and kbar / pbar, tf / |f| are
non-increasing in h, so on the plane the field is admissible for

    lambda_sf = min( tf(h_max) / f(h_max),  c kbar(h_max) / pbar(h_max) ),   c = sqrt(3) (2D), 2 (1D),

with h_max the largest thickness. On a bed every facet T has its own g_n,T and g_t,T (S = 0 has no
traction to match across the kinks), so the same holds facet by facet with the cell's proved h_max,T:

    lambda_sf = min over wet facets of min( tf_T(h_max,T) / (rho |g_t,T| h_max,T),  c kbar_T / pbar_T ),

tf_T / (rho |g_t,T| h) = mu_f / tan(the facet's own slope) for the Coulomb threshold. A wall takes
any reaction, so it does not change the field.
"""

from __future__ import annotations

import math

import numpy as np

from onset.fem.thickness import cell_thickness_range
from onset.mesh import Mesh
from onset.model import MeshThickness, ShallowLaw

from .facets import FacetLoads


def stress_free_bound(mesh: Mesh, thickness, law: ShallowLaw, bed=None) -> float | None:
    """lambda_sf on ``mesh`` (module docstring; ``bed`` the facets of a bed, None for the plane),
    with h_max from the proved cell ranges; None when the thickness has no proved range (an
    expression: its h_max is sampled) or is zero."""
    if not (isinstance(thickness, MeshThickness) or getattr(thickness, "cell_range", None) is not None):
        return None
    h_cells = cell_thickness_range(mesh, thickness)[1]
    h_max = float(np.max(h_cells, initial=0.0))
    if not h_max > 0:
        return None
    c = collapse_constant(mesh.p.shape[0])
    if bed is not None:
        return _facet_bound(mesh, law, bed, h_cells, c)
    return float(stress_free_caps(law, np.array([h_max]), c)[0])


def collapse_constant(dim: int) -> float:
    """c = 1 / |M I|: sqrt(3) in 2D, 2 in 1D."""
    return math.sqrt(3.0) if dim == 2 else 2.0


def stress_free_caps(law: ShallowLaw, h: np.ndarray, c: float) -> np.ndarray:
    """min(tf(h) / f(h), c kbar(h) / pbar(h)) on the plane, per value of h > 0: the largest lambda at
    which S = 0 is admissible at thickness h (inf where f = 0)."""
    h = np.asarray(h, dtype=float)
    f, tf = law.driving_force(h), law.basal_friction_threshold(h)
    basal = np.where(f > 0, tf / np.where(f > 0, f, 1.0), np.inf)
    return np.minimum(basal, c * law.shallow_yield_limit(h) / law.depth_integrated_pressure(h))


def _facet_bound(mesh: Mesh, law: ShallowLaw, bed, h_cells: np.ndarray, c: float) -> float:
    """The bed's lambda_sf: the smallest of the two caps over the wet facets (module docstring)."""
    loads = FacetLoads.of(mesh, bed)
    wet = np.flatnonzero(h_cells > 0)
    h, gn = h_cells[wet], bed.normal_gravity[wet]
    f = loads.slope_weight(law, wet) * h
    tf = law.basal_friction_threshold(h, gn)
    basal = np.where(f > 0, tf / np.where(f > 0, f, 1.0), np.inf)
    collapse = c * law.shallow_yield_limit(h, gn) / law.depth_integrated_pressure(h, gn)
    return float(min(basal.min(), collapse.min()))
