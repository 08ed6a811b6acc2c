"""Static (equilibrium-element) lower bounds: exact 1D values, derived 2D values, certification,
invariances."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import skfem
from conftest import make_problem

from onset import ShallowLaw, Thickness, Wall, safety_factor
from onset.bounds.static import solve_static
from onset.fem import discretise
from onset.fem.p1 import barycentric_gradients
from onset.fem.thickness import cell_thickness_range
from onset.mesh import mesh_facets, structured_interval, structured_rectangle, wall_facets
from onset.model.constitutive import membrane_yield_function, membrane_yield_map
from onset.model.thickness import MeshThickness, ThicknessFunction, dome

DOME_1D = Thickness("dome", center=(5.0, 0.0), radius=5.0, height=1.0)


def exact_1d(problem):
    return safety_factor(problem, "sheet").safety_factor


def static(problem, **kw):
    return safety_factor(problem, "static", **kw)


def test_membrane_yield_map():
    """|M N'| is ||A^{-1} N'||_s for random membrane stresses (2D), and in 1D M = 1/2 is the smallest
    ||A^{-1} N'||_s over N'22 divided by |N'11| (a sheet leaves N'22 free), at N'22 = N'11 / 2."""
    N = np.random.default_rng(7).normal(size=(50, 3)) * 1e4
    assert np.allclose(np.linalg.norm(N @ membrane_yield_map(2).T, axis=1), membrane_yield_function(N), rtol=1e-13)
    n11 = np.array([3.0, -2.0])
    n22 = np.linspace(-10, 10, 200001)
    for v in n11:
        vals = membrane_yield_function(np.stack([np.full_like(n22, v), n22, 0 * n22], axis=1))
        assert vals.min() == pytest.approx(membrane_yield_map(1)[0, 0] * abs(v), rel=1e-9)
        assert n22[np.argmin(vals)] == pytest.approx(v / 2, abs=1e-4)


# ---------------------------------------------------------------------------
# 1D: the exact interval formula of docs/model.md, section 4
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "mu, basal, kappa0",
    [
        (0.0, 0.5, 2000.0),  # Bingham, edge collapse
        (0.0, 0.2, 2000.0),  # Bingham, rigid sliding
        (0.3, 0.5, 1000.0),
    ],
)  # Drucker-Prager, edge collapse
def test_uniform_sheet_lower_bound_is_exact(mu, basal, kappa0):
    """Uniform sheet: the field S = 0, N'11 = lambda pbar is admissible for lambda = 2 kbar / pbar
    (|N'11| <= 2 kbar) when friction allows, and S = 0 with tau = lambda f for lambda = mu_f / tan(theta):
    the closed form min(...) is reached by the static problem on every mesh, and stays below p1."""
    p = make_problem(mu=mu, basal=basal, yield_stress=kappa0)
    exact = exact_1d(p)
    for n in (7, 40):
        mesh = structured_interval(10.0, n)
        lo = static(p, mesh=mesh)
        up = safety_factor(p, "p1", mesh=mesh).safety_factor
        assert lo.lower == pytest.approx(exact, rel=1e-7)
        assert lo.lower <= exact * (1 + 1e-9) <= up * (1 + 2e-9)
        assert lo.upper is None and lo.converged


@pytest.mark.parametrize(
    "mu, basal, kappa0, walls", [(0.0, 0.5, 2000.0, ()), (0.3, 0.8, 1000.0, ()), (0.2, 0.6, 1000.0, (3.0, 8.0))]
)
def test_dome_sheet_bracket_converges(mu, basal, kappa0, walls):
    """Parabolic dome h = 1 - ((x - 5) / 5)^2 (thin edges at both ends), Bingham and Drucker-Prager,
    with and without walls (critical blocks [6.0, 10], [7.2, 10], [8, 10]): lower <= exact <= upper on
    every mesh, and the gap closes under refinement (first order: h varies inside the cells)."""
    ws = [Wall((x, 0.0), (x, 0.0)) for x in walls]
    p = make_problem(mu=mu, basal=basal, yield_stress=kappa0, thickness=DOME_1D, walls=ws)
    exact = exact_1d(p)
    gaps = []
    for n in (20, 40, 80, 160):
        pts = np.unique(np.concatenate([np.linspace(0, 10, n + 1), np.array(walls, dtype=float)]))
        mesh = skfem.MeshLine(pts)
        r = safety_factor(p, "bracket", mesh=mesh)
        assert r.lower <= exact * (1 + 1e-8), (n, r.lower, exact)
        assert exact <= r.upper * (1 + 1e-8), (n, r.upper, exact)
        assert r.details["relative_gap"] == pytest.approx((r.upper - r.lower) / r.upper)
        gaps.append(r.details["relative_gap"])
    rates = np.log2(np.array(gaps[:-1]) / np.array(gaps[1:]))
    assert np.all(rates[1:] > 0.9), (gaps, rates)  # first order at least (the p1 upper bound)
    assert all(b < a for a, b in zip(gaps, gaps[1:])), gaps
    assert gaps[-1] < 0.25 * gaps[0], gaps


def test_interior_wall_takes_the_reaction():
    """A wall in the middle of a uniform sheet on a weak base: the static field may jump at the wall
    (the wall carries the reaction), as the exact factor (block [5, 10] against the wall) requires."""
    p = make_problem(basal=0.1, walls=[Wall((5.0, 0.0), (5.0, 0.0))])
    exact = exact_1d(p)
    mesh = structured_interval(10.0, 40)
    lo = static(p, mesh=mesh).lower
    up = safety_factor(p, "p1", mesh=mesh).safety_factor
    free = static(dataclasses.replace(p, walls=()), mesh=mesh).lower
    assert lo <= exact * (1 + 1e-9) <= up * (1 + 1e-9)
    # uniform h: the exact field (linear S on each side of the wall, a jump at it) is in the space
    assert lo == pytest.approx(exact, rel=1e-7)
    assert lo > 1.3 * free  # the wall holds the sheet


# ---------------------------------------------------------------------------
# 2D: values derived by hand
# ---------------------------------------------------------------------------
def test_sliding_only_mechanism_is_exact_in_2d():
    """Bingham dome on a disc, weak base: lambda_c = mu_f / tan(theta) exactly. Lower: S = 0,
    N' = lambda pbar I (||A^{-1} N'||_s = lambda pbar / sqrt 3 <= kbar for this lambda and h <= 1)
    and tau_b = -lambda f (|tau_b| <= tf iff lambda <= mu_f / tan theta). Upper: v = e1 is a P1 field
    with j / L = int tf / int rho g sin(theta) h = mu_f / tan theta. Both bounds must hit it."""
    p = make_problem(
        "disc",
        basal=0.1,
        mesh_size=1.0,
        radius=4.0,
        center=(0.0, 0.0),
        thickness=Thickness("dome", center=(0.0, 0.0), radius=4.0, height=1.0),
    )
    target = 0.1 / math.tan(math.radians(20.0))
    lw = ShallowLaw.from_problem(p)
    assert target < math.sqrt(3) * lw.shallow_yield_limit(1.0) / lw.depth_integrated_pressure(1.0)
    r = safety_factor(p, "bracket")
    assert r.lower == pytest.approx(target, rel=1e-6)
    assert r.upper == pytest.approx(target, rel=1e-6)


def test_uniform_rectangle_corner_value():
    """Uniform Bingham layer on a rectangle, edge collapse dominant. The field S = 0 (N' = lambda pbar I)
    is admissible for lambda = sqrt(3) kbar / pbar, and at a corner that lies in a single triangle
    (structured mesh) S n = 0 on both edges forces S = 0 there, so no larger lambda is admissible:
    the static factor is exactly sqrt(3) kbar / pbar = (sqrt 3 / 2) x the 1D edge collapse factor
    (the isotropic expansion of a corner, ||d||_s = sqrt(3) |d11| for d = d11 I, has the same ratio)."""
    p = make_problem("rectangle", mesh_size=1.0)
    lw = ShallowLaw.from_problem(p)
    expected = math.sqrt(3) * lw.shallow_yield_limit(1.0) / lw.depth_integrated_pressure(1.0)
    assert expected < lw.sliding_factor()
    r = safety_factor(p, "bracket")
    assert r.lower == pytest.approx(expected, rel=1e-7)
    # the corners hold no total stress (S n = 0 on two edges), and S = pbar(h) Q with h uniform is
    # the same field space: the pressure-weighted element must find the same value
    mesh = r.discretisation.mesh
    corners = [np.argmin(np.hypot(mesh.p[0] - x, mesh.p[1] - y)) for x, y in ((0, 0), (10, 0), (10, 5), (0, 5))]
    at = np.isin(mesh.t, corners).T  # (cell, local vertex) at a corner
    assert np.abs(r.stress.total[at]).max() <= 1e-6 * lw.shallow_yield_limit(1.0)
    w = safety_factor(p, "static", static_weight="pressure", discretisation=r.discretisation)
    assert w.lower == pytest.approx(expected, rel=1e-7)


def test_no_load_is_infinite():
    """theta = 0, uniform layer, walls on the whole boundary: L(v) = int pbar div v = 0 for every v,
    and the static field S = -lambda pbar I (N' = 0) is admissible for every lambda."""
    L, W = 4.0, 2.0
    walls = [Wall((0, 0), (L, 0)), Wall((L, 0), (L, W)), Wall((L, W), (0, W)), Wall((0, W), (0, 0))]
    p = make_problem("rectangle", angle=0.0, length=L, width=W, mesh_size=1.0, walls=walls)
    r = static(p)
    assert r.no_load and math.isinf(r.safety_factor) and not r.flows
    b = safety_factor(p, "bracket")
    assert b.no_load and b.lower is None and b.upper is None


# ---------------------------------------------------------------------------
# the field is what it claims
# ---------------------------------------------------------------------------
def _tilted_problem(**kw):
    return make_problem(
        "polygon",
        mu=0.2,
        yield_stress=800.0,
        basal=0.45,
        angle=25.0,
        mesh_size=1.2,
        vertices=((0, 0), (8, 0), (8, 5), (2, 6), (0, 4)),
        walls=[Wall((6.0, 1.0), (6.0, 4.0))],
        **kw,
    )


def test_field_is_statically_admissible_p0():
    """Cell (P0) thickness: re-check the returned field independently: traction continuity of
    S = N' - lambda pbar I at both end points of interior non-wall facets, S n = 0 on free facets,
    ||A^{-1} N'||_s <= kbar at the vertices and |tau_b| <= tf per cell."""
    p = _tilted_problem()
    mesh = skfem.MeshTri.init_tensor(np.linspace(0, 8, 9), np.linspace(0, 4, 6))
    p = dataclasses.replace(p, walls=(Wall((6.0, 1.0), (6.0, 4.0)),))
    rng = np.random.default_rng(3)
    h = MeshThickness(0.5 + rng.random(mesh.t.shape[1]), "cell")
    r = static(p, mesh=mesh, thickness=h)
    st = r.stress
    lw = r.discretisation.law
    lam = r.lower
    hv = np.asarray(h.values)
    kb = lw.shallow_yield_limit(hv)
    ratio = membrane_yield_function(st.membrane) / kb[:, None]
    assert ratio.max() <= 1 + 1e-9 and ratio.max() > 0.999
    assert np.all(np.linalg.norm(st.basal_shear, axis=1) <= lw.basal_friction_threshold(hv) * (1 + 1e-9))
    assert np.allclose(st.total[..., 0], st.membrane[..., 0] - lam * lw.depth_integrated_pressure(hv)[:, None])
    fac = mesh_facets(mesh)
    wall = wall_facets(mesh, p.walls)
    scale = kb.max()
    for f in np.flatnonzero(~wall):
        c0, c1 = fac.cells[f]
        n = fac.normal[f]
        for node in fac.nodes[f]:
            i0 = list(mesh.t[:, c0]).index(node)
            S0 = st.total[c0, i0]
            t0 = np.array([S0[0] * n[0] + S0[2] * n[1], S0[2] * n[0] + S0[1] * n[1]])
            if c1 < 0:
                assert np.abs(t0).max() <= 1e-7 * scale
            else:
                i1 = list(mesh.t[:, c1]).index(node)
                S1 = st.total[c1, i1]
                t1 = np.array([S1[0] * n[0] + S1[2] * n[1], S1[2] * n[0] + S1[1] * n[1]])
                assert np.abs(t0 - t1).max() <= 1e-7 * scale
    # the wall does carry a traction jump (the wall matters)
    jumps = []
    for f in np.flatnonzero(wall & fac.interior):
        c0, c1 = fac.cells[f]
        node = fac.nodes[f][0]
        S0, S1 = st.total[c0, list(mesh.t[:, c0]).index(node)], st.total[c1, list(mesh.t[:, c1]).index(node)]
        jumps.append(abs(S0[0] - S1[0]) + abs(S0[2] - S1[2]))
    assert max(jumps) > 1e-3 * scale


def test_thickness_range_is_exact_for_mesh_values():
    mesh = structured_rectangle(2.0, 1.0, 0.5)
    vals = np.linspace(0.0, 1.0, mesh.p.shape[1])
    lo, hi = cell_thickness_range(mesh, MeshThickness(vals, "node"))
    assert np.allclose(lo, vals[mesh.t].min(axis=0)) and np.allclose(hi, vals[mesh.t].max(axis=0))
    cv = np.arange(mesh.t.shape[1], dtype=float)
    lo, hi = cell_thickness_range(mesh, MeshThickness(cv, "cell"))
    assert np.array_equal(lo, cv) and np.array_equal(hi, cv)


def test_lower_below_upper_with_varying_thickness_drucker_prager():
    """Dome (thin edge, h -> 0 inside the domain) with Drucker-Prager: the cones at h_min and h_max of
    every cell keep the bound rigorous; p1 and p1-discontinuous are both above it."""
    p = _tilted_problem(thickness=Thickness("dome", center=(4.0, 3.0), radius=3.5, height=1.2))
    disc = discretise(p)
    lo = static(p, discretisation=disc).lower
    for m in ("p1", "p1-discontinuous"):
        assert lo <= safety_factor(p, m, discretisation=disc).safety_factor
    assert lo > 0.2


# ---------------------------------------------------------------------------
# invariances
# ---------------------------------------------------------------------------
def _dome_case():
    p = _tilted_problem()
    mesh = discretise(p).mesh
    th = dome((4.0, 3.0), 3.8, 1.1)
    return p, mesh, th


def _both(p, mesh, th):
    lo = static(p, mesh=mesh, thickness=th).lower
    up = safety_factor(p, "p1", mesh=mesh, thickness=th).safety_factor
    return lo, up


def test_unit_independence_translation_and_mirror():
    """Scaling rho by 2 and g by 1.5 with kappa0 by 3 multiplies kbar, pbar, f, tf by 3 (lambda unchanged);
    translating the layer, its mesh, thickness and walls, or mirroring x2 -> -x2, changes nothing."""
    p, mesh, th = _dome_case()
    base = _both(p, mesh, th)
    # units
    m2 = dataclasses.replace(p.material, density=2 * p.material.density, yield_stress=3 * p.material.yield_stress)
    p_units = dataclasses.replace(p, material=m2, slope=dataclasses.replace(p.slope, gravity=1.5 * p.slope.gravity))
    assert _both(p_units, mesh, th) == pytest.approx(base, rel=1e-6)
    # translation
    dx = np.array([123.0, -45.0])
    mt = skfem.MeshTri(mesh.p + dx[:, None], mesh.t)
    tht = ThicknessFunction(lambda x, y: th.func(x - dx[0], y - dx[1]), "shifted dome")
    walls_t = tuple(Wall(tuple(np.add(w.start, dx)), tuple(np.add(w.end, dx))) for w in p.walls)
    assert _both(dataclasses.replace(p, walls=walls_t), mt, tht) == pytest.approx(base, rel=1e-6)
    # mirror x2 -> -x2
    mm = skfem.MeshTri(mesh.p * np.array([[1.0], [-1.0]]), mesh.t)
    thm = ThicknessFunction(lambda x, y: th.func(x, -y), "mirrored dome")
    walls_m = tuple(Wall((w.start[0], -w.start[1]), (w.end[0], -w.end[1])) for w in p.walls)
    assert _both(dataclasses.replace(p, walls=walls_m), mm, thm) == pytest.approx(base, rel=1e-6)


def test_field_is_admissible_inside_cells_for_varying_thickness():
    """Dome thickness with Drucker-Prager (h varies inside every cell, h -> 0 at the rim): sample each
    cell on a barycentric lattice and check the yield condition ||A^{-1}(S(x) + lambda pbar(h(x)) I)||_s
    <= kbar(h(x)) and |div S + lambda f(h(x))| <= tf(h(x)) at the true h(x), not at the cones' points."""
    p = _tilted_problem(thickness=Thickness("dome", center=(4.0, 3.0), radius=3.5, height=1.2))
    r = static(p)
    mesh, law, lam, st = r.discretisation.mesh, r.discretisation.law, r.lower, r.stress
    n = 6
    bary = np.array([(i / n, j / n, 1 - (i + j) / n) for i in range(n + 1) for j in range(n + 1 - i)])
    verts = mesh.p[:, mesh.t]  # (2, 3, m)
    pts = np.einsum("qv,dvm->mqd", bary, verts)  # (m, q, 2)
    h = r.discretisation.thickness(pts)  # (m, q)
    S = np.einsum("qv,mvc->mqc", bary, st.total)  # (m, q, 3)
    N = S.copy()
    N[..., 0] += lam * law.depth_integrated_pressure(h)
    N[..., 1] += lam * law.depth_integrated_pressure(h)
    yield_value = membrane_yield_function(N)
    kb = law.shallow_yield_limit(h)
    scale = kb.max()
    assert np.all(yield_value <= kb * (1 + 1e-7) + 1e-9 * scale)
    g = barycentric_gradients(mesh)  # (m, 3, 2)
    dS = np.einsum("mvc,mvd->mcd", st.total, g)  # d_d S_c, constant per cell
    div = np.stack([dS[:, 0, 0] + dS[:, 2, 1], dS[:, 2, 0] + dS[:, 1, 1]], axis=1)
    tau = div[:, None, :] + np.stack([lam * law.driving_force(h), np.zeros_like(h)], axis=2)
    tf = law.basal_friction_threshold(h)
    assert np.all(np.linalg.norm(tau, axis=2) <= tf * (1 + 1e-7) + 1e-9 * tf.max())
    # and the reported basal shear is -(div S + lambda f) at the cell's mid thickness
    hmid = 0.5 * np.add(*cell_thickness_range(mesh, r.discretisation.thickness))
    assert np.allclose(st.basal_shear[:, 1], -div[:, 1]) and np.allclose(
        st.basal_shear[:, 0], -div[:, 0] - lam * law.driving_force(hmid)
    )


# ---------------------------------------------------------------------------
# quadratic stresses (degree 2)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "mu, basal, kappa0, walls", [(0.0, 0.5, 2000.0, ()), (0.0, 0.3, 2000.0, (7.0,)), (0.2, 0.25, 2000.0, (3.0, 8.0))]
)
def test_quadratic_stress_converges_at_second_order(mu, basal, kappa0, walls):
    """Dome sheet, quadratic S (Bernstein control points, thickness correlated through its control net):
    error rate 2, and the walls cases, where lambda_c > mu_f / tan(theta), are no longer capped at
    mu_f / tan(theta) (a linear S must vanish next to a dry point, which caps it there)."""
    ws = [Wall((x, 0.0), (x, 0.0)) for x in walls]
    p = make_problem(mu=mu, basal=basal, yield_stress=kappa0, thickness=DOME_1D, walls=ws)
    exact = exact_1d(p)
    errs = []
    for n in (20, 40, 80):
        pts = np.unique(np.concatenate([np.linspace(0, 10, n + 1), np.array(walls, dtype=float)]))
        lo = static(p, mesh=skfem.MeshLine(pts), static_degree=2).lower
        assert lo <= exact * (1 + 1e-8)
        errs.append((exact - lo) / exact)
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > 1.8), (errs, rates)
    if walls:
        lw = ShallowLaw.from_problem(p)
        assert exact > 1.05 * lw.sliding_factor() and lo > lw.sliding_factor() * 1.04


