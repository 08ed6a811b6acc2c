"""The exact 1D factor of a layer on a bed of piecewise-constant slope (docs/sheet_factor.md, section 8).

The sheet's axis x (m) lies in the reference plane of ``[slope]`` (angle theta); the bed is
x3 = b(x) above it, linear between breakpoints x_0 < x_1 < ... < x_n with slope c_k = b' on
[x_k, x_k+1]. Piece k is a plane facet inclined at

    theta_k = theta - arctan(c_k)    (signed: < 0 where the bed rises along x),
    J_k = sqrt(1 + c_k^2) = ds / dx, g_n,k = g cos(theta_k), g_t,k = g sin(theta_k),

and a mechanism is a speed u(s) along the bed (s the arc length). By the coarea formula the
infimum of j / L is again approached by blocks u = +-1 on [a, b] (section 4 of the same page,
in arc length, with each facet's own loads):

    J = 2 kbar_k(a)(h(a)) [a cut] + 2 kbar_k(b)(h(b)) [b cut] + int_a^b tf_k(h) J_k dx
    P = int_a^b rho g sin(theta_k) J_k h dx + pbar_k(a)(h(a)) [a cut] - pbar_k(b)(h(b)) [b cut]

where a cut at a kink may take either facet's kbar and pbar (a cut just before or just after
it). ``onset.bounds.sheet.interval_factor`` searches these blocks exactly (``SheetPiece`` per
facet). ``continuity="projected"`` gives instead the infimum over a continuous *projected*
velocity v (bed-tangent speed J_k v, a jump (J_k - J_k-1) v at every kink, counted with
kbar and pbar of the mean g_n): the limit of the P1 factor with that velocity, above the exact one
when the critical block crosses a kink.

A bed given as an expression is read as a profile by sampling it (``detect_profile``): runs of
cells of equal slope, a kink where two runs meet (the intersection of their lines), and the
piecewise-linear profile so found checked against the expression between the samples; a bed
that is not piecewise linear is refused.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from onset.model.bed import bed_heights
from onset.model.constitutive import ShallowLaw
from onset.model.errors import ProblemError

from .sheet import SheetFactor, SheetPiece, interval_factor

DETECT_CELLS = 8192  # sample cells of a bed expression along the sheet
SLOPE_TOLERANCE = 1e-8  # slopes equal to this (relative to the profile's scale / length) are one run
FIT_TOLERANCE = 1e-9  # the profile must reproduce the bed to this (relative to its scale)


@dataclass(frozen=True)
class BedProfile:
    """A bed of piecewise-constant slope along the axis: b linear between ``breaks`` (m, x_0 <
    ... < x_n) with slope ``slopes[k]`` (-) on [x_k, x_k+1] and ``heights`` b(x_k) (m)."""

    breaks: tuple[float, ...]
    slopes: tuple[float, ...]
    heights: tuple[float, ...]

    @property
    def kinks(self) -> tuple[float, ...]:
        """The interior breaks (m)."""
        return self.breaks[1:-1]

    def facet_angles(self, angle_radians: float) -> np.ndarray:
        """theta_k = theta - arctan(c_k) (rad): each facet's inclination, signed like x."""
        return angle_radians - np.arctan(np.asarray(self.slopes))

    def __call__(self, x):
        """b(x) (m)."""
        return np.interp(np.asarray(x, dtype=float), self.breaks, self.heights)


def detect_profile(heights, x0: float, x1: float, n: int = DETECT_CELLS) -> BedProfile:
    """The piecewise-linear profile of a bed b = heights(x) (vectorised, m) on [x0, x1] (module
    docstring). Raises ValueError, saying where, if b is not piecewise linear at this resolution
    (a curved bed, or two kinks closer than two sample cells)."""
    x = np.linspace(x0, x1, n + 1)
    b = np.asarray(heights(x), dtype=float)
    s = np.diff(b) / np.diff(x)
    scale = max(1.0, float(np.max(np.abs(b))), (x1 - x0) * float(np.max(np.abs(s))))
    same = np.abs(np.diff(s)) <= SLOPE_TOLERANCE * scale / (x1 - x0)
    starts = np.concatenate([[0], np.flatnonzero(~same) + 1])
    stops = np.concatenate([starts[1:], [n]])  # run r: cells starts[r] .. stops[r] - 1
    lines = [(int(a), int(z)) for a, z in zip(starts, stops) if z - a >= 2]
    if not lines:
        raise ValueError(
            f"not piecewise linear: no two neighbouring sample cells of {(x1 - x0) / n:.3g} m share a slope"
        )
    breaks, slopes = [x0], []
    for (a, z), (a2, z2) in zip(lines[:-1], lines[1:]):
        cl, cr = _line(x, b, a, z), _line(x, b, a2, z2)
        if a2 - z > 1 or cl[0] == cr[0]:
            raise ValueError(f"not piecewise linear between x = {x[z]:.6g} and {x[a2]:.6g} m")
        k = x[z] if a2 == z else (cr[1] - cl[1]) / (cl[0] - cr[0])  # the lines meet at the kink
        breaks.append(float(k))
        slopes.append(cl[0])
    slopes.append(_line(x, b, *lines[-1])[0])
    breaks.append(x1)
    first, last = lines[0][0], lines[-1][1]
    if first > 1 or last < n - 1:
        raise ValueError(f"not piecewise linear near x = {x[first] if first > 1 else x[last]:.6g} m")
    c0 = _line(x, b, *lines[0])
    hs = [c0[1] + c0[0] * x0]
    for xk, ck in zip(breaks[1:], slopes):
        hs.append(hs[-1] + ck * (xk - breaks[len(hs) - 1]))
    profile = BedProfile(tuple(breaks), tuple(float(c) for c in slopes), tuple(float(v) for v in hs))
    _check_fit(profile, heights, x, scale)
    return profile


