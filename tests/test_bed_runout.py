"""The run-out on a bed (docs/bed.md, "Flow on a bed: reference solutions"): a Coulomb mass
released on a 35 deg slope that flattens (a circular arc of radius 10 m) into a horizontal run-out
zone, mu_f = tan 22 deg. It stops there; its centre of mass travels less than the energy line
(H / mu_f for a point mass without the centripetal term) by about the centripetal friction's work,
and close to the point mass with it; the fine 1D reference (dynamics.thalweg_reference) converges;
the project's 1D flow on the same bed (a shape = "interval" problem with [bed]) against it at
several mesh sizes (slow)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dynamics.exact import point_mass_runout
from dynamics.thalweg_profile import runout_profile
from dynamics.thalweg_reference import ThalwegFlow, held, release, run

G = 9.81
ANGLE, RADIUS = 35.0, 10.0  # the slope (deg) and the arc's radius (m); the flat zone is x >= 0
MU = math.tan(math.radians(22.0))
CENTRE, HALF, H_MAX = -20.0, 4.0, 0.5  # the release: a parabolic cap (x, half-length, thickness: m)
PROFILE = runout_profile(ANGLE, RADIUS)


def cap(x):
    """The release thickness normal to the bed (m) at horizontal x (m)."""
    return H_MAX * np.maximum(1.0 - ((np.asarray(x, dtype=float) - CENTRE) / HALF) ** 2, 0.0)


def reference(cells: int, curvature: bool = True):
    """The 1D reference run to arrest: (run, initial state)."""
    s0 = release(PROFILE, cap, CENTRE - HALF, CENTRE + HALF, cells)
    return run(ThalwegFlow(PROFILE, MU, curvature=curvature), s0, 60.0), s0


def _travel(r, s0):
    """(centre-of-mass horizontal travel L_c, drop H_c) (m)."""
    (x0, z0), (x1, z1) = s0.centre_of_mass(PROFILE), r.state.centre_of_mass(PROFILE)
    return x1 - x0, z0 - z1


def test_the_mass_stops_in_the_runout_zone_short_of_the_energy_line():
    """The reference (80 cells) stops (every node at rest and held) with its front and centre of
    mass in the flat zone and all of it where the bed is flatter than the friction angle. With the
    centripetal term its centre of mass travels L_c = 24.4 m for a drop H_c = 11.8 m, 17 % short
    of the energy line H_c / mu_f = 29.2 m: the energy line less the centripetal friction's work
    W_c / (mu_f g m) (25.07 m, the point mass's run-out with the centripetal term to 1e-3) is
    within 4 % of L_c; the rest is the pressure's spreading and the bores. Without the centripetal
    term L_c is within 3 % of the energy line, below it. The friction's work without its
    centripetal part is mu_f g sum m dx: at least mu_f g m L_c (equal if no part moves back)."""
    r, s0 = reference(80)
    assert r.arrested and held(ThalwegFlow(PROFILE, MU), r.state) and r.state.m.sum() == s0.m.sum()
    assert r.state.x[-1] > 0.0 and r.state.centre_of_mass(PROFILE)[0] > 0.0
    assert -PROFILE.dz(r.state.x[0]) < MU  # the rear too: tan(phi) < mu_f there
    L, H = _travel(r, s0)
    m = float(s0.m.sum())
    line = H / MU
    corrected = line - r.centripetal_work / (MU * G * m)
    assert 0.96 * corrected < L < corrected < 0.9 * line
    x0 = s0.centre_of_mass(PROFILE)[0]
    assert point_mass_runout(PROFILE, x0, MU, G) - x0 == pytest.approx(corrected, rel=3e-3)
    base = (r.friction_work - r.centripetal_work) / (MU * G * m)
    assert L <= base < 1.02 * L
    flat, s0 = reference(80, curvature=False)
    Lf, Hf = _travel(flat, s0)
    assert 0.97 * Hf / MU < Lf < Hf / MU and flat.centripetal_work == 0.0


@pytest.mark.slow
def test_reference_runout_converges():
    """Self-convergence of the reference on 50 / 100 / 200 / 400 / 800 cells: the centre of mass
    at rest (differences to the finest falling at least like the cell size) and the front (within
    3 cm of the finest from 200 cells). The error table is in the development note."""
    runs = {n: reference(n) for n in (50, 100, 200, 400, 800)}
    com = {n: r.state.centre_of_mass(PROFILE)[0] for n, (r, _) in runs.items()}
    front = {n: r.state.x[-1] for n, (r, _) in runs.items()}
    err = [abs(com[n] - com[800]) for n in (50, 100, 200)]
    assert err[0] / err[2] > 4.0 and err[2] < 0.01
    assert all(abs(front[n] - front[800]) < 0.03 for n in (200, 400))
    assert all(r.arrested for r, _ in runs.values())


# --- The project's 1D flow on the bed against the reference ---------------------------------------

SHIFT = CENTRE - HALF - 1.0  # the mesh's x = 0 at this profile x (m)
LENGTH = 40.0  # the mesh interval [0, LENGTH] (m): the profile's x from SHIFT to SHIFT + LENGTH


def project_problem(mesh_size: float, order: int = 1):
    """The same release and bed as a shape = "interval" problem (horizontal reference plane)."""
    from onset.model import parse_problem
    from onset.model.bed import Bed

    X = f"(x + {SHIFT!r})"
    problem = parse_problem(
        {
            "slope": {"angle": 0.0},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": 0.0, "viscosity": 0.0},
            "base": {"friction": MU},
            "domain": {"shape": "interval", "length": LENGTH, "mesh_size": mesh_size},
            "thickness": {
                "kind": "expression",
                "expression": f"{H_MAX!r} * maximum(1 - (({X} - {CENTRE!r}) / {HALF!r})**2, 0)",
            },
            "dynamics": {
                "t_end": 30.0,
                "cfl": 0.45,
                "output_interval": 30.0,
                "dry_threshold": 1e-4,
                "order": order,
                "stop_at_arrest": True,
            },
        }
    )
    return dataclasses.replace(problem, bed=Bed(expression=PROFILE.expression(SHIFT)))


def project_runout(mesh_size: float, order: int = 1) -> dict:
    """The project's run to arrest: centre of mass (profile x, m; mass J h per projected length),
    front (the furthest wet node, profile x, m), arrest time (s), mass error (kg)."""
    from dynamics.simulate import simulate
    from onset.fem.bed import problem_facets

    res = simulate(project_problem(mesh_size, order), final_factor=False)
    setup, st = res.setup, res.state
    J = problem_facets(setup.problem, setup.mesh).area_factor
    xc = setup.mesh.p[0][setup.mesh.t].mean(axis=0) + SHIFT
    w = J * st.h * setup.ops.area
    return {
        "centre": float(w @ xc / w.sum()),
        "front": float(st.runout + SHIFT),
        "arrest": st.arrest_time,
        "mass_error": float(res.summary["mass_balance_error"]),
    }


@pytest.mark.slow
@pytest.mark.parametrize("order", [1, 2])
def test_project_runout_converges_to_the_reference(order):
    """The project's 1D flow on the bed at 0.4 / 0.2 / 0.1 m against the reference (400 cells:
    centre of mass at rest 4.3415 m, front 8.5047 m, arrest 7.775 s). Measured (profile x):
    centre of mass -0.410 / -0.231 / -0.126 m at order 1 (rates 0.83, 0.88), -0.243 / -0.117 /
    -0.060 m at order 2 (1.05, 0.95); front (the furthest wet vertex, in steps of a cell) -0.30 /
    -0.50 / -0.40 m at order 1, -0.30 / -0.30 / -0.10 m at order 2; arrest 8.016 / 7.650 / 7.690 s
    and 7.758 / 7.755 / 7.793 s."""
    r, s0 = reference(400)
    ref_c, ref_f = r.state.centre_of_mass(PROFILE)[0], r.state.x[-1]
    runs = [project_runout(dx, order) for dx in (0.4, 0.2, 0.1)]
    assert all(p["arrest"] is not None and abs(p["mass_error"]) < 1e-9 for p in runs)
    ec = [p["centre"] - ref_c for p in runs]
    assert all(e < 0 for e in ec) and min(math.log2(a / b) for a, b in zip(ec[:-1], ec[1:])) > 0.7
    assert abs(ec[-1]) < (0.15 if order == 1 else 0.08)
    assert abs(runs[-1]["front"] - ref_f) < (0.5 if order == 1 else 0.2)
    assert all(abs(p["arrest"] - r.state.t) < 0.3 for p in runs)