def test_quadratic_field_is_admissible_inside_cells():
    """As the linear test: sample S(x) = sum B_a(x) C_a and the true h(x) on a lattice per cell."""
    p = _tilted_problem(thickness=Thickness("dome", center=(4.0, 3.0), radius=3.5, height=1.2))
    r = static(p, static_degree=2)
    mesh, law, lam, st = r.discretisation.mesh, r.discretisation.law, r.lower, r.stress
    assert st.degree == 2 and st.control.shape == (mesh.t.shape[1], 6, 3)
    n = 6
    bary = np.array([(i / n, j / n, 1 - (i + j) / n) for i in range(n + 1) for j in range(n + 1 - i)])
    ctrl = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2)]
    B = np.stack([bary[:, i] ** 2 if i == j else 2 * bary[:, i] * bary[:, j] for i, j in ctrl], axis=1)
    pts = np.einsum("qv,dvm->mqd", bary, mesh.p[:, mesh.t])
    h = r.discretisation.thickness(pts)
    S = np.einsum("qa,mac->mqc", B, st.control)
    N = S.copy()
    N[..., 0] += lam * law.depth_integrated_pressure(h)
    N[..., 1] += lam * law.depth_integrated_pressure(h)
    kb = law.shallow_yield_limit(h)
    assert np.all(membrane_yield_function(N) <= kb * (1 + 1e-7) + 1e-9 * kb.max())
    div = np.einsum("qv,mvd->mqd", bary, st.divergence)
    tau = div + np.stack([lam * law.driving_force(h), np.zeros_like(h)], axis=2)
    tf = law.basal_friction_threshold(h)
    assert np.all(np.linalg.norm(tau, axis=2) <= tf * (1 + 1e-7) + 1e-9 * tf.max())
    up = safety_factor(p, "p1", discretisation=r.discretisation).safety_factor
    assert lam <= up and lam > static(p, discretisation=r.discretisation).lower


