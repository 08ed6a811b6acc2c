"""The references for the flow on a bed (docs/bed.md, "Flow on a bed: reference solutions"):
Thacker's solutions solve the classical shallow-water equations in the paraboloidal bowl; the
point-mass run-out by its energy equation equals the time integration and, without the
centripetal term, the energy line; the Lagrangian thalweg reference (dynamics.thalweg_reference)
against exact solutions: the centre of mass on a plane, Mangeney's fan, point masses on a circular
bowl (second order in time), a short block on the bowl against the point mass, exact Coulomb
arrest, and Thacker's oscillation in a parabolic channel, from which the model departs at the
relative order (slope)^2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynamics.exact import (
    bowl_frequency,
    dam_break,
    point_mass_path,
    point_mass_runout,
    point_mass_stop,
    thacker_channel,
    thacker_model_variables,
    thacker_planar,
    thacker_radial,
)
from dynamics.thalweg_profile import bowl_profile, parabola_profile, plane_profile, runout_profile
from dynamics.thalweg_reference import ThalwegFlow, ThalwegState, held, release, run, step

G = 9.81


def _rate(errors):
    return [math.log2(abs(a / b)) for a, b in zip(errors[:-1], errors[1:])]


def _shallow_water_residuals(solution, R, t, dt=1e-6, n=801, half=3.0):
    """max |H_t + div(H u)| and max |u_t + u . grad u + g grad(H + b)| (central differences) at
    points wet in a neighbourhood, for a solution (x, y, t) -> (H, u1, u2) in the bowl."""
    x, y = np.meshgrid(np.linspace(-half, half, n), np.linspace(-half, half, n), indexing="ij")
    d = x[1, 0] - x[0, 0]
    H, u, v = solution(x, y, t)
    H1, u1, v1 = solution(x, y, t + dt)
    H0, u0, v0 = solution(x, y, t - dt)
    gx = lambda f: np.gradient(f, d, axis=0)  # noqa: E731
    gy = lambda f: np.gradient(f, d, axis=1)  # noqa: E731
    wet = H > 1e-3 * H.max()
    for _ in range(3):  # keep away from the shoreline, where differences straddle the dry side
        wet = wet & np.roll(wet, 1, 0) & np.roll(wet, -1, 0) & np.roll(wet, 1, 1) & np.roll(wet, -1, 1)
    eta = H + (x * x + y * y) / (2.0 * R)
    mass = (H1 - H0) / (2 * dt) + gx(H * u) + gy(H * v)
    mom1 = (u1 - u0) / (2 * dt) + u * gx(u) + v * gy(u) + G * gx(eta)
    mom2 = (v1 - v0) / (2 * dt) + u * gx(v) + v * gy(v) + G * gy(eta)
    return float(np.abs(mass[wet]).max()), float(max(np.abs(mom1[wet]).max(), np.abs(mom2[wet]).max())), H


@pytest.mark.parametrize("t", [0.3, 1.7])
def test_thacker_planar_solves_the_shallow_water_equations(t):
    """The rotating lens (X0 = 0.6, Y0 = 0.4 m) in the bowl R = 5 m: residuals of the mass and
    momentum balances by central differences at the level of their truncation (against terms of
    size g |grad eta| ~ 1 m/s2), the volume 2 pi R h_c^2 / 2 conserved."""
    R, hc = 5.0, 0.3
    sol = lambda x, y, t: thacker_planar(x, y, t, R, hc, (0.6, 0.4), G)  # noqa: E731
    mass, mom, H = _shallow_water_residuals(sol, R, t)
    assert mass < 1e-5 and mom < 1e-5
    d = 6.0 / 800
    assert np.sum(H) * d * d == pytest.approx(math.pi * R * hc * hc, rel=1e-4)


@pytest.mark.parametrize("t", [0.4, 1.1])
def test_thacker_radial_solves_the_shallow_water_equations(t):
    """The breathing lens (q0 R = 0.6: not the lake at rest) solves the balances; its period is
    pi / omega; with q0 = 1 / R it is the lake at rest (H constant, u = 0)."""
    R, h0, q0 = 5.0, 0.3, 0.12
    sol = lambda x, y, t: thacker_radial(x, y, t, R, h0, q0, G)  # noqa: E731
    mass, mom, H = _shallow_water_residuals(sol, R, t)
    assert mass < 1e-5 and mom < 1e-5
    d = 6.0 / 800
    assert np.sum(H) * d * d == pytest.approx(math.pi * h0 * h0 / q0, rel=1e-4)  # volume pi h0^2 / q0
    period = math.pi / bowl_frequency(R, G)
    x = np.linspace(-3, 3, 101)
    assert np.allclose(
        thacker_radial(x, 0 * x, period + t, R, h0, q0, G)[0], thacker_radial(x, 0 * x, t, R, h0, q0, G)[0]
    )
    H_rest, u_rest, _ = thacker_radial(x, 0 * x, t, R, h0, 1.0 / R, G)
    assert np.allclose(H_rest, np.maximum(h0 - x * x / (2 * R), 0.0), atol=1e-15) and not np.any(u_rest)


def test_thacker_in_model_variables():
    """h = H / J normal to the bed, J h = H the mass per projected area."""
    H = np.array([0.2, 0.1])
    h, J = thacker_model_variables(H, np.array([[0.0, 0.0], [0.3, 0.4]]))
    assert np.allclose(J, [1.0, math.sqrt(1.25)]) and np.allclose(h * J, H)


def test_point_mass_stops_on_the_energy_line_without_the_centripetal_term():
    """Released at rest at x0 on the run-out profile (35 deg, R = 10 m, mu_f = tan 22 deg), the
    point mass without the centripetal term stops at x0 + z(x0) / mu_f (on the flat zone); with
    it, earlier; the energy integration in x and the time integration with a stop event agree."""
    mu = math.tan(math.radians(22.0))
    p = runout_profile(35.0, 10.0)
    x0 = -20.0
    plain = point_mass_runout(p, x0, mu, G, curvature=False)
    assert plain == pytest.approx(x0 + float(p.z(x0)) / mu, abs=1e-8)
    bent = point_mass_runout(p, x0, mu, G)
    assert 0.0 < bent < plain - 1.0
    _, x_stop = point_mass_stop(p, x0, 1e-9, mu, G)
    assert x_stop == pytest.approx(bent, abs=1e-6)


def test_block_on_a_plane_centre_of_mass_and_fan():
    """A 20 m block 1 m thick sliding at 6 m/s down a 30 deg plane, mu_f = 0.3: everything moves
    downslope, so its centre of mass moves exactly as a point mass (to round-off) and its front
    is Mangeney's fan (dynamics.exact.dam_break in the frame of the initial speed). Cells graded
    towards the ends: observed rates of the tip position and of the L1 error of h over the front
    half: tip 0.26 / 0.13 / 0.067 m (rate 1.0), L1 h 0.0127 / 0.0049 / 0.0018 m2 (1.4) on 100 /
    200 / 400 cells at t = 1 s."""
    th, mu, U0, L, t = 30.0, 0.3, 6.0, 20.0, 1.0
    ct, st = math.cos(math.radians(th)), math.sin(math.radians(th))
    a, c0 = G * (st - mu * ct), math.sqrt(G * ct)
    prof = plane_profile(th)
    tip, l1 = [], []
    for n in (100, 200, 400):
        s0 = release(prof, lambda x: np.ones_like(x), 0.0, L * ct, n, speed=U0, cluster=1.0)
        r = run(ThalwegFlow(prof, mu), s0, t, until_arrest=False)
        s = r.state
        assert np.all(s.V > 0.0) and s.m.sum() == s0.m.sum()
        assert s.centre_of_mass(prof)[0] == pytest.approx((L / 2 + U0 * t + 0.5 * a * t * t) * ct, abs=1e-11)
        xm, h = s.thickness(prof)
        sm = xm / ct
        he, _ = dam_break(sm - U0 * t, t, 1.0, L, G * ct, a)
        front = sm - U0 * t > L / 2
        l1.append(float(np.sum((np.abs(h - he) * np.diff(s.x) / ct)[front])))
        tip.append(s.x[-1] / ct - (L + U0 * t + 2 * c0 * t + 0.5 * a * t * t))
    assert min(_rate(tip)) > 0.9 and min(_rate(l1)) > 1.2
    assert abs(tip[-1]) < 0.08 and l1[-1] < 0.0025


def test_point_masses_on_a_circular_bowl_second_order_in_time():
    """Without the pressure every node is a point mass; on the circular bowl (R = 10 m, mu_f =
    0.3) with the centripetal term, against the exact ODE: errors of x and V at t = 2 s fall
    fourfold when dt is halved (velocity Verlet, the second half kick implicit in kappa V^2).
    Measured: 1.4e-4, 3.6e-5, 8.9e-6 m at dt = 0.02, 0.01, 0.005 s."""
    prof = bowl_profile(10.0)
    x0, V0, mu, T = np.array([-6.0, -5.0, -4.0]), np.array([0.5, 1.0, 2.0]), 0.3, 2.0
    exact = [point_mass_path(prof, x0[k], V0[k], mu, G, [T]) for k in range(3)]
    errs = []
    for dt in (0.02, 0.01, 0.005):
        s = ThalwegState(0.0, x0.copy(), V0.copy(), np.ones(2))
        r = run(ThalwegFlow(prof, mu, pressure=False, max_step=dt), s, T, until_arrest=False)
        errs.append(max(max(abs(r.state.x[k] - e[0][0]), abs(r.state.V[k] - e[1][0])) for k, e in enumerate(exact)))
    assert all(3.6 < 2**q < 4.4 for q in _rate(errs)) and errs[-1] < 2e-5


def test_short_block_on_a_bowl_tends_to_the_point_mass():
    """A Coulomb block (parabolic cap, thickness / length = 1/50) on the circular bowl, started
    at 1 m/s: its centre of mass after 0.6 s against the point mass started at the block's centre:
    the difference falls as the block shortens (the slope and the centripetal force vary over
    the block's length)."""
    prof, mu, x0, T = bowl_profile(10.0), 0.3, -6.0, 0.6
    errs = []
    for ell in (2.0, 1.0, 0.5):
        cap = lambda x: (ell / 50) * np.maximum(1 - ((x - x0) / (ell / 2)) ** 2, 0)  # noqa: E731
        s0 = release(prof, cap, x0 - ell / 2, x0 + ell / 2, 30, speed=1.0)
        xc0 = s0.centre_of_mass(prof)[0]
        xe, _ = point_mass_path(prof, xc0, 1.0, mu, G, [T])
        r = run(ThalwegFlow(prof, mu, max_step=3e-3), s0, T, until_arrest=False)
        errs.append(abs(r.state.centre_of_mass(prof)[0] - xe[0]))
    assert errs[1] < errs[0] / 3 and errs[2] < errs[1] / 3 and errs[0] < 5e-3


def test_coulomb_arrest_is_exact():
    """A lens at rest on a 15 deg plane with mu_f = 0.5 (its surface slopes +-0.12 against the bed,
    within what friction holds: tan 15 deg - 0.5 < dh/ds < tan 15 deg + 0.5) stays exactly at rest
    (x and V unchanged to the bit over 300 steps, the friction doing no work); a lens launched
    uphill stops and then stays at rest."""
    prof, mu = plane_profile(15.0), 0.5
    s0 = release(prof, lambda x: 0.15 * np.maximum(1 - ((x - 2.5) / 2.5) ** 2, 0), 0.0, 5.0, 50)
    flow = ThalwegFlow(prof, mu)
    assert held(flow, s0)
    s = s0
    for _ in range(300):
        s, work = step(flow, s, 1e-3)
    assert np.array_equal(s.x, s0.x) and not np.any(s.V) and work[0] == 0.0
    up = release(prof, lambda x: 0.1 * np.maximum(1 - ((x - 2.5) / 2.5) ** 2, 0), 0.0, 5.0, 50, speed=-2.0)
    r = run(flow, up, 10.0)
    assert r.arrested and r.state.t < 1.0 and not np.any(r.state.V)
    before = r.state
    for _ in range(100):
        after, _ = step(flow, before, 1e-3)
        assert np.array_equal(after.x, before.x)
        before = after


def test_parabolic_channel_departs_from_thacker_at_the_order_slope_squared():
    """The model (h normal to the bed, pressure g cos(phi) h^2 / 2) in the parabolic channel
    z = x^2 / (2 R), released at rest as Thacker's lens (J h = H): over one period its centre of
    mass departs from X0 cos(omega t) by a relative 0.53 eps^2 (eps = X0 / (R / 2) the slope scale;
    measured 2.11e-2, 5.32e-3, 1.33e-3 at eps = 0.2, 0.1, 0.05, the same on 100 to 400 cells): the
    model is Thacker's to that order, and the discretisation's part is below it."""
    R = 10.0
    p = parabola_profile(R)
    w = bowl_frequency(R, G)
    T = 2 * math.pi / w
    dev = {}
    for eps, n in ((0.2, 60), (0.1, 60), (0.1, 120)):
        X0, hc = eps * R / 2, eps**2 * R / 8
        r0 = math.sqrt(2 * R * hc)
        H0 = lambda x: thacker_channel(x, 0.0, R, hc, X0, G)[0]  # noqa: E731
        s0 = release(p, lambda x: thacker_model_variables(H0(x), (x / R)[..., None])[0], X0 - r0, X0 + r0, n)
        r = run(ThalwegFlow(p, 0.0, max_step=T / 200), s0, T, until_arrest=False)
        dev[eps, n] = float(np.max(np.abs(r.centre - X0 * np.cos(w * r.times)))) / X0
        xm, h = r.state.thickness(p)
        He, _ = thacker_channel(xm, T, R, hc, X0, G)
        Jh = h * np.sqrt(1 + (xm / R) ** 2)
        assert np.sum(np.abs(Jh - He) * np.diff(r.state.x)) < 2 * dev[eps, n] * hc * r0
    assert 3.6 < dev[0.2, 60] / dev[0.1, 60] < 4.4
    assert dev[0.1, 60] == pytest.approx(dev[0.1, 120], rel=0.02)


def test_thacker_problem_starts_as_the_lens_in_the_model_variables():
    """The flow problem of Thacker's lens on the bowl (eps = 0.4, so that J - 1 reaches 8 % and a
    missing J would show): its initial thickness, read as J h per projected area, is Thacker's H
    to the second order of the mesh (the cells' means against the values at their centroids:
    L1 relative error falling about fourfold from 20 to 10 m), the centre of mass at X0, at rest."""
    from types import SimpleNamespace

    from dynamics.exact import thacker_errors, thacker_problem
    from dynamics.simulate import initial_state, setup_flow

    errs = []
    for dx in (20.0, 10.0):
        setup = setup_flow(thacker_problem(dx, slope=0.4))
        e = thacker_errors(SimpleNamespace(setup=setup, state=initial_state(setup)), slope=0.4)
        assert e["u_l1"] == 0.0 and abs(e["centre"]) < 1e-4
        errs.append(e["h_l1"])
    assert errs[0] / errs[1] > 3.0 and errs[1] < 2e-3


def _reference_channel(radius, slope, t_end, cells=400):
    """The thalweg reference of ``thacker_channel_problem``: the final state."""
    from dynamics.exact import thacker_lens

    p = parabola_profile(radius)
    X0, hc = thacker_lens(radius, slope)
    H0 = lambda x: thacker_channel(x, 0.0, radius, hc, X0, G)[0]  # noqa: E731
    s0 = release(p, lambda x: thacker_model_variables(H0(x), (x / radius)[..., None])[0], 0.0, 2 * X0, cells)
    return run(ThalwegFlow(p, 0.0, max_step=1e-3), s0, t_end, until_arrest=False).state, p


@pytest.mark.slow
@pytest.mark.parametrize("order", [1, 2])
def test_project_channel_converges_to_the_model_reference(order):
    """The project's 1D flow on the parabolic channel (R = 10 m, eps = 0.1, t = 1 s: a quarter
    period is 1.57 s) against the thalweg reference in the model's variables (400 cells) on 0.05 /
    0.025 / 0.0125 m. Measured: L1 error of J h relative to the volume 0.0745 / 0.0378 / 0.0200
    at order 1, 0.0200 / 0.0073 / 0.0034 at order 2; centre of mass 5.3e-3 / 2.5e-3 / 1.2e-3 m and
    1.4e-3 / 7.1e-4 / 3.6e-4 m. (Against Thacker's H instead, order 2 at 0.0125 m gives 0.0048: the
    model's own departure, 0.5 eps^2, shows.)"""
    from dynamics.exact import thacker_channel_problem, thacker_channel_shift
    from dynamics.simulate import simulate
    from onset.fem.bed import problem_facets

    R, eps, T = 10.0, 0.1, 1.0
    ref, p = _reference_channel(R, eps, T)
    xr, hr = ref.thickness(p)
    Jh_ref = hr * np.sqrt(1 + (xr / R) ** 2)
    com_ref = ref.centre_of_mass(p)[0]
    e_h, e_c = [], []
    for dx in (0.05, 0.025, 0.0125):
        res = simulate(thacker_channel_problem(dx, R, eps, T, order), final_factor=False)
        su, st = res.setup, res.state
        J = problem_facets(su.problem, su.mesh).area_factor
        xc = su.mesh.p[0][su.mesh.t].mean(axis=0) + thacker_channel_shift(R, eps)
        ref_at = np.interp(xc, xr, Jh_ref, left=0.0, right=0.0)
        e_h.append(float(np.sum(np.abs(J * st.h - ref_at) * su.ops.area) / np.sum(J * st.h * su.ops.area)))
        w = J * st.h * su.ops.area
        e_c.append(abs(float(w @ xc / w.sum()) - com_ref))
    assert min(_rate(e_h)) > (0.8 if order == 1 else 1.0)
    assert min(_rate(e_c)) > 0.8
    assert e_h[-1] < (0.025 if order == 1 else 0.005)
