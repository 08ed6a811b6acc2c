"""The analytical sheet factors of docs/model.md, section 4, checked against independent computations."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import skfem
from conftest import make_problem

from onset import ShallowLaw, Thickness, Wall, interval_factor, safety_factor, uniform_sheet_factor
from onset.bounds.sheet import _min_pair, rim_factor, rim_slope
from onset.mesh import structured_interval


def law(angle=20.0, k0=2000.0, mu=0.0, muf=0.5, rho=1000.0, g=9.81):
    return ShallowLaw(
        density=rho,
        gravity=g,
        angle_radians=math.radians(angle),
        yield_stress=k0,
        friction_coefficient=mu,
        basal_friction=muf,
    )


def brute_force(lw, h, length, walls=(), n=161):
    """O(n^2) enumeration of all blocks [x_i, x_j] of the docs/model.md formula (no Dinkelbach, no polish)."""
    xs = np.unique(np.concatenate([np.linspace(0, length, n), np.asarray(walls, float)]))
    hx = h(xs)
    # cumulative integral of h (fine trapezoid on a refined grid)
    fine = np.linspace(0, length, 200 * n + 1)
    Hf = np.concatenate([[0], np.cumsum(0.5 * (h(fine[1:]) + h(fine[:-1])) * np.diff(fine))])
    H = np.interp(xs, fine, Hf)
    best = math.inf
    for i in range(len(xs)):
        for j in range(i + 1, len(xs)):
            if any(xs[i] < w < xs[j] for w in walls):
                continue
            ca = 0.0 if (i == 0 and 0.0 not in walls) else 1.0
            cb = 0.0 if (j == len(xs) - 1 and length not in walls) else 1.0
            J = (
                2 * lw.shallow_yield_limit(hx[i]) * ca
                + 2 * lw.shallow_yield_limit(hx[j]) * cb
                + lw.basal_friction * lw.normal_weight * (H[j] - H[i])
            )
            P = (
                lw.downslope_weight * (H[j] - H[i])
                + lw.depth_integrated_pressure(hx[i]) * ca
                - lw.depth_integrated_pressure(hx[j]) * cb
            )
            for s in (1, -1):
                if s * P > 0:
                    best = min(best, J / (s * P))
    # blocks shrinking onto a free end tend to 2 kbar / pbar there (an infimum, not a minimum)
    for x_end in (0.0, length):
        if x_end not in walls:
            he = float(h(np.array([x_end]))[0])
            if he > 0:
                best = min(best, 2 * lw.shallow_yield_limit(he) / lw.depth_integrated_pressure(he))
    return best


def block_ratio(lw, h, length, walls, a, b, s):
    """J / (s P) of docs/model.md, section 4 for the block v = s on [a, b] (a == b: the zero-length limit
    2 kbar / pbar at a free end); an end is free only at 0 or length and not on a wall."""
    from scipy.integrate import quad

    hx = lambda x: float(h(np.array([x]))[0])  # noqa: E731
    if a == b:
        return 2 * lw.shallow_yield_limit(hx(a)) / lw.depth_integrated_pressure(hx(a))
    ca = 0.0 if (a == 0.0 and a not in walls) else 1.0
    cb = 0.0 if (b == length and b not in walls) else 1.0
    Hab = quad(hx, a, b, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    J = (
        2 * lw.shallow_yield_limit(hx(a)) * ca
        + 2 * lw.shallow_yield_limit(hx(b)) * cb
        + lw.basal_friction * lw.normal_weight * Hab
    )
    P = lw.downslope_weight * Hab + lw.depth_integrated_pressure(hx(a)) * ca - lw.depth_integrated_pressure(hx(b)) * cb
    return J / (s * P)


def test_bad_sheet_input_is_a_clear_error():
    lw = law()
    with pytest.raises(ValueError, match="outside the sheet"):
        interval_factor(lw, lambda x: np.ones_like(x), 10.0, walls=(12.0,))
    with pytest.raises(ValueError, match="length"):
        interval_factor(lw, lambda x: np.ones_like(x), 0.0)
    with pytest.raises(ValueError, match=">= 0"):
        interval_factor(lw, lambda x: np.ones_like(x) - 2.0, 10.0)


@pytest.mark.parametrize(
    "k0,mu,muf,angle", [(2000, 0, 0.5, 20), (2000, 0, 0.3, 20), (500, 0.4, 0.6, 30), (100, 0.0, 0.2, 5)]
)
def test_uniform_interval_equals_closed_form(k0, mu, muf, angle):
    lw = law(angle, k0, mu, muf)
    closed = uniform_sheet_factor(lw, 1.3)
    num = interval_factor(lw, lambda x: np.full_like(x, 1.3), 10.0)
    assert num.factor == pytest.approx(closed.factor, rel=1e-12)
    assert num.mechanism == closed.mechanism
    # the closed form itself: min(mu_f / tan, 4 kappa0 / (rho g h cos) + 2 mu)
    t = math.radians(angle)
    assert closed.factor == pytest.approx(min(muf / math.tan(t), 4 * k0 / (1000 * 9.81 * 1.3 * math.cos(t)) + 2 * mu))


DOME = lambda x: 1.2 * np.maximum(0.0, 1 - ((x - 5.0) / 5.0) ** 2)  # noqa: E731
BUMPY = lambda x: 0.8 + 0.3 * np.sin(1.3 * x) + 0.1 * x  # noqa: E731


@pytest.mark.parametrize(
    "h,walls,k0,mu",
    [
        (DOME, (), 500.0, 0.0),
        (DOME, (), 300.0, 0.3),
        (BUMPY, (), 800.0, 0.0),
        (DOME, (8.5,), 500.0, 0.0),
        (BUMPY, (3.0, 6.0), 400.0, 0.2),
    ],
)
def test_interval_formula_matches_brute_force(h, walls, k0, mu):
    lw = law(25.0, k0, mu, 0.35)
    fast = interval_factor(lw, h, 10.0, walls=walls)
    slow = brute_force(lw, h, 10.0, walls=walls)
    # the fast one minimises over a finer set (4001 samples + polish): never above, and close
    assert fast.factor <= slow * (1 + 1e-9)
    assert fast.factor == pytest.approx(slow, rel=2e-3)
    # and its block reproduces its factor through the formula (adaptive quadrature of int h)
    assert fast.a <= fast.b and not any(fast.a < w < fast.b for w in walls)
    assert block_ratio(lw, h, 10.0, walls, fast.a, fast.b, fast.sign) == pytest.approx(fast.factor, rel=1e-9)


def test_wall_raises_the_factor():
    lw = law(25.0, 500.0, 0.0, 0.35)
    free = interval_factor(lw, DOME, 10.0)
    held = interval_factor(lw, DOME, 10.0, walls=(0.5 * (free.a + free.b),))
    assert held.factor > free.factor * (1 + 1e-3)


def test_no_load_level_ground_between_walls():
    lw = law(0.0, 500.0, 0.0, 0.35)
    res = interval_factor(lw, lambda x: np.ones_like(x), 10.0, walls=(0.0, 10.0))
    assert res.no_load and math.isinf(res.factor)


def test_running_minimum_pair():
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=50), rng.normal(size=50)
    i, j, v = _min_pair(A, B)
    ref = min((A[a] + B[b], a, b) for a in range(50) for b in range(a + 1, 50))
    assert (v, i, j) == pytest.approx(ref)


# ---------------------------------------------------------------------------
# dry rims and free ends: the zero-length limits (docs/sheet_factor.md, section 3)
# ---------------------------------------------------------------------------
def test_rim_factor_is_the_limit_of_shrinking_blocks():
    """(2 mu s + mu_f) / (s +- tan(theta)) against J / (s P) of blocks of length eps -> 0 next to a
    rim where h = s d (1 + 0.3 d) (d the distance from the rim), integrals by adaptive quadrature."""
    from scipy.integrate import quad

    for angle, muf, mu, s in (
        (20.0, 0.5, 0.4, 0.4),
        (10.0, 0.3, 0.2, 2.0),
        (40.0, 0.1, 0.4, 0.1),
        (0.0, 0.3, 0.4, 0.5),
    ):
        lw = law(angle, 0.0, mu, muf)
        t = math.tan(math.radians(angle))
        for side in ("downslope", "upslope"):
            lam, sign = rim_factor(lw, s, side)
            eps = 1e-7
            h = lambda d: s * d * (1 + 0.3 * d)  # noqa: E731  (d: distance from the rim)
            H = quad(h, 0.0, eps, epsabs=0.0, epsrel=1e-13)[0]
            J = 2 * lw.shallow_yield_limit(h(eps)) + lw.basal_friction * lw.normal_weight * H
            # v = sign on [r - eps, r] (downslope rim) or [r, r + eps] (upslope rim): the cut is at the
            # upslope end of the block in the first case, at its downslope end in the second
            cut = lw.depth_integrated_pressure(h(eps)) * (1 if side == "downslope" else -1)
            P = sign * (lw.downslope_weight * H + cut)
            assert P > 0
            assert J / P == pytest.approx(lam, rel=1e-6)
            den = s + t if side == "downslope" else abs(s - t)
            assert lam == pytest.approx((2 * mu * s + muf) / den, rel=1e-14)
    # kappa0 > 0: J / P -> inf at a rim
    assert rim_factor(law(20.0, 10.0, 0.4, 0.5), 0.4, "downslope") == (math.inf, 0)
    # square-root rim (s = inf): 2 mu; quadratic rim (s = 0): mu_f / tan(theta)
    assert rim_factor(law(20.0, 0.0, 0.4, 0.5), math.inf, "upslope")[0] == pytest.approx(0.8)
    assert rim_factor(law(20.0, 0.0, 0.4, 0.5), 0.0, "downslope")[0] == pytest.approx(0.5 / math.tan(math.radians(20)))


@pytest.mark.parametrize(
    "expr,rim,direction,expected",
    [
        ("1 - (2*x/10 - 1)**2", 10.0, -1, 0.4),
        ("1 - (2*x/10 - 1)**2", 0.0, 1, 0.4),
        ("(1 - (2*x/10 - 1)**2)**2", 10.0, -1, 0.0),
        ("sqrt(1 - (2*x/10 - 1)**2)", 0.0, 1, math.inf),
        ("maximum(0, 3.0 - x)**1.0", 3.0, -1, 1.0),
    ],
)
def test_rim_slope_is_read_from_the_thickness(expr, rim, direction, expected):
    from onset.model.expression import compile_expression

    f = compile_expression(expr)
    s = rim_slope(lambda x: f(x, 0 * x), rim, direction, 3.0)
    assert s == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_cohesionless_dome_is_not_twice_mu():
    """A Drucker-Prager dome with kappa0 = 0 thins linearly to dry rims, and its
    factor is the rim collapse (2 mu s + mu_f) / (s + tan(theta)), s = 4 / l, not 2 mu."""
    lw = law(20.0, 0.0, 0.4, 0.5)
    res = interval_factor(lw, lambda x: 1.0 - (2 * x / 10.0 - 1.0) ** 2, 10.0)
    s, t = 0.4, math.tan(math.radians(20.0))
    assert res.factor == pytest.approx((0.8 * s + 0.5) / (s + t), rel=1e-9)
    assert res.factor > 0.8 * 1.3
    assert res.mechanism == "rim-collapse" and res.a == res.b == 10.0 and res.sign == 1


# ---------------------------------------------------------------------------
# the formula against refined P1 meshes
# ---------------------------------------------------------------------------
SHAPES = {
    "linear rim": "1 - (2*x/10 - 1)**2",  # a dome: h ~ 0.4 (distance to the rim)
    "quadratic rim": "(1 - (2*x/10 - 1)**2)**2",
    "square-root rim": "sqrt(1 - (2*x/10 - 1)**2)",
    "free end h > 0": "0.2 + 0.1*x",
    "upslope rim": "tanh(5*x)",
    "convex upslope rim": "0.2*x + 0.05*x**2",
}
LAWS = {"bingham": (300.0, 0.0), "drucker-prager": (0.0, 0.4), "cohesive drucker-prager": (100.0, 0.3)}


def graded_mesh(bounds, n):
    """n cells over [bounds[0], bounds[-1]], nodes at the walls, each stretch graded towards both of
    its ends (x ~ xi^2): the first cell is ~ n^-2, so that a square-root rim (P1 error ~ the square
    root of the rim cell) converges at the rate 1 of the other cases."""
    pts = []
    for c, d in zip(bounds[:-1], bounds[1:]):
        xi = np.linspace(0.0, 1.0, round(n * (d - c) / (bounds[-1] - bounds[0])) + 1)
        g = np.where(xi < 0.5, 0.5 * (2 * xi) ** 2, 1 - 0.5 * (2 * (1 - xi)) ** 2)
        pts.append(c + (d - c) * g)
    return skfem.MeshLine(np.unique(np.concatenate(pts)))


def sheet_case(shape, law_name, walls=(), angle=20.0, basal=0.5):
    k0, mu = LAWS[law_name]
    return make_problem(
        angle=angle,
        basal=basal,
        length=10.0,
        yield_stress=k0,
        mu=mu,
        law="drucker-prager" if mu > 0 else "bingham",
        walls=[Wall((w, 0.0), (w, 0.0)) for w in walls],
        thickness=Thickness("expression", expression=SHAPES[shape]),
    )


def p1_factors(problem, method="p1", levels=(200, 400, 800, 1600), graded=False):
    """The P1 factors on a sequence of meshes halving the cell size (nodes at the walls)."""
    bounds = sorted({0.0, 10.0, *(w.start[0] for w in problem.walls)})
    meshes = [graded_mesh(bounds, n) if graded else structured_interval(10.0, n) for n in levels]
    return [safety_factor(problem, method, mesh=m).safety_factor for m in meshes]


def richardson(values):
    """Two Richardson steps (errors c1 h + c2 h^2) on the last four factors of a halving sequence."""
    v = np.asarray(values[-4:], dtype=float)
    r1 = 2 * v[1:] - v[:-1]
    return float((4 * r1[-1] - r1[-2]) / 3)


# (shape, law, walls, angle, mu_f, P1 method, graded): walls at a dry rim need the jump of
# p1-discontinuous (continuous P1 converges like h^(1/2) there); square-root rims graded meshes
P1_CASES = [
    ("linear rim", "drucker-prager", (), 20.0, 0.5, "p1", False),
    ("linear rim", "drucker-prager", (10.0,), 20.0, 0.5, "p1-discontinuous", False),
    ("linear rim", "bingham", (6.0,), 20.0, 0.5, "p1", False),
    ("quadratic rim", "drucker-prager", (6.0,), 20.0, 0.5, "p1", False),
    ("square-root rim", "drucker-prager", (), 20.0, 0.5, "p1", True),
    ("free end h > 0", "bingham", (), 20.0, 0.5, "p1", False),
    ("free end h > 0", "drucker-prager", (10.0,), 20.0, 0.5, "p1", False),
    ("convex upslope rim", "drucker-prager", (10.0,), 45.0, 0.2, "p1", False),
]


def _slow_cases():
    cases = []
    for shape in ("linear rim", "quadratic rim", "square-root rim", "free end h > 0"):
        for law_name in LAWS:
            for walls in ((), (6.0,), (10.0,)):
                graded = shape == "square-root rim"
                # a wall at a dry rim: the jump of p1-discontinuous (continuous P1 converges like
                # h^(1/2) there), except on the graded meshes (continuous P1 converges there)
                dg = walls == (10.0,) and "rim" in shape and not graded
                cases.append((shape, law_name, walls, 20.0, 0.5, "p1-discontinuous" if dg else "p1", graded))
    cases += [
        ("upslope rim", "drucker-prager", (10.0,), 20.0, 0.5, "p1", False),
        ("upslope rim", "drucker-prager", (10.0,), 10.0, 0.9, "p1", False),
    ]
    return [c for c in cases if c not in P1_CASES]


SLOW_P1_CASES = _slow_cases()


def _check_against_p1(case):
    shape, law_name, walls, angle, basal, method, graded = case
    problem = sheet_case(shape, law_name, walls, angle, basal)
    exact = safety_factor(problem, "sheet").safety_factor
    values = p1_factors(problem, method, graded=graded)
    assert richardson(values) == pytest.approx(exact, rel=1e-4)
    # P1 is an upper bound of the infimum: the formula is never above any of them
    assert all(exact <= v * (1 + 1e-9) for v in values)
    return exact, values


@pytest.mark.parametrize("case", P1_CASES, ids=lambda c: f"{c[0]}-{c[1]}-walls{c[2]}-{c[5]}")
def test_interval_formula_matches_extrapolated_p1(case):
    _check_against_p1(case)


@pytest.mark.slow
@pytest.mark.parametrize("case", SLOW_P1_CASES, ids=lambda c: f"{c[0]}-{c[1]}-walls{c[2]}-{c[3]}deg-{c[5]}")
def test_interval_formula_matches_extrapolated_p1_all(case):
    _check_against_p1(case)


@pytest.mark.parametrize("shape", ["linear rim", "square-root rim", "free end h > 0"])
@pytest.mark.parametrize("law_name", ["bingham", "drucker-prager"])
def test_formula_is_never_above_a_coarse_p1_factor(shape, law_name):
    """The infimum lies below every discrete upper bound, coarse meshes included."""
    problem = sheet_case(shape, law_name, (6.0,))
    exact = safety_factor(problem, "sheet").safety_factor
    for m in (structured_interval(10.0, 5), structured_interval(10.0, 20), graded_mesh([0.0, 6.0, 10.0], 30)):
        for method in ("p1", "p1-discontinuous"):
            assert exact <= safety_factor(problem, method, mesh=m).safety_factor * (1 + 1e-9)


# ---------------------------------------------------------------------------
# the basal strength cap (docs/sheet_factor.md, section 5)
# ---------------------------------------------------------------------------
def test_capped_basal_threshold_and_its_closed_forms():
    lw = law(20.0, 2000.0, 0.0, 0.5)
    capped = lw.with_strength_cap()
    n = lw.normal_weight
    h = np.array([0.1, 0.3, 1.0, 2.0])
    assert np.allclose(capped.basal_friction_threshold(h), np.minimum(0.5 * n * h, 2000.0), rtol=1e-15)
    assert np.allclose(lw.basal_friction_threshold(h), 0.5 * n * h, rtol=1e-15)
    assert capped.strength_cap_thickness() == pytest.approx(2000.0 / (0.5 * n))
    # Drucker-Prager: the strength kappa0 + mu rho g cos(theta) h, the cap active only if mu_f > mu
    dp = law(20.0, 500.0, 0.3, 0.5).with_strength_cap()
    assert np.allclose(dp.basal_friction_threshold(h), np.minimum(0.5 * n * h, 500.0 + 0.3 * n * h), rtol=1e-15)
    assert dp.strength_cap_thickness() == pytest.approx(500.0 / (0.2 * n))
    assert law(20.0, 500.0, 0.6, 0.5).strength_cap_thickness() == math.inf
    # uniform sheet: sliding on the band kappa0 / (rho g h sin(theta)) (the shipped uniform_sheet example)
    t = math.radians(20.0)
    assert capped.sliding_factor(1.0) == pytest.approx(2000.0 / (1000 * 9.81 * math.sin(t)), rel=1e-14)
    res = uniform_sheet_factor(capped, 1.0)
    assert res.mechanism == "sliding" and res.factor == pytest.approx(capped.sliding_factor(1.0), rel=1e-14)
    num = interval_factor(capped, lambda x: np.ones_like(x), 10.0)
    assert num.factor == pytest.approx(res.factor, rel=1e-12)
    with pytest.raises(ValueError, match="depends on h"):
        capped.sliding_factor()


CAPPED_P1_CASES = [
    # (shape, law, walls, mu_f, mesh levels): the capped drucker-prager rim collapse
    # (2 mu s + min(mu_f, mu)) / (s + tan(theta)); P1 solves on the finer meshes of that layer stall
    # about 1e-4 above their discrete optimum (see the report), so its levels stop at 800 cells
    ("linear rim", "drucker-prager", (), 0.5, (100, 200, 400, 800)),
    ("linear rim", "bingham", (), 0.5, (200, 400, 800, 1600)),  # tf kinks at h* = 0.065 m
    ("linear rim", "cohesive drucker-prager", (6.0,), 0.6, (200, 400, 800, 1600)),
    ("free end h > 0", "bingham", (10.0,), 0.5, (200, 400, 800, 1600)),
]


@pytest.mark.parametrize("case", CAPPED_P1_CASES, ids=lambda c: f"{c[0]}-{c[1]}-walls{c[2]}")
def test_capped_formula_matches_extrapolated_p1(case):
    from onset.methods.basal_cap import with_strength_cap

    shape, law_name, walls, basal, levels = case
    problem = with_strength_cap(sheet_case(shape, law_name, walls, 20.0, basal))
    exact = safety_factor(problem, "sheet").safety_factor
    paper = safety_factor(with_strength_cap(problem, False), "sheet").safety_factor
    assert exact < paper * (1 - 1e-3)  # the cap is active and lowers the factor
    values = p1_factors(problem, "p1", levels=levels)
    assert richardson(values) == pytest.approx(exact, rel=1e-4)
    # never above a P1 factor, up to the quadrature of the kinked threshold in the P1 integrals
    assert all(exact <= v * (1 + 1e-7) for v in values)


def test_strength_cap_is_a_toml_key(tmp_path):
    from conftest import shipped_example

    from onset import ProblemError, load_problem

    path = shipped_example(tmp_path, "uniform_sheet", {"friction = 0.5": "friction = 0.5\nstrength_cap = true"})
    problem = load_problem(path)
    assert problem.base.strength_cap is True and ShallowLaw.from_problem(problem).basal_strength_cap
    bad = shipped_example(tmp_path, "uniform_sheet", {"friction = 0.5": 'friction = 0.5\nstrength_cap = "yes"'})
    with pytest.raises(ProblemError, match="base.strength_cap"):
        load_problem(bad)
    assert load_problem(shipped_example(tmp_path, "uniform_sheet")).base.strength_cap is False


def test_every_result_warns_where_the_friction_exceeds_the_basal_strength(tmp_path):
    """examples/uniform_sheet.toml: tf = 4610 Pa > kappa0 = 2000 Pa. The paper's factor 0.868
    comes with a warning that names the capped factor 0.596 (the section model: [0.569, 0.585])."""
    from conftest import shipped_example

    from onset import load_problem
    from onset.methods.basal_cap import with_strength_cap
    from onset.methods.registry import paper_and_capped

    problem = load_problem(shipped_example(tmp_path, "uniform_sheet"))
    band = 2000.0 / (1000.0 * 9.81 * math.sin(math.radians(20.0)))  # kappa0 / (rho g h sin(theta))
    for method in ("sheet", "p1"):
        res = safety_factor(problem, method, mesh=structured_interval(10.0, 40) if method == "p1" else None)
        assert len(res.warnings) == 1 and "over-estimates" in res.warnings[0] and "0.5961" in res.warnings[0]
        assert res.details["basal_cap"]["capped_sheet_factor"] == pytest.approx(band, rel=1e-12)
        edge = 4 * 2000.0 / (1000.0 * 9.81 * math.cos(math.radians(20.0)))  # the paper's edge collapse
        assert res.details["basal_cap"]["paper_sheet_factor"] == pytest.approx(edge, rel=1e-12)
    capped = safety_factor(with_strength_cap(problem), "sheet")
    assert capped.safety_factor == pytest.approx(band, rel=1e-12)
    assert "capped there" in capped.warnings[0]
    # below the cap thickness: no warning
    thin = make_problem(yield_stress=2000.0, basal=0.5, thickness=Thickness("uniform", value=0.4))
    assert safety_factor(thin, "sheet").warnings == ()
    # a 2D layer: the warning, the capped factor through the helper; the certified bracket of the
    # capped uniform plate is the capped sliding kappa0 / (rho g h sin(theta)) on both sides (the
    # stress-free field holds it, the whole layer sliding attains it)
    plate = make_problem("rectangle", yield_stress=2000.0, basal=0.5, length=4.0, width=2.0, mesh_size=0.5)
    paper, capped2d = paper_and_capped(plate, "p1")
    assert any("strength_cap = true" in w for w in paper.warnings)
    assert capped2d.safety_factor < 0.75 * paper.safety_factor
    capped_bracket = safety_factor(with_strength_cap(plate), "bracket")
    assert capped_bracket.lower == pytest.approx(band, rel=1e-6) and capped_bracket.upper == pytest.approx(
        band, rel=1e-6
    )
    # where the cap is not active on the layer (h < h* = 0.434 m) the capped threshold is the
    # paper's, and the static bound stands
    thin_plate = dataclasses.replace(plate, thickness=Thickness("uniform", value=0.4))
    lower = safety_factor(with_strength_cap(thin_plate), "static")
    assert lower.warnings == () and 0 < lower.lower <= safety_factor(thin_plate, "p1").safety_factor


def test_the_layer_integrals_of_every_method_take_the_capped_threshold():
    """The P1 bounds, DVDS and the dynamics integrate tf from ShallowLaw.basal_friction_threshold
    (onset.fem.layer_integrals): with the cap the basal resistance of a uniform 1 m sheet on 10 m
    is kappa0 l = 20 kN/m, not mu_f rho g cos(theta) h l = 46 kN/m."""
    from onset.fem import discretise
    from onset.methods.basal_cap import with_strength_cap

    problem = make_problem(yield_stress=2000.0, basal=0.5, mesh_size=0.5)
    paper = discretise(problem).layer.F.sum()
    capped = discretise(with_strength_cap(problem)).layer.F.sum()
    assert capped == pytest.approx(2000.0 * 10.0, rel=1e-12)
    assert paper == pytest.approx(0.5 * 1000 * 9.81 * math.cos(math.radians(20.0)) * 10.0, rel=1e-12)