def test_thin_cell_yield_is_kept_for_a_granular_layer():
    """kappa0 = 0 (kbar = mu pbar): a cell 1e-5 m thick has yield limit and pressure below the pinning
    threshold, so S = 0 is imposed there; its cone still reads lambda pbar / sqrt(3) <= mu pbar, i.e.
    lambda <= sqrt(3) mu. Walled box (no free corner imposes that cap elsewhere): the returned field must
    satisfy the yield condition at every vertex, the thin cell included."""
    L, W = 4.0, 2.0
    walls = [Wall((0, 0), (L, 0)), Wall((L, 0), (L, W)), Wall((L, W), (0, W)), Wall((0, W), (0, 0))]
    p = make_problem(
        "rectangle",
        yield_stress=0.0,
        mu=0.3,
        basal=1.5,
        length=L,
        width=W,
        mesh_size=0.5,
        law="drucker-prager",
        walls=walls,
    )
    mesh = structured_rectangle(L, W, 0.5)
    c = mesh.p[:, mesh.t].mean(axis=1)
    h = np.ones(mesh.t.shape[1])
    h[np.argmin(np.hypot(c[0] - 2.0, c[1] - 1.0))] = 1e-5
    r = static(p, mesh=mesh, thickness=MeshThickness(h, "cell"), static_weight="none")  # the polynomial S
    kb = r.discretisation.law.shallow_yield_limit(h)
    assert np.all(membrane_yield_function(r.stress.membrane) <= kb[:, None] * (1 + 1e-9))
    assert r.lower == pytest.approx(math.sqrt(3) * 0.3, rel=1e-7)
    assert r.lower <= safety_factor(p, "p1-discontinuous", mesh=mesh, thickness=MeshThickness(h, "cell")).safety_factor


