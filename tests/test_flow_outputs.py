"""What a flow run reports: envelopes, the smooth front, the force on the walls during the flow,
the mass leaving the domain, the restart fingerprint and the resource guards."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
from conftest import make_problem

from dynamics.envelopes import Envelopes
from dynamics.fingerprint import check_restart, run_fingerprint
from dynamics.front import front_contour, front_geometry, front_thickness
from dynamics.guards import cfl_length, check_snapshots, check_steps, initial_time_step
from dynamics.recorder import FlowRecorder
from dynamics.simulate import initial_state, setup_flow, simulate, step_on
from dynamics.wall_force import momentum_balance, wall_frames
from onset import Thickness, Wall
from onset.fem import layer_integrals
from onset.fem.p1 import divergence_matrix, load_vector, nodal_sum
from onset.mesh import build_mesh
from onset.model import DynamicsSettings, MeshThickness, ProblemError, VelocitySettings


def _dyn(problem, tolerance=1e-6, **kw):
    return dc.replace(
        problem, dynamics=DynamicsSettings(velocity=VelocitySettings(tolerance=tolerance, max_iterations=50000), **kw)
    )


def _run_with_states(pb):
    """simulate with a recorder, keeping every state the observer saw."""
    setup = setup_flow(pb)
    st0 = initial_state(setup)
    rec = FlowRecorder(setup, st0)
    states = [st0]

    def on_step(st, status):
        rec.on_step(st, status)
        states.append(st)

    res = simulate(pb, setup=setup, state=st0, on_step=on_step, final_factor=False)
    return setup, rec, states, res


# ----------------------------------------------------------------------------- envelopes


def test_envelopes_are_the_running_maxima_and_first_arrival_of_every_step():
    pb = _dyn(
        make_problem(
            length=8.0,
            mesh_size=0.2,
            basal=0.45,
            yield_stress=300.0,
            viscosity=5.0,
            thickness=Thickness("dome", center=(2.0, 0.0), radius=1.2, height=1.0),
        ),
        t_end=0.6,
        output_interval=0.2,
        dry_threshold=1e-3,
    )
    setup, rec, states, _ = _run_with_states(pb)
    H = np.array([s.h for s in states])
    speed = np.array([np.linalg.norm(s.u, axis=1) for s in states])
    env = rec.envelopes
    np.testing.assert_array_equal(env.max_thickness, H.max(axis=0))
    np.testing.assert_array_equal(env.max_speed, speed.max(axis=0))
    np.testing.assert_allclose(env.max_dynamic_pressure, 1000.0 * speed.max(axis=0) ** 2, rtol=1e-14)
    level = front_thickness(setup.settings)
    t = np.array([s.t for s in states])
    reached = H > level
    first = np.where(reached.any(axis=0), t[np.argmax(reached, axis=0)], np.nan)
    np.testing.assert_array_equal(env.arrival_time, first)
    assert level == 0.01 and np.isnan(env.arrival_time).any() and (env.arrival_time > 0).any()


def test_envelopes_restore_and_idempotent_update():
    env = Envelopes.empty(3, 4, 1000.0, 0.01)
    h, u = np.array([0.0, 0.02, 0.5]), np.array([[1.0], [0.0], [2.0], [0.5]])
    env.update(1.0, h, u)
    copy = Envelopes.empty(3, 4, 1000.0, 0.01)
    copy.restore(env.arrays())
    env.update(1.0, h, u)  # the same state again: nothing changes
    for k, v in copy.arrays().items():
        np.testing.assert_array_equal(v, env.arrays()[k])
    np.testing.assert_array_equal(env.arrival_time, [np.nan, 1.0, 1.0])
    assert env.max_dynamic_pressure[2] == 4000.0


# ----------------------------------------------------------------------------- front


def test_front_of_a_linear_ramp_is_exact_away_from_the_boundary():
    """h_T = f(centroid) with f linear: the nodal means at interior nodes of a uniform (1D) or
    one-way structured (2D: centrally symmetric fans) mesh are f(node), so the contour h = c lies
    exactly on f = c, x1 = (a - c) / b. On the sides of the strip the fans are one-sided and the
    mean is biased: there the contour is off by 0.22 of a cell (measured; asserted < 0.25)."""
    a, b, c = 1.0, 0.2, 0.31  # f = a - b x1: the level at x1 = 3.45
    x_c = (a - c) / b
    for pb in (
        make_problem(length=8.0, mesh_size=0.25),
        make_problem("rectangle", length=8.0, width=2.0, mesh_size=0.25),
    ):
        mesh = build_mesh(pb.domain)
        xc = mesh.p[0][mesh.t].mean(axis=0)
        fr = front_contour(mesh, front_geometry(mesh), a - b * xc, c)
        assert not fr.at_boundary
        pts = fr.segments.reshape(-1, mesh.p.shape[0])
        inner = (abs(pts[:, 1] - 1.0) <= 0.75 + 1e-9) if mesh.p.shape[0] == 2 else np.ones(len(pts), bool)
        np.testing.assert_allclose(pts[inner, 0], x_c, atol=1e-12)
        assert abs(fr.position - x_c) < 0.25 * 0.25
        if mesh.p.shape[0] == 1:
            assert fr.position == pytest.approx(x_c, abs=1e-12)
        else:  # the segments cross the whole strip
            assert pts[:, 1].min() == pytest.approx(0.0) and pts[:, 1].max() == pytest.approx(2.0)


def test_front_does_not_bleed_through_a_wall_and_flags_the_boundary():
    pb = make_problem("rectangle", length=6.0, width=2.0, mesh_size=0.25, walls=(Wall((3.0, 0.0), (3.0, 2.0)),))
    mesh = build_mesh(pb.domain, pb.walls)
    xc = mesh.p[0][mesh.t].mean(axis=0)
    h = np.where(xc < 3.0, 1.0, 0.0)  # full up to the wall, dry beyond
    held = front_contour(mesh, front_geometry(mesh, pb.walls), h, 0.01)
    assert held.position == pytest.approx(3.0, abs=1e-12) and len(held.segments) == 0
    smeared = front_contour(mesh, front_geometry(mesh), h, 0.01)  # walls ignored: it would bleed
    assert smeared.position > 3.1
    full = front_contour(mesh, front_geometry(mesh, pb.walls), np.ones_like(h), 0.01)
    assert full.position == pytest.approx(6.0) and full.at_boundary


# ----------------------------------------------------------------------------- walls


def test_wall_frames_orientation_and_corner_shares():
    pb = make_problem(
        "rectangle",
        length=4.0,
        width=2.0,
        mesh_size=0.5,
        walls=(Wall((0.0, 0.0), (0.0, 2.0)), Wall((0.0, 2.0), (4.0, 2.0)), Wall((2.0, 0.5), (2.0, 1.5))),
    )
    mesh = build_mesh(pb.domain, pb.walls)
    fr = wall_frames(mesh, pb.walls)
    np.testing.assert_allclose(fr.normal, [[-1, 0], [0, 1], [1, 0]], atol=1e-12)  # outward, outward, downslope
    np.testing.assert_allclose(fr.tangent, [[0, 1], [1, 0], [0, 1]], atol=1e-12)
    corner = np.flatnonzero(np.all(np.isclose(mesh.p.T, [0.0, 2.0]), axis=1))[0]
    assert fr.share[0, corner] == 0.5 and fr.share[1, corner] == 0.5
    assert np.allclose(np.asarray(fr.share.sum(axis=0)).ravel()[np.asarray(fr.share.sum(axis=0)).ravel() > 0], 1.0)


def test_step_load_is_the_quadrature_load_of_a_p0_thickness():
    """The velocity step's load, plastic and friction weights (closed forms for cell values) are
    the safety factor's quadrature of the same P0 thickness, on the wet cells only; its mass is
    the whole thickness's (the dry film included), its wet volume the wet layer's."""
    pb = make_problem("rectangle", length=4.0, width=2.0, mesh_size=0.4, walls=(Wall((2.0, 0.0), (2.0, 2.0)),))
    setup = setup_flow(_dyn(pb, dry_threshold=0.2))
    rng = np.random.default_rng(1)
    h = rng.uniform(0.0, 1.0, setup.mesh.t.shape[1])
    step = step_on(setup, h, 0.01)
    hw = np.where(h > 0.2, h, 0.0)
    assert 0 < int(step.wet.sum()) < len(h)
    layer = layer_integrals(setup.mesh, MeshThickness(hw, "cell"), setup.law)
    full = load_vector(nodal_sum(setup.mesh, layer.G), layer.P, divergence_matrix(setup.mesh), 2)
    np.testing.assert_allclose(step.load, full, rtol=1e-12, atol=1e-9 * np.abs(full).max())
    np.testing.assert_allclose(step.plastic, 2 * layer.K, rtol=1e-12, atol=1e-12 * layer.K.max())
    np.testing.assert_allclose(step.friction, nodal_sum(setup.mesh, layer.F), rtol=1e-12, atol=1e-9)
    area = setup.ops.area
    assert step.mass.sum() == pytest.approx(setup.law.density * float(h @ area), rel=1e-12)
    assert step.volume.sum() == pytest.approx(float(hw @ area), rel=1e-12)
    assert not np.any(step.active[setup.ops.wall])


def _wall_problem_1d(transport, mesh_size, t_end):
    pb = make_problem(
        length=6.0,
        mesh_size=mesh_size,
        basal=0.3,
        yield_stress=200.0,
        viscosity=20.0,
        thickness=Thickness("dome", center=(2.0, 0.0), radius=1.0, height=0.8),
        walls=(Wall((4.0, 0.0), (4.0, 0.0)),),
    )
    return _dyn(pb, t_end=t_end, output_interval=0.4, transport=transport)


def test_wall_force_during_the_flow_is_the_discrete_momentum_balance():
    """With transport = "none" (u* = u^n) the velocity step is M^{n+1} (u^{n+1} - u^n)/dt = forces
    (of h^{n+1}) on every free node, so the sum of the wall reactions equals the momentum balance of
    the whole layer, G - basal - M^{n+1} (u^{n+1} - u^n)/dt, every step, up to the equilibrium residual that
    ALG2 leaves: its stopping test bounds velocity residuals by tol U (U the step's velocity scale,
    max(|u|, g dt)), i.e. forces by tol M U / dt (M the layer's mass). Measured at most 0.27 of
    that (0.25 at tol 1e-7: the error scales with the tolerance); asserted <= 1. The flow hits the
    wall (peak force > 0.9 G) and the viscous stress counts (eta = 20 Pa s)."""
    setup, rec, states, res = _run_with_states(_wall_problem_1d("none", 0.2, 1.2))
    rops = rec.walls
    vol = float(states[0].h @ rops.area)
    G, M = setup.law.downslope_weight * vol, setup.law.density * vol
    pairs = list(zip(states, states[1:]))
    F = np.array([np.asarray(rops.share_wall @ b.wall_reaction.T).sum(axis=0) for a, b in pairs])
    bal = np.array([momentum_balance(setup, rops, a.h, a.u, b, b.t - a.t, mass="solve") for a, b in pairs])
    dt = np.array([b.t - a.t for a, b in pairs])
    U = np.array([max(np.abs(a.u).max(), setup.law.gravity * d) for (a, _), d in zip(pairs, dt)])
    assert F[:, 0].max() > 0.9 * G
    assert np.max(np.abs(F - bal)[:, 0] / (1e-6 * M * U / dt)) <= 1.0
    rows = rec.take_pending()
    np.testing.assert_allclose([r["wall_normal_N"][0] for r in rows], F[:, 0], rtol=1e-14)  # wall at the right: n = +e1


def test_wall_force_series_against_the_momentum_of_the_layer_with_upwind_transport():
    """With the scheme's transport the check is the momentum P = rho sum b_i(h) u_i of the states:
    the transport carries the momentum conservatively and the wall stops what it brings to the wall
    nodes (part of the reaction), so the wall force is the layer's momentum balance
    G - basal - (P^{n+1} - P^n) / dt every step, up to ALG2's residual. 1D, 0.1 m mesh: peaks
    3.6e-9 apart, impulses 9.1e-6 (0.2 m: 3.3e-8, 2.5e-6); asserted 1e-4."""
    setup, rec, states, res = _run_with_states(_wall_problem_1d("upwind", 0.1, 1.5))
    rows = rec.take_pending()
    F = np.array([r["wall_force_N"][0][0] for r in rows])
    bal = np.array([r["balance_N"][0] for r in rows])
    dt = np.array([r["dt"] for r in rows])
    vol = float(states[0].h @ rec.walls.area)
    assert F.max() > 0.7 * setup.law.downslope_weight * vol  # the flow hits the wall
    assert F.max() == pytest.approx(bal.max(), rel=1e-4)
    assert F @ dt == pytest.approx(bal @ dt, rel=1e-4)


# ----------------------------------------------------------------------------- outflow


def test_outflow_is_located_on_the_open_end_and_adds_up():
    pb = _dyn(
        make_problem(
            length=4.0,
            mesh_size=0.2,
            basal=0.1,
            yield_stress=1e5,
            thickness=Thickness("expression", expression="0.2 * heaviside(x - 2.5)"),
        ),
        t_end=3.0,
        dt_max=0.05,
        tolerance=1e-5,
    )
    setup, rec, states, res = _run_with_states(pb)
    o = rec.outflow.summary(res.summary["mass_initial"])
    assert o["mass_left_domain"] and o["mass_kg"] == pytest.approx(res.summary["mass_outflow"], rel=1e-12)
    assert len(o["segments"]) == 1 and o["segments"][0]["x1_m"] == [4.0, 4.0]
    first = next(s.t for a, s in zip(states, states[1:]) if s.mass_outflow > a.mass_outflow)
    assert o["first_time_s"] == first and o["unattributed_kg"] == 0.0


def test_outflow_in_2d_goes_to_the_side_it_crosses():
    pb = _dyn(
        make_problem(
            "rectangle",
            length=3.0,
            width=2.0,
            mesh_size=0.25,
            basal=0.1,
            yield_stress=1e5,
            thickness=Thickness("expression", expression="0.2 * heaviside(x - 2.0)"),
        ),
        t_end=0.6,
        tolerance=1e-5,
    )
    setup, rec, states, res = _run_with_states(pb)
    o = rec.outflow.summary(res.summary["mass_initial"])
    assert o["mass_kg"] == pytest.approx(res.summary["mass_outflow"], rel=1e-12) and o["mass_kg"] > 0
    main = o["segments"][0]
    assert main["x1_m"] == [3.0, 3.0] and main["outward_normal"] == [1.0, 0.0]
    assert main["mass_kg"] > 0.99 * o["mass_kg"]


# ----------------------------------------------------------------------------- fingerprint and guards


def test_fingerprint_names_the_changed_key_and_allows_t_end():
    pb = _dyn(make_problem(mesh_size=0.5), t_end=1.0, output_interval=0.1)
    mesh = build_mesh(pb.domain)
    fp = run_fingerprint(pb, mesh)
    longer = dc.replace(pb, dynamics=dc.replace(pb.dynamics, t_end=2.0, stop_at_arrest=False))
    check_restart(fp, run_fingerprint(longer, mesh), "out")  # allowed
    for changed, key in (
        (dc.replace(pb, dynamics=dc.replace(pb.dynamics, output_interval=0.2)), "dynamics.output_interval"),
        (dc.replace(pb, material=dc.replace(pb.material, density=1200.0)), "material.density"),
        (dc.replace(pb, dynamics=dc.replace(pb.dynamics, dt_max=1e-3)), "dynamics.dt_max"),
    ):
        with pytest.raises(ProblemError, match=f"^{key}: changed"):
            check_restart(fp, run_fingerprint(changed, mesh), "out")
    # without an explicit output_interval the interval is t_end / 20: a new t_end changes it
    implicit = _dyn(make_problem(mesh_size=0.5), t_end=1.0)
    fp2 = run_fingerprint(implicit, mesh)
    with pytest.raises(ProblemError, match="^dynamics.output_interval: changed .*0.05 -> 0.1"):
        check_restart(
            fp2, run_fingerprint(dc.replace(implicit, dynamics=dc.replace(implicit.dynamics, t_end=2.0)), mesh), "o"
        )
    finer = build_mesh(dc.replace(pb.domain, mesh_size=0.25))
    with pytest.raises(ProblemError, match="^mesh: changed"):
        check_restart(fp, run_fingerprint(pb, finer), "out")


def test_guards_estimate_snapshots_and_steps():
    pb = _dyn(
        make_problem(length=8.0, mesh_size=0.2, thickness=Thickness("uniform", value=0.5)),
        t_end=10.0,
        output_interval=0.01,
    )
    setup = setup_flow(pb)
    with pytest.raises(ProblemError, match="^dynamics.output_interval: 0.01 s writes 1001 snapshots"):
        check_snapshots(setup)
    check_snapshots(setup, limit=1001)
    st = initial_state(setup)
    # uniform 0.5 m layer at rest on a uniform 0.2 m mesh: l_T = 0.1 m, c = sqrt(g cos 20 0.5)
    assert cfl_length(setup.mesh) == pytest.approx(np.full(40, 0.1))
    dt = 0.5 * 0.1 / math.sqrt(9.81 * math.cos(math.radians(20.0)) * 0.5)
    assert initial_time_step(setup, st) == pytest.approx(dt, rel=1e-12)
    assert check_steps(setup, st) == math.ceil(10.0 / dt)
    with pytest.raises(ProblemError, match="^dynamics.t_end: 10 s .* needs at least"):
        check_steps(setup, st, limit=100)
    tiny = setup_flow(dc.replace(pb, dynamics=dc.replace(pb.dynamics, dt_max=1e-7)))
    with pytest.raises(ProblemError, match="^dynamics.dt_max: 1e-07 s needs at least 1e\\+08 time steps"):
        check_steps(tiny, st)
