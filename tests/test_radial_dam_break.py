"""2D check: a cylinder of fluid (h0 = 1 m, radius 1 m) collapsing on flat frictionless ground, no
yield stress or viscosity, against an independent 1D radial reference written here: the
axisymmetric Saint-Venant equations

    (r h)_t + (r h u)_r = 0,    (r h u)_t + (r (h u^2 + g h^2 / 2))_r = g h^2 / 2

by finite volumes on rings (HLL fluxes, minmod reconstruction, Heun steps) on a fine grid. The
2D runs (structured triangles, first and second order) must converge to it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import velocity_solvers, with_solver

from dynamics.simulate import simulate
from onset.model import parse_problem

G = 9.81
R0, CENTRE, SIDE, T_END = 1.0, 3.5, 7.0, 0.3


def _hll(hl, ql, hr, qr):
    """HLL flux of (h, h u) between left and right states (dry states allowed)."""
    ul = np.where(hl > 1e-12, ql / np.maximum(hl, 1e-12), 0.0)
    ur = np.where(hr > 1e-12, qr / np.maximum(hr, 1e-12), 0.0)
    cl, cr = np.sqrt(G * hl), np.sqrt(G * hr)
    sl, sr = np.minimum(ul - cl, ur - cr), np.maximum(ul + cl, ur + cr)
    fl = np.stack([ql, ql * ul + 0.5 * G * hl * hl])
    fr = np.stack([qr, qr * ur + 0.5 * G * hr * hr])
    ul_, ur_ = np.stack([hl, ql]), np.stack([hr, qr])
    mid = (sr * fl - sl * fr + sl * sr * (ur_ - ul_)) / np.maximum(sr - sl, 1e-12)
    return np.where(sl >= 0, fl, np.where(sr <= 0, fr, mid)), np.maximum(np.abs(sl), np.abs(sr)).max()


def _minmod(a, b):
    return np.where(a * b > 0, np.sign(a) * np.minimum(np.abs(a), np.abs(b)), 0.0)


def radial_reference(n_cells: int, radius: float = 3.5, t_end: float = T_END):
    """(r_centres, h, u) at t_end of the axisymmetric dam break (see the module docstring)."""
    dr = radius / n_cells
    edges = np.linspace(0.0, radius, n_cells + 1)
    r = 0.5 * (edges[1:] + edges[:-1])
    vol = 0.5 * (edges[1:] ** 2 - edges[:-1] ** 2)
    h = np.where(r < R0, 1.0, 0.0)
    q = np.zeros(n_cells)

    def rates(h, q):
        u = np.where(h > 1e-12, q / np.maximum(h, 1e-12), 0.0)
        hp, up = np.pad(h, 1, mode="edge"), np.pad(u, 1, mode="edge")
        up[0] = -up[1]  # symmetry at r = 0
        sh, su = _minmod(hp[1:-1] - hp[:-2], hp[2:] - hp[1:-1]), _minmod(up[1:-1] - up[:-2], up[2:] - up[1:-1])
        hL, hR = h + 0.5 * sh, h - 0.5 * sh  # values at the right / left face of each cell
        uL, uR = u + 0.5 * su, u - 0.5 * su
        flux, speed = _hll(hL[:-1], hL[:-1] * uL[:-1], hR[1:], hR[1:] * uR[1:])
        F = np.zeros((2, n_cells + 1))
        F[:, 1:-1] = flux
        F[:, -1] = np.stack([hL[-1] * uL[-1], hL[-1] * uL[-1] ** 2 + 0.5 * G * hL[-1] ** 2])  # outflow
        F[1, 0] = 0.5 * G * hR[0] ** 2  # the centre: no mass flux, only the pressure
        rF = F * edges
        dh = -(rF[0, 1:] - rF[0, :-1]) / vol
        dq = (-(rF[1, 1:] - rF[1, :-1]) + 0.5 * G * h * h * dr) / vol
        return dh, dq, speed

    t = 0.0
    while t < t_end - 1e-12:
        _, _, speed = rates(h, q)
        dt = min(0.4 * dr / max(speed, 1e-12), t_end - t)
        dh, dq, _ = rates(h, q)
        h1, q1 = np.maximum(h + dt * dh, 0.0), q + dt * dq
        dh1, dq1, _ = rates(h1, q1)
        h, q = np.maximum(0.5 * (h + h1 + dt * dh1), 0.0), 0.5 * (q + q1 + dt * dq1)
        t += dt
    return r, h, np.where(h > 1e-8, q / np.maximum(h, 1e-8), 0.0)


def _problem(mesh_size: float, order: int):
    return parse_problem(
        {
            "slope": {"angle": 0.0},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": 0.0, "viscosity": 0.0},
            "base": {"friction": 0.0},
            "domain": {"shape": "rectangle", "length": SIDE, "width": SIDE, "mesh_size": mesh_size},
            "thickness": {
                "kind": "expression",
                "expression": f"heaviside({R0} - sqrt((x - {CENTRE})**2 + (y - {CENTRE})**2))",
            },
            "dynamics": {
                "t_end": T_END,
                "cfl": 0.45,
                "output_interval": T_END,
                "dry_threshold": 1e-6,
                "order": order,
                "stop_at_arrest": False,
                "alg2": {"tolerance": 1e-6, "max_iterations": 2000},
            },
        }
    )


@pytest.fixture(scope="module")
def reference():
    return radial_reference(1400)


def _l1_error(res, reference):
    """sum_T |h_T - h_ref(r_T)| |T| (m3) and the mass-weighted L1 error of the radial velocity (m/s)."""
    r_ref, h_ref, u_ref = reference
    mesh, st = res.setup.mesh, res.state
    xc = mesh.p[:, mesh.t].mean(axis=1)
    rc = np.hypot(xc[0] - CENTRE, xc[1] - CENTRE)
    eh = float(np.sum(np.abs(st.h - np.interp(rc, r_ref, h_ref)) * res.setup.ops.area))
    x = mesh.p - CENTRE
    rn = np.hypot(x[0], x[1])
    ur = np.where(rn > 0, (st.u[:, 0] * x[0] + st.u[:, 1] * x[1]) / np.maximum(rn, 1e-12), 0.0)
    mass = res.setup.ops.lumping @ st.h
    eu = float(np.sum(mass * np.abs(ur - np.interp(rn, r_ref, u_ref))) / np.sum(mass))
    return eh, eu


def test_radial_reference_is_converged_and_conserves_mass(reference):
    r, h, _ = reference
    r2, h2, _ = radial_reference(700)
    dr = r[1] - r[0]
    mass = 2 * math.pi * np.sum(h * r) * dr
    assert mass == pytest.approx(math.pi * R0**2, rel=2e-3)  # the initial step is resolved to dr
    diff = 2 * math.pi * np.sum(np.abs(np.interp(r, r2, h2) - h) * r) * dr
    assert diff < 0.01  # 10 times below the 2D errors it judges
    assert h[-1] == 0.0  # nothing has reached the edge of the domain


# measured (benchmarks/dynamics_accuracy.py): L1(h) 0.679 / 0.485 / 0.342 m3 (order 1) and
# 0.791 / 0.453 / 0.225 m3 (order 2) on 0.4 / 0.2 / 0.1 m; velocity 0.519 / 0.306 / 0.186 and
# 0.312 / 0.140 / 0.070 m/s
RATES = {1: (0.4, 0.6), 2: (0.7, 0.9)}  # (h, u) lower bounds of the observed rates


def _errors(order, mesh_sizes, reference, solver="alg2"):
    errors = []
    for ms in mesh_sizes:
        res = simulate(with_solver(_problem(ms, order), solver), final_factor=False)
        assert abs(res.summary["mass_balance_error"]) <= 1e-12 * res.summary["mass_initial"]
        assert res.summary["mass_outflow"] < 1e-3 * res.summary["mass_initial"]  # a thin film at most
        errors.append(_l1_error(res, reference))
    return errors


@pytest.mark.parametrize("solver", velocity_solvers(slow_interior_point=True))
@pytest.mark.parametrize("order", [1, 2])
def test_2d_collapse_converges_to_the_radial_reference(reference, order, solver):
    """L1 errors of h and of the radial velocity fall at the observed rates from 0.4 to 0.2 m."""
    e = _errors(order, (0.4, 0.2), reference, solver=solver)
    assert math.log2(e[0][0] / e[1][0]) > RATES[order][0]
    assert math.log2(e[0][1] / e[1][1]) > RATES[order][1]


@pytest.mark.slow
def test_2d_second_order_converges_at_rate_one():
    e = _errors(2, (0.2, 0.1), radial_reference(1400))
    assert math.log2(e[0][0] / e[1][0]) > 0.9 and math.log2(e[0][1] / e[1][1]) > 0.9
