"""The stress-free field: a certified lower bound of every layer without a solve, walls or not.

With S = N' - lambda pbar(h) I = 0 and tau_b = -lambda f(h) (f = rho g sin(theta) h e1, N/m^2), the
equilibrium div S + tau_b + lambda f = 0 holds, S n = 0 on every free edge, and the cones read
lambda |M pbar(h) I| <= kbar(h), lambda f(h) <= tf(h) at every point. |M I| = 1 / sqrt(3) in 2D
and 1 / 2 in 1D (docs/static_bound.md, section 1), and kbar / pbar, tf / f are non-increasing in h,
so the field is admissible for

    lambda_sf = min( tf(h_max) / f(h_max),  c kbar(h_max) / pbar(h_max) ),   c = sqrt(3) (2D), 2 (1D),

with h_max the largest thickness. A wall takes any reaction, so it does not change the field.
"""

from __future__ import annotations

import math

import numpy as np

from onset.fem.thickness import cell_thickness_range
from onset.mesh import Mesh
from onset.model import MeshThickness, ShallowLaw


def stress_free_bound(mesh: Mesh, thickness, law: ShallowLaw) -> float | None:
    """lambda_sf on ``mesh`` (module docstring), with h_max from the proved cell ranges; None when
    the thickness has no proved range (an expression: its h_max is sampled) or is zero."""
    if not (isinstance(thickness, MeshThickness) or getattr(thickness, "cell_range", None) is not None):
        return None
    h_max = float(np.max(cell_thickness_range(mesh, thickness)[1], initial=0.0))
    if not h_max > 0:
        return None
    c = math.sqrt(3.0) if mesh.p.shape[0] == 2 else 2.0
    f = float(law.driving_force(h_max))
    basal = float(law.basal_friction_threshold(h_max)) / f if f > 0 else math.inf
    return min(basal, c * float(law.shallow_yield_limit(h_max) / law.depth_integrated_pressure(h_max)))
