"""The time loop: rigid sliding and stopping against closed forms, mass balance, positivity,
arrest with a safety factor >= 1, symmetry, restart, outputs."""

from __future__ import annotations

import dataclasses as dc
import json
import math

import numpy as np
import pytest
from conftest import make_problem, velocity_solvers, with_solver

from dynamics.output import SnapshotWriter, last_state, write_summary
from dynamics.simulate import initial_state, setup_flow, simulate, step_on
from dynamics.wall_force import wall_forces
from onset import Thickness, Wall
from onset.model import DynamicsSettings, Inflow, ProblemError, VelocitySettings, ViscosityLaw, parse_problem
from onset.reports.flow_figures import plot_run

SHEET = Thickness("expression", expression="heaviside(x - 2) * heaviside(8 - x)")


def _dyn(problem, tolerance=1e-6, **kw):
    return dc.replace(
        problem, dynamics=DynamicsSettings(velocity=VelocitySettings(tolerance=tolerance, max_iterations=20000), **kw)
    )


def _centroid(setup, h):
    xc = setup.mesh.p[0][setup.mesh.t].mean(axis=0)
    return float(np.sum(h * setup.ops.area * xc) / np.sum(h * setup.ops.area))


@pytest.mark.parametrize("solver", velocity_solvers())
def test_rigid_sliding_acceleration(solver):
    """A stiff sheet (edge collapse excluded) with mu_f < tan(theta): u = g (sin - mu_f cos) t."""
    pb = _dyn(
        make_problem(length=20.0, mesh_size=0.1, basal=0.2, yield_stress=1e5, thickness=SHEET),
        t_end=1.0,
        output_interval=0.25,
    )
    pb = with_solver(pb, solver)
    res = simulate(pb, final_factor=False)
    th = math.radians(20.0)
    a = 9.81 * (math.sin(th) - 0.2 * math.cos(th))
    for rec in res.summary["history"][1:]:
        assert rec["mean_velocity"][0] == pytest.approx(a * rec["t"], rel=2e-4)
        assert rec["max_speed"] == pytest.approx(rec["mean_velocity"][0], rel=1e-5)  # rigid
    assert res.summary["arrest_time"] is None


@pytest.mark.parametrize("solver", velocity_solvers())
def test_stopping_time_and_distance(solver):
    """Started at U0 with mu_f > tan(theta): stops at U0/a, after U0^2/(2a), a = g (mu_f cos - sin)."""
    U0 = 3.0
    pb = _dyn(
        make_problem(length=20.0, mesh_size=0.1, basal=0.6, yield_stress=1e5, thickness=SHEET),
        t_end=3.0,
        output_interval=0.5,
        initial_velocity=(U0, 0.0),
    )
    pb = with_solver(pb, solver)
    setup = setup_flow(pb)
    dts = []
    res = simulate(pb, setup=setup, final_factor=False, on_step=lambda st, s: dts.append(st.last_dt))
    th = math.radians(20.0)
    a = 9.81 * (0.6 * math.cos(th) - math.sin(th))
    t_stop = U0 / a
    dt = max(dts)
    at = res.summary["arrest_time"]
    assert at is not None and t_stop <= at + 1e-9 <= t_stop + 2 * dt
    x0 = _centroid(setup, initial_state(setup).h)
    dist = _centroid(setup, res.state.h) - x0
    assert dist == pytest.approx(U0**2 / (2 * a), abs=2 * U0 * dt)
    assert res.state.h.min() >= 0.0


@pytest.mark.parametrize("viscosity", [ViscosityLaw(), ViscosityLaw("power-law", 30.0, 2.0)])
def test_mass_conserved_between_walls_and_h_nonnegative(viscosity):
    """Walls at both ends (no open edge): mass to round-off, h >= 0 on every step
    (constant viscosity, and the power law with its pointwise scalar solve)."""
    pb = _dyn(
        make_problem(
            length=10.0,
            mesh_size=0.1,
            basal=0.1,
            yield_stress=200.0,
            thickness=Thickness("dome", center=(4.0, 0.0), radius=2.0, height=1.0),
            walls=(Wall((0.0, 0.0), (0.0, 0.0)), Wall((10.0, 0.0), (10.0, 0.0))),
        ),
        t_end=1.0,
        tolerance=1e-5,
    )
    pb = dc.replace(pb, material=dc.replace(pb.material, viscosity_law=viscosity))
    hmin = []
    res = simulate(pb, final_factor=False, on_step=lambda st, s: hmin.append(st.h.min()))
    s = res.summary
    assert s["mass_outflow"] == 0.0 and s["mass_inflow"] == 0.0
    assert s["stop_reason"] == "t_end reached" and s["reaches_boundary"] is False
    assert abs(s["mass_final"] - s["mass_initial"]) <= 1e-12 * s["mass_initial"]
    assert min(hmin) >= 0.0
    assert s["history"][-1]["max_speed"] > 0.1  # it did flow


