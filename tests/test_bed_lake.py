"""A lake at rest stays exactly at rest (docs/bed.md, "Flow on a bed: a lake at rest"): the P0
lake whose free surface is horizontal (the cell means of the flat lake of one head eta = Phi + g_n h,
computed here from the nodal bed heights by clipping every cell, independently of onset.fem.lake)
in a paraboloidal bowl, in an irregular bowl (a rough bed of several sines on an odd polygon), in
a 1D bowl and against walls on a tilted plane (the plane's own code path): the solver's velocity
stays below 1e-12 m/s and h unchanged to round-off over 10^2 steps (10^3 in the slow suite), at
orders 1 and 2, with a shoreline where h -> 0 in every case. The same lake without the balance
(the load l alone) is far from balanced, and a lake perturbed by 1 % moves at once: the balance is
not a zero load."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest

from dynamics.simulate import initial_state, setup_flow, simulate, step_on
from onset.fem.lake import LakeHeads, lake_load, wet_mean
from onset.model import parse_problem
from onset.model.bed import Bed

DEPTH = 0.5  # m, the lake's deepest cell


def _problem(domain: dict, angle: float, steps: int, order: int, walls=()):
    return parse_problem(
        {
            "slope": {"angle": angle},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": 0.0, "viscosity": 0.0},
            "base": {"friction": 0.0},
            "domain": domain,
            "thickness": {"kind": "uniform", "value": 0.1},
            "walls": [{"segment": s} for s in walls],
            "dynamics": {
                "t_end": steps * 1e-3,
                "dt_max": 1e-3,
                "output_interval": steps * 1e-3,
                "dry_threshold": 1e-6,
                "order": order,
                "stop_at_arrest": False,
                "velocity": {"tolerance": 1e-8, "max_iterations": 20000},
            },
        }
    )


def _case(name: str, steps: int, order: int):
    if name == "paraboloid":
        p = _problem({"shape": "disc", "radius": 4.0, "mesh_size": 0.5}, 0.0, steps, order)
        return dc.replace(p, bed=Bed(expression="(x * x + y * y) / 10"))
    if name == "irregular":
        poly = [[-4.0, -3.0], [1.0, -4.2], [4.5, -1.0], [3.5, 3.0], [-0.5, 4.0], [-4.2, 1.5]]
        p = _problem({"shape": "polygon", "vertices": poly, "mesh_size": 0.45}, 0.0, steps, order)
        bed = "(x * x + 1.7 * y * y) / 12 + 0.12 * sin(2.3 * x + 1) * cos(1.9 * y) + 0.05 * sin(5.1 * x - 3.7 * y)"
        return dc.replace(p, bed=Bed(expression=bed))
    if name == "1D bowl":
        p = _problem({"shape": "interval", "length": 8.0, "origin": [-4.0, 0.0], "mesh_size": 0.2}, 0.0, steps, order)
        return dc.replace(p, bed=Bed(expression="x * x / 10 + 0.1 * sin(3 * x)"))
    # a plane at 20 deg, walls across its foot and along its sides: the lake fills the foot
    walls = [[[6.0, 0.0], [6.0, 2.0]], [[0.0, 0.0], [6.0, 0.0]], [[0.0, 2.0], [6.0, 2.0]]]
    return _problem({"shape": "rectangle", "length": 6.0, "width": 2.0, "mesh_size": 0.3}, 20.0, steps, order, walls)


def _clipped_mean(xy: np.ndarray, f: np.ndarray) -> float:
    """The mean over the triangle xy (3, 2) of max(0, f), f linear with vertex values f (3,): the
    triangle clipped by f >= 0 (one Sutherland-Hodgman pass), fanned into triangles whose integral
    of f is their area times the mean of f at their corners."""
    pts, vals = [], []
    for k in range(3):
        a, b = k, (k + 1) % 3
        if f[a] >= 0:
            pts.append(xy[a])
            vals.append(f[a])
        if (f[a] >= 0) != (f[b] >= 0):
            s = f[a] / (f[a] - f[b])
            pts.append(xy[a] + s * (xy[b] - xy[a]))
            vals.append(0.0)

    def area(p, q, r):
        return 0.5 * abs((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    fan = range(1, len(pts) - 1)
    total = sum(area(pts[0], pts[k], pts[k + 1]) * (vals[0] + vals[k] + vals[k + 1]) / 3 for k in fan)
    return total / area(*xy)


def _lake(setup) -> np.ndarray:
    """The P0 lake at rest of depth DEPTH: the cell means of the flat lake of one head eta,
    h_T = mean over T of max(0, eta - Phi) / g_n,T, Phi = g (cos theta b - sin theta x1) linear on
    the facet, g_n,T the facet's (g cos theta on the plane); eta: DEPTH above the lowest centroid."""
    law, mesh = setup.law, setup.mesh
    st, ct = math.sin(law.angle_radians), math.cos(law.angle_radians)
    b = np.zeros(mesh.p.shape[1]) if setup.ops.bed is None else setup.ops.bed.heights
    phi = law.gravity * (ct * b - st * mesh.p[0])
    phi = phi - phi.mean()
    g_n = np.full(mesh.t.shape[1], law.gravity * ct) if setup.ops.bed is None else setup.ops.bed.normal_gravity
    eta = np.min(phi[mesh.t].mean(axis=0) + g_n * DEPTH)
    if mesh.p.shape[0] == 1:  # a segment: the wet part's length times the mean of f over it
        f = eta - phi[mesh.t]
        hi, lo = f.max(axis=0), f.min(axis=0)
        wet = np.where(lo >= 0, 1.0, np.where(hi > 0, hi / np.where(hi > lo, hi - lo, 1.0), 0.0))
        return wet * np.where(lo >= 0, f.mean(axis=0), 0.5 * np.maximum(hi, 0.0)) / g_n
    cells = range(mesh.t.shape[1])
    return np.array([_clipped_mean(mesh.p[:, mesh.t[:, T]].T, eta - phi[mesh.t[:, T]]) / g_n[T] for T in cells])


