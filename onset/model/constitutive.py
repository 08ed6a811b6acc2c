"""The shallow constitutive layer (docs/model.md, section 2): depth-integrated laws.

Nothing here knows about meshes: every function takes thickness values h (m,
any numpy shape) and returns per-unit-area quantities in SI units.

    kbar(h)  = kappa0 h + mu rho g cos(theta) h^2 / 2      shallow yield limit (N/m)
    etabar(h)= eta h                                       shallow viscosity (Pa s m)
    pbar(h)  = rho g cos(theta) h^2 / 2                    depth-integrated pressure (N/m)
    tf(h)    = mu_f rho g cos(theta) h                     basal friction threshold (Pa)
               min(mu_f rho g cos(theta) h, kappa0 + mu rho g cos(theta) h) with the strength cap
    f(h)     = rho g sin(theta) h e1                       driving force of gravity (Pa)

Strain-rate tensors d = sym(grad u) are stored as (d11, d22, d12) in the last axis.
    ||D||_s = sqrt((|d|^2 + (tr d)^2) / 2),   |d|^2 = d11^2 + d22^2 + 2 d12^2
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .problem import Problem


def drucker_prager_coefficient(phi: float, convention: str = "tan") -> float:
    """Drucker-Prager mu from a friction angle phi (rad), after the seed's three conventions:

    "tan": mu = tan(phi); "plane-strain": mu = sin(phi);
    "triaxial": mu = 6 sin(phi) / (sqrt(3) (3 - sin(phi))).
    """
    if convention == "tan":
        return math.tan(phi)
    if convention == "plane-strain":
        return math.sin(phi)
    if convention == "triaxial":
        s = math.sin(phi)
        return 6 * s / (math.sqrt(3) * (3 - s))
    raise ValueError(f"unknown convention {convention!r} (expected 'tan', 'plane-strain' or 'triaxial')")


@dataclass(frozen=True)
class ShallowLaw:
    """Depth-integrated material of a layer on a slope (all inputs SI; this internal object takes
    the slope angle theta in radians, ``angle_radians``; the problem's ``Slope`` takes degrees).

    ``basal_strength_cap`` ([base] strength_cap): the basal resistance is at most the material's
    own shear strength at the base, tf(h) = min(mu_f rho g cos(theta) h, kappa0 + mu rho g
    cos(theta) h) (a shear band just above the bed; docs/sheet_factor.md, section 5)."""

    density: float
    gravity: float
    angle_radians: float
    yield_stress: float
    friction_coefficient: float
    basal_friction: float
    viscosity: float = 0.0
    basal_strength_cap: bool = False

    @classmethod
    def from_problem(cls, problem: Problem) -> ShallowLaw:
        m = problem.material
        return cls(
            density=m.density,
            gravity=problem.slope.gravity,
            angle_radians=problem.slope.angle_radians,
            yield_stress=m.yield_stress,
            friction_coefficient=m.friction_coefficient,
            basal_friction=problem.base.friction,
            viscosity=m.viscosity,
            basal_strength_cap=problem.base.strength_cap,
        )

    def with_strength_cap(self, cap: bool = True) -> ShallowLaw:
        """The same law with the basal strength cap switched on (or off)."""
        return dataclasses.replace(self, basal_strength_cap=bool(cap))

    @property
    def normal_gravity(self) -> float:
        """g cos(theta) (m/s2): gravity normal to the slope (the hydrostatic pressure's and the
        shallow-water wave speed's)."""
        return self.gravity * math.cos(self.angle_radians)

    @property
    def normal_weight(self) -> float:
        """rho g cos(theta) (N/m3): weight per unit volume normal to the slope."""
        return self.density * self.normal_gravity

    @property
    def downslope_weight(self) -> float:
        """rho g sin(theta) (N/m3): weight per unit volume along the slope."""
        return self.density * self.gravity * math.sin(self.angle_radians)

    def weight(self, normal_gravity=None):
        """rho g_n (N/m3): the normal weight per unit volume, g_n = g cos(theta) on the plane or a
        facet's own ``normal_gravity`` (m/s2, an array broadcast against h) on a bed."""
        if normal_gravity is None:
            return self.normal_weight
        return self.density * np.asarray(normal_gravity, dtype=float)

    def shallow_yield_limit(self, h, normal_gravity=None):
        """kbar(h) = kappa0 h + mu rho g_n h^2 / 2  (N/m), g_n = g cos(theta) unless given."""
        h = np.asarray(h, dtype=float)
        return self.yield_stress * h + 0.5 * self.friction_coefficient * self.weight(normal_gravity) * h * h

    def shallow_viscosity(self, h):
        """etabar(h) = eta h  (Pa s m)."""
        return self.viscosity * np.asarray(h, dtype=float)

    def depth_integrated_pressure(self, h, normal_gravity=None):
        """pbar(h) = rho g_n h^2 / 2  (N/m), g_n = g cos(theta) unless given."""
        h = np.asarray(h, dtype=float)
        return 0.5 * self.weight(normal_gravity) * h * h

    def basal_friction_threshold(self, h, normal_gravity=None):
        """tf(h) (Pa): Coulomb mu_f rho g cos(theta) h, capped by ``basal_shear_strength(h)`` when
        ``basal_strength_cap`` is set. Every method takes the basal threshold from here."""
        tf = self.coulomb_friction_threshold(h, normal_gravity)
        if self.basal_strength_cap:
            return np.minimum(tf, self.basal_shear_strength(h, normal_gravity))
        return tf

    def coulomb_friction_threshold(self, h, normal_gravity=None):
        """mu_f rho g_n h  (Pa): the paper's basal threshold, never capped."""
        return self.basal_friction * self.weight(normal_gravity) * np.asarray(h, dtype=float)

    def basal_shear_strength(self, h, normal_gravity=None):
        """kappa(p) at the base, kappa0 + mu rho g cos(theta) h  (Pa): the shear stress a band of
        the material just above the bed carries under the lithostatic pressure there
        (||sigma'|| is the shear stress in simple shear)."""
        return self.yield_stress + self.friction_coefficient * self.weight(normal_gravity) * np.asarray(h, dtype=float)

    def strength_cap_thickness(self) -> float:
        """h* (m): the Coulomb threshold exceeds the basal shear strength exactly where h > h*,
        h* = kappa0 / ((mu_f - mu) rho g cos(theta)) (inf when mu_f <= mu: never)."""
        excess = (self.basal_friction - self.friction_coefficient) * self.normal_weight
        if not excess > 0:
            return math.inf
        return self.yield_stress / excess

    def driving_force(self, h):
        """Downslope component of f(h) = rho g sin(theta) h e1  (Pa); the x2 component is 0."""
        return self.downslope_weight * np.asarray(h, dtype=float)

    # closed forms ---------------------------------------------------------
    def sliding_factor(self, h: float | None = None) -> float:
        """Rigid sliding of a whole uniform sheet of thickness h: tf(h) / (rho g sin(theta) h),
        mu_f / tan(theta) without the strength cap (h not needed then); inf on level ground."""
        if self.angle_radians == 0.0:
            return math.inf
        if not self.basal_strength_cap:
            return self.basal_friction / math.tan(self.angle_radians)
        if h is None or not h > 0:
            raise ValueError("sliding_factor: with the basal strength cap the factor depends on h > 0")
        return float(self.basal_friction_threshold(h)) / (self.downslope_weight * h)

    def edge_collapse_factor(self, h: float) -> float:
        """Collapse of a free edge of thickness h > 0 (the zero-length limit 2 kbar / pbar there):
        4 kbar(h) / (rho g h^2 cos(theta)) = 4 kappa0 / (rho g h cos(theta)) + 2 mu. Not the limit
        at a dry rim (h -> 0): ``onset.bounds.sheet.rim_factor``."""
        if not h > 0:
            raise ValueError(f"edge_collapse_factor: needs an edge thickness h > 0, got {h}")
        return 4.0 * float(self.shallow_yield_limit(h)) / (self.normal_weight * h * h)


# ---------------------------------------------------------------------------
# tensor algebra of the shallow model
# ---------------------------------------------------------------------------
def shallow_strain_norm(d):
    """||D||_s = sqrt(d11^2 + d22^2 + d11 d22 + d12^2) for d = (d11, d22, d12) in the last axis."""
    d = np.asarray(d, dtype=float)
    d11, d22, d12 = d[..., 0], d[..., 1], d[..., 2]
    return np.sqrt(np.maximum(d11 * d11 + d22 * d22 + d11 * d22 + d12 * d12, 0.0))


def shallow_norm_map() -> np.ndarray:
    """Matrix E (3x3) with ||D||_s = |E (d11, d22, d12)|:
    rows (sqrt(3)/2 (d11 + d22), (d11 - d22)/2, d12)."""
    r3 = math.sqrt(3.0) / 2.0
    return np.array([[r3, r3, 0.0], [0.5, -0.5, 0.0], [0.0, 0.0, 1.0]])


def membrane_yield_map(dim: int = 2) -> np.ndarray:
    """Matrix M with ||A^{-1}(N')||_s = |M (N11, N22, N12)| (N/m), so that the yield condition of a
    membrane stress is |M N'| <= kbar (docs/model.md, section 2).

    2D: M = E A^{-1} with E the norm map (``shallow_norm_map``) and A^{-1}(s) = s - (tr s / 3) I,
    rows (tr N' / (2 sqrt 3), (N11 - N22) / 2, N12). 1D (sheet flow, N'22 free): the smallest
    ||A^{-1} N'||_s over N'22 is |N'11| / 2 (at N'22 = N'11 / 2), so M = [[1/2]] acting on N'11."""
    if dim == 1:
        return np.array([[0.5]])
    t = 1.0 / (2.0 * math.sqrt(3.0))
    return np.array([[t, t, 0.0], [0.5, -0.5, 0.0], [0.0, 0.0, 1.0]])


def A_inv(s):
    """A^{-1}(s) = s - (tr s / 3) I, the inverse of A(d) = d + (tr d) I."""
    s = np.asarray(s, dtype=float)
    tr = s[..., 0] + s[..., 1]
    return np.stack([s[..., 0] - tr / 3, s[..., 1] - tr / 3, s[..., 2]], axis=-1)


def membrane_yield_function(n_dev):
    """||A^{-1}(N')||_s, to be compared with kbar (N/m)."""
    return shallow_strain_norm(A_inv(n_dev))