# ---------------------------------------------------------------------------
# pressure-weighted stresses S = pbar(h) Q (cohesionless layers with dry rims)
# ---------------------------------------------------------------------------
def dry_end_factor(law: ShallowLaw, slope: float) -> float:
    """Limit of J / P of a cohesionless sheet's block [a, l] as a -> l, where the layer thins to a dry
    free end like h ~ slope (l - x) (docs/static_bound.md, section 5): (2 mu s + mu_f) / (tan(theta) + s)."""
    return (2 * law.friction_coefficient * slope + law.basal_friction) / (math.tan(law.angle_radians) + slope)


@pytest.mark.parametrize("basal, walls", [(0.5, ()), (0.8, (3.0, 8.0))])
def test_cohesionless_dome_sheet_lower_bound_is_exact(basal, walls):
    """Drucker-Prager, kappa0 = 0, dome h = 1 - (2x / l - 1)^2 (dry ends, |h'| = 4 / l there): the
    blocks shrinking to a dry end give lambda_c <= (2 mu s + mu_f) / (tan(theta) + s), and the
    pressure-weighted static field reaches that value on every mesh, so it is lambda_c. A polynomial S
    must vanish on the cells at the dry ends and stops at 2 mu; p1 upper bounds converge to the value."""
    ws = [Wall((x, 0.0), (x, 0.0)) for x in walls]
    p = make_problem(mu=0.3, yield_stress=0.0, basal=basal, thickness=DOME_1D, walls=ws, law="drucker-prager")
    exact = dry_end_factor(ShallowLaw.from_problem(p), 4.0 / 10.0)
    assert exact < ShallowLaw.from_problem(p).sliding_factor()
    for n in (20, 80):
        pts = np.unique(np.concatenate([np.linspace(0, 10, n + 1), np.array(walls, dtype=float)]))
        lo = static(p, mesh=skfem.MeshLine(pts))
        assert lo.stress.weight == "pressure" and lo.converged
        assert lo.lower == pytest.approx(exact, rel=1e-7)
    assert static(p, mesh=skfem.MeshLine(pts), static_weight="none").lower == pytest.approx(0.6, rel=1e-7)
    err = [safety_factor(p, "p1", mesh=structured_interval(10.0, n)).safety_factor - exact for n in (80, 320)]
    assert 0 < err[1] < 0.5 * err[0]


