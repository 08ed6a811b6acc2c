"""The exact 1D factor on a bed of piecewise-constant slope (onset.bounds.sheet_bed), checked against
independent computations: the plane formula in arc length, a finite-element LP of the same
continuum (its own assembly, scipy's HiGHS), its convergence from above at an observed rate, and a
brute-force block enumeration with adaptive quadrature."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import make_problem
from scipy.integrate import quad
from scipy.optimize import linprog
from scipy.sparse import coo_matrix, hstack, identity

from onset import ShallowLaw, Slope, Thickness, Wall, interval_factor, safety_factor
from onset.bounds.sheet_bed import BedProfile, bed_interval_factor, bed_pieces, detect_profile
from onset.model import ProblemError
from onset.model.bed import Bed


def law(angle=0.0, k0=300.0, mu=0.0, muf=0.5, cap=False):
    return ShallowLaw(1000.0, 9.81, math.radians(angle), k0, mu, muf, basal_strength_cap=cap)


def profile_of(breaks, slopes, b0=0.0):
    hs = [b0]
    for k, c in enumerate(slopes):
        hs.append(hs[-1] + c * (breaks[k + 1] - breaks[k]))
    return BedProfile(tuple(map(float, breaks)), tuple(map(float, slopes)), tuple(hs))


def slope_profile(angles_deg, breaks):
    """A bed over horizontal reference (theta = 0) whose facets descend along x at these angles."""
    return profile_of(breaks, [-math.tan(math.radians(a)) for a in angles_deg])


DOME = lambda x: np.maximum(1.2 - 0.048 * (x - 5.0) ** 2, 0.0)  # noqa: E731  wet everywhere on [0, 10]
WEDGE = lambda x: 0.6 + 0.05 * x  # noqa: E731

RIMMED = lambda x: np.maximum(1.0 - 0.04 * (x - 5.0) ** 2, 0.0)  # noqa: E731  dry rims at 0 and 10

# (law, profile, h, walls): the critical block of each is noted (from the formula, checked by the LP)
CASES = {
    # Bingham, a slope that steepens: a block inside the steep facet
    "bingham-steepening": (law(k0=500.0, muf=0.6), slope_profile([12.0, 34.0], [0, 5, 10]), RIMMED, ()),
    # Bingham, flattening, a wall at the toe: the block ends at the kink x = 7
    "bingham-flattening-wall": (
        law(k0=200.0, muf=0.45),
        slope_profile([35.0, 25.0, 5.0], [0, 3, 7, 10]),
        DOME,
        (10.0,),
    ),
    # Drucker-Prager, flattening: the block [0, 6] ends at the kink, cut with the steep facet's kbar, pbar
    "dp-flattening": (law(k0=0.0, mu=0.4, muf=0.55), slope_profile([38.0, 12.0], [0, 6, 10]), RIMMED, ()),
    # cohesive Drucker-Prager, steepening, a wall upslope: the block [5, 10] starts at the kink
    "dp-steepening-wall": (law(k0=50.0, mu=0.3, muf=0.5), slope_profile([10.0, 40.0], [0, 5, 10]), WEDGE, (2.5,)),
    # Drucker-Prager in a hollow: the first facet rises along x (-25 deg), its rim at x = 0 collapses
    "dp-counter-slope-rim": (law(k0=0.0, mu=0.3, muf=0.5), slope_profile([-25.0, 10.0], [0, 3, 10]), RIMMED, ()),
}


# ---------------------------------------------------------------------------
# an independent discretisation: P1 along the projected axis, an LP
# ---------------------------------------------------------------------------
def fe_factor(lw, h, profile, cells, walls=(), continuity="bed"):
    """The P1 factor of the 1D layer on the bed, assembled here from scratch and solved as an LP.

    Nodes: ``cells`` uniform cells, moved so that every kink and wall is a node. Unknown: the
    bed-tangent speed u at the nodes ("bed": u continuous along the bed, strain du/ds = Delta u /
    (J l) in a cell) or the projected velocity v ("projected": u = J_k v on cell k, a jump (J_k -
    J_k-1) v at each kink counted with kbar, pbar of the mean g_n). Friction lumped at the nodes
    (an upper bound by convexity), 6-point Gauss per cell."""
    x0, x1 = profile.breaks[0], profile.breaks[-1]
    x = np.linspace(x0, x1, cells + 1)
    for p in list(profile.kinks) + list(walls):
        x[np.argmin(np.abs(x - p))] = p
    x = np.unique(x)
    ncell, nn = len(x) - 1, len(x)
    gq, wq = np.polynomial.legendre.leggauss(6)
    a, b = x[:-1], x[1:]
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    k = np.searchsorted(np.asarray(profile.breaks[1:-1]), mid)
    th = profile.facet_angles(lw.angle_radians)[k]
    J = np.hypot(1.0, np.asarray(profile.slopes)[k])
    gn = lw.gravity * np.cos(th)
    W = J if continuity == "projected" else np.ones_like(J)
    xq = mid[:, None] + half[:, None] * gq[None, :]
    hq = h(xq)
    wts = half[:, None] * wq[None, :]
    phi0, phi1 = (1 - gq) / 2, (1 + gq) / 2
    K = np.sum(wts * lw.shallow_yield_limit(hq, gn[:, None]), axis=1) * W
    P = np.sum(wts * lw.depth_integrated_pressure(hq, gn[:, None]), axis=1) * W
    tf = wts * lw.basal_friction_threshold(hq, gn[:, None]) * (J * W)[:, None]
    ld = wts * lw.density * lw.gravity * np.sin(th)[:, None] * hq * (J * W)[:, None]
    F = np.zeros(nn)
    G = np.zeros(nn)
    for side, phi in ((0, phi0), (1, phi1)):
        np.add.at(F, np.arange(ncell) + side, tf @ phi)
        np.add.at(G, np.arange(ncell) + side, ld @ phi)
    ell = b - a
    rows, cols, vals = [], [], []
    for c in range(ncell):  # strain rows: Delta u / ell
        rows += [c, c]
        cols += [c, c + 1]
        vals += [-1.0 / ell[c], 1.0 / ell[c]]
    D = coo_matrix((vals, (rows, cols)), shape=(ncell, nn)).tocsr()
    cost_strain = 2 * K  # per unit |Delta u| / ell
    load = G + D.T @ P  # L(u) = G . u + sum P_c Delta u_c / ell_c
    extra_rows, extra_cost = [], []
    if continuity == "projected":
        for kx in profile.kinks:
            i = int(np.flatnonzero(x == kx)[0])
            dJ, gm = J[i] - J[i - 1], 0.5 * (gn[i] + gn[i - 1])
            hk = float(h(np.array([kx]))[0])
            extra_rows.append(i)
            extra_cost.append(2 * abs(dJ) * float(lw.shallow_yield_limit(hk, gm)))
            load[i] += dJ * float(lw.depth_integrated_pressure(hk, gm))
    fixed = [int(np.argmin(np.abs(x - w))) for w in walls]
    # variables: u (nn), t (ncell) >= |D u|, r (nn) >= |u| (with the kink costs on r)
    Fr = F.copy()
    for i, c in zip(extra_rows, extra_cost):
        Fr[i] += c
    cvec = np.concatenate([np.zeros(nn), cost_strain, Fr])
    I_c, I_n = identity(ncell), identity(nn)
    Z_cn, Z_nc = coo_matrix((ncell, nn)), coo_matrix((nn, ncell))
    A_ub = np.vstack(
        [
            hstack([D, -I_c, Z_cn]).toarray(),
            hstack([-D, -I_c, Z_cn]).toarray(),
            hstack([I_n, Z_nc, -I_n]).toarray(),
            hstack([-I_n, Z_nc, -I_n]).toarray(),
        ]
    )
    b_ub = np.zeros(A_ub.shape[0])
    A_eq = [np.concatenate([load, np.zeros(ncell + nn)])]
    b_eq = [1.0]
    for i in fixed:
        e = np.zeros(2 * nn + ncell)
        e[i] = 1.0
        A_eq.append(e)
        b_eq.append(0.0)
    bounds = [(None, None)] * nn + [(0, None)] * (ncell + nn)
    res = linprog(cvec, A_ub=A_ub, b_ub=b_ub, A_eq=np.array(A_eq), b_eq=b_eq, bounds=bounds, method="highs")
    assert res.status == 0, res.message
    return float(res.fun)


def observed_rates(errors):
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


# ---------------------------------------------------------------------------
# limits that must hold exactly
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("c", [-0.4, 0.25])
@pytest.mark.parametrize("lw", [law(angle=20.0, k0=300.0), law(angle=20.0, k0=0.0, mu=0.4)])
def test_one_facet_is_the_plane_sheet_in_arc_length(c, lw):
    """A bed of one slope c over a reference plane at theta is the plane sheet at theta - arctan(c)
    on the arc length s = J x, with h(s / J)."""
    J = math.hypot(1.0, c)
    prof = profile_of([0.0, 8.0], [c])
    got = bed_interval_factor(lw, DOME, prof)
    plane = dataclasses.replace(lw, angle_radians=lw.angle_radians - math.atan(c))
    ref = interval_factor(plane, lambda s: DOME(s / J), 8.0 * J)
    assert got.factor == pytest.approx(ref.factor, rel=1e-11)
    assert got.a == pytest.approx(ref.a / J, abs=1e-6) and got.b == pytest.approx(ref.b / J, abs=1e-6)


@pytest.mark.parametrize("continuity", ["bed", "projected"])
def test_a_break_between_equal_slopes_changes_nothing(continuity):
    lw = law(angle=10.0, k0=0.0, mu=0.35, muf=0.5)
    one = bed_interval_factor(lw, WEDGE, profile_of([0.0, 10.0], [-0.3]), continuity=continuity)
    two = bed_interval_factor(lw, WEDGE, profile_of([0.0, 3.7, 10.0], [-0.3, -0.3]), continuity=continuity)
    assert two.factor == pytest.approx(one.factor, rel=1e-12)


def test_uniform_layer_slides_as_one_block_along_the_bed():
    """Cohesionless uniform layer, mu_f small: the whole layer slides; its factor is the ratio of
    the facets' total basal resistance to their total downslope pull (arc-length weighted)."""
    lw = law(k0=0.0, mu=0.5, muf=0.35)
    prof = slope_profile([30.0, 20.0, 26.0], [0, 3, 6, 10])
    res = bed_interval_factor(lw, lambda x: np.full_like(x, 0.5), prof)
    th = np.radians([30.0, 20.0, 26.0])
    ds = np.diff(prof.breaks) / np.cos(th)  # arc lengths
    expected = 0.35 * np.sum(np.cos(th) * ds) / np.sum(np.sin(th) * ds)
    assert res.mechanism == "sliding"
    assert res.factor == pytest.approx(expected, rel=1e-12)


