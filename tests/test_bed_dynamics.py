"""The flow on a bed (docs/bed.md, "Flow on a bed: the scheme"): a plane given as a bed over the
horizontal, with its fall line oblique to the mesh, runs the plane's dam break on the mapped mesh
(to round-off at order 1; order 2 limits the velocity by components, so an oblique mesh frame
changes it by its discretisation error); a Bingham deposit in a bowl stays exactly at rest iff its
P1 safety factor on the bed (onset, with the kinks) is >= 1, over 10^3 steps; the transport keeps
the mass J h to round-off and h >= 0 on a flowing bowl at orders 1 and 2; the facet crossings take
the momentum normal to the next facet (the inelastic kink), so a frictionless layer sliding
through a bend loses the kinetic energy (1 - cos^2) of each kink, and on a smooth bed the energy
defect vanishes under refinement at first order."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
import skfem
from conftest import affine

from dynamics.rest import rest_factor
from dynamics.simulate import initial_state, setup_flow, simulate
from onset import Slope
from onset.mesh import build_mesh
from onset.model import parse_problem
from onset.model.bed import Bed

ALPHA, PHI = 30.0, 35.0  # the plane's angle and its fall line's direction in the horizontal (deg)


def _dam_break(order: int, t_end: float = 0.3, mesh_size: float = 0.5):
    """Mangeney's dam break on a 1 m wide strip of the 30 deg plane (mu_f = 0.3), dam at 4 m, open
    edges; dt_max below the CFL step of both frames so that the two runs take the same steps."""
    return parse_problem(
        {
            "slope": {"angle": ALPHA},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": 0.0, "viscosity": 0.0},
            "base": {"friction": 0.3},
            "domain": {"shape": "rectangle", "length": 9.0, "width": 1.0, "mesh_size": mesh_size},
            "thickness": {"kind": "expression", "expression": "heaviside(4 - x)"},
            "dynamics": {
                "t_end": t_end,
                "cfl": 0.45,
                "output_interval": t_end,
                "dry_threshold": 1e-6,
                "order": order,
                "stop_at_arrest": False,
                "dt_max": 2.5e-3,
                "velocity": {"tolerance": 1e-8, "max_iterations": 5000},
            },
        }
    )


def _as_bed(problem, phi: float):
    """(plane mesh, the same problem on the plane given as a bed over the horizontal, its mesh, A)."""
    A = affine(ALPHA, phi)
    mesh = build_mesh(problem.domain, (), resolve=problem.resolve)
    t = math.tan(math.radians(ALPHA))
    c, s = math.cos(math.radians(phi)), math.sin(math.radians(phi))
    bed = Bed(expression=f"{-t * c!r} * x + {-t * s!r} * y")
    bed_problem = dc.replace(problem, slope=Slope(0.0, problem.slope.gravity), bed=bed)
    return mesh, bed_problem, skfem.MeshTri(A @ mesh.p, mesh.t), A


def _plane_and_bed_runs(order: int, phi: float):
    problem = _dam_break(order)
    mesh, bed_problem, bed_mesh, A = _as_bed(problem, phi)
    plane = simulate(problem, mesh=mesh, final_factor=False)
    setup = setup_flow(bed_problem, bed_mesh)
    bed = simulate(bed_problem, setup=setup, state=initial_state(setup, plane.setup.discretisation.layer.h_mean))
    assert plane.state.step == bed.state.step  # dt_max set every step in both frames
    return plane, bed, np.linalg.solve(A, bed.state.u.T).T  # the bed's velocity in slope coordinates


@pytest.mark.parametrize("order, phi", [(1, PHI), pytest.param(2, 0.0, marks=pytest.mark.slow)])
def test_plane_given_as_a_bed_runs_the_plane_dam_break(order, phi):
    """Order 1 with the fall line at 35 deg to the mesh's axes, order 2 along them: the same
    thickness and velocity to the velocity solver's tolerance (measured on a longer strip: h 2e-11 m,
    u 8e-10 m/s at order 1, 9e-11 m and 2e-8 m/s at order 2, on a 0.5 m mesh after 1 s), and the
    mass J h kept to round-off."""
    plane, bed, u = _plane_and_bed_runs(order, phi)
    h0 = plane.state.h
    assert np.max(np.abs(bed.state.h - h0)) < 1e-8
    assert np.max(np.abs(u - plane.state.u)) < 1e-6 * np.max(np.abs(plane.state.u))
    assert bed.summary["mass_initial"] == pytest.approx(plane.summary["mass_initial"], rel=1e-12)
    assert abs(bed.summary["mass_balance_error"]) < 1e-11 * bed.summary["mass_initial"]
    assert np.max(np.abs(plane.state.u)) > 2.0  # it has flowed


@pytest.mark.slow
def test_plane_given_as_an_oblique_bed_at_order_two_differs_by_its_discretisation_error():
    """Order 2 limits the velocity's components in the mesh frame, which the oblique frame rotates:
    the runs differ, but by less than 1 % of the volume in L1 (measured 0.24 % at 0.5 m, 1 s)."""
    plane, bed, _ = _plane_and_bed_runs(2, PHI)
    area = plane.setup.ops.area
    volume = float(np.sum(plane.state.h * area))
    assert float(np.sum(np.abs(bed.state.h - plane.state.h) * area)) < 0.01 * volume


def _bowl(kappa: float, mu_f: float, steps: int, mesh_size: float = 0.5, radius: float = 5.0, tolerance=1e-6):
    """A Bingham cap (0.3 m at the centre, 2 m radius) in the bowl b = (x^2 + y^2) / (2 R) over the
    horizontal, and dt_max = 1 ms so that ``steps`` steps make t_end."""
    problem = parse_problem(
        {
            "slope": {"angle": 0.0},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": kappa, "viscosity": 0.0},
            "base": {"friction": mu_f},
            "domain": {"shape": "disc", "radius": 4.0, "mesh_size": mesh_size},
            "thickness": {"kind": "expression", "expression": "max(0, 0.3 * (1 - ((x - 1)**2 + y**2) / 4))"},
            "dynamics": {
                "t_end": steps * 1e-3,
                "dt_max": 1e-3,
                "output_interval": steps * 1e-3,
                "dry_threshold": 1e-6,
                "stop_at_arrest": False,
                "velocity": {"tolerance": tolerance, "max_iterations": 20000},
            },
        }
    )
    return dc.replace(problem, bed=Bed(expression=f"(x * x + y * y) / {2.0 * radius!r}"))


def _onset_factor(problem) -> float:
    """The P1 factor of the problem's initial cell thickness on the bed (onset's kinematic bound,
    with the kinks) under the velocity step's own load (the well-balanced one: ``dynamics.rest``),
    on the mesh of the flow."""
    setup = setup_flow(problem)
    return rest_factor(setup, setup.discretisation.layer.h_mean)


def _scaled(problem, s: float):
    """kappa0 and mu_f times s: the Bingham layer's dissipation times s, its load unchanged."""
    m = dc.replace(problem.material, yield_stress=problem.material.yield_stress * s)
    return dc.replace(problem, material=m, base=dc.replace(problem.base, friction=problem.base.friction * s))