def _run(problem, h0):
    setup = setup_flow(problem)
    speeds = []
    res = simulate(
        problem,
        setup=setup,
        state=initial_state(setup, h0),
        final_factor=False,
        on_step=lambda st, status: speeds.append(status.max_speed),
    )
    return res, np.array(speeds)


CASES = ["paraboloid", "irregular", "plane with walls", "1D bowl"]


def _check_rest(name: str, steps: int, order: int):
    problem = _case(name, steps, order)
    h0 = _lake(setup_flow(problem))
    wet = h0 > 0
    assert 0.2 < wet.mean() < 0.9  # a lake with a shoreline inside the domain
    res, speeds = _run(problem, h0)
    assert res.state.step == steps
    assert speeds.max() < 1e-12  # the solver's velocity, before the arrest sets it to 0
    assert np.max(np.abs(res.state.h - h0)) < 1e-14 * DEPTH
    assert res.state.mass_outflow == 0.0


@pytest.mark.parametrize("name, order", [(name, 1) for name in CASES] + [("irregular", 2)])
def test_a_lake_stays_at_rest_to_round_off_over_100_steps(name, order):
    """Every case at order 1 and the irregular bowl at order 2 (all of them at both orders in the
    slow suite's 10^3 steps)."""
    _check_rest(name, 100, order)


@pytest.mark.slow
@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("name", CASES)
def test_a_lake_stays_at_rest_to_round_off_over_1000_steps(name, order):
    _check_rest(name, 1000, order)