# ---------------------------------------------------------------------------
# against the independent LP: from above, at a rate
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(CASES))
def test_fe_factor_converges_to_the_formula_from_above(name):
    lw, prof, h, walls = CASES[name]
    exact = bed_interval_factor(lw, h, prof, walls=walls).factor
    fe = [fe_factor(lw, h, prof, n, walls) for n in (40, 80, 160, 320)]
    err = np.array(fe) / exact - 1.0
    assert np.all(err > -1e-9), (exact, fe)
    rates = observed_rates(err)
    assert err[-1] < 3e-3, (exact, fe)
    assert np.all(rates > 0.9), (exact, fe, rates)


def test_a_rim_on_a_counter_slope_collapses_at_the_facets_rim_factor():
    """The rim at x = 0 of a cohesionless dome on a facet rising along x at 25 deg (the layer's
    low end): docs/sheet_factor.md section 3.3 on the facet, (2 mu s + mu_f) / (s + tan 25 deg)
    with s = |h'(0)| / J the rim's slope along the bed, the block moving towards -x."""
    lw, prof, h, _ = CASES["dp-counter-slope-rim"]
    res = bed_interval_factor(lw, h, prof)
    J = math.hypot(1.0, math.tan(math.radians(25.0)))
    s = 0.4 / J
    assert res.mechanism == "rim-collapse" and res.sign == -1 and res.a == pytest.approx(0.0, abs=1e-12)
    assert res.factor == pytest.approx((2 * 0.3 * s + 0.5) / (s + math.tan(math.radians(25.0))), rel=1e-6)