def test_square_root_rim_is_exact():
    """h = sqrt(1 - (2x / l - 1)^2): the thickness falls to zero with an infinite slope, so the dry-end
    limit (2 mu s + mu_f) / (tan(theta) + s) is 2 mu (s -> infinity). The gradient model cannot follow
    h next to the ends: those cells carry S = 0 (admissible up to 2 kbar / pbar = 2 mu for kappa0 = 0)
    instead of a bound of zero; the static factor is 2 mu, and the p1 bounds come down towards it."""
    th = Thickness("expression", expression="sqrt(maximum(0, 1 - ((x - 5) / 5)**2))")
    p = make_problem(mu=0.3, yield_stress=0.0, basal=0.5, thickness=th, law="drucker-prager")
    assert dry_end_factor(ShallowLaw.from_problem(p), 1e12) == pytest.approx(0.6, rel=1e-9)
    assert static(p, mesh=structured_interval(10.0, 41)).lower == pytest.approx(0.6, rel=1e-7)
    ups = [safety_factor(p, "p1", mesh=structured_interval(10.0, n)).safety_factor for n in (41, 161)]
    assert 0.6 < ups[1] < ups[0]


@pytest.mark.parametrize("mu, basal, kappa0, walls", [(0.0, 0.5, 2000.0, ()), (0.0, 0.3, 2000.0, (7.0,))])
def test_pressure_weighted_stress_converges_at_second_order(mu, basal, kappa0, walls):
    """Bingham dome sheet with S = pbar(h) Q (Q quadratic): the yield limit rho = kbar / pbar is taken
    through its tangent at the cell's largest thickness, friction through the cubic control net: error
    rate 2 against the interval formula (kappa0 > 0: the dry ends cost nothing there)."""
    ws = [Wall((x, 0.0), (x, 0.0)) for x in walls]
    p = make_problem(mu=mu, basal=basal, yield_stress=kappa0, thickness=DOME_1D, walls=ws)
    exact = exact_1d(p)
    errs = []
    for n in (20, 40, 80):
        pts = np.unique(np.concatenate([np.linspace(0, 10, n + 1), np.array(walls, dtype=float)]))
        lo = static(p, mesh=skfem.MeshLine(pts), static_weight="pressure", static_degree=2).lower
        assert lo <= exact * (1 + 1e-8)
        errs.append((exact - lo) / exact)
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > 1.8), (errs, rates)