@pytest.mark.parametrize("name", CASES)
def test_without_the_reference_lakes_the_lake_is_not_balanced(name):
    """The step's load l alone (l = (l - R) + R) on the lake: R is a sizeable part of the gravity
    at the active nodes (the imbalance that set a lake moving at mm/s), and the balanced load is
    round-off of it."""
    setup = setup_flow(_case(name, 10, 1))
    step = step_on(setup, _lake(setup), 1e-3)
    R = lake_load(setup.ops, setup.law, step.h_wet, setup.settings.dry_threshold)
    act = np.tile(step.active, setup.ops.dim)
    scale = np.max(np.abs(step.load + R)[act])
    assert np.max(np.abs(R[act])) > 1e-3 * scale
    assert np.max(np.abs(step.load[act])) < 1e-12 * scale


@pytest.mark.parametrize("name", CASES)
def test_a_lake_perturbed_by_one_percent_moves(name):
    """1 % more water in the wet cells on one side: the surface is no longer flat and the lake
    moves in the first steps (above 1e-4 m/s after 10 ms)."""
    problem = _case(name, 10, 1)
    setup = setup_flow(problem)
    h0 = _lake(setup)
    c = setup.mesh.p[:, setup.mesh.t].mean(axis=1)
    h1 = h0 * np.where(c[-1] > (1.0 if setup.ops.dim == 2 else 0.0), 1.01, 1.0)
    res, speeds = _run(problem, h1)
    assert speeds.max() > 1e-4


def test_the_wet_mean_and_the_head_of_a_cell_are_exact():
    """The closed-form mean of max(0, f) over a triangle against the clipping of the test, on random
    triangles and levels that cut them in every way; over a segment against its exact value; and the
    head's Newton root: L_T(eta_T) = h_T to round-off on partly wet cells."""
    rng = np.random.default_rng(7)
    xy = rng.normal(size=(200, 3, 2))
    f = rng.normal(size=(200, 3))
    ref = np.array([_clipped_mean(p, v) for p, v in zip(xy, f)])
    assert all(np.sum((f > 0).sum(axis=1) == k) > 10 for k in range(4))  # 0 to 3 corners wet
    np.testing.assert_allclose(wet_mean(f.T), ref, rtol=1e-12, atol=1e-15)
    a, b = rng.normal(size=(2, 100))  # segment: the positive part of a + (b - a) s, s in [0, 1]
    exact = np.where((a > 0) & (b > 0), (a + b) / 2, np.maximum(a, b) ** 2 / (2 * np.abs(a - b)) * ((a > 0) | (b > 0)))
    np.testing.assert_allclose(wet_mean(np.stack([a, b])), exact, rtol=1e-13)
    phi = np.sort(9.81 * rng.uniform(0, 1, size=(3, 200)), axis=0)  # increasing, as LakeHeads holds them
    heads = LakeHeads(vertex_potential=phi, normal_gravity=np.full(200, 9.0))
    h = rng.uniform(1e-4, 0.2, 200)
    assert np.any(heads.head(h) < heads.vertex_potential.max(axis=0))  # partly wet cells among them
    np.testing.assert_allclose(heads.lake(heads.head(h)), h, rtol=1e-13)


def test_the_reference_lakes_change_nothing_on_a_horizontal_plane():
    """On a horizontal plane the reference lake of every node is uniform, whose load at an interior
    node is zero: a layer 1 % from flat (omega = 1 everywhere) keeps its load to round-off."""
    problem = _problem({"shape": "rectangle", "length": 4.0, "width": 3.0, "mesh_size": 0.3}, 0.0, 10, 1)
    setup = setup_flow(problem)
    c = setup.mesh.p[:, setup.mesh.t].mean(axis=1)
    step = step_on(setup, 1.0 + 0.01 * np.sin(c[0]) * np.cos(c[1]), 1e-3)
    R = lake_load(setup.ops, setup.law, step.h_wet, setup.settings.dry_threshold)
    scale = np.abs(step.load).max()
    assert scale > 1.0
    assert np.abs(R).max() < 1e-12 * scale