def test_walls_standing_on_kinks():
    """Walls at both ends and on both kinks: each facet's stretch is held on its own; the critical
    block is the steep facet's [4, 7], both ends cut at walls; the LP converges to it from above."""
    lw = law(k0=100.0, mu=0.3, muf=0.5)
    prof = slope_profile([15.0, 40.0, 10.0], [0, 4, 7, 10])
    walls = (0.0, 4.0, 7.0, 10.0)
    res = bed_interval_factor(lw, WEDGE, prof, walls=walls)
    assert (res.a, res.b) == (4.0, 7.0)
    alone = bed_interval_factor(lw, WEDGE, slope_profile([40.0], [4, 7]), walls=(4.0, 7.0))
    assert res.factor == pytest.approx(alone.factor, rel=1e-12)
    err = np.array([fe_factor(lw, WEDGE, prof, n, walls) for n in (40, 80, 160)]) / res.factor - 1.0
    assert np.all(err > -1e-9) and np.all(observed_rates(err) > 0.9), err


def test_blocks_that_end_at_a_kink_are_found():
    """A Drucker-Prager dome on a slope that flattens: the critical block ends exactly at the kink,
    cut with the steep facet's kbar and pbar; brute force over blocks on a grid (both facets' values
    for a cut at the kink) with adaptive quadrature finds nothing lower, and the block's own J / P
    is the factor."""
    lw, prof, h, _ = CASES["dp-flattening"]
    res = bed_interval_factor(lw, h, prof)
    assert res.a == pytest.approx(0.0, abs=1e-12) and res.b == 6.0 and res.sign == 1
    pieces = bed_pieces(lw, prof)
    steep, flat = (block_ratio(pieces, h, res.a, res.b, 1, side_b=side) for side in (0, 1))
    assert steep == pytest.approx(res.factor, rel=1e-10) and flat > steep * 1.01
    grid = np.linspace(0, 10, 21)
    best = math.inf
    for i, a in enumerate(grid):
        for b in grid[i + 1 :]:
            for sa, sb in [
                (sa, sb) for sa in ((0, 1) if a == 6.0 else (None,)) for sb in ((0, 1) if b == 6.0 else (None,))
            ]:
                for s in (1, -1):
                    best = min(best, block_ratio(pieces, h, a, b, s, side_a=sa, side_b=sb))
    assert best >= res.factor * (1 - 1e-10)
    assert best == pytest.approx(res.factor, rel=1e-10)  # the grid holds the critical block