def _line(x, b, a, z):
    """(slope, intercept at x = 0) of the bed on sample cells a .. z - 1."""
    c = (b[z] - b[a]) / (x[z] - x[a])
    return float(c), float(b[a] - c * x[a])


def _check_fit(profile: BedProfile, heights, x, scale):
    """The profile reproduces the bed at the samples and at three points inside every cell."""
    inner = (x[:-1, None] + np.diff(x)[:, None] * np.array([0.25, 0.5, 0.75])[None, :]).ravel()
    t = np.concatenate([x, inner])
    err = np.abs(np.asarray(heights(t), dtype=float) - profile(t))
    i = int(np.argmax(err))
    if err[i] > FIT_TOLERANCE * scale:
        raise ValueError(
            f"not piecewise linear: it departs from its piecewise-linear fit by {err[i]:.3g} m at x = {t[i]:.6g} m"
        )


def bed_pieces(law: ShallowLaw, profile: BedProfile, continuity: str = "bed") -> tuple[SheetPiece, ...]:
    """One ``SheetPiece`` per facet: the law at the facet's angle theta_k, J_k, and the weight of
    the mechanism space (1 along the bed; J_k for a continuous projected velocity)."""
    if continuity not in ("bed", "projected"):
        raise ValueError(f"continuity must be 'bed' or 'projected', got {continuity!r}")
    out = []
    angles = profile.facet_angles(law.angle_radians)
    for k, (c, th) in enumerate(zip(profile.slopes, angles)):
        if not math.cos(th) > 0:
            raise ValueError(
                f"the bed overhangs at x = {profile.breaks[k]:.6g} m (facet at {math.degrees(th):.1f} deg)"
            )
        J = math.hypot(1.0, c)
        lw = dataclasses.replace(law, angle_radians=float(th))
        out.append(SheetPiece(profile.breaks[k], profile.breaks[k + 1], lw, J, J if continuity == "projected" else 1.0))
    return tuple(out)


def bed_interval_factor(
    law: ShallowLaw,
    h,
    profile: BedProfile,
    walls: tuple[float, ...] = (),
    n_samples: int = 4001,
    polish: bool = True,
    continuity: str = "bed",
) -> SheetFactor:
    """The exact 1D factor of the layer h(x) (m) on the bed ``profile`` over [x_0, x_n] (module
    docstring); ``law`` is the problem's (the reference plane's angle)."""
    x0, x1 = profile.breaks[0], profile.breaks[-1]
    pieces = bed_pieces(law, profile, continuity)
    return interval_factor(
        law, h, x1 - x0, x0, walls, n_samples, polish, pieces=pieces, kink_jumps=continuity == "projected"
    )


def problem_bed_profile(problem) -> BedProfile | None:
    """The bed of an interval-domain problem as a profile (None without ``[bed]``); a bed that is
    not piecewise linear, or steeper than ``bed.max_slope``, is refused (ProblemError)."""
    bed = problem.bed
    if bed is None:
        return None
    dom = problem.domain
    x0, x1 = dom.origin[0], dom.origin[0] + dom.length
    key = "bed.expression" if bed.expression is not None else "bed.file"

    def heights(x):
        return bed_heights(bed, x, None, resolve=problem.resolve, site=problem.site)

    try:
        profile = _expression_profile(bed, x0, x1) if bed.expression is not None else detect_profile(heights, x0, x1)
    except ValueError as exc:
        raise ProblemError(
            f"{key}: the exact sheet factor needs a bed of piecewise-constant slope; this one is {exc} (use method p1)"
        ) from None
    slope = np.degrees(np.arctan(np.abs(profile.slopes)))
    if slope.max() > bed.max_slope:
        k = int(np.argmax(slope))
        raise ProblemError(
            f"bed.max_slope: the bed is {slope[k]:.1f} deg steep at x1 = "
            f"{0.5 * (profile.breaks[k] + profile.breaks[k + 1]):.6g} m, steeper than max_slope = "
            f"{bed.max_slope:g} deg (a cliff; raise max_slope or smooth the bed)"
        )
    return profile


@functools.lru_cache(maxsize=32)
def _expression_profile(bed, x0: float, x1: float) -> BedProfile:
    """The profile of an expression bed (remembered: a result's method, its basal-cap note and the
    report's limits all read it)."""
    return detect_profile(lambda x: bed.heights(x), x0, x1)


def problem_sheet_factor(problem, law: ShallowLaw, h, walls=(), n_samples: int = 4001) -> SheetFactor:
    """The exact 1D factor of an interval-domain problem with thickness h(x1) and ``law`` (the
    problem's, possibly with the strength cap changed): on its bed when it has one."""
    dom = problem.domain
    profile = problem_bed_profile(problem)
    if profile is None:
        return interval_factor(law, h, dom.length, dom.origin[0], walls=tuple(walls), n_samples=n_samples)
    try:
        bed_pieces(law, profile)  # an overhanging facet
    except ValueError as exc:
        raise ProblemError(f"bed: {exc}") from None
    return bed_interval_factor(law, h, profile, walls=tuple(walls), n_samples=n_samples)