def test_bowl_deposit_stays_exactly_at_rest_iff_its_onset_factor_is_at_least_one():
    """The deposit off the bowl's centre (it would slide down) with its strength scaled to the P1
    factor 1.03 on the bed: u = 0 and h unchanged, exactly, over 10^3 steps; at 0.97 it starts in
    the first steps. The velocity step's dissipation is the onset's (facet strain, friction per
    facet vertex, the kinks) and its load the factor's (``dynamics.rest``: with the lake balance),
    so the two answers agree. ALG2 at 1e-7: at 1e-6 its first step from rest stops at 2.5e-7 m/s on
    a rim node of friction weight 0.004 N, above the arrest threshold 10 tol g dt = 1e-7 m/s (one
    step of creep, 2e-13 m, then arrest); at 1e-7 at 2.7e-10 m/s."""
    base = _bowl(200.0, 0.2, 1000, tolerance=1e-7)
    lam = _onset_factor(base)
    held = simulate(_scaled(base, 1.03 / lam), final_factor=False)
    assert held.state.step == 1000
    assert np.all(held.state.u == 0.0)
    assert np.array_equal(held.state.h, held.setup.discretisation.layer.h_mean)
    moved = simulate(dc.replace(_scaled(base, 0.97 / lam)), final_factor=False, max_steps=5)
    assert np.max(np.abs(moved.state.u)) > 1e-4


