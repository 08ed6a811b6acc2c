"""Inflow edges (a reservoir feeding the slope): prescribed velocity on the inflow nodes (a
Dirichlet condition of the ALG2 v-step), exact mass balance, exact integral of the time
series, and the uniform stream that is an exact steady solution."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import make_problem

from dynamics.fv import critical_thickness, fv_geometry, inflow_volumes, inflow_wave_speed
from dynamics.simulate import initial_state, setup_flow, simulate
from onset.mesh import build_mesh
from onset.model import Inflow, parse_problem

ANGLE = 20.0
RHO = 1000.0
G_NORMAL = 9.81 * math.cos(math.radians(ANGLE))


def _channel(
    feed,
    friction,
    yield_stress=200.0,
    thickness=None,
    length=5.0,
    t_end=1.5,
    output_interval=0.5,
    tolerance=1e-6,
    **dyn,
):
    """A 1D channel [0, length] on a 20-degree slope, fed at x = 0, open at x = length."""
    return parse_problem(
        {
            "slope": {"angle": ANGLE},
            "material": {"law": "bingham", "density": RHO, "yield_stress": yield_stress, "viscosity": 10.0},
            "base": {"friction": friction},
            "domain": {"shape": "interval", "length": length, "mesh_size": 0.1},
            "thickness": thickness or {"kind": "expression", "expression": "0.2 * heaviside(3 - x)"},
            "dynamics": {
                "t_end": t_end,
                "output_interval": output_interval,
                "alg2": {"tolerance": tolerance, "max_iterations": 20000},
                **dyn,
            },
            "inflow": [{"segment": [[0.0, 0.0], [0.0, 0.0]], **feed}],
        }
    )


def _run(pb):
    setup = setup_flow(pb)
    steps = []
    res = simulate(
        pb,
        setup=setup,
        final_factor=False,
        on_step=lambda st, status: steps.append((st.t, st.last_dt, st.u[:, 0].copy(), st.h.copy())),
    )
    return setup, res, steps


@pytest.mark.parametrize("friction, slides", [(0.8, False), (0.2, True)])
def test_constant_feed_prescribes_the_velocity_and_balances_mass(friction, slides):
    """h_in = 0.25 m entering at u_in = 0.8 m/s into a sheet that decelerates (mu_f = 0.8 >
    tan 20 deg, held) or slides out of the open end (mu_f = 0.2): u = u_in on the inflow node on
    every step (exactly: it is eliminated from the v-step), inflow = h_in u_in t_end, and
    mass_final = mass_initial + inflow - outflow to round-off; h >= 0."""
    h_in, u_in = 0.25, 0.8
    pb = _channel({"thickness": h_in, "velocity": [u_in, 0.0]}, friction, initial_velocity=[1.0, 0.0])
    setup, res, steps = _run(pb)
    s = res.summary
    inlet = int(np.argmin(setup.mesh.p[0]))
    assert all(u[inlet] == u_in for _, _, u, _ in steps)
    assert min(h.min() for *_, h in steps) >= 0.0
    assert s["mass_inflow"] == pytest.approx(RHO * h_in * u_in * 1.5, rel=1e-12)
    total = s["mass_initial"] + s["mass_inflow"]
    assert abs(s["mass_balance_error"]) <= 1e-13 * total
    if slides:
        assert s["mass_outflow"] > 0.1 * s["mass_initial"]
    else:
        assert s["mass_outflow"] == 0.0
        # the sheet away from the inlet has stopped (friction > tan theta, started at 1 m/s) ...
        far = setup.mesh.p[0] > 1.5
        u_end, h_end = steps[-1][2], steps[-1][3]
        assert np.max(np.abs(u_end[far])) < 0.01
        # ... while the fed fluid piles up at the inlet (a bore thicker than h_in) and pushes
        # the layer next to it
        second = int(np.argsort(setup.mesh.p[0])[1])
        first = int(np.argmin(setup.mesh.p[0][setup.mesh.t].mean(axis=0)))
        assert u_end[second] > 0.1 and h_end[first] > 2 * h_in


@pytest.mark.parametrize("feed", ["thickness-velocity", "discharge"])
def test_uniform_stream_is_an_exact_steady_state(feed):
    """mu_f = tan(theta): gravity and friction balance on every node (G_i = F_i), so a uniform
    plug h_in, u_in is stationary for the inertia, friction and yield terms; the pressure push
    pbar = rho g cos h^2/2 at the open end is held by the yield stress iff
    edge_collapse_factor = 4 kappa0/(rho g cos h) >= 1 (kappa0 = 2000 Pa: 4.3). With
    u = u_in prescribed at x = 0 (or u = q/h_ref, h_ref = h_T = h_in >= h_c for a discharge
    q = h_in u_in) the uniform stream is the exact discrete solution: h and u stay uniform
    (to the ALG2 tolerance) and the outflow equals the inflow q t_end."""
    h_in, u_in, t_end = 0.2, 1.0, 1.0
    assert critical_thickness(h_in * u_in, G_NORMAL) < h_in  # subcritical: h_ref = h_T
    spec = {"thickness": h_in, "velocity": [u_in, 0.0]} if feed == "thickness-velocity" else {"discharge": h_in * u_in}
    pb = _channel(
        spec,
        math.tan(math.radians(ANGLE)),
        yield_stress=2000.0,
        thickness={"kind": "uniform", "value": h_in},
        t_end=t_end,
        tolerance=1e-8,
        initial_velocity=[u_in, 0.0],
    )
    setup, res, steps = _run(pb)
    s = res.summary
    assert 4 * 2000.0 / (RHO * G_NORMAL * h_in) > 1.0
    assert max(np.abs(u - u_in).max() for _, _, u, _ in steps) <= 1e-6 * u_in
    assert max(np.abs(h - h_in).max() for *_, h in steps) <= 1e-8 * h_in
    q = h_in * u_in
    assert s["mass_inflow"] == pytest.approx(RHO * q * t_end, rel=1e-12)
    assert s["mass_outflow"] == pytest.approx(RHO * q * t_end, rel=1e-7)
    assert abs(s["mass_balance_error"]) <= 1e-13 * s["mass_initial"]


# piecewise-linear feeds that rise and stop, with breakpoints off the output times (0.4 s):
# discharge 0 -> 0.3 m2/s over 0.5 s, held to 1.0 s, down to 0 at 1.2 s:
#   int q = 0.3 * 0.5/2 + 0.3 * 0.5 + 0.3 * 0.2/2 = 0.255 m2
# thickness 0.1 -> 0.2 m over 1 s at 1 m/s, then the velocity falls from 1 to -1 m/s over [1, 2]
# (the inflow stops at 1.5 s, when u_in . n changes sign):
#   int h max(0, u) = int_0^1 (0.1 + 0.1 t) dt + int_1^1.5 0.2 (1 - 2 (t - 1)) dt = 0.15 + 0.05
SERIES = [
    ({"discharge": [0.0, 0.3, 0.3, 0.0], "times": [0.0, 0.5, 1.0, 1.2]}, 0.255, 1.2),
    (
        {"thickness": [0.1, 0.2, 0.2], "velocity": [[1.0, 0.0], [1.0, 0.0], [-1.0, 0.0]], "times": [0.0, 1.0, 2.0]},
        0.2,
        1.5,
    ),
]


@pytest.mark.parametrize("feed, volume, t_stop", SERIES)
def test_time_series_inflow_integral_is_exact_and_nodes_are_freed(feed, volume, t_stop):
    """The total inflow equals rho int q(t) |e| dt exactly (to round-off) for piecewise-linear
    series whose breakpoints fall inside steps; while the inflow is on, the inlet node carries
    the prescribed velocity at mid-step; once it has stopped the node is free again (the
    sliding layer moves it downslope, where a prescribed q = 0 would have held it at 0)."""
    pb = _channel(feed, 0.2, t_end=2.0, output_interval=0.4)
    setup, res, steps = _run(pb)
    s = res.summary
    assert s["mass_inflow"] == pytest.approx(RHO * volume, rel=1e-12)
    assert abs(s["mass_balance_error"]) <= 1e-13 * (s["mass_initial"] + s["mass_inflow"])
    inlet = int(np.argmin(setup.mesh.p[0]))
    f = pb.inflow[0]
    previous_h = initial_state(setup).h
    checked = 0
    for t, dt, u, h in steps:
        t_mid = t - 0.5 * dt
        if t <= t_stop - 1e-9 and t - dt >= 1e-12:
            if f.discharge is not None:
                q = float(np.interp(t_mid, f.times, f.discharge))
                first = int(np.argmin(setup.mesh.p[0][setup.mesh.t].mean(axis=0)))
                expected = q / max(previous_h[first], critical_thickness(q, G_NORMAL))
            else:
                expected = float(np.interp(t_mid, f.times, [v[0] for v in f.velocity]))
            assert u[inlet] == pytest.approx(expected, rel=1e-12, abs=1e-15)
            checked += 1
        previous_h = h
    assert checked > 20
    after = [u[inlet] for t, dt, u, _ in steps if t - dt > t_stop + 1e-9]
    assert len(after) > 5 and max(after) > 0.05


def test_inflow_volumes_are_additive_over_any_partition():
    """inflow_volumes over a random partition of [0, 2.3] sums to the closed form (independent
    of where the cuts fall relative to the breakpoints and the sign change of u_in . n)."""
    pb = make_problem(length=5.0, mesh_size=0.5)
    feed, volume, _ = SERIES[1]
    f = Inflow(
        segment=((0.0, 0.0), (0.0, 0.0)),
        thickness=tuple(feed["thickness"]),
        velocity=tuple(tuple(v) for v in feed["velocity"]),
        times=tuple(feed["times"]),
    )
    geom = fv_geometry(build_mesh(pb.domain, ()), (), (f,))
    cuts = np.sort(np.concatenate([[0.0, 2.3], np.random.default_rng(3).uniform(0, 2.3, 17)]))
    total = sum(inflow_volumes(geom, (f,), a, b).sum() for a, b in zip(cuts[:-1], cuts[1:]))
    assert total == pytest.approx(volume, rel=1e-13)
    assert inflow_volumes(geom, (f,), 0.0, 2.3).sum() == pytest.approx(volume, rel=1e-13)
    assert inflow_volumes(geom, (f,), 1.6, 2.3).sum() == 0.0


def test_alg2_dirichlet_lift_matches_the_direct_constrained_solve():
    """No yield stress and no friction: the v-step is the quadratic problem
    min |v - u*|_M^2/(2 dt) + sum_T 2 eta h_T |T| |e_T|^2 - l.v with v = v_D on the inlet node,
    i.e. A_FF v_F = (M u*/dt + l)_F - A_FD v_D, A = M/dt + S^T diag(4 eta a) S (a direct sparse
    solve, no penalty). ALG2 with the lifted Dirichlet condition converges to the same v."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from dynamics.alg2 import Alg2Solver
    from dynamics.simulate import step_on

    pb = make_problem(length=4.0, mesh_size=0.1, basal=0.0, yield_stress=0.0, viscosity=20.0, thickness=None)
    setup = setup_flow(pb)
    ops, law = setup.ops, setup.law
    h = np.full(ops.n_cells, 0.3)
    dt, v_in = 0.01, 2.0
    x = setup.mesh.p[0]
    inlet = int(np.argmin(x))
    prescribed = np.zeros(ops.n_nodes, dtype=bool)
    prescribed[inlet] = True
    u_star = (0.5 + 0.1 * np.sin(x))[:, None]
    u_D = np.zeros((ops.n_nodes, 1))
    u_D[inlet] = v_in
    step = step_on(setup, h, dt, u_star, prescribed=prescribed, prescribed_velocity=u_D)
    res = Alg2Solver(1e-10, 20000).solve(step)
    assert res.velocity[inlet, 0] == v_in
    # the direct solve on all nodes (none is a wall, all are wet)
    a = h * ops.area
    A = (sp.diags(step.mass / dt) + ops.strain.T @ sp.diags(4.0 * law.viscosity * a) @ ops.strain).tocsr()
    rhs = step.mass / dt * u_star[:, 0] + step.load
    free = np.flatnonzero(~prescribed)
    v = np.zeros(ops.n_nodes)
    v[inlet] = v_in
    v[free] = spla.spsolve(A[free][:, free].tocsc(), rhs[free] - A[free][:, [inlet]] @ [v_in])
    assert np.max(np.abs(res.velocity[:, 0] - v)) <= 1e-8 * np.max(np.abs(v))
    second = int(np.argsort(x)[1])
    assert v[second] - u_star[second, 0] > 0.1  # the inlet drags its neighbour


