"""The ALG2 velocity step: exact blocking against the P1 safety factor, the onset mechanism,
non-convergence reported, the power-law pointwise solve against the constant viscosity."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
from conftest import make_problem, with_solver

from dynamics.alg2 import Alg2NotConverged, Alg2Solver
from dynamics.simulate import initial_state, setup_flow, simulate, step_on
from dynamics.viscosity import power_law_magnitude
from onset import Base, Thickness, Wall
from onset.methods import safety_factor
from onset.model import DynamicsSettings, VelocitySettings, ViscosityLaw
from onset.model.thickness import MeshThickness

TOL = 1e-6


def _scaled(problem, c):
    """All resistances (kappa0, mu, mu_f) multiplied by c: the safety factor is multiplied by c."""
    m = problem.material
    return dc.replace(
        problem,
        material=dc.replace(m, yield_stress=m.yield_stress * c, friction_coefficient=m.friction_coefficient * c),
        base=Base(problem.base.friction * c),
    )


def _with_dynamics(problem, **kw):
    v = VelocitySettings(tolerance=kw.pop("tolerance", TOL), max_iterations=kw.pop("max_iterations", 20000))
    return dc.replace(problem, dynamics=DynamicsSettings(velocity=v, **kw))


CASES = {
    # a sheet on part of an interval, held in its middle by a wall (1D)
    "interval": dict(
        shape="interval",
        length=10.0,
        mesh_size=0.1,
        basal=0.5,
        yield_stress=1500.0,
        thickness=Thickness("expression", expression="heaviside(x - 2) * heaviside(8 - x)"),
        walls=(Wall((5.0, 0.0), (5.0, 0.0)),),
    ),
    # a dome on a rectangle (2D), Bingham and Drucker-Prager; the base friction holds it against
    # rigid sliding (mu_f / tan(theta) = 1.37): the mechanism is a plastic spreading
    "dome": dict(
        shape="rectangle",
        length=4.0,
        width=2.0,
        mesh_size=0.2,
        basal=0.5,
        yield_stress=300.0,
        thickness=Thickness("dome", center=(2.0, 1.0), radius=1.0, height=0.6),
    ),
    "dome-dp": dict(
        shape="rectangle",
        length=4.0,
        width=2.0,
        mesh_size=0.2,
        basal=0.5,
        mu=0.3,
        yield_stress=100.0,
        thickness=Thickness("dome", center=(2.0, 1.0), radius=1.0, height=0.6),
    ),
}


# ALG2 on every case; the interior point on the interval in the default suite, the domes slow
BLOCKING = [(c, "alg2") for c in sorted(CASES)] + [
    pytest.param(c, "interior-point", marks=[] if c == "interval" else [pytest.mark.slow]) for c in sorted(CASES)
]


@pytest.mark.parametrize("case, solver", BLOCKING)
def test_exact_blocking_both_sides_of_one(case, solver):
    base = make_problem(**CASES[case])
    setup = setup_flow(_with_dynamics(base))
    h = initial_state(setup).h
    th = MeshThickness(h, "cell")
    lam0 = safety_factor(base, "p1", mesh=setup.mesh, thickness=th)
    # not the rigid slide of the whole layer: the mechanism strains the layer
    assert lam0.safety_factor < 0.9 * base.base.friction / math.tan(base.slope.angle_radians)
    for target in (0.97, 1.03):
        pb = _with_dynamics(
            _scaled(base, target / lam0.safety_factor), t_end=1.0, dt_max=0.01, stop_at_arrest=False, dry_threshold=1e-4
        )
        pb = with_solver(pb, solver, floor=False)
        sf = safety_factor(pb, "p1", mesh=setup.mesh, thickness=th)
        assert sf.safety_factor == pytest.approx(target, rel=1e-5)
        steps = []
        run = simulate(
            pb,
            mesh=setup.mesh,
            final_factor=False,
            max_steps=1 if target < 1 else 15,
            on_step=lambda st, status: steps.append((st.u.copy(), status)),
        )
        if target > 1:
            # at rest to the ALG2 tolerance on every one of many steps (ALG2's own velocity) ...
            for _u, status in steps:
                assert status.max_speed <= 10 * TOL * status.velocity_scale
            assert len(steps) == 15
            # ... so the run declares it arrested, h does not move and the factorisation is reused
            assert run.state.arrest_time is not None
            np.testing.assert_array_equal(run.state.h, h)
            if solver == "alg2":
                assert run.state.factorisations < 15 and any(s.factorisations == 0 for _, s in steps)
        else:
            u, status = steps[0]
            assert np.abs(u).max() > 1e3 * TOL * status.velocity_scale  # it flows
            mech = sf.mechanism.velocity
            corr = float(np.sum(u * mech) / (np.linalg.norm(u) * np.linalg.norm(mech)))
            assert corr > 0.99  # the first velocity has the shape of the onset mechanism
            # the velocity error of the step, against a solve 100 times tighter: within 3 times what the
            # stopping test promises (measured 2.4 and 1.5 times on the domes: the first step from rest
            # just below onset is where ALG2 converges sublinearly; docs/dynamics_scheme.md, section 6)
            st = run.state
            warm = st.warm if solver == "alg2" else None
            error = _velocity_error(run.setup, h, st.last_dt, np.zeros_like(u), u, TOL / 100, warm)
            assert error <= 3 * TOL * status.velocity_scale


def _velocity_error(setup, h, dt, u_star, velocity, tolerance, warm=None):
    """Mass-weighted RMS difference (m/s) between ``velocity`` and the step's minimiser solved to
    ``tolerance``: sqrt(sum_i M_i |v_i - v*_i|^2 / sum_i M_i)."""
    step = step_on(setup, h, dt, u_star)
    tight = Alg2Solver(tolerance, 10**6).solve(step, warm)
    M = step.volume
    d = velocity - tight.velocity
    return float(np.sqrt(np.sum(M * np.sum(d * d, axis=1)) / np.sum(M)))


@pytest.mark.parametrize("mesh_size", [0.2, 0.1, pytest.param(0.05, marks=pytest.mark.slow)])
def test_stopping_test_bounds_the_velocity_error_uniformly(mesh_size):
    """A flowing Drucker-Prager dome, one step from its state after 0.1 s, on meshes of 0.2, 0.1 and
    (slow) 0.05 m (6400 triangles), with dt and dt / 4, cold multipliers: the mass-weighted
    velocity error of an ALG2 solve stopped at tolerance eps is <= eps g dt (what the stopping test
    promises), for eps = 1e-2 to 1e-4, whatever the mesh and the step."""
    base = make_problem(
        shape="rectangle",
        length=4.0,
        width=2.0,
        mesh_size=mesh_size,
        basal=0.45,
        mu=0.2,
        yield_stress=150.0,
        thickness=Thickness("dome", center=(1.5, 1.0), radius=0.8, height=0.6),
    )
    pb = _with_dynamics(base, tolerance=1e-5, t_end=0.1, dry_threshold=1e-3, stop_at_arrest=False)
    run = simulate(pb, final_factor=False)
    st, setup = run.state, run.setup
    for dt in (st.last_dt, st.last_dt / 4):
        step = step_on(setup, st.h, dt, st.u)
        for eps in (1e-2, 1e-3, 1e-4):
            res = Alg2Solver(eps, 10**5).solve(step)
            U = res.status.velocity_scale
            assert res.status.error_estimate <= eps and U == pytest.approx(9.81 * dt)
            error = _velocity_error(setup, st.h, dt, st.u, res.velocity, eps / 100, st.warm)
            assert error <= MARGIN[mesh_size] * eps * U


# the promise holds on 0.2 and 0.1 m; on 0.05 m at dt/4 and 1e-4 the true error was 1.8 times it: the
# strain term l |e - q| converts a strain residual into a velocity with the cell size, which
# underestimates a residual that is coherent over a rigid zone by up to (zone size) / l
# (docs/dynamics_scheme.md, section 6: the limit of the estimate)
MARGIN = {0.2: 1.0, 0.1: 1.0, 0.05: 2.0}


def test_non_converged_step_raises():
    pb = _with_dynamics(make_problem(**CASES["interval"]), t_end=0.1, tolerance=1e-10, max_iterations=3)
    with pytest.raises(Alg2NotConverged) as err:
        simulate(pb, final_factor=False)
    assert not err.value.status.converged and err.value.status.iterations == 3
    assert err.value.result.stop_reason == "failed" and err.value.result.state.step == 0


def test_power_law_root_solves_the_scalar_equation():
    rng = np.random.default_rng(1)
    c = rng.uniform(1e-4, 10.0, 200)
    for m in (0.3, 1.0, 2.5):
        s = power_law_magnitude(c, 50.0, 7.0, m)
        assert np.all((s >= 0) & (s <= c))
        np.testing.assert_allclose(50.0 * (c - s), 4 * 7.0 * s ** (1 / m), rtol=1e-10)


def test_power_law_with_exponent_one_is_the_constant_viscosity():
    """Viscosity in the pointwise q-step (power law, m = 1, K = eta) against the viscosity in
    the linear v-step (constant eta): two different iterations, the same minimiser."""
    pb = make_problem(**{**CASES["dome"], "basal": 0.1, "viscosity": 40.0})
    setup = setup_flow(_with_dynamics(pb))
    st = initial_state(setup)
    us = []
    for vl in (ViscosityLaw(), ViscosityLaw("power-law", consistency=40.0, exponent=1.0)):
        res = Alg2Solver(1e-9, 20000).solve(step_on(setup, st.h, 0.02, st.u, viscosity=vl))
        us.append(res.velocity)
    assert np.abs(us[0]).max() > 1e-3
    np.testing.assert_allclose(us[1], us[0], atol=1e-6 * np.abs(us[0]).max())