def _dome_2d(**kw):
    return make_problem(
        "rectangle",
        mu=0.3,
        yield_stress=0.0,
        basal=0.5,
        law="drucker-prager",
        mesh_size=0.5,
        thickness=Thickness("dome", center=(5.0, 2.5), radius=2.0, height=1.0),
        **kw,
    )


def _q_and_gradient(Q, bary, grads):
    """Q(x) and grad Q(x) (m, nq, 3) and (m, nq, 3, 2) of a quadratic Q with Bernstein coefficients
    ordered (0,0), (1,1), (2,2), (0,1), (1,2), (0,2), written out (independent of the package's tables)."""
    pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2)]
    B = np.stack([bary[:, i] ** 2 if i == j else 2 * bary[:, i] * bary[:, j] for i, j in pairs], axis=1)
    dB = np.zeros((len(bary), 6, 3))  # d B_a / d lambda_k
    for a, (i, j) in enumerate(pairs):
        if i == j:
            dB[:, a, i] = 2 * bary[:, i]
        else:
            dB[:, a, i], dB[:, a, j] = 2 * bary[:, j], 2 * bary[:, i]
    val = np.einsum("qa,mac->mqc", B, Q)
    grad = np.einsum("qak,mkd,mac->mqcd", dB, grads, Q)
    return val, grad


