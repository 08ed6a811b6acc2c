"""ALG2's system laid out on the wet cells and a halo of dry ones (dynamics.alg2._layout): the
pattern, strain map and symbolic analysis survive a moving front, the halo's inactive nodes are
exactly at rest, and the flow is the one of a system on the wet cells alone to the tolerance;
the warm start extrapolated in time."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from conftest import make_problem

import dynamics.alg2 as alg2
from dynamics.simulate import initial_state, setup_flow, simulate, step_on
from onset import Thickness, Wall
from onset.model import DynamicsSettings, VelocitySettings


def _spreading_dome(tolerance: float):
    pb = make_problem(
        shape="rectangle",
        length=4.0,
        width=2.0,
        mesh_size=0.2,
        basal=0.3,
        yield_stress=60.0,
        viscosity=15.0,
        thickness=Thickness("dome", center=(1.5, 1.0), radius=0.7, height=0.5),
        walls=(Wall((3.0, 0.2), (3.0, 1.8)),),
    )
    v = VelocitySettings(tolerance=tolerance, max_iterations=50000)
    return dc.replace(pb, dynamics=DynamicsSettings(t_end=0.4, dry_threshold=1e-3, velocity=v))


def _run(pb, steps):
    setup = setup_flow(pb)
    log = []

    def record(st, status):
        system = st.warm.system
        log.append((system.pattern, system.cells.copy(), st.active.copy(), st.u.copy(), st.h > 1e-3))

    return simulate(pb, setup=setup, final_factor=False, max_steps=steps, on_step=record), log


def test_the_pattern_survives_a_moving_front_and_dry_nodes_stay_exactly_at_rest():
    result, log = _run(_spreading_dome(1e-5), 12)
    fronts = [np.flatnonzero(active) for _, _, active, _, _ in log]
    moved = [i for i in range(1, len(log)) if not np.array_equal(fronts[i], fronts[i - 1])]
    kept = [i for i in moved if log[i][0] is log[i - 1][0]]
    assert len(moved) >= 3 and len(kept) >= 2  # the front moved and the pattern was kept over it
    for _, cells, active, u, wet in log:
        assert np.count_nonzero(cells) > np.count_nonzero(wet)  # a halo of dry cells
        np.testing.assert_array_equal(u[~active], 0.0)  # exactly at rest off the active nodes
    assert result.summary["steps"] == 12


def test_the_halo_changes_a_step_only_within_the_tolerance():
    """One flowing step solved on the wet cells alone (no halo) and with the halo: the same
    minimiser, so the velocities agree far below the tolerance's g dt, and the halo's nodes that
    are not active are exactly 0."""
    pb = _spreading_dome(1e-10)
    setup = setup_flow(pb)
    st = initial_state(setup)
    u_star = np.random.default_rng(7).uniform(-0.2, 0.6, st.u.shape)
    step = step_on(setup, st.h, 0.01, u_star)
    with_halo = alg2.Alg2Solver(1e-10, 50000).solve(step)
    system = with_halo.warm.system
    dry = system.nodes & ~step.active
    assert np.any(dry) and np.any(system.cells & ~step.wet)
    np.testing.assert_array_equal(with_halo.velocity[dry], 0.0)
    mp = pytest.MonkeyPatch()
    mp.setattr(alg2, "HALO_RINGS", 0)
    try:
        bare = alg2.Alg2Solver(1e-10, 50000).solve(step)
    finally:
        mp.undo()
    assert np.array_equal(bare.warm.system.cells, step.wet)
    assert np.max(np.abs(with_halo.velocity)) > 0.1
    assert np.max(np.abs(with_halo.velocity - bare.velocity)) <= 1e-7 * step.velocity_scale


def test_the_extrapolated_warm_start_saves_iterations_and_keeps_the_flow():
    """The warm start moved on along the last step's change: fewer iterations on a spreading
    layer (order 1 and Heun's order 2; measured 19 % and 12 % fewer over these 40 steps), the
    same thickness to the tolerance's level."""
    for order in (1, 2):
        pb = _spreading_dome(1e-5)
        pb = dc.replace(pb, dynamics=dc.replace(pb.dynamics, order=order, t_end=0.15))
        runs = {}
        for extrapolate in (False, True):
            velocity = dc.replace(pb.dynamics.velocity, options=(("extrapolate", extrapolate),))
            run = simulate(dc.replace(pb, dynamics=dc.replace(pb.dynamics, velocity=velocity)), final_factor=False)
            runs[extrapolate] = run
        plain, moved = runs[False], runs[True]
        assert plain.summary["steps"] == moved.summary["steps"]
        assert moved.summary["velocity_iterations_total"] < 0.95 * plain.summary["velocity_iterations_total"]
        h0, h1 = plain.state.h, moved.state.h
        assert np.abs(h1 - h0).sum() <= 1e-6 * np.abs(h0).sum()  # measured 2e-8 (order 1), 6e-8 (2)
