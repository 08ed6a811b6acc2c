"""A bed profile along a thalweg: the elevation z(x) over the horizontal coordinate x (m), its
slope and curvature, for the 1D reference flow (``dynamics.thalweg_reference``) and the
point-mass references (``dynamics.exact``). docs/bed.md, "Flow on a bed: reference solutions".

With z' = dz/dx and z'' = d2z/dx2 (x increasing downstream):

    downslope angle   sin(phi) = -z' / sqrt(1 + z'^2),  cos(phi) = 1 / sqrt(1 + z'^2)
    curvature         kappa = z'' / (1 + z'^2)^(3/2)    (1/m; > 0 where the bed is concave up,
                                                        i.e. flattens downstream)
    arc length        s(b) - s(a) = int_a^b sqrt(1 + z'^2) dx   (3-point Gauss per interval)

Profiles: a plane, a parabola z = x^2 / (2 R), a circular bowl of radius R, and the run-out
profile: a plane of angle theta (x < x_a), a circular arc of radius R tangent to it and to the
horizontal (x_a = -R sin(theta) <= x <= 0), the horizontal run-out zone z = 0 (x >= 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# 3-point Gauss-Legendre on [0, 1]
_GAUSS_X = np.array([0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6)])
_GAUSS_W = np.array([5.0, 8.0, 5.0]) / 18.0


@dataclass(frozen=True)
class BedProfile:
    """z(x) (m) with its first and second derivatives (vectorised callables); ``expression`` is
    the same bed as text for a problem's ``[bed] expression`` (in x, m), or None."""

    z: Callable[[np.ndarray], np.ndarray]
    dz: Callable[[np.ndarray], np.ndarray]
    d2z: Callable[[np.ndarray], np.ndarray]
    name: str
    expression_text: Callable[[float], str] | None = None

    def angles(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(sin(phi), cos(phi)) of the downslope angle phi at x (phi > 0 where z falls with x)."""
        d = self.dz(np.asarray(x, dtype=float))
        c = 1.0 / np.sqrt(1.0 + d * d)
        return -d * c, c

    def curvature(self, x) -> np.ndarray:
        """kappa (1/m), > 0 where the bed is concave up."""
        x = np.asarray(x, dtype=float)
        d = self.dz(x)
        return self.d2z(x) / (1.0 + d * d) ** 1.5

    def arc_length(self, a, b) -> np.ndarray:
        """Arc length (m) of the bed between x = a and x = b (arrays), 3-point Gauss."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        xq = a[..., None] + (b - a)[..., None] * _GAUSS_X
        d = self.dz(xq)
        return (b - a) * (np.sqrt(1.0 + d * d) @ _GAUSS_W)

    def expression(self, shift: float = 0.0) -> str:
        """b(x) as a problem's bed expression, for a mesh coordinate x = x_profile - shift (m)."""
        if self.expression_text is None:
            raise ValueError(f"the {self.name} profile has no expression")
        return self.expression_text(shift)


def plane_profile(angle_degrees: float) -> BedProfile:
    """A plane falling at ``angle_degrees`` downstream: z = -tan(theta) x."""
    t = math.tan(math.radians(angle_degrees))
    return BedProfile(
        z=lambda x: -t * np.asarray(x, dtype=float),
        dz=lambda x: np.full_like(np.asarray(x, dtype=float), -t),
        d2z=lambda x: np.zeros_like(np.asarray(x, dtype=float)),
        name=f"plane {angle_degrees:g} deg",
        expression_text=lambda s: f"-{t!r} * (x + {s!r})",
    )


def parabola_profile(radius: float) -> BedProfile:
    """The parabolic channel z = x^2 / (2 R) (Thacker's bowl, in 1D)."""
    R = float(radius)
    return BedProfile(
        z=lambda x: np.asarray(x, dtype=float) ** 2 / (2.0 * R),
        dz=lambda x: np.asarray(x, dtype=float) / R,
        d2z=lambda x: np.full_like(np.asarray(x, dtype=float), 1.0 / R),
        name=f"parabola R = {R:g} m",
        expression_text=lambda s: f"(x + {s!r})**2 / {2.0 * R!r}",
    )


def bowl_profile(radius: float) -> BedProfile:
    """A circular bowl of radius R: z = R - sqrt(R^2 - x^2) (|x| < R); its curvature is 1/R."""
    R = float(radius)

    def root(x):
        return np.sqrt(R * R - np.asarray(x, dtype=float) ** 2)

    return BedProfile(
        z=lambda x: R - root(x),
        dz=lambda x: np.asarray(x, dtype=float) / root(x),
        d2z=lambda x: R * R / root(x) ** 3,
        name=f"circular bowl R = {R:g} m",
        expression_text=lambda s: f"{R!r} - sqrt({R * R!r} - (x + {s!r})**2)",
    )


def runout_profile(angle_degrees: float, radius: float) -> BedProfile:
    """A plane of angle theta for x < x_a = -R sin(theta), a circular arc of radius R (centre
    (0, R)) for x_a <= x <= 0, and the horizontal run-out zone z = 0 for x > 0 (continuous slope:
    the bed is C1, its curvature 1/R on the arc, 0 elsewhere)."""
    th = math.radians(angle_degrees)
    R = float(radius)
    xa, za, t = -R * math.sin(th), R * (1.0 - math.cos(th)), math.tan(th)

    def zone(x):
        x = np.asarray(x, dtype=float)
        return x, x < xa, (x >= xa) & (x < 0.0)

    def z(x):
        x, slope, arc = zone(x)
        xc = np.clip(x, xa, 0.0)
        return np.where(slope, za + t * (xa - x), np.where(arc, R - np.sqrt(R * R - xc * xc), 0.0))

    def dz(x):
        x, slope, arc = zone(x)
        xc = np.clip(x, xa, 0.0)
        return np.where(slope, -t, np.where(arc, xc / np.sqrt(R * R - xc * xc), 0.0))

    def d2z(x):
        x, slope, arc = zone(x)
        xc = np.clip(x, xa, 0.0)
        return np.where(arc, R * R / np.sqrt(R * R - xc * xc) ** 3, 0.0)

    def text(s):
        X = f"(x + {s!r})"
        arc = f"{R!r} - sqrt(maximum({R * R!r} - minimum({X}, 0.0)**2, 0.0))"
        return f"where({X} < {xa!r}, {za!r} + {t!r} * ({xa!r} - {X}), where({X} < 0.0, {arc}, 0.0))"

    return BedProfile(z=z, dz=dz, d2z=d2z, name=f"run-out {angle_degrees:g} deg, R = {R:g} m", expression_text=text)
