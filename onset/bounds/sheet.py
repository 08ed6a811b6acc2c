"""Analytical safety factors of a sheet (docs/model.md, section 4): u = (v(x1), 0) on 0 < x1 < l.

By the coarea formula the infimum of j/L is approached by rigid blocks v = s on [a, b] and 0
elsewhere, so (docs/sheet_factor.md, sections 1-2)

    lambda_c = inf_{a < b, s = +-1, s P > 0}  J / (s P)
    J = 2 kbar(h(a)) [a cut] + 2 kbar(h(b)) [b cut] + int_a^b tf(h)
    P = rho g sin(theta) int_a^b h + pbar(h(a)) [a cut] - pbar(h(b)) [b cut]

where an end is "cut" unless it is a free end of the layer (an end at a wall is cut). The
infimum is either reached by a block of positive length or approached by blocks shrinking onto an
end point e of the wet layer (docs/sheet_factor.md, section 3):

    h(e) = h0 > 0 at a free end:     2 kbar(h0) / pbar(h0)          (``edge_collapse_factor``)
    h(e) = 0 (a dry rim), kappa0 > 0: no limit (J / P -> inf)
    h(e) = 0, kappa0 = 0:            (2 mu s + mu_f0) / (s + tan(theta))   downslope rim
                                     (2 mu s + mu_f0) / |s - tan(theta)|   upslope rim
                                     s = |h'| at the rim (0 <= s <= inf), mu_f0 = tf(h) / (rho g cos(theta) h)

(``rim_factor``); a wall end with h > 0 and an interior point give J / P -> inf.

``interval_factor`` computes the infimum for any h(x): rims are located by bisection and their
slope read from h; sample points are graded geometrically towards every end and rim; on those
samples the fractional program is solved exactly by Dinkelbach's method (each iteration an O(N)
minimisation of A(a) + B(b) over a < b by a running minimum), blocks with one end at an end
point are scanned with integrals anchored there (no cancellation), the zero-length limits are
added, and the best block is polished in the continuum. Every block integral is a sum of
positive Gauss-Legendre cell integrals, so short blocks are as accurate as long ones.

On a bed of piecewise-constant slope (``pieces``: one ``SheetPiece`` per facet, built by
``onset.bounds.sheet_bed``) the same search runs on the facets' own coefficients, the integrals
weighted by each facet's arc-length stretch J_k, every kink sampled twice (once per facet: a cut
there may take either facet's kbar and pbar) with a cell of zero length between
(docs/sheet_factor.md, section 8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from onset.model.constitutive import ShallowLaw

GRADED_LEVELS = 12  # samples e +- delta 2^-k, k = 1..GRADED_LEVELS, next to every end point (h is
# evaluated to about 1e-16 absolute, so finer samples next to a rim would carry round-off)
SLOPE_EXPONENT_TOLERANCE = 0.05  # |alpha - 1| below this: the rim thins linearly (finite slope)
_GAUSS = np.polynomial.legendre.leggauss(8)  # nodes and weights of the cell integrals on [-1, 1]


@dataclass(frozen=True)
class SheetFactor:
    """The 1D safety factor with its critical block: v = sign on [a, b] (m); a == b for the limit
    of blocks shrinking onto an end ("edge-collapse" at a free end with h > 0, "rim-collapse" at
    a dry rim)."""

    factor: float
    a: float
    b: float
    sign: int
    mechanism: str  # "sliding", "edge-collapse", "rim-collapse", "block", "none"
    n_samples: int
    no_load: bool = False


def uniform_sheet_factor(law: ShallowLaw, h: float) -> SheetFactor:
    """Closed form for a uniform sheet with free ends:
    min(tf(h) / (rho g sin(theta) h), 4 kbar(h) / (rho g h^2 cos(theta))), the first term
    mu_f / tan(theta) without the basal strength cap.

    The length does not enter, so the block [a, b] is given as fractions of it: (0, 1) the whole
    sheet (sliding), (1, 1) its downslope edge (edge collapse)."""
    if not h > 0:
        raise ValueError(f"thickness must be > 0, got {h}")
    slide = law.sliding_factor(h)
    edge = law.edge_collapse_factor(h)
    if slide <= edge:
        return SheetFactor(slide, 0.0, 1.0, 1, "sliding", 0)
    return SheetFactor(edge, 1.0, 1.0, 1, "edge-collapse", 0)


def rim_factor(law: ShallowLaw, slope: float, side: str) -> tuple[float, int]:
    """(lambda, sign): the limit of J / (s P) for blocks shrinking onto a dry rim (h -> 0 there).

    slope: s = lim |h'| at the rim on its wet side (0 <= s <= inf; inf for a square-root rim,
    0 for a quadratic one); side: "downslope" (the layer lies upslope of the rim) or "upslope".
    With kappa0 > 0 there is no finite limit (inf, 0). With kappa0 = 0, kbar = mu pbar and
    tf = mu_f0 rho g cos(theta) h (mu_f0 = min(mu_f, mu) under the strength cap), and
    (docs/sheet_factor.md, section 3.3)

        downslope rim:  (2 mu s + mu_f0) / (s + tan(theta)),   block moving downslope (+1)
        upslope rim:    (2 mu s + mu_f0) / |s - tan(theta)|,   upslope (-1) if s > tan(theta), else +1
    """
    if side not in ("downslope", "upslope"):
        raise ValueError(f"side must be 'downslope' or 'upslope', got {side!r}")
    if law.yield_stress > 0 or not slope >= 0:
        return math.inf, 0
    mu = law.friction_coefficient
    mu_f0 = float(law.basal_friction_threshold(1.0)) / law.normal_weight  # tf is linear in h here
    t = math.tan(law.angle_radians)
    outward = 1 if side == "downslope" else -1
    if math.isinf(slope):
        return 2.0 * mu, outward
    den = slope + t if side == "downslope" else slope - t
    if den == 0.0:
        return math.inf, 0
    sign = outward if den > 0 else -outward
    return (2.0 * mu * slope + mu_f0) / abs(den), sign


def rim_slope(h, rim: float, direction: int, extent: float) -> float:
    """s = lim_{eps -> 0} h(rim + direction eps) / eps (0 <= s <= inf) of a thickness vanishing at
    ``rim``, read from h at eps = extent 2^-k (k = 10..20; extent: the wet length on that side).

    h ~ c eps^alpha: the exponent is read from two levels; alpha < 1 (a square-root rim) gives
    inf, alpha > 1 (quadratic) gives 0, and alpha = 1 the slope by two Richardson steps
    (error O(eps^3))."""
    eps = extent * 2.0 ** -np.arange(10, 21)
    t = _h(h, rim + direction * eps) / eps
    if not np.all(t > 0):
        return 0.0 if not np.any(t > 0) else float(t[-1])
    alpha = 1.0 - math.log2(t[-1] / t[-5]) / 4.0
    if alpha < 1.0 - SLOPE_EXPONENT_TOLERANCE:
        return math.inf
    if alpha > 1.0 + SLOPE_EXPONENT_TOLERANCE:
        return 0.0
    r1, r2 = 2 * t[-2] - t[-3], 2 * t[-1] - t[-2]
    return float(max((4 * r2 - r1) / 3, 0.0))


def interval_factor(
    law: ShallowLaw,
    h,
    length: float,
    origin: float = 0.0,
    walls: tuple[float, ...] = (),
    n_samples: int = 4001,
    polish: bool = True,
    pieces: tuple[SheetPiece, ...] | None = None,
    kink_jumps: bool = False,
) -> SheetFactor:
    """Exact 1D safety factor for a thickness h(x) (vectorised callable, m) on [origin, origin+length].

    walls: positions (m) where the velocity vanishes, inside [origin, origin + length].
    pieces: the facets of a bed of piecewise-constant slope (``SheetPiece``, contiguous, covering
    the sheet; ``onset.bounds.sheet_bed`` builds them); None: the plane of ``law``.
    kink_jumps: count the jump of the bed-tangent velocity at every kink (the pieces' weights
    then make the mechanisms those of a continuous projected velocity, docs/sheet_factor.md,
    section 8.5). Returns the factor and its block.
    """
    if not length > 0:
        raise ValueError(f"length must be > 0, got {length}")
    x0, x1 = float(origin), float(origin) + float(length)
    tol = 1e-12 * length
    outside = [w for w in walls if not x0 - tol <= float(w) <= x1 + tol]
    if outside:
        raise ValueError(f"walls {outside} lie outside the sheet [{x0}, {x1}]")
    facets = _Pieces((SheetPiece(x0, x1, law),) if pieces is None else tuple(pieces), x0, x1, kink_jumps)
    cuts = sorted({min(max(float(w), x0), x1) for w in walls})
    bounds = [x0] + cuts + [x1]
    best = SheetFactor(math.inf, x0, x1, 1, "none", n_samples, no_load=True)
    for c, d in zip(bounds[:-1], bounds[1:]):
        if d - c <= tol:
            continue
        n = max(3, int(round(n_samples * (d - c) / length)))
        seg = _Segment(facets, h, c, d, wall_c=c in cuts, wall_d=d in cuts, n=n)
        res = _segment_factor(seg, polish)
        if res.factor < best.factor:
            best = res
    return SheetFactor(
        best.factor, best.a, best.b, best.sign, best.mechanism, n_samples, no_load=not math.isfinite(best.factor)
    )


@dataclass(frozen=True)
class SheetPiece:
    """A stretch [start, end] (m) of the sheet's axis on which the layer lies on one flat facet.

    law: the facet's own law (its angle theta_k to the horizontal, signed: g_n = g cos(theta_k)
    and the downslope weight rho g sin(theta_k), negative where the facet rises along x1);
    stretch: J_k = ds / dx, the bed's arc length per unit of the axis; weight: a factor on every
    term of j and L on this piece (1: velocities continuous along the bed; J_k: a continuous
    projected velocity, whose bed-tangent speed is J_k v). docs/sheet_factor.md, section 8."""

    start: float
    end: float
    law: ShallowLaw
    stretch: float = 1.0
    weight: float = 1.0


class _Pieces:
    """The facets under a sheet and every coefficient read on them: per piece k, the cut's
    cost 2 kbar_k(h) w_k and pressure pbar_k(h) w_k, the friction density tf_k(h) J_k w_k and the
    load density rho g sin(theta_k) J_k w_k h per unit of the axis (w_k the piece's weight)."""

    def __init__(self, pieces: tuple[SheetPiece, ...], x0: float, x1: float, kink_jumps: bool):
        tol = 1e-12 * (x1 - x0)
        starts = np.array([p.start for p in pieces])
        ends = np.array([p.end for p in pieces])
        if abs(starts[0] - x0) > tol or abs(ends[-1] - x1) > tol or np.any(np.abs(starts[1:] - ends[:-1]) > tol):
            raise ValueError(f"pieces must cover the sheet [{x0}, {x1}] contiguously")
        if np.any(ends <= starts):
            raise ValueError("every piece must have a positive length")
        self.items = pieces
        self.single = len(pieces) == 1
        self.law = pieces[0].law  # the coefficient functions below take each piece's g_n
        self.inner = starts[1:]
        self.g_n = None if self.single else np.array([p.law.normal_gravity for p in pieces])
        self.weight = np.array([p.weight for p in pieces])
        self.friction = np.array([p.stretch * p.weight for p in pieces])
        load = np.array([p.law.downslope_weight * p.stretch * p.weight for p in pieces])
        # a single piece keeps the plane's arithmetic: P = w int h + ..., w = load_scale
        self.load_scale = float(load[0]) if self.single else 1.0
        self.load = np.ones(1) if self.single else load
        self.kink_jumps = bool(kink_jumps) and not self.single

    def index(self, x):
        """The piece of points x (strictly inside a piece; at a break: the right one)."""
        return np.searchsorted(self.inner, x, side="right")

    def _gn(self, k, shape_of=None):
        if self.g_n is None:
            return None
        g = self.g_n[k]
        return g if shape_of is None or np.ndim(g) == 0 else g.reshape(np.shape(g) + (1,) * (np.ndim(shape_of) - 1))

    def cut(self, h, k):
        """(2 kbar w, pbar w) of a cut at thickness h on piece k (N/m)."""
        g = self._gn(k)
        w = self.weight[k]
        return 2 * self.law.shallow_yield_limit(h, g) * w, self.law.depth_integrated_pressure(h, g) * w

    def cells(self, hq, weights, half, k):
        """(load / load_scale, friction) of intervals from Gauss values hq (n, nq), per unit weight."""
        H = half * (hq @ weights)
        T = half * (self.law.basal_friction_threshold(hq, self._gn(k, hq)) @ weights) * self.friction[k]
        return H * self.load[k if not self.single else 0], T

    def kink(self, h, k):
        """(friction, load / load_scale) of the velocity jump at the break between pieces k - 1 and
        k with a continuous projected velocity: 2 kbar |J_k - J_k-1| and pbar (J_k - J_k-1), with
        g_n the mean of the two facets' (zero without kink jumps)."""
        if not self.kink_jumps:
            return 0.0, 0.0
        dJ = self.items[k].stretch - self.items[k - 1].stretch
        g = 0.5 * (self.g_n[k] + self.g_n[k - 1])
        return 2 * abs(dJ) * float(self.law.shallow_yield_limit(h, g)), dJ * float(
            self.law.depth_integrated_pressure(h, g)
        )


@dataclass(frozen=True)
class _End:
    """An end point of the wet layer: a segment bound or a dry rim, with the side the layer is on."""

    index: int  # its sample index
    direction: int  # -1: the layer lies at smaller x (blocks [a, e]); +1: at larger x (blocks [e, b])
    free: bool  # a free end of the layer (costs nothing to cut)
    slope: float  # |dh/ds| there when h = 0 (a rim; s the arc length on the bed), else nan
    piece: int = 0  # the facet the layer lies on next to it


class _Segment:
    """The samples of one wall-free stretch [c, d] and their integrals (docs/sheet_factor.md,
    section 4). At a break between two facets the break is sampled twice, once with each facet's
    coefficients (a cut there may take either side's), with a cell of zero length between them."""

    def __init__(self, facets: _Pieces, h, c, d, wall_c, wall_d, n):
        self.facets, self.h, self.c, self.d = facets, h, c, d
        self.wall_c, self.wall_d = wall_c, wall_d
        self.load_scale = facets.load_scale
        parts, rims = [], []
        for k, p in enumerate(facets.items):
            lo, hi = max(c, p.start), min(d, p.end)
            if hi - lo <= 1e-12 * (d - c):
                continue
            nk = n if facets.single else max(3, int(round(n * (hi - lo) / (d - c))))
            xs, hx, found = _piece_samples(p.law, h, lo, hi, nk)
            base = sum(len(q[0]) for q in parts)
            rims += [(e, dr, k, base + int(np.searchsorted(xs, e))) for e, dr in found]
            parts.append((xs, hx, np.full(len(xs), k)))
        self.xs = np.concatenate([q[0] for q in parts])
        self.hx = np.concatenate([q[1] for q in parts])
        self.piece = np.concatenate([q[2] for q in parts])  # the facet of each sample
        self.cut = np.ones(len(self.xs))
        self.cut[0], self.cut[-1] = float(wall_c), float(wall_d)
        alpha, p = facets.cut(self.hx, self.piece)
        self.alpha, self.p = alpha * self.cut, p * self.cut  # cost and pressure power of a cut (N/m)
        self.cell_g, self.cell_t = self._cell_integrals(self.xs[:-1], self.xs[1:], self.piece[:-1])
        for i in np.flatnonzero(self.piece[1:] != self.piece[:-1]):  # the zero-length cells at breaks
            t, g = facets.kink(self.hx[i], int(self.piece[i + 1]))
            self.cell_t[i] += t
            self.cell_g[i] += g
        self.ends = self._ends(rims)

    def _cell_integrals(self, a, b, k=None):
        """(int of the load density / load_scale, int of the friction density) for arrays of
        intervals inside one piece each (k: their pieces; default from their midpoints), 8-point
        Gauss-Legendre."""
        g, w = _GAUSS
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        k = self.facets.index(mid) if k is None else k
        hq = _h(self.h, mid[:, None] + half[:, None] * g[None, :])
        return self.facets.cells(hq, w, half, k)

    def _ends(self, rims):
        xs, ends = self.xs, []
        for i, free, direction in ((0, not self.wall_c, 1), (len(xs) - 1, not self.wall_d, -1)):
            if self.hx[i] > 0:
                ends.append(_End(i, direction, free, math.nan, int(self.piece[i])))
        for e, direction, k, i in rims:
            extent = self._wet_extent(i, direction)
            slope = rim_slope(self.h, e, direction, extent) / self.facets.items[k].stretch
            ends.append(_End(i, direction, True, slope, k))
        return ends

    def _wet_extent(self, i, direction):
        """Distance from sample i to the last consecutive wet sample in ``direction`` (m)."""
        wet = self.hx > 0
        j = i + direction
        while 0 <= j + direction < len(self.xs) and wet[j + direction]:
            j += direction
        return abs(self.xs[j] - self.xs[i])

    def block(self, i, j, s):
        """(J, s P) of the sampled block [x_i, x_j] (i < j), integrals summed cell by cell."""
        G, T = float(self.cell_g[i:j].sum()), float(self.cell_t[i:j].sum())
        J = self.alpha[i] + self.alpha[j] + T
        P = s * (self.load_scale * G + self.p[i] - self.p[j])
        return J, P

    def ratio(self, i, j, s):
        J, P = self.block(i, j, s)
        return J / P if P > 0 else math.inf

    def integrals(self, a, b):
        """(load / load_scale, friction) of the block [a, b] for any c <= a < b <= d, summed from
        positive pieces (a, b not at a break)."""
        xs = self.xs
        k = int(np.clip(np.searchsorted(xs, a, side="right") - 1, 0, len(xs) - 2))
        m = int(np.clip(np.searchsorted(xs, b, side="left") - 1, 0, len(xs) - 2))
        if k == m:
            G, T = self._cell_integrals(np.array([a]), np.array([b]))
            return float(G[0]), float(T[0])
        Ga, Ta = self._cell_integrals(np.array([a, xs[m]]), np.array([xs[k + 1], b]))
        return float(Ga.sum() + self.cell_g[k + 1 : m].sum()), float(Ta.sum() + self.cell_t[k + 1 : m].sum())

    def cut_at(self, x, h, piece=None):
        """(2 kbar w, pbar w) of a cut at x (m) with thickness h there (m), on ``piece`` (default:
        the piece x lies strictly inside)."""
        a, p = self.facets.cut(h, int(self.facets.index(x)) if piece is None else int(piece))
        return float(a), float(p)


def _piece_samples(law, h, lo, hi, n):
    """Samples of one facet's part [lo, hi] of a stretch: n uniform ones, the dry rims (located by
    bisection, h = 0 there), the strength cap's kinks and the graded samples next to both ends
    (where h > 0) and to every rim.
    Returns (xs, h(xs), [(rim, direction of its wet side)])."""
    xs = np.linspace(lo, hi, n)
    hx = _h(h, xs)
    if np.any(hx < 0) or not np.all(np.isfinite(hx)):
        raise ValueError("thickness must be finite and >= 0 on the sheet")
    delta = (hi - lo) / (n - 1)
    rims = _rims(h, xs, hx)
    kinks = _kinks(law, h, xs, hx)
    graded = [_graded(e, dr, delta, lo, hi) for e, dr in rims]
    if hx[0] > 0:
        graded.append(_graded(lo, 1, delta, lo, hi))
    if hx[-1] > 0:
        graded.append(_graded(hi, -1, delta, lo, hi))
    dry = [e for e, _ in rims]
    xs = np.unique(np.concatenate([xs, dry, kinks, *graded]))
    hx = np.array(_h(h, xs))
    hx[np.isin(xs, dry)] = 0.0  # the rims are dry points by construction (bisection ends)
    return xs, hx, rims


def _rims(h, xs, hx) -> list[tuple[float, int]]:
    """Dry rims (position, direction of the wet side) between samples, located by bisection."""
    dry = hx == 0
    out = []
    for i in np.flatnonzero(dry[:-1] != dry[1:]):
        lo, hi = float(xs[i]), float(xs[i + 1])
        wet_right = bool(dry[i])
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if not lo < mid < hi:
                break
            if (_h(h, np.array([mid]))[0] == 0) == wet_right:
                lo = mid
            else:
                hi = mid
        out.append((lo, 1) if wet_right else (hi, -1))
    return out


def _kinks(law, h, xs, hx) -> np.ndarray:
    """Where h crosses the thickness h* of the basal strength cap (a kink of tf), by bisection."""
    hstar = law.strength_cap_thickness() if law.basal_strength_cap else math.inf
    if not (0 < hstar < math.inf):
        return np.zeros(0)
    above = hx > hstar
    out = []
    for i in np.flatnonzero(above[:-1] != above[1:]):
        lo, hi = float(xs[i]), float(xs[i + 1])
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if not lo < mid < hi:
                break
            if (_h(h, np.array([mid]))[0] > hstar) == above[i]:
                lo = mid
            else:
                hi = mid
        out.append(lo)
    return np.array(out)


def _graded(e, direction, delta, c, d) -> np.ndarray:
    """Samples e + direction delta 2^-k (k = 1..GRADED_LEVELS) inside [c, d]."""
    x = e + direction * delta * 2.0 ** -np.arange(1, GRADED_LEVELS + 1)
    return x[(x > c) & (x < d)]


def _segment_factor(seg: _Segment, polish: bool) -> SheetFactor:
    cands = _dinkelbach(seg) + _end_scans(seg) + _end_limits(seg)
    if not cands:
        return SheetFactor(math.inf, seg.c, seg.d, 1, "none", len(seg.xs), no_load=True)
    lam, i, j, s, mech = min(cands, key=lambda t: t[0])
    xs = seg.xs
    a, b = xs[i], xs[j]
    if polish and i != j:
        lam, a, b = _polish(seg, i, j, s, lam)
    if mech == "block" and not ((a > seg.c or seg.wall_c) or (b < seg.d or seg.wall_d)):
        mech = "sliding"
    return SheetFactor(float(lam), float(a), float(b), int(s), mech, len(xs))


def _dinkelbach(seg: _Segment) -> list:
    """min over sampled pairs i < j of J / (s P), both signs, by Dinkelbach iterations."""
    W = seg.load_scale * np.concatenate([[0.0], np.cumsum(seg.cell_g)])
    T = np.concatenate([[0.0], np.cumsum(seg.cell_t)])
    alpha, p = seg.alpha, seg.p
    cands = []
    for s in (1, -1):
        i0, j0, val = _min_pair(s * (W - p), -s * (W - p))  # maximise s P = s (W_j - W_i + p_i - p_j)
        if -val <= 0:
            continue
        lam, pair = seg.ratio(i0, j0, s), (i0, j0)
        if not math.isfinite(lam):
            continue
        for _ in range(100):
            i, j, _val = _min_pair(alpha - T + lam * s * (W - p), alpha + T - lam * s * (W - p))
            r = seg.ratio(i, j, s)
            if not r < lam * (1 - 1e-15):
                break
            lam, pair = r, (i, j)
        else:  # Dinkelbach ends in finitely many steps on a finite set: this is not expected
            raise RuntimeError(f"Dinkelbach iteration did not settle in 100 steps (ratio {lam:g})")
        cands.append((lam, pair[0], pair[1], s, "block"))
    return cands


def _end_scans(seg: _Segment) -> list:
    """Blocks with one end at an end point e of the layer and the other at any sample on its wet
    side, with the integrals summed from e (exact for the shortest blocks too)."""
    cands = []
    w = seg.load_scale
    for e in seg.ends:
        i = e.index
        if e.direction < 0:  # blocks [x_k, x_i], k < i
            H = np.cumsum(seg.cell_g[:i][::-1])[::-1]
            T = np.cumsum(seg.cell_t[:i][::-1])[::-1]
            k = np.arange(i)
            J = seg.alpha[k] + seg.alpha[i] + T
            P = w * H + seg.p[k] - seg.p[i]
        else:  # blocks [x_i, x_k], k > i
            H = np.cumsum(seg.cell_g[i:])
            T = np.cumsum(seg.cell_t[i:])
            k = np.arange(i + 1, len(seg.xs))
            J = seg.alpha[i] + seg.alpha[k] + T
            P = w * H + seg.p[i] - seg.p[k]
        for s in (1, -1):
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(s * P > 0, J / (s * P), np.inf)
            if len(r) and np.isfinite(r.min()):
                m = int(np.argmin(r))
                lo, hi = (int(k[m]), i) if e.direction < 0 else (i, int(k[m]))
                cands.append((float(r[m]), lo, hi, s, "block"))
    return cands


def _end_limits(seg: _Segment) -> list:
    """The zero-length limits at the ends of the layer (module docstring)."""
    cands = []
    for e in seg.ends:
        side = "downslope" if e.direction < 0 else "upslope"
        law = seg.facets.items[e.piece].law  # the facet the layer lies on there
        if seg.hx[e.index] > 0:
            if not e.free:
                continue  # a wall end: J -> 4 kbar > 0 while P -> 0
            h0 = seg.hx[e.index]
            lam = 2 * float(law.shallow_yield_limit(h0)) / float(law.depth_integrated_pressure(h0))
            cands.append((lam, e.index, e.index, -e.direction, "edge-collapse"))
        else:
            lam, sign = rim_factor(law, e.slope, side)
            if math.isfinite(lam):
                cands.append((lam, e.index, e.index, sign, "rim-collapse"))
    return cands


def _min_pair(A, B):
    """argmin over i < j of A[i] + B[j], in O(n)."""
    pm = np.minimum.accumulate(A[:-1])
    arg = _running_argmin(A[:-1])
    tot = pm + B[1:]
    j = int(np.argmin(tot))
    return int(arg[j]), j + 1, float(tot[j])


def _running_argmin(A):
    pm = np.minimum.accumulate(A)
    is_new = A <= pm
    idx = np.where(is_new, np.arange(len(A)), 0)
    return np.maximum.accumulate(idx)


def _h(h, x):
    return np.asarray(h(np.asarray(x, dtype=float)), dtype=float)


def _polish(seg: _Segment, i, j, s, lam):
    """Refine the interior ends of the best block in the continuum (Nelder-Mead inside the
    neighbouring sample cells; an end at a segment bound stays there)."""
    xs, n = seg.xs, len(seg.xs)
    free_a, free_b = i != 0, j != n - 1
    if not (free_a or free_b):
        return lam, xs[i], xs[j]
    lo_a, hi_a = xs[max(i - 1, 0)], xs[min(i + 1, n - 1)]
    lo_b, hi_b = xs[max(j - 1, 0)], xs[min(j + 1, n - 1)]

    def ends(z):
        return (z[0] if free_a else xs[i]), (z[-1] if free_b else xs[j])

    def R(z):
        a, b = ends(z)
        if (free_a and not lo_a < a < hi_a) or (free_b and not lo_b < b < hi_b) or not b > a:
            return math.inf
        ha, hb = _h(seg.h, np.array([a, b]))
        cut_a = 1.0 if free_a else seg.cut[0]
        cut_b = 1.0 if free_b else seg.cut[-1]
        alpha_a, p_a = seg.cut_at(a, ha, None if free_a else seg.piece[i])
        alpha_b, p_b = seg.cut_at(b, hb, None if free_b else seg.piece[j])
        G, T = seg.integrals(a, b)
        J = alpha_a * cut_a + alpha_b * cut_b + T
        P = s * (seg.load_scale * G + p_a * cut_a)
        P -= s * p_b * cut_b
        return J / P if P > 0 else math.inf

    z0 = [v for v, f in ((xs[i], free_a), (xs[j], free_b)) if f]
    r0 = R(z0)
    if not math.isfinite(r0):
        return lam, xs[i], xs[j]
    step = 0.5 * min(hi - lo for (lo, hi), f in (((lo_a, hi_a), free_a), ((lo_b, hi_b), free_b)) if f)
    simplex = [np.array(z0)] + [np.array(z0) + 0.5 * step * e for e in np.eye(len(z0))]
    opts = {"xatol": 1e-13 * (seg.d - seg.c), "fatol": 1e-14 * abs(r0), "maxiter": 400}
    res = minimize(R, z0, method="Nelder-Mead", options={**opts, "initial_simplex": np.array(simplex)})
    if res.fun < min(r0, lam):
        a, b = ends(list(res.x))
        return float(res.fun), a, b
    return min(r0, lam), xs[i], xs[j]
