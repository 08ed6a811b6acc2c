"""Finite-element (P1) upper bounds: convergence to the exact 1D factor, bounds and invariances in 2D."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import make_problem

from onset import ShallowLaw, Thickness, Wall, safety_factor
from onset.mesh import structured_interval, structured_rectangle

DOME = Thickness("dome", center=(5.0, 0.0), radius=5.0, height=1.0)


def exact_1d(problem):
    return safety_factor(problem, "sheet").safety_factor


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
def test_uniform_edge_collapse_converges_at_first_order(method):
    """Edge collapse of a uniform sheet: a P1 field has to spread the jump over one cell of size delta,
    giving (2 kbar + tf delta / 2) / (pbar + f delta / 2) = lambda + O(delta): rate 1."""
    p = make_problem(basal=0.5)  # sliding 1.37 > edge collapse 0.868
    exact = exact_1d(p)
    lw = ShallowLaw.from_problem(p)
    assert exact == pytest.approx(lw.edge_collapse_factor(1.0), rel=1e-12)
    errs = []
    for n in (40, 80, 160, 320):
        mesh = structured_interval(10.0, n)
        f = safety_factor(p, method, mesh=mesh).safety_factor
        assert f >= exact * (1 - 1e-9)
        errs.append(f - exact)
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - 1.0) < 0.1), rates
    if method == "p1":
        d = 10.0 / 320
        k, pb = lw.shallow_yield_limit(1.0), lw.depth_integrated_pressure(1.0)
        predicted = (2 * k + lw.basal_friction_threshold(1.0) * d / 2) / (pb + lw.driving_force(1.0) * d / 2)
        assert exact + errs[-1] == pytest.approx(predicted, rel=1e-6)
    else:
        # the continuous field is a discontinuous one with zero jumps: never above p1
        p1 = safety_factor(p, "p1", mesh=structured_interval(10.0, 320)).safety_factor
        assert exact + errs[-1] <= p1 * (1 + 1e-7)


@pytest.mark.parametrize("law,mu,k0", [("bingham", 0.0, 500.0), ("drucker-prager", 0.3, 500.0)])
@pytest.mark.parametrize("walls", [(), (Wall((8.5, 0.0), (8.5, 0.0)),)])
def test_dome_p1_converges_to_interval_formula_from_above(law, mu, k0, walls):
    p = make_problem(thickness=DOME, yield_stress=k0, mu=mu, law=law, basal=0.3, walls=walls)
    exact = exact_1d(p)
    errs = []
    for n in (20, 40, 80, 160, 320):
        mesh = structured_interval(10.0, n)
        if walls:
            from onset.mesh import build_mesh

            mesh = build_mesh(p.domain.__class__("interval", 10.0 / n, length=10.0), walls)
        f = safety_factor(p, "p1", mesh=mesh).safety_factor
        assert f >= exact * (1 - 1e-8), (n, f, exact)
        errs.append((f - exact) / exact)
    # a block ending at a wall needs a one-cell ramp in P1: first order; a free block: faster
    assert errs[-1] < (3e-3 if walls else 2e-4)
    # overall at least first order from the coarsest to the finest mesh (16x finer)
    assert errs[-1] < errs[0] / 16


def test_discontinuous_slips_at_an_interior_wall_exactly():
    """With a wall at 8.5 the critical block is [8.5, 10]: discontinuous P1 can jump at the wall node,
    paying 2 kbar and receiving pbar there, exactly as the interval formula does."""
    from onset import Domain
    from onset.mesh import build_mesh

    walls = (Wall((8.5, 0.0), (8.5, 0.0)),)
    p = make_problem(thickness=DOME, yield_stress=500.0, basal=0.3, walls=walls)
    exact = safety_factor(p, "sheet")
    assert exact.details["interval"][0] == pytest.approx(8.5)
    for n in (20, 80):
        mesh = build_mesh(Domain("interval", 10.0 / n, length=10.0), walls)
        f = safety_factor(p, "p1-discontinuous", mesh=mesh).safety_factor
        assert f == pytest.approx(exact.safety_factor, rel=1e-6)
        assert f >= exact.safety_factor * (1 - 1e-8)


def test_1d_sliding_is_exact():
    p = make_problem(basal=0.3, yield_stress=20000.0)
    f = safety_factor(p, "p1", mesh=structured_interval(10.0, 50)).safety_factor
    assert f == pytest.approx(0.3 / math.tan(math.radians(20.0)), rel=1e-7)


def stress_free_lower_bound(p, h_values):
    """Static field S = N' - lambda pbar I = 0, tau = -lambda f: admissible when
    lambda pbar / sqrt(3) <= kbar (since ||A^{-1}(I)/1||_s = 1/sqrt(3)) and lambda |f| <= tf, everywhere:
    lambda_c >= min(mu_f / tan(theta), sqrt(3) min_x kbar / pbar)."""
    lw = ShallowLaw.from_problem(p)
    h = h_values[h_values > 0]
    bound = np.min(math.sqrt(3) * lw.shallow_yield_limit(h) / lw.depth_integrated_pressure(h))
    return min(lw.sliding_factor(), bound)


@pytest.mark.parametrize("basal,k0", [(0.5, 2000.0), (0.3, 4000.0), (0.8, 1000.0)])
def test_2d_uniform_between_proved_bounds(basal, k0):
    """sqrt(3)-bound <= lambda_c <= P1 2D <= P1 1D on the same x grid (a sheet flow is a 2D P1 field)."""
    p2 = make_problem("rectangle", basal=basal, yield_stress=k0, mesh_size=0.5)
    p1 = make_problem("interval", basal=basal, yield_stress=k0)
    f2 = safety_factor(p2, "p1").safety_factor
    f1 = safety_factor(p1, "p1", mesh=structured_interval(10.0, 20)).safety_factor
    lower = stress_free_lower_bound(p2, np.array([1.0]))
    assert lower <= f2 <= f1 * (1 + 1e-7)


def test_2d_nested_refinement_does_not_increase():
    p = make_problem("rectangle", basal=0.5, mesh_size=1.0)
    mesh = structured_rectangle(10.0, 5.0, 1.0)
    prev = math.inf
    for _ in range(3):
        f = safety_factor(p, "p1", mesh=mesh).safety_factor
        assert f <= prev * (1 + 1e-7)
        prev = f
        mesh = mesh.refined()


def test_discontinuous_not_above_continuous_on_same_mesh():
    """The continuous P1 space lies inside the discontinuous one (zero jumps): lower or equal factor."""
    p = make_problem(
        "rectangle",
        thickness=Thickness("dome", center=(5.0, 2.5), radius=3.0, height=1.0),
        basal=0.3,
        yield_stress=400.0,
        mesh_size=0.5,
    )
    fc = safety_factor(p, "p1").safety_factor
    fd = safety_factor(p, "p1-discontinuous").safety_factor
    assert fd <= fc * (1 + 1e-7)
    assert fd >= stress_free_lower_bound(p, np.linspace(1e-3, 1.0, 1000))


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
def test_units_do_not_matter(method):
    base = make_problem("rectangle", basal=0.4, yield_stress=1500.0, mesh_size=1.0)
    ref = safety_factor(base, method).safety_factor
    # forces: rho x 3, g x 0.5, kappa0 x 1.5 (all stresses scale by 1.5)
    forces = make_problem(
        "rectangle", basal=0.4, yield_stress=1500.0 * 1.5, mesh_size=1.0, density=3000.0, gravity=9.81 * 0.5
    )
    # lengths x 7 (kappa0 x 7 keeps kappa0 / (rho g h) fixed)
    lengths = make_problem(
        "rectangle",
        basal=0.4,
        yield_stress=1500.0 * 7,
        mesh_size=7.0,
        length=70.0,
        width=35.0,
        thickness=Thickness("uniform", value=7.0),
    )
    assert safety_factor(forces, method).safety_factor == pytest.approx(ref, rel=1e-6)
    assert safety_factor(lengths, method).safety_factor == pytest.approx(ref, rel=1e-6)


def test_resistances_and_walls_only_raise_the_factor():
    th = Thickness("dome", center=(5.0, 2.5), radius=3.0, height=1.0)
    kw = dict(shape="rectangle", thickness=th, mesh_size=0.5, angle=25.0)
    ref = safety_factor(make_problem(basal=0.3, yield_stress=400.0, **kw), "p1").safety_factor
    stiffer = safety_factor(make_problem(basal=0.3, yield_stress=600.0, **kw), "p1").safety_factor
    rougher = safety_factor(make_problem(basal=0.4, yield_stress=400.0, **kw), "p1").safety_factor
    walled = safety_factor(
        make_problem(basal=0.3, yield_stress=400.0, walls=(Wall((7.0, 1.0), (7.0, 4.0)),), **kw), "p1"
    ).safety_factor
    assert stiffer > ref and rougher > ref and walled > ref


def test_scaling_the_resistances_scales_the_factor():
    """lambda_c is also the factor by which kappa0, mu and mu_f can be divided (docs/model.md, section 3)."""
    th = Thickness("dome", center=(5.0, 2.5), radius=3.0, height=1.0)
    kw = dict(shape="rectangle", thickness=th, mesh_size=0.5, angle=25.0)
    ref = safety_factor(make_problem(basal=0.3, yield_stress=400.0, mu=0.2, **kw), "p1").safety_factor
    half = safety_factor(make_problem(basal=0.15, yield_stress=200.0, mu=0.1, **kw), "p1").safety_factor
    assert half == pytest.approx(ref / 2, rel=1e-6)


def test_no_load_is_infinite_not_an_error():
    """Level ground, uniform layer, every side a wall: int pbar div v = pbar int_boundary v.n = 0."""
    walls = (Wall((0, 0), (4, 0)), Wall((4, 0), (4, 2)), Wall((4, 2), (0, 2)), Wall((0, 2), (0, 0)))
    p = make_problem("rectangle", angle=0.0, length=4.0, width=2.0, mesh_size=0.5, walls=walls)
    res = safety_factor(p, "p1")
    assert res.no_load and math.isinf(res.safety_factor) and not res.flows


def test_thin_edges_second_solver_agrees():
    """A dome tapering to h = 0 is badly scaled; SCS (an independent first-order solver) must agree.

    SCS runs without Anderson acceleration (acceleration_lookback = 0): plain Douglas-Rachford
    splitting converges on every release, where the accelerated default stalled on SCS 3.3.2."""
    import cvxpy as cp

    p = make_problem(
        "rectangle",
        thickness=Thickness("dome", center=(5.0, 2.5), radius=2.5, height=0.5),
        basal=0.2,
        yield_stress=100.0,
        mesh_size=0.5,
        angle=15.0,
    )
    a = safety_factor(p, "p1").safety_factor
    scs = safety_factor(
        p,
        "p1",
        solver_settings={
            "solver": cp.SCS,
            "eps_abs": 1e-9,
            "eps_rel": 1e-9,
            "acceleration_lookback": 0,
            "max_iters": 200000,
        },
    )
    assert scs.status.converged, scs.status.describe()
    b = scs.safety_factor
    assert a == pytest.approx(b, rel=2e-4)
    assert a <= b * (1 + 1e-6)  # the interior point optimum is not beaten by SCS


def test_dry_rim_factor_does_not_depend_on_the_solver_settings():
    """A cohesionless sheet thinning linearly to a dry end (h = 1 - (2x/l - 1)^2) on 1600 cells: the
    optimum moves the rim node like a zero-length block, its integrals vanish like dx^2, and the
    unscaled program gave 1.07349 / 1.07346 / 1.07602 with default settings / tight tolerances / no
    equilibration, each with a reported gap below 1e-5. With the dofs scaled (``dof_scaling``) the
    answers agree to 1e-7, and the error against the exact sheet value falls at rate 1 (1600 -> 6400)."""
    p = make_problem(
        length=10.0,
        mu=0.4,
        yield_stress=0.0,
        basal=0.5,
        thickness=Thickness("expression", expression="1 - (2*x/10 - 1)**2"),
    )
    exact = safety_factor(p, "sheet").safety_factor
    mesh = structured_interval(10.0, 1600)
    values = [
        safety_factor(p, "p1", mesh=mesh, solver_settings=s).safety_factor
        for s in ({}, {"tol_gap_rel": 1e-12, "tol_gap_abs": 1e-12, "tol_feas": 1e-12}, {"equilibrate_enable": False})
    ]
    values.append(safety_factor(p, "p1-discontinuous", mesh=mesh).safety_factor)
    assert max(values) - min(values) <= 1e-7 * exact
    fine = safety_factor(p, "p1", mesh=structured_interval(10.0, 6400)).safety_factor
    assert (values[0] - exact) / (fine - exact) == pytest.approx(4.0, rel=0.01)