@pytest.mark.parametrize(
    "feed, volume",
    [
        # piecewise linear discharge q(t): int_0^2 q = 0.1 + 0.2 (m2) (fv.inflow_volumes integrates it exactly)
        ({"discharge": [0.0, 0.2, 0.2], "times": [0.0, 1.0, 10.0]}, 0.3),
        # constant thickness 0.25 m entering at 0.8 m/s: 0.2 m2/s for 2 s
        ({"thickness": 0.25, "velocity": [0.8, 0.0]}, 0.4),
    ],
)
def test_inflow_and_outflow_balance(feed, volume):
    """A reservoir feeding the top of an interval, open bottom end: mass in - out balances."""
    data = {
        "slope": {"angle": 25.0},
        "material": {"law": "bingham", "density": 1000.0, "yield_stress": 50.0, "viscosity": 5.0},
        "base": {"friction": 0.2},
        "domain": {"shape": "interval", "length": 5.0, "mesh_size": 0.1},
        "thickness": {"kind": "expression", "expression": "0.3 * heaviside(3 - x)"},
        "dynamics": {"t_end": 2.0, "output_interval": 0.5, "alg2": {"tolerance": 1e-5}},
        "inflow": [{"segment": [[0.0, 0.0], [0.0, 0.0]], **feed}],
    }
    res = simulate(parse_problem(data), final_factor=False)
    s = res.summary
    assert s["mass_outflow"] > 10.0
    assert s["mass_inflow"] == pytest.approx(1000.0 * volume, rel=1e-9)
    assert abs(s["mass_balance_error"]) <= 1e-11 * s["mass_initial"]
    assert s["min_thickness"] >= 0.0


def test_inflow_segment_off_the_mesh_is_rejected():
    pb = make_problem(thickness=SHEET)
    pb = dc.replace(
        pb, dynamics=DynamicsSettings(), inflow=(Inflow(segment=((3.3, 0.0), (3.3, 0.0)), discharge=(0.1,)),)
    )
    with pytest.raises(ProblemError, match="inflow"):
        setup_flow(pb)


@pytest.mark.parametrize("solver", velocity_solvers(slow_interior_point=True))
def test_bingham_release_arrests_with_factor_at_least_one(solver):
    pb = _dyn(
        make_problem(
            length=12.0,
            mesh_size=0.1,
            basal=0.45,
            yield_stress=400.0,
            thickness=Thickness("dome", center=(3.0, 0.0), radius=1.5, height=1.0),
        ),
        t_end=20.0,
        tolerance=1e-6,
        dry_threshold=1e-3,
    )
    res = simulate(with_solver(pb, solver))
    s = res.summary
    assert s["history"][1]["max_speed"] > 0.05  # it was released (factor < 1 at the start)
    assert s["arrest_time"] is not None and s["arrest_time"] < 20.0
    assert s["stop_reason"] == "arrested"
    assert s["final_safety_factor"] >= 1.0
    assert s["runout"] > 4.5


def test_dome_on_level_ground_stays_symmetric():
    """Level ground, 2D structured mesh (symmetric under the half-turn about the centre); the
    domain is large enough that nothing reaches its open edges by t = 0.3 s (so the mass stays)."""
    pb = _dyn(
        make_problem(
            shape="rectangle",
            angle=0.0,
            length=5.0,
            width=5.0,
            mesh_size=0.2,
            basal=0.2,
            yield_stress=300.0,
            thickness=Thickness("dome", center=(2.5, 2.5), radius=1.2, height=0.8),
        ),
        t_end=0.3,
        tolerance=1e-7,
    )
    res = simulate(pb, final_factor=False)
    setup = res.setup
    c = setup.mesh.p[:, setup.mesh.t].mean(axis=1).T
    # cell T' = image of T under x -> (5, 5) - x
    key = {tuple(np.round(x, 9)): i for i, x in enumerate(c)}
    img = np.array([key[tuple(np.round(5.0 - x, 9))] for x in c])
    h = res.state.h
    h0 = res.state.history[0]
    assert res.summary["history"][-1]["max_speed"] > 0.05
    assert np.abs(h - h[img]).max() <= 1e-6 * h.max()
    # the half-turn maps u to -u: the mass-weighted mean velocity is zero
    assert abs(res.summary["history"][-1]["mean_velocity"][0]) < 1e-6
    assert h0["mass"] == pytest.approx(res.summary["mass_final"], rel=1e-12)


