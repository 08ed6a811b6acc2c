"""The velocity step behind one protocol: the solver as data ([dynamics.velocity], the older
[dynamics.alg2]), the physical result (momentum balance of the step with the membrane stress and
the basal shear), the warm state a restart stores without reading, and old restart files."""

from __future__ import annotations

import dataclasses as dc
import json

import numpy as np
import pytest
from conftest import make_problem

from dynamics.alg2 import Alg2Solver
from dynamics.interior_point import InteriorPointSolver
from dynamics.output import load_state, read_state, save_state
from dynamics.simulate import initial_state, setup_flow, simulate, step_on
from onset import Thickness, Wall
from onset.model import DynamicsSettings, ProblemError, VelocitySettings, parse_problem

BASE = {
    "slope": {"angle": 20.0},
    "material": {"law": "bingham", "density": 1800.0, "yield_stress": 100.0, "viscosity": 10.0},
    "base": {"friction": 0.3},
    "domain": {"shape": "interval", "length": 6.0, "mesh_size": 0.5},
    "thickness": {"kind": "uniform", "value": 0.5},
}


def _parse(dynamics: dict):
    return parse_problem({**BASE, "dynamics": dynamics}).dynamics.velocity


def test_old_alg2_table_and_the_velocity_table_give_the_same_settings():
    old = _parse({"alg2": {"tolerance": 1e-4, "max_iterations": 300, "penalty": 50.0}})
    new = _parse({"velocity": {"solver": "alg2", "tolerance": 1e-4, "max_iterations": 300, "alg2": {"penalty": 50.0}}})
    assert old == new == VelocitySettings("alg2", 1e-4, 300, (("penalty", 50.0),))
    assert _parse({}) == VelocitySettings()
    assert Alg2Solver.from_settings(new) == Alg2Solver(1e-4, 300, 50.0, True)


@pytest.mark.parametrize(
    "dynamics, key",
    [
        ({"alg2": {"tolerance": 1e-4}, "velocity": {"tolerance": 1e-4}}, "^dynamics.alg2: give"),
        ({"alg2": {"tolerance": -1.0}}, "^dynamics.alg2.tolerance:"),
        ({"velocity": {"tolerance": 0.0}}, "^dynamics.velocity.tolerance:"),
        ({"velocity": {"max_iterations": 2.5}}, "^dynamics.velocity.max_iterations:"),
        ({"velocity": {"newton": {"damping": 1.0}}}, "^dynamics.velocity.newton: unknown key"),
        ({"velocity": {"alg2": 3.0}}, "^dynamics.velocity.alg2: must be a table"),
    ],
)
def test_bad_velocity_settings_name_the_key(dynamics, key):
    with pytest.raises(ProblemError, match=key):
        _parse(dynamics)


@pytest.mark.parametrize(
    "velocity, key",
    [
        ({"solver": "magic"}, "^dynamics.velocity.solver: unknown solver 'magic'"),
        ({"alg2": {"relaxation": 1.5}}, "^dynamics.velocity.alg2.relaxation: unknown key"),
        ({"alg2": {"penalty": -3.0}}, "^dynamics.velocity.alg2.penalty: must be a number > 0"),
        ({"alg2": {"accelerate": 1}}, "^dynamics.velocity.alg2.accelerate: must be true or false"),
    ],
)
def test_unknown_solver_or_option_is_refused_before_the_run(velocity, key):
    pb = parse_problem({**BASE, "dynamics": {"velocity": velocity}})
    with pytest.raises(ProblemError, match=key):
        setup_flow(pb)


def _flowing_dome():
    pb = make_problem(
        shape="rectangle",
        length=4.0,
        width=2.0,
        mesh_size=0.25,
        basal=0.3,
        yield_stress=80.0,
        viscosity=15.0,
        thickness=Thickness("dome", center=(1.5, 1.0), radius=0.8, height=0.5),
        walls=(Wall((3.0, 0.2), (3.0, 1.8)),),
    )
    v = VelocitySettings(tolerance=1e-6, max_iterations=20000)
    return dc.replace(pb, dynamics=DynamicsSettings(t_end=0.3, dry_threshold=1e-3, velocity=v))


@pytest.mark.parametrize(
    "solver", [Alg2Solver(1e-10, 50000), InteriorPointSolver(1e-5)], ids=["alg2", "interior-point"]
)
def test_result_satisfies_the_momentum_balance_of_the_step(solver):
    """On every free node, M (u - u*) / dt = l - S^T (|T| n) - b (dynamics.velocity) for the
    physical result of a flowing step with viscosity, dry cells and a wall: the membrane stress
    and the basal shear are the forces of the step, whatever the solver's internals. The residual
    is the solver's equilibrium error, asserted below 1e-5 of the weight of a node's layer; the
    basal shear is admissible, |b_i| <= F_i, and zero off the active nodes."""
    setup = setup_flow(_flowing_dome())
    st = initial_state(setup)
    rng = np.random.default_rng(3)
    u_star = rng.uniform(-0.2, 0.6, st.u.shape)
    step = step_on(setup, st.h, 0.01, u_star)
    assert np.any(~step.wet) and np.any(setup.ops.wall)
    res = solver.solve(step)
    dim, n = setup.ops.dim, setup.ops.n_nodes
    inertia = (step.mass[None, :] * (res.velocity - step.u_star).T / step.dt).ravel()
    forces = step.load - res.internal_force(step) - res.basal.ravel()
    free = np.tile(step.active & ~step.prescribed, dim)
    scale = float(np.max(np.abs(np.tile(step.gravity_load, dim))))
    assert np.max(np.abs(res.velocity)) > 0.1  # it flows
    assert np.max(np.abs(inertia - forces)[free]) <= 1e-5 * scale
    np.testing.assert_array_equal(res.basal[:, ~step.active], 0.0)
    assert np.all(np.linalg.norm(res.basal, axis=0) <= step.friction * (1 + 1e-9) + 1e-12)
    # the membrane stress of a dry cell is zero; the viscous part is in it (eta > 0)
    np.testing.assert_array_equal(res.membrane[:, ~step.wet], 0.0)
    assert res.velocity.shape == (n, dim) and res.status.converged


