"""Exact solutions of the shallow flow without yield stress or viscosity (docs/model.md, section
5, "Dam breaks"; docs/dynamics_scheme.md): references for the convergence tests.

Ritter (1892): a dam at x_d holding h0, dry ground ahead, flat and frictionless. With
c0 = sqrt(g' h0), g' = g cos(theta), and xi = (x - x_d) / t:

    h = h0,                    u = 0                    for xi <= -c0
    h = (2 c0 - xi)^2 / (9 g'), u = 2 (c0 + xi) / 3     for -c0 <= xi <= 2 c0
    h = 0                                               for xi >= 2 c0

Mangeney, Heinrich and Roche (2000): on a plane of angle theta with Coulomb friction mu_f < tan
theta, the same fan in the frame moving with the acceleration m = g cos(theta) (tan(theta) - mu_f):
x -> x - m t^2 / 2, u -> u - m t (everything moves downslope, so the friction is -mu_f g' h e1).
"""

from __future__ import annotations

import math

import numpy as np


def dam_break(x, t: float, h0: float, x_dam: float, gravity_normal: float, acceleration: float = 0.0):
    """(h, u) of the dam break at positions x (m) and time t > 0 (s); acceleration m (m/s2)."""
    x = np.asarray(x, dtype=float)
    c0 = math.sqrt(gravity_normal * h0)
    xi = (x - x_dam - 0.5 * acceleration * t * t) / t
    fan = (xi > -c0) & (xi < 2.0 * c0)
    h = np.where(xi <= -c0, h0, 0.0)
    h = np.where(fan, (2.0 * c0 - xi) ** 2 / (9.0 * gravity_normal), h)
    u = np.where(fan, 2.0 * (c0 + xi) / 3.0, 0.0) + acceleration * t
    u = np.where(xi >= 2.0 * c0, 0.0, u)
    return h, u


def level_position(x, h, level: float, side: str) -> float:
    """Where a profile h(x) (sorted x) crosses ``level``, by linear interpolation: the furthest
    crossing downstream (side = "front") or the first one upstream (side = "rear", where it first
    falls below the level)."""
    x, h = np.asarray(x, dtype=float), np.asarray(h, dtype=float)
    above = h > level
    if side == "front":
        k = np.flatnonzero(above[:-1] & ~above[1:])
        k = k[-1] if len(k) else None
    else:
        k = np.flatnonzero(above[:-1] & ~above[1:])
        k = k[0] if len(k) else None
    if k is None:
        return math.nan
    return float(x[k] + (level - h[k]) * (x[k + 1] - x[k]) / (h[k + 1] - h[k]))


def dam_position(t_end: float) -> float:
    """x of the dam in ``dam_break_problem`` (m): 12 m per second of flow (at least 12 m), far
    enough from the wall at x = 0 that the wall's disturbance (speed u + c) stays behind the fan."""
    return 12.0 * max(1.0, t_end)


def dam_break_problem(mesh_size: float, angle: float = 0.0, friction: float = 0.0, t_end: float = 1.0, order: int = 1):
    """1D dam break on [0, dam + 14 m per second]: h0 = 1 m behind the dam (``dam_position``),
    dry ahead, no yield stress, no viscosity, a wall at x = 0, open downstream end."""
    from onset.model import parse_problem

    dam = dam_position(t_end)
    return parse_problem(
        {
            "slope": {"angle": angle},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": 0.0, "viscosity": 0.0},
            "base": {"friction": friction},
            "domain": {"shape": "interval", "length": dam + 14.0 * max(1.0, t_end), "mesh_size": mesh_size},
            "thickness": {"kind": "expression", "expression": f"heaviside({dam} - x)"},
            "walls": [{"position": 0.0}],
            "dynamics": {
                "t_end": t_end,
                "cfl": 0.45,
                "output_interval": t_end,
                "dry_threshold": 1e-6,
                "order": order,
                "stop_at_arrest": False,
                "alg2": {"tolerance": 1e-6, "max_iterations": 2000},
            },
        }
    )


def dam_break_errors(result, front_level: float = 1e-3, rear_level: float = 0.99) -> dict:
    """Errors of a 1D dam-break run against ``dam_break`` at its final time: L1 of h over the
    cells and of u over the nodes where the exact h > 1 cm (m2/s... m2 and m2/s), and the
    positions of the front (h = front_level) and of the rear (h = rear_level) minus the exact
    ones (m). Only x > (rear of the fan) - 4 m counts (the wall's disturbance stays behind)."""
    setup, st = result.setup, result.state
    law = setup.law
    g_normal = law.normal_gravity
    acc = g_normal * (math.tan(law.angle_radians) - setup.problem.base.friction)
    t = st.t
    dam = dam_position(setup.settings.t_end)
    mesh = setup.mesh
    xc = mesh.p[0][mesh.t].mean(axis=0)
    oc = np.argsort(xc)
    xc, h = xc[oc], st.h[oc]
    xn = mesh.p[0]
    on = np.argsort(xn)
    xn, u = xn[on], st.u[on, 0]
    he, _ = dam_break(xc, t, 1.0, dam, g_normal, acc)
    hn, ue = dam_break(xn, t, 1.0, dam, g_normal, acc)
    x0 = dam + 0.5 * acc * t * t - math.sqrt(g_normal) * t - 4.0
    wc, wn = xc > x0, (xn > x0) & (hn > 1e-2)
    dx_c = np.diff(mesh.p[0][mesh.t], axis=0)[0][oc]
    dx_n = np.gradient(xn)
    return {
        "h_l1": float(np.sum((np.abs(h - he) * np.abs(dx_c))[wc])),
        "u_l1": float(np.sum((np.abs(u - ue) * dx_n)[wn])),
        "front": level_position(xc, h, front_level, "front") - level_position(xc, he, front_level, "front"),
        "rear": level_position(xc[wc], h[wc], rear_level, "rear") - level_position(xc[wc], he[wc], rear_level, "rear"),
    }
