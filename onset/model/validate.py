"""Small validators shared by the data model and the TOML reader: each raises ``ProblemError``
naming the key."""

from __future__ import annotations

import math

from .errors import ProblemError


def check_finite(key, v):
    if not math.isfinite(v):
        raise ProblemError(f"{key}: must be finite, got {v}")


def check_positive(key, v):
    check_finite(key, v)
    if not v > 0:
        raise ProblemError(f"{key}: must be > 0, got {v}")


def check_nonneg(key, v):
    check_finite(key, v)
    if v < 0:
        raise ProblemError(f"{key}: must be >= 0, got {v}")


def check_range(key, v, lo, hi, lo_open=False, hi_open=False):
    check_finite(key, v)
    bad_lo = v <= lo if lo_open else v < lo
    bad_hi = v >= hi if hi_open else v > hi
    if bad_lo or bad_hi:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ProblemError(f"{key}: must be in {lb}{lo}, {hi}{rb}, got {v}")


# Bounds on physical magnitudes (SI units), far beyond any natural layer but low enough that the
# derived coefficients (pbar = rho g cos(theta) h^2 / 2 <= 5e15 Pa m, areas <= 1e14 m2) are finite
# and the conic solver's data stay within floating-point range (docs/model.md, section 1).
MAX_THICKNESS = 1e4  # m: 10 km (the deepest landslides are about 1 km)
MAX_EXTENT = 1e7  # m: 10,000 km, domain sizes and coordinates
MAX_DENSITY = 1e5  # kg/m3 (osmium: 2.3e4)
MAX_GRAVITY = 1e3  # m/s2 (100 g)
MAX_STRESS = 1e12  # Pa: yield stresses and consistencies (diamond: 1e11)
MIN_EXTENT = 1e-6  # m: 1 micrometre, the smallest domain length, width, radius or mesh size
MAX_FRICTION = 1e3  # Coulomb coefficients (tan 89.94 degrees)
MAX_TIME = 1e10  # s: 317 years, dynamics.t_end and inflow times
MAX_SPEED = 1e4  # m/s: 10 km/s, initial and inflow velocities (a rock avalanche: 100 m/s)
MAX_DISCHARGE = MAX_THICKNESS * MAX_SPEED  # m2/s per unit length of an inflow edge
MAX_CELLS_LIMIT = 10**9  # [domain] max_cells and --max-cells: beyond it no machine has the memory
MAX_VISCOSITY = 1e20  # Pa s (glacier ice: 1e13, mantle rock: 1e21 is not a flowing layer)


def check_at_least(key, v, limit, unit=""):
    """Refuse a positive magnitude below ``limit`` (a domain too small for floating point)."""
    check_finite(key, v)
    if v < limit:
        raise ProblemError(
            f"{key}: {v:g} {unit} is below the smallest supported value {limit:g} {unit}".replace("  ", " ")
        )


def check_at_most(key, v, limit, unit=""):
    """Refuse a magnitude |v| above ``limit`` (a number outside the physical range, or a typo)."""
    check_finite(key, v)
    if abs(v) > limit:
        raise ProblemError(
            f"{key}: {v:g} {unit} is beyond the physical range (|value| <= {limit:g} {unit})".replace("  ", " ")
        )