def block_ratio(pieces, h, a, b, s, side_a=None, side_b=None):
    """J / (s P) of the block u = s on [a, b] along the bed, by adaptive quadrature per facet
    (side_*: the facet whose kbar, pbar a cut at a break takes, default the block's own)."""
    L0, L1 = pieces[0].start, pieces[-1].end

    def piece_at(x, side):
        starts = [p.start for p in pieces]
        k = int(np.searchsorted(starts, x, side="right") - 1)
        return pieces[max(0, min(k if side is None else (k if side else k - 1), len(pieces) - 1))]

    J = P = 0.0
    for p in pieces:
        lo, hi = max(a, p.start), min(b, p.end)
        if hi <= lo:
            continue
        lw = p.law
        T = quad(lambda x: float(lw.basal_friction_threshold(h(np.array([x])))[0]), lo, hi, epsrel=1e-13)[0]
        H = quad(lambda x: float(h(np.array([x]))[0]), lo, hi, epsrel=1e-13)[0]
        J += p.stretch * T
        P += lw.downslope_weight * p.stretch * H
    ha, hb = float(h(np.array([a]))[0]), float(h(np.array([b]))[0])
    if a > L0:
        la = piece_at(a, 1 if side_a is None else side_a).law
        J += 2 * float(la.shallow_yield_limit(ha))
        P += float(la.depth_integrated_pressure(ha))
    if b < L1:
        lb = piece_at(b, 0 if side_b is None else side_b).law
        J += 2 * float(lb.shallow_yield_limit(hb))
        P -= float(lb.depth_integrated_pressure(hb))
    return J / (s * P) if s * P > 0 else math.inf