def test_pressure_weighted_field_is_admissible_inside_cells():
    """Cohesionless dome whose rim crosses the cells: sample S = pbar(h) Q and the true h on a lattice
    of every cell; check |M N'| <= kbar and |tau_b| <= tf with the dome's own gradient,
    div S = pbar div Q + rho g cos(theta) h Q grad h (the bound certifies the true thickness)."""
    p = _dome_2d()
    r = static(p, static_degree=2)
    mesh, law, lam, st = r.discretisation.mesh, r.discretisation.law, r.lower, r.stress
    assert st.weight == "pressure" and lam > 0.7  # a polynomial S stops near 2 mu = 0.6
    n = 8
    bary = np.array([(i / n, j / n, 1 - (i + j) / n) for i in range(n + 1) for j in range(n + 1 - i)])
    pts = np.einsum("qv,dvm->mqd", bary, mesh.p[:, mesh.t])
    h = r.discretisation.thickness(pts)
    Q, dQ = _q_and_gradient(st.multiplier, bary, barycentric_gradients(mesh))
    pb, kb, c = law.depth_integrated_pressure(h), law.shallow_yield_limit(h), law.normal_weight
    N = pb[..., None] * Q
    N[..., :2] += lam * pb[..., None]
    assert np.all(membrane_yield_function(N) <= kb * (1 + 1e-7) + 1e-9 * kb.max())
    gh = np.where(h[..., None] > 0, -2 * (pts - np.array([5.0, 2.5])) / 4.0, 0.0)  # grad of the dome
    divQ = np.stack([dQ[..., 0, 0] + dQ[..., 2, 1], dQ[..., 2, 0] + dQ[..., 1, 1]], axis=-1)
    QG = np.stack(
        [Q[..., 0] * gh[..., 0] + Q[..., 2] * gh[..., 1], Q[..., 2] * gh[..., 0] + Q[..., 1] * gh[..., 1]], -1
    )
    tau = pb[..., None] * divQ + c * h[..., None] * QG
    tau[..., 0] += lam * law.driving_force(h)
    tf = law.basal_friction_threshold(h)
    assert np.all(np.linalg.norm(tau, axis=2) <= tf * (1 + 1e-7) + 1e-9 * tf.max())
    up = safety_factor(p, "p1", discretisation=r.discretisation).safety_factor
    assert (up - lam) / up < 0.05


def test_pressure_weighted_node_values_are_exact():
    """P1 node values (h linear on every cell, so the model of h is exact: r = e = 0) of the 2D dome,
    whose rim runs through the cells: the field, sampled on a lattice of every cell with the linear h
    and its constant gradient, satisfies yield and friction; the p1 bound of the same data is close."""
    p = _dome_2d()
    disc = discretise(p)
    hn = disc.thickness(disc.mesh.p.T)
    th = MeshThickness(hn, "node")
    r = static(p, mesh=disc.mesh, thickness=th, static_degree=1)
    mesh, law, lam, st = r.discretisation.mesh, r.discretisation.law, r.lower, r.stress
    assert st.weight == "pressure"
    n = 8
    bary = np.array([(i / n, j / n, 1 - (i + j) / n) for i in range(n + 1) for j in range(n + 1 - i)])
    g = barycentric_gradients(mesh)
    h = bary @ hn[mesh.t]  # (q, m)
    h = h.T
    gh = np.einsum("vm,mvd->md", hn[mesh.t], g)[:, None, :]  # constant per cell
    Q = np.einsum("qv,mvc->mqc", bary, st.multiplier)
    dQ = np.einsum("mvc,mvd->mcd", st.multiplier, g)[:, None]  # (m, 1, 3, 2)
    pb, kb, c = law.depth_integrated_pressure(h), law.shallow_yield_limit(h), law.normal_weight
    N = pb[..., None] * Q
    N[..., :2] += lam * pb[..., None]
    assert np.all(membrane_yield_function(N) <= kb * (1 + 1e-7) + 1e-9 * kb.max())
    divQ = np.stack([dQ[..., 0, 0] + dQ[..., 2, 1], dQ[..., 2, 0] + dQ[..., 1, 1]], axis=-1)
    QG = np.stack(
        [Q[..., 0] * gh[..., 0] + Q[..., 2] * gh[..., 1], Q[..., 2] * gh[..., 0] + Q[..., 1] * gh[..., 1]], -1
    )
    tau = pb[..., None] * divQ + c * h[..., None] * QG
    tau[..., 0] += lam * law.driving_force(h)
    tf = law.basal_friction_threshold(h)
    assert np.all(np.linalg.norm(tau, axis=2) <= tf * (1 + 1e-7) + 1e-9 * tf.max())
    up = safety_factor(p, "p1", mesh=disc.mesh, thickness=th).safety_factor
    assert lam <= up and (up - lam) / up < 0.05


# ---------------------------------------------------------------------------
# a concave basal friction threshold (capped by the material's strength at the base)
# ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class CappedLaw(ShallowLaw):
    """tf(h) = min(mu_f rho g cos(theta) h, kappa0 + mu rho g cos(theta) h): concave, tf(0) = 0."""

    def basal_friction_threshold(self, h, normal_gravity=None):
        h = np.asarray(h, dtype=float)
        c = self.weight(normal_gravity)
        return np.minimum(self.basal_friction * c * h, self.yield_stress + self.friction_coefficient * c * h)