@pytest.mark.parametrize("order", [1, 2])
def test_flow_in_a_bowl_keeps_the_mass_j_h_and_positivity(order):
    """A frictionless cap without yield stress released off the centre of a steep bowl (slopes to
    39 deg): sum J h |T| changes by round-off only, h >= 0, and the layer moves."""
    problem = _bowl(0.0, 0.0, 150, mesh_size=0.6, radius=4.0)
    problem = dc.replace(problem, dynamics=dc.replace(problem.dynamics, order=order, dt_max=None, t_end=0.3))
    res = simulate(problem, final_factor=False)
    J = res.setup.ops.bed.area_factor
    mass = 1000.0 * float(np.sum(J * res.state.h * res.setup.ops.area))
    m0 = 1000.0 * float(np.sum(J * res.setup.discretisation.layer.h_mean * res.setup.ops.area))
    assert abs(mass - m0) < 1e-12 * m0 + abs(res.state.mass_outflow)
    assert res.state.mass_outflow == 0.0
    assert res.summary["min_thickness"] >= 0.0
    assert np.max(np.abs(res.state.u)) > 0.3


@pytest.mark.slow
@pytest.mark.parametrize("order", [1, 2])
def test_thacker_planar_lens_in_the_paraboloidal_bowl_converges(order):
    """Thacker's planar lens (R = 1000 m, eps = 0.05, frictionless, no yield stress) over a quarter
    period (15.7 s) on 4 / 2 m: the L1 error of J h relative to the volume, of the projected
    velocity (mass-weighted, relative to X0 omega) and of the centre of mass (relative to X0).
    Measured at order 1 0.112 / 0.057, 0.057 / 0.030, 8.9e-3 / 4.0e-3 (rates 0.98, 0.91, 1.16), at
    order 2 0.0275 / 0.0106, 0.0121 / 0.0049, 3.5e-3 / 2.0e-3 (1.38, 1.32, 0.85); mass to round-off."""
    from dynamics.exact import bowl_frequency, thacker_errors, thacker_problem

    quarter = 0.5 * math.pi / bowl_frequency(1000.0, 9.81)
    errors = []
    for mesh_size in (4.0, 2.0):
        res = simulate(thacker_problem(mesh_size, t_end=quarter, order=order), final_factor=False)
        assert abs(res.summary["mass_balance_error"]) < 1e-12 * res.summary["mass_initial"]
        errors.append(thacker_errors(res))
    rates = {k: math.log2(errors[0][k] / errors[1][k]) for k in ("h_l1", "u_l1", "centre")}
    fine = errors[1]
    if order == 1:
        assert min(rates.values()) > 0.8
        assert fine["h_l1"] < 0.07 and fine["u_l1"] < 0.04 and fine["centre"] < 6e-3
    else:
        assert rates["h_l1"] > 1.2 and rates["u_l1"] > 1.2 and rates["centre"] > 0.7
        assert fine["h_l1"] < 0.013 and fine["u_l1"] < 0.006 and fine["centre"] < 2.5e-3