def test_restart_from_last_snapshot_gives_the_same_result(tmp_path):
    pb = _dyn(
        make_problem(
            length=10.0,
            mesh_size=0.2,
            basal=0.3,
            yield_stress=300.0,
            thickness=Thickness("dome", center=(3.0, 0.0), radius=1.5, height=1.0),
        ),
        t_end=0.8,
        output_interval=0.2,
        tolerance=1e-6,
    )
    full = simulate(pb, on_output=SnapshotWriter(tmp_path / "a"), final_factor=False)
    part = simulate(pb, on_output=SnapshotWriter(tmp_path / "b"), final_factor=False, max_steps=25)
    assert part.state.t < 0.8
    st = last_state(tmp_path / "b")
    again = simulate(pb, state=st, on_output=SnapshotWriter(tmp_path / "b", keep_existing=True), final_factor=False)
    assert again.state.step == full.state.step
    np.testing.assert_array_equal(again.state.h, full.state.h)
    np.testing.assert_array_equal(again.state.u, full.state.u)
    assert again.summary["history"] == full.summary["history"]
    # outputs: pvd index, vtu snapshots, summary and plots
    write_summary(again, tmp_path / "b")
    plot_run(again, tmp_path / "b")
    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    for key in (
        "arrest_time",
        "runout",
        "mass_initial",
        "mass_final",
        "mass_outflow",
        "mass_inflow",
        "steps",
        "velocity_iterations_total",
        "velocity_iterations_per_step",
        "wall_seconds",
        "history",
    ):
        assert key in s
    for key in ("t", "dt", "mass", "kinetic_energy", "max_speed", "mean_velocity", "velocity_iterations"):
        assert key in s["history"][-1]
    assert s["velocity_solver"] == "alg2"

    pvd = (tmp_path / "b" / "flow.pvd").read_text()
    assert pvd.count("<DataSet") == 5
    import meshio

    m = meshio.read(tmp_path / "b" / "snapshot_0004.vtu")
    np.testing.assert_array_equal(m.cell_data["h"][0], full.state.h)
    assert (tmp_path / "b" / "thickness.png").exists() and (tmp_path / "b" / "front_energy.png").exists()


def test_layer_that_leaves_the_slope_ends_the_run_also_with_dt_max():
    """A stiff sheet sliding out of the open end: once no cell is wet (and no inflow is to come)
    the run stops before t_end, also when dt_max would give a finite step on dry ground."""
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
    setup = setup_flow(pb)
    leaving = []

    def check_outflow(st, status):
        """boundary_outflow: kg through each facet on the step, only on open facets, summing to
        the step's increase of mass_outflow."""
        assert np.all(st.boundary_outflow >= 0) and np.all(st.boundary_outflow[~setup.geom.open] == 0)
        leaving.append((st.mass_outflow, float(st.boundary_outflow.sum())))

    res = simulate(pb, setup=setup, final_factor=False, on_step=check_outflow)
    totals = np.array([x[0] for x in leaving])
    np.testing.assert_allclose(np.diff(totals), [x[1] for x in leaving[1:]], rtol=1e-12, atol=1e-12)
    assert max(x[1] for x in leaving) > 0
    s = res.summary
    assert s["stop_reason"] == "left the domain" and s["reaches_boundary"] is True
    assert s["t_final"] < 3.0 and s["arrest_time"] is None
    assert np.all(res.state.h <= pb.dynamics.dry_threshold)
    assert s["mass_outflow"] > 0.99 * s["mass_initial"]
    assert abs(s["mass_balance_error"]) <= 1e-12 * s["mass_initial"]


def test_wall_force_of_a_sheet_held_by_a_wall_in_1d():
    """1D (the wall is a node): the nodal residual and the facet traction differ by exactly the
    load G of the wall node; their total is the momentum balance (weight along the slope minus
    the basal friction carried), at least the weight minus the largest friction; the stress
    field is admissible."""
    pb = make_problem(
        length=8.0,
        mesh_size=0.1,
        basal=0.2,
        yield_stress=6000.0,
        thickness=Thickness("expression", expression="0.5 * heaviside(x - 2) * heaviside(6 - x)"),
        walls=(Wall((6.0, 0.0), (6.0, 0.0)),),
    )
    setup = setup_flow(_dyn(pb, t_end=1.0, dt_max=0.01))
    st = initial_state(setup)
    wf = wall_forces(setup, st)
    step = step_on(setup, st.h, 0.01)
    G, F = step.gravity_load, step.friction
    wall = setup.ops.wall
    assert wf.max_speed <= 1e-6
    np.testing.assert_allclose(wf.nodal - wf.traction, G[wall].sum(), rtol=1e-9)
    assert wf.nodal[0, 0] == pytest.approx(wf.driving[0] - wf.basal[0], rel=1e-5)
    assert wf.nodal[0, 0] >= wf.driving[0] - F[~wall].sum() - 1e-6 * wf.driving[0] > 0
    assert wf.yield_ratio <= 1 + 1e-6 and wf.friction_ratio <= 1 + 1e-6


@pytest.mark.parametrize("value", [0, 3, 2.0, "2", True])
def test_dynamics_order_is_1_or_2(value):
    data = {
        "slope": {"angle": 20.0},
        "material": {"law": "bingham", "density": 1000.0, "yield_stress": 50.0, "viscosity": 5.0},
        "base": {"friction": 0.2},
        "domain": {"shape": "interval", "length": 5.0, "mesh_size": 0.5},
        "thickness": {"kind": "uniform", "value": 0.3},
        "dynamics": {"order": value},
    }
    with pytest.raises(ProblemError, match=r"^dynamics\.order: must be 1 or 2"):
        parse_problem(data)
    data["dynamics"]["order"] = 2
    assert parse_problem(data).dynamics.order == 2