def _capped(p, mesh, thickness=None):
    from onset.fem.layer import layer_integrals

    disc = discretise(p, mesh=mesh, thickness=thickness)
    law = CappedLaw(**dataclasses.asdict(disc.law))
    return dataclasses.replace(disc, law=law, layer=layer_integrals(disc.mesh, disc.thickness, law))


def test_capped_friction_uniform_sheet_is_exact():
    """Uniform Bingham sheet, 1 m, mu_f rho g cos(theta) = 4.6 kPa > kappa0 = 2 kPa: the base holds
    only kappa0, so the whole sheet slides at lambda = kappa0 / (rho g sin(theta) h) = 0.596, below the
    edge collapse 4 kappa0 / (rho g cos(theta) h) = 0.868. Static (both fields) and p1 reach it exactly."""
    p = make_problem(basal=0.5)
    disc = _capped(p, structured_interval(10.0, 20))
    lw = disc.law
    expected = lw.yield_stress / lw.downslope_weight
    assert expected < lw.edge_collapse_factor(1.0) and lw.basal_friction_threshold(1.0) < 0.5 * lw.normal_weight
    for weight in ("none", "pressure"):
        assert static(p, discretisation=disc, static_weight=weight).lower == pytest.approx(expected, rel=1e-7)
    assert safety_factor(p, "p1", discretisation=disc).safety_factor == pytest.approx(expected, rel=1e-7)


@pytest.mark.parametrize("weight", ["none", "pressure"])
def test_capped_friction_dome_is_certified_inside_cells(weight):
    """Drucker-Prager dome sheet with the capped tf (active where h > kappa0 / ((mu_f - mu) rho g cos)):
    the field's basal shear satisfies |tau_b| <= tf(h) at 50 points per cell for the true h, and the
    bracket on 200 cells is tight (the cap changes lambda_c: it is below the uncapped lower bound)."""
    p = make_problem(mu=0.2, yield_stress=1000.0, basal=0.6, thickness=DOME_1D)
    disc = _capped(p, structured_interval(10.0, 200))
    r = static(p, discretisation=disc, static_weight=weight, static_degree=2)
    law, lam, st = disc.law, r.lower, r.stress
    t = np.linspace(0, 1, 50)
    x = disc.mesh.p[0, disc.mesh.t[0]][:, None] * (1 - t) + disc.mesh.p[0, disc.mesh.t[1]][:, None] * t
    h = disc.thickness(x[..., None])
    L = np.diff(disc.mesh.p[0, disc.mesh.t], axis=0)[0][:, None]
    if weight == "none":  # S' of the quadratic Bernstein S = C0 (1-t)^2 + 2 C01 t (1-t) + C1 t^2
        C = st.control[..., 0]
        dS = 2 * ((C[:, 2:3] - C[:, 0:1]) * (1 - t) + (C[:, 1:2] - C[:, 2:3]) * t) / L
    else:  # S = pbar(h) Q: S' = pbar Q' + rho g cos h h' Q
        Qc = st.multiplier[..., 0]
        Q = Qc[:, 0:1] * (1 - t) ** 2 + 2 * Qc[:, 2:3] * t * (1 - t) + Qc[:, 1:2] * t**2
        dQ = 2 * ((Qc[:, 2:3] - Qc[:, 0:1]) * (1 - t) + (Qc[:, 1:2] - Qc[:, 2:3]) * t) / L
        dS = law.depth_integrated_pressure(h) * dQ + law.normal_weight * h * (-0.4 * (x / 5.0 - 1.0)) * Q
    tau = dS + lam * law.driving_force(h)
    tf = law.basal_friction_threshold(h)
    assert np.all(np.abs(tau) <= tf * (1 + 1e-7) + 1e-9 * tf.max())
    up = safety_factor(p, "p1-discontinuous", discretisation=disc).safety_factor
    assert (up - lam) / up < 0.01
    assert lam < static(p, mesh=disc.mesh, static_degree=2).lower * (1 - 1e-3)


@pytest.mark.parametrize("degree", [1, 2])
def test_pressure_field_on_a_thickness_with_a_jump_stays_below_p1(degree):
    """h = 1.5 m inside an ellipse and 0 outside (an expression with ``where``): S = pbar(h) Q would
    jump with h inside the cells the ellipse crosses, a traction nothing balances (it gave 0.70, above
    the exact rigid-sliding upper bound mu_f / tan(theta) = 0.6997 and p1's 0.074). The cells where the
    samples are not those of a continuous h get S = 0: the bound stays below p1 of the same mesh."""
    ellipse = Thickness("expression", expression="where(((x - 30)/20)**2 + ((y - 20)/16)**2 < 1, 1.5, 0)")
    p = make_problem(
        "rectangle", angle=30.0, yield_stress=300.0, basal=0.404, density=1800.0, length=60.0, width=40.0,
        mesh_size=4.0, thickness=ellipse,
    )  # fmt: skip
    disc = discretise(p)
    up = safety_factor(p, "p1", discretisation=disc).safety_factor
    lo = solve_static(disc.mesh, disc.thickness, disc.law, degree=degree, weight="pressure").factor
    assert up < 0.5 * 0.404 / math.tan(math.radians(30.0))  # the edge's collapse, far below sliding
    assert 0 < lo <= up