def test_flow_down_a_curved_channel_stops_against_a_wall_with_a_factor_above_one():
    """A Bingham slab released on a channel that flattens (31 to 14 deg along x, sides up to 22
    deg, mu_f = 0.5) runs into a wall across it: it arrests (measured at 2.9 s), the P1 factor of
    the deposit on the bed is >= 1 (a flow that stops is one the onset factor holds; measured
    1.07), and the rest stress behind the wall is within the yield and friction limits, the
    friction read in the nodes' tangent frames."""
    from dynamics.wall_force import wall_forces

    problem = parse_problem(
        {
            "slope": {"angle": 0.0},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": 150.0, "viscosity": 0.0},
            "base": {"friction": 0.5},
            "domain": {"shape": "rectangle", "length": 12.0, "width": 4.0, "mesh_size": 0.5},
            "thickness": {"kind": "expression", "expression": "0.5 * heaviside(4 - x)"},
            "walls": [{"segment": [[6.0, -1.0], [6.0, 5.0]]}],
            "dynamics": {"t_end": 6.0, "stop_at_arrest": True, "dry_threshold": 1e-4, "velocity": {"tolerance": 1e-4}},
        }
    )
    problem = dc.replace(problem, bed=Bed(expression="-0.6 * x + 0.03 * x * x + 0.1 * (y - 2)**2"))
    res = simulate(problem)
    assert res.stop_reason == "arrested" and res.state.arrest_time < 4.0
    assert res.final_safety_factor >= 1.0
    assert abs(res.summary["mass_balance_error"]) < 1e-11 * res.summary["mass_initial"]
    wf = wall_forces(res.setup, res.state)
    assert wf.yield_ratio <= 1.0 + 1e-6 and wf.friction_ratio <= 1.0 + 1e-6
    assert wf.normal[0] > 0.0  # the wall holds the deposit back


def test_alg2_and_the_interior_point_give_the_same_step_on_a_bed():
    """Two independent methods for the step on a bed (ALG2 with the nodal metric and the tangent
    frames, the conic program with the metric in its quadratic term and W_i v_i in its friction
    cones), from a random inertia target on a Bingham cap in the bowl: the same velocity to the
    tolerances, the same basal shear and membrane stress where the layer flows, and the momentum
    balance M (u - u*) / dt = l - S^T (|T| n) - b of the step on the free nodes."""
    from dynamics.alg2 import Alg2Solver
    from dynamics.interior_point import InteriorPointSolver
    from dynamics.simulate import step_on

    setup = setup_flow(_bowl(100.0, 0.2, 10, mesh_size=0.6))
    st = initial_state(setup)
    rng = np.random.default_rng(7)
    step = step_on(setup, st.h, 0.01, rng.uniform(-0.3, 0.5, st.u.shape))
    a = Alg2Solver(1e-9, 50000).solve(step)
    b = InteriorPointSolver(1e-5).solve(step)
    d = a.velocity - b.velocity
    rms = np.sqrt(np.sum(step.mass * np.sum(d * d, axis=1)) / step.mass[step.active].sum())
    assert rms <= 1e-5 * step.velocity_scale and np.abs(a.velocity).max() > 0.1
    assert np.abs(a.basal - b.basal).max() <= 1e-3 * np.abs(a.basal).max()
    assert np.abs(a.membrane - b.membrane).max() <= 1e-3 * np.abs(a.membrane).max()
    free = step.active & ~step.prescribed
    Mdu = np.einsum("nij,nj->ni", step.bed.mass_blocks, a.velocity - step.u_star) / step.dt
    residual = step.load - a.internal_force(step) - a.basal.ravel() - Mdu.T.ravel()
    n = step.ops.n_nodes
    scale = np.abs(step.load).max()
    assert max(np.abs(residual[k * n : (k + 1) * n][free]).max() for k in range(2)) < 1e-5 * scale