# ---------------------------------------------------------------------------
# a continuous projected velocity: its limit, above the exact factor where blocks cross kinks
# ---------------------------------------------------------------------------
def test_projected_velocity_limit_matches_its_fe_and_lies_above_the_exact_factor():
    """With a continuous projected velocity (the bed-tangent speed J_k v jumps at every kink) the
    P1 factor tends to the 'projected' formula; when the critical block crosses a kink that is
    strictly above the exact factor: here whole-layer sliding over a slope that flattens, which both
    P1 spaces hold exactly at every mesh size."""
    lw = law(k0=0.0, mu=1.0, muf=0.4)
    prof = slope_profile([40.0, 20.0], [0, 5, 10])
    h = lambda x: np.full_like(x, 1.0)  # noqa: E731
    exact = bed_interval_factor(lw, h, prof)
    proj = bed_interval_factor(lw, h, prof, continuity="projected")
    th = np.radians([40.0, 20.0])
    ds = 5.0 / np.cos(th)
    assert exact.mechanism == proj.mechanism == "sliding"
    assert exact.factor == pytest.approx(0.4 * np.sum(np.cos(th) * ds) / np.sum(np.sin(th) * ds), rel=1e-12)
    assert proj.factor > exact.factor * 1.015
    for n in (40, 80):
        assert fe_factor(lw, h, prof, n) == pytest.approx(exact.factor, rel=1e-9)
        assert fe_factor(lw, h, prof, n, continuity="projected") == pytest.approx(proj.factor, rel=1e-9)


# ---------------------------------------------------------------------------
# the project's p1 method on the bed against the formula
# ---------------------------------------------------------------------------
THICKNESS_TEXT = {
    "bingham-steepening": "maximum(1 - 0.04 * (x - 5)**2, 0)",
    "bingham-flattening-wall": "maximum(1.2 - 0.048 * (x - 5)**2, 0)",
    "dp-flattening": "maximum(1 - 0.04 * (x - 5)**2, 0)",
    "dp-steepening-wall": "0.6 + 0.05 * x",
    "dp-counter-slope-rim": "maximum(1 - 0.04 * (x - 5)**2, 0)",
}


def profile_text(prof):
    """b(x) = c_0 x + sum_k (c_k - c_k-1) max(x - x_k, 0): the profile as a bed expression."""
    terms = [f"{prof.slopes[0]!r} * x"]
    for k in range(1, len(prof.slopes)):
        terms.append(f"+ {prof.slopes[k] - prof.slopes[k - 1]!r} * maximum(x - {prof.breaks[k]!r}, 0)")
    return " ".join(terms)


def bed_case_problem(name, cells):
    """CASES[name] as a problem with [bed] and a mesh of ``cells`` cells (nodes at every kink and wall)."""
    lw, prof, _, walls = CASES[name]
    p = make_problem(
        angle=math.degrees(lw.angle_radians),
        yield_stress=lw.yield_stress,
        mu=lw.friction_coefficient,
        basal=lw.basal_friction,
        length=10.0,
        mesh_size=10.0 / cells,  # nodes at every kink and wall
        thickness=Thickness("expression", expression=THICKNESS_TEXT[name]),
        walls=[Wall((w, 0.0), (w, 0.0)) for w in walls],
    )
    return dataclasses.replace(p, bed=Bed(expression=profile_text(prof)))


def p1_on_bed(name, cells):
    return safety_factor(bed_case_problem(name, cells), method="p1").upper


@pytest.mark.parametrize("name", sorted(CASES))
def test_p1_on_the_bed_converges_to_the_formula_from_above(name):
    """The p1 method on a bed (velocity continuous along the bed), meshes whose nodes hold the
    kinks: above the exact factor, the error falling at rate >= 0.9 (observed 1.0 for blocks cut
    at a kink or a wall, 1.9-2.2 for a block inside a facet; 40..320 cells in
    benchmarks/bed_sheet_formula.py's table)."""
    lw, prof, h, walls = CASES[name]
    exact = bed_interval_factor(lw, h, prof, walls=walls).factor
    err = np.array([p1_on_bed(name, n) for n in (40, 80, 160)]) / exact - 1.0
    assert np.all(err > -1e-9), err
    assert np.all(observed_rates(err) > 0.9), err
    assert err[-1] < 5e-3, err


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_certified_bracket_on_the_bed_encloses_the_formula(name):
    """The bracket method on the bed (the certified static lower bound on the facets and p1, one
    mesh of 40 cells): lower <= formula <= upper, the lower bound within 1e-3 of the formula (the
    formula is exact to about 1e-11; a lower bound above it would show an error in one of them)."""
    lw, prof, h, walls = CASES[name]
    exact = bed_interval_factor(lw, h, prof, walls=walls).factor
    res = safety_factor(bed_case_problem(name, 40), method="bracket")
    assert res.lower <= exact * (1 + 1e-8) and exact <= res.upper * (1 + 1e-9), (res.lower, exact, res.upper)
    assert exact - res.lower < 1e-3 * exact