def test_inflow_wave_speed_is_an_upper_bound_between_breakpoints():
    """h_in rising while |u_in| falls: |u_in| + sqrt(g' h_in) peaks between the breakpoints
    (2.46 m/s at t = 0.25 s against 2 and 1.92 m/s at the ends); the CFL speed bounds it."""
    pb = make_problem(length=5.0, mesh_size=0.5)
    f = Inflow(
        segment=((0.0, 0.0), (0.0, 0.0)), thickness=(0.0, 0.4), velocity=((2.0, 0.0), (0.0, 0.0)), times=(0.0, 1.0)
    )
    geom = fv_geometry(build_mesh(pb.domain, ()), (), (f,))
    fed = geom.c0[geom.inflow == 0]
    for t0 in (0.0, 0.1, 0.5):
        s = np.linspace(t0, 2.0, 2001)
        u = np.abs(np.interp(s, f.times, [v[0] for v in f.velocity]))
        actual = np.max(u + np.sqrt(G_NORMAL * np.interp(s, f.times, f.thickness)))
        bound = inflow_wave_speed(geom, (f,), t0, G_NORMAL, len(geom.area))
        assert np.all(bound[fed] >= actual) and np.all(np.delete(bound, fed) == 0.0)


def test_feeding_that_starts_later_onto_dry_ground():
    """Dry slope, discharge 0 until 0.3 s then rising to 0.2 m2/s at 0.6 s: the steps before the
    feeding have no unknown (no wet node) and are not an arrest; the run goes on to t_end and
    takes in exactly int q = 0.2 * 0.3 / 2 + 0.2 * 0.4 = 0.11 m2."""
    pb = _channel(
        {"discharge": [0.0, 0.0, 0.2], "times": [0.0, 0.3, 0.6]},
        0.2,
        yield_stress=50.0,
        thickness={"kind": "uniform", "value": 0.0},
        length=3.0,
        t_end=1.0,
        tolerance=1e-5,
    )
    setup, res, steps = _run(pb)
    s = res.summary
    assert s["arrest_time"] is None and s["t_final"] == pytest.approx(1.0)
    assert all(np.all(h == 0.0) for t, _, _, h in steps if t <= 0.3)
    assert s["mass_inflow"] == pytest.approx(RHO * 0.11, rel=1e-12)
    assert abs(s["mass_balance_error"]) <= 1e-13 * s["mass_inflow"]
    assert s["runout"] > 0.3
