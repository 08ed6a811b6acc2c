"""Dam breaks against their exact solutions (docs/model.md, section 5; docs/dynamics_scheme.md):
Ritter on a flat frictionless bed and Mangeney et al. (2000) on a 30-degree plane with Coulomb
friction, h0 = 1 m behind a dam, dry ahead, no yield stress, no viscosity. Observed convergence
rates of the L1 errors of h and u and of the positions of the rear (h = 0.99 h0) and of the front
(h = 1e-3 h0) at t = 1 s, first order on 0.2 / 0.1 / 0.05 m and second order on 0.2 / 0.1 m (the
finer meshes and t = 2 s: benchmarks/dynamics_accuracy.py, and the slow test below)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import velocity_solvers, with_solver

from dynamics.exact import dam_break, dam_break_errors, dam_break_problem, level_position
from dynamics.simulate import simulate

CASES = {"ritter": (0.0, 0.0), "mangeney": (30.0, 0.3)}


def _errors(case, mesh_sizes, order, t_end=1.0, solver="alg2"):
    angle, friction = CASES[case]
    out = []
    for dx in mesh_sizes:
        res = simulate(with_solver(dam_break_problem(dx, angle, friction, t_end, order), solver), final_factor=False)
        s = res.summary
        assert abs(s["mass_balance_error"]) <= 1e-12 * s["mass_initial"] and s["min_thickness"] >= 0.0
        out.append(dam_break_errors(res))
    return out


def _rate(errors, key, ratio=2.0):
    return [math.log(abs(a[key] / b[key])) / math.log(ratio) for a, b in zip(errors[:-1], errors[1:])]


def test_exact_solution_is_the_fan_in_the_accelerated_frame():
    """The closed form solves the equations: mass and momentum balances of the fan by finite
    differences, h continuous at the rear, zero at the front, u = m t behind the fan."""
    g, m, t = 8.5, 2.3, 0.7
    x = np.linspace(5.0, 30.0, 20001)
    dt = 1e-6
    h0, u0 = dam_break(x, t, 1.0, 12.0, g, m)
    h1, u1 = dam_break(x, t + dt, 1.0, 12.0, g, m)
    fan = (h0 > 1e-3) & (h0 < 0.999) & (h1 > 1e-3) & (h1 < 0.999)
    dx = x[1] - x[0]
    ht = (h1 - h0) / dt
    qx = np.gradient(h0 * u0, dx)
    ut = (u1 - u0) / dt
    ux = np.gradient(u0, dx)
    hx = np.gradient(h0, dx)
    inner = fan & np.roll(fan, 1) & np.roll(fan, -1)
    assert np.max(np.abs(ht + qx)[inner]) < 1e-4
    assert np.max(np.abs(ut + u0 * ux + g * hx - m)[inner]) < 1e-4
    c0 = math.sqrt(g)
    assert level_position(x, h0, 0.5, "front") == pytest.approx(
        12.0 + 0.5 * m * t * t + t * (2 * c0 - 3 * math.sqrt(0.5 * g)), abs=2 * dx
    )
    behind = x < 12.0 + 0.5 * m * t * t - c0 * t
    assert np.all(u0[behind] == pytest.approx(m * t))


@pytest.mark.parametrize("solver", velocity_solvers(slow_interior_point=True))
@pytest.mark.parametrize("case", sorted(CASES))
def test_first_order_converges(case, solver):
    """Measured (docs/dynamics_scheme.md): rates h 0.57-0.67, u 0.61-0.82, rear 0.64-0.86; the
    front at the 1e-3 level stays within a metre (first-order smearing of the thin tip; the
    standard HLL scheme on the same meshes does the same)."""
    e = _errors(case, (0.2, 0.1, 0.05), 1, solver=solver)
    assert min(_rate(e, "h_l1")) > 0.5
    assert min(_rate(e, "u_l1")) > 0.55
    assert min(_rate(e, "rear")) > 0.55
    assert e[-1]["h_l1"] < 0.085 and e[-1]["u_l1"] < 1.5
    assert all(abs(x["front"]) < 1.0 for x in e)


@pytest.mark.parametrize("solver", velocity_solvers(slow_interior_point=True))
@pytest.mark.parametrize("case", sorted(CASES))
def test_second_order_converges_fronts_included(case, solver):
    """Order 2 (limited reconstruction + Heun): rate >= 0.9 for h, the front converging (rate
    measured 0.5-0.85 on these meshes, about 1 further down), errors 2 to 3 times below first order."""
    e = _errors(case, (0.2, 0.1), 2, solver=solver)
    assert _rate(e, "h_l1")[0] > 0.9
    assert _rate(e, "u_l1")[0] > 1.0
    assert _rate(e, "front")[0] > 0.4 and _rate(e, "rear")[0] > 0.6
    assert e[-1]["h_l1"] < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_second_order_front_converges_at_rate_one_at_t2(case):
    """t = 2 s, 0.1 / 0.05 / 0.025 m (the meshes of the issue's measurement)."""
    e = _errors(case, (0.1, 0.05, 0.025), 2, t_end=2.0)
    assert min(_rate(e, "h_l1")) > 0.85
    assert _rate(e, "front")[-1] > 0.9
    assert abs(e[-1]["front"]) < 0.2