def test_two_solvers_give_the_same_step():
    """ALG2 (augmented Lagrangian, its own stopping estimate) and the interior point (the conic
    program, a certified gap) are two independent methods for the same minimiser: their
    velocities agree to the tolerances, and the stress and basal shear the step selects agree
    where the layer flows (the stress of a flowing step is unique where it yields)."""
    setup = setup_flow(_flowing_dome())
    st = initial_state(setup)
    rng = np.random.default_rng(5)
    step = step_on(setup, st.h, 0.01, rng.uniform(-0.2, 0.6, st.u.shape))
    a = Alg2Solver(1e-9, 50000).solve(step)
    b = InteriorPointSolver(1e-5).solve(step)
    d = a.velocity - b.velocity
    rms = np.sqrt(np.sum(step.mass * np.sum(d * d, axis=1)) / step.mass[step.active].sum())
    assert rms <= 1e-5 * step.velocity_scale and b.status.error_estimate <= 1e-5
    assert np.abs(a.basal - b.basal).max() <= 1e-4 * np.abs(a.basal).max()
    assert np.abs(a.membrane - b.membrane).max() <= 1e-4 * np.abs(a.membrane).max()


def test_interior_point_refuses_a_power_law_before_the_run():
    pb = parse_problem(
        {
            **BASE,
            "material": {
                "law": "bingham",
                "density": 1800.0,
                "yield_stress": 100.0,
                "viscosity_law": {"kind": "power-law", "consistency": 20.0, "exponent": 0.5},
            },
            "dynamics": {"velocity": {"solver": "interior-point"}},
        }
    )
    with pytest.raises(ProblemError, match="^dynamics.velocity.solver: 'interior-point' needs a constant viscosity"):
        setup_flow(pb)


@pytest.mark.parametrize("extrapolate", [False, True])
def test_restart_stores_the_solver_state_as_its_arrays_and_continues_bit_for_bit(tmp_path, extrapolate):
    pb = _flowing_dome()
    velocity = dc.replace(pb.dynamics.velocity, options=(("extrapolate", extrapolate),))
    pb = dc.replace(pb, dynamics=dc.replace(pb.dynamics, velocity=velocity))
    setup = setup_flow(pb)
    full = simulate(pb, setup=setup, final_factor=False, max_steps=8)
    half = simulate(pb, setup=setup, final_factor=False, max_steps=4)
    save_state(tmp_path / "s.npz", half.state)
    back, _, _ = read_state(tmp_path / "s.npz")
    assert isinstance(back.warm, dict) and set(back.warm) == set(half.state.warm.arrays())
    again = simulate(pb, setup=setup, state=back, final_factor=False, max_steps=4)
    np.testing.assert_array_equal(again.state.h, full.state.h)
    np.testing.assert_array_equal(again.state.u, full.state.u)


def test_a_state_with_the_older_alg2_iteration_keys_restarts_under_the_new_ones(tmp_path):
    """A state file and run log of an onset simulate that named the iteration counts after ALG2
    (alg2_iterations_total, last_alg2_iterations, the records' alg2_iterations) are read under the
    solver-neutral names."""
    pb = _flowing_dome()
    half = simulate(pb, final_factor=False, max_steps=3)
    assert half.state.velocity_iterations_total > 0
    path = tmp_path / "state_0000.npz"
    save_state(path, half.state, {"output": 0, "history_records": 1})
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    header = json.loads(str(arrays.pop("_header")))
    st = header["state"]
    st["alg2_iterations_total"] = st.pop("velocity_iterations_total")
    st["last_alg2_iterations"] = st.pop("last_velocity_iterations")
    np.savez(path, _header=np.array(json.dumps(header)), **arrays)
    record = {"t": 0.0, "alg2_iterations": 7, "alg2_iterations_total": 9}
    (tmp_path / "history.jsonl").write_text(json.dumps({"output": 0, "records": [record]}) + "\n")
    back = load_state(path)
    assert back.velocity_iterations_total == half.state.velocity_iterations_total
    assert back.last_velocity_iterations == half.state.last_velocity_iterations
    assert back.history == ({"t": 0.0, "velocity_iterations": 7, "velocity_iterations_total": 9},)


def test_old_restart_file_is_refused_in_one_line(tmp_path):
    path = tmp_path / "state_0001.npz"
    header = {"format": "onset-flow-state/2", "state": {"t": 1.0}, "meta": {}}
    np.savez(path, _header=np.array(json.dumps(header)), h=np.ones(3), sigma=np.zeros((1, 3)))
    with pytest.raises(ProblemError, match="^--restart: .* older onset simulate .*start a new run$") as err:
        read_state(path)
    assert "\n" not in str(err.value)