def test_p1_on_the_bed_slides_over_a_kink_at_the_exact_factor():
    """Whole-layer sliding over a 40 -> 20 deg kink: p1 (velocity continuous along the bed) holds
    the mechanism exactly and gives the exact factor, not the projected-velocity limit 1.7 % above."""
    p = make_problem(angle=0.0, yield_stress=0.0, mu=1.0, basal=0.4, length=10.0, mesh_size=0.5)
    prof = slope_profile([40.0, 20.0], [0, 5, 10])
    p = dataclasses.replace(p, bed=Bed(expression=profile_text(prof)))
    lw = law(k0=0.0, mu=1.0, muf=0.4)
    exact = bed_interval_factor(lw, lambda x: np.ones_like(x), prof).factor
    assert safety_factor(p, method="p1").upper == pytest.approx(exact, rel=1e-7)
    assert safety_factor(p, method="sheet").safety_factor == pytest.approx(exact, rel=1e-12)


# ---------------------------------------------------------------------------
# the method on a problem with [bed]
# ---------------------------------------------------------------------------
def bed_problem(expression, angle=0.0, walls=(), **kw):
    p = make_problem(angle=angle, yield_stress=300.0, basal=0.5, length=10.0, walls=walls, **kw)
    return dataclasses.replace(p, bed=Bed(expression=expression))


def test_the_sheet_method_reads_a_piecewise_linear_bed_expression():
    expr = "-tan(15 * pi / 180) * minimum(x, 4) - tan(32 * pi / 180) * maximum(x - 4, 0)"
    p = dataclasses.replace(bed_problem(expr), thickness=Thickness("expression", expression="1.2 - 0.048 * (x - 5)**2"))
    res = safety_factor(p, method="sheet")
    ref = bed_interval_factor(law(k0=300.0), DOME, slope_profile([15.0, 32.0], [0, 4, 10]))
    assert res.safety_factor == pytest.approx(ref.factor, rel=1e-9)
    assert res.details["bed"]["kinks_m"] == [pytest.approx(4.0, abs=1e-9)]
    assert res.details["bed"]["facet_angles_deg"] == [pytest.approx(15.0), pytest.approx(32.0)]
    held = safety_factor(dataclasses.replace(p, walls=(Wall((10.0, 0.0), (10.0, 0.0)),)), method="sheet")
    assert held.safety_factor >= res.safety_factor


def test_a_curved_bed_is_refused_naming_the_key():
    with pytest.raises(ProblemError, match=r"^bed\.expression: .*piecewise-constant slope"):
        safety_factor(bed_problem("-0.3 * x + 0.01 * x**2"), method="sheet")


def test_a_cliff_is_refused_by_max_slope():
    with pytest.raises(ProblemError, match=r"^bed\.max_slope: the bed is 75\.0 deg"):
        safety_factor(bed_problem("-tan(75 * pi / 180) * maximum(x - 5, 0)"), method="sheet")


def test_detected_kinks_are_exact_between_samples():
    """Kinks inside a sample cell are placed where the two lines meet (not at a sample)."""
    b = lambda x: -0.2 * x + 0.1 * np.abs(x - 3.3) - 0.4 * np.maximum(x - 7.77, 0)  # noqa: E731
    prof = detect_profile(b, 0.0, 10.0)
    assert prof.kinks == (pytest.approx(3.3, abs=1e-12), pytest.approx(7.77, abs=1e-12))
    assert prof.slopes == pytest.approx((-0.3, -0.1, -0.5), abs=1e-12)


def test_an_overhanging_facet_is_refused():
    """A reference plane at 60 deg and a facet tilted a further 40 deg back past the vertical."""
    p = dataclasses.replace(bed_problem("-tan(40 * pi / 180) * maximum(x - 5, 0)"), slope=Slope(60.0, 9.81))
    with pytest.raises(ProblemError, match=r"^bed: the bed overhangs at x = 5 m \(facet at 100\.0 deg\)"):
        safety_factor(p, method="sheet")
