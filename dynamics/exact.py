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


def _reference_run(t_end: float, order: int, dry_threshold: float = 1e-6) -> dict:
    """The ``[dynamics]`` table of a run compared with an exact solution: to ``t_end`` (s) at
    ``order``, one output at the end, no stop at arrest, the velocity step solved to 1e-6."""
    return {
        "t_end": t_end,
        "cfl": 0.45,
        "output_interval": t_end,
        "dry_threshold": dry_threshold,
        "order": order,
        "stop_at_arrest": False,
        "alg2": {"tolerance": 1e-6, "max_iterations": 2000},
    }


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
            "dynamics": _reference_run(t_end, order),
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


def block_dam_break_problem(
    mesh_size: float,
    angle: float = 30.0,
    friction: float = 0.55,
    t_end: float = 1.0,
    order: int = 2,
    half_width: float | None = None,
    dry_threshold: float = 1e-4,
):
    """2D Coulomb dam break of a block h0 = 1 m wide in y, with free lateral edges, on a plane
    of ``angle`` (deg) with friction ``friction`` < tan(angle): the block fills
    [up, dam] x [-b, b] of the rectangle [0, dam + ahead] x [-b, b] (every edge open), with
    c0 = sqrt(g cos(theta)), T = ``t_end`` and

        up = 0.1 c0 T,  dam = up + 0.6 c0 T,  ahead = 2.3 c0 T + m T^2 / 2,  b = 1.2 c0 T / 2.915

    (rounded up to whole multiples of ``mesh_size``, so that a row of nodes lies on y = 0 and
    one on x = dam). Along y = 0, away from the lateral edges, the fan of the front is
    Mangeney's (``dam_break``) near the thin front: the upslope end's rarefaction does not catch
    it by T, and the lateral edges move its 1 cm level by a fraction of a cell (0.19 cell on the
    0.6 m mesh at T = 1 s when b doubles; tests/test_thin_front.py). The 10 cm level feels the
    lateral edges more: take b several times larger for it. Returns (problem, x of the dam (m))."""
    from onset.model import parse_problem

    g_normal = 9.81 * math.cos(math.radians(angle))
    c0 = math.sqrt(g_normal)
    acc = g_normal * (math.tan(math.radians(angle)) - friction)
    cells = lambda length: mesh_size * math.ceil(length / mesh_size - 1e-9)  # noqa: E731
    up = cells(0.1 * c0 * t_end)
    dam = up + cells(0.6 * c0 * t_end)
    length = dam + cells(2.3 * c0 * t_end + 0.5 * acc * t_end**2)
    b = cells(1.2 * c0 * t_end / 2.915 if half_width is None else half_width)
    return parse_problem(
        {
            "slope": {"angle": angle},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": 0.0, "viscosity": 0.0},
            "base": {"friction": friction},
            "domain": {
                "shape": "rectangle",
                "origin": [0.0, -b],
                "length": length,
                "width": 2 * b,
                "mesh_size": mesh_size,
            },
            "thickness": {"kind": "expression", "expression": f"heaviside(x - {up!r}) * heaviside({dam!r} - x)"},
            "dynamics": _reference_run(t_end, order, dry_threshold),
        }
    ), dam


def centre_line_fronts(result, dam: float, levels=(1e-2, 1e-1)) -> dict:
    """Positions minus the exact ones (m) of the levels h = ``levels`` (m) on the centre line
    y = 0 of a run of ``block_dam_break_problem`` (or along a 1D run of ``dam_break_problem``,
    dam = ``dam_position``) at its final time: the furthest downslope crossing of the P1
    interpolant of the cell thickness (``dynamics.front``: the project's front) along the row of
    nodes on y = 0, against Mangeney's fan (``dam_break``, h0 = 1 m). Keys "front_<level>";
    "cell" is the largest node spacing on the line (m)."""
    from .front import front_geometry, nodal_thickness

    setup, st = result.setup, result.state
    law, mesh = setup.law, setup.mesh
    g_normal = law.normal_gravity
    acc = g_normal * (math.tan(law.angle_radians) - setup.problem.base.friction)
    on = np.arange(mesh.p.shape[1]) if mesh.p.shape[0] == 1 else np.flatnonzero(np.abs(mesh.p[1]) < 1e-9)
    on = on[np.argsort(mesh.p[0, on])]
    x = mesh.p[0, on]
    h = nodal_thickness(front_geometry(mesh), st.h)[on]
    fine = np.linspace(x[0], x[-1], 200 * len(x) + 1)
    he, _ = dam_break(fine, st.t, 1.0, dam, g_normal, acc)
    out = {"cell": float(np.max(np.diff(x)))}
    for level in levels:
        out[f"front_{level:g}"] = level_position(x, h, level, "front") - level_position(fine, he, level, "front")
    return out


# --- Flow on a bed (docs/bed.md, "Flow on a bed: reference solutions") ---------------------------
#
# Thacker (1981), in the classical shallow-water variables: the vertical depth H (m) over the bed
# z = b(x, y) and the horizontal velocity u (m/s), frictionless, in the paraboloidal bowl
# b = (x^2 + y^2) / (2 R). The project's model measures h normal to the bed and its mass per
# projected area is J h (J = sqrt(1 + |grad b|^2)): the model's own solution differs from these
# by terms of relative order |grad b|^2 (``thacker_model_variables``).


def bowl_frequency(radius: float, gravity: float) -> float:
    """omega = sqrt(g / R) (1/s): a point mass's small oscillation in the bowl, and the planar
    solution's; the radial (breathing) solution oscillates at 2 omega."""
    return math.sqrt(gravity / radius)


def thacker_planar(x, y, t: float, radius: float, h_centre: float, amplitude, gravity: float):
    """Thacker's planar solution: the lens H = max(0, h_c - |x - x_c(t)|^2 / (2 R)) translating
    rigidly with x_c = (X0 cos(omega t), Y0 sin(omega t)), u = dx_c/dt everywhere, omega =
    sqrt(g / R) (``amplitude`` = (X0, Y0) in m; Y0 = 0: the back-and-forth motion). Returns
    (H (m), u1, u2 (m/s)); u is the lens's velocity wherever H > 0 (0 on dry ground)."""
    X0, Y0 = amplitude
    w = bowl_frequency(radius, gravity)
    xc, yc = X0 * math.cos(w * t), Y0 * math.sin(w * t)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    H = np.maximum(0.0, h_centre - ((x - xc) ** 2 + (y - yc) ** 2) / (2.0 * radius))
    wet = H > 0.0
    return H, np.where(wet, -X0 * w * math.sin(w * t), 0.0), np.where(wet, Y0 * w * math.cos(w * t), 0.0)


def thacker_channel(x, t: float, radius: float, h_centre: float, amplitude: float, gravity: float):
    """The same in the parabolic channel b = x^2 / (2 R) (1D): (H, u) at x (m) and time t (s)."""
    H, u, _ = thacker_planar(
        x, np.zeros_like(np.asarray(x, dtype=float)), t, radius, h_centre, (amplitude, 0.0), gravity
    )
    return H, u


def thacker_radial(x, y, t: float, radius: float, h_centre: float, curvature: float, gravity: float):
    """Thacker's radially symmetric (breathing) solution, at rest at t = 0 with
    H = h0 - q0 r^2 / 2 (``h_centre`` h0 in m, ``curvature`` q0 in 1/m; q0 = 1/R is the lake at
    rest): with m(t) = ((1 + q0 R) + (1 - q0 R) cos(2 omega t)) / 2,

        H = max(0, h0 / m - q0 r^2 / (2 m^2)),   u = (dm/dt / (2 m)) (x, y)

    (the Ermakov-Pinney equation of the lens's scale l = sqrt(m)). Returns (H, u1, u2)."""
    w = bowl_frequency(radius, gravity)
    e = curvature * radius
    m = 0.5 * ((1.0 + e) + (1.0 - e) * math.cos(2.0 * w * t))
    dm = -w * (1.0 - e) * math.sin(2.0 * w * t)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    H = np.maximum(0.0, h_centre / m - curvature * (x * x + y * y) / (2.0 * m * m))
    wet = H > 0.0
    s = dm / (2.0 * m)
    return H, np.where(wet, s * x, 0.0), np.where(wet, s * y, 0.0)


def thacker_model_variables(H, grad_b):
    """The classical depth H (m) in the model's variables on a bed of gradient ``grad_b`` (..., dim):
    the thickness normal to the bed h = H / J and the mass per projected area J h = H, with
    J = sqrt(1 + |grad b|^2). Returns (h, J). The two models agree to relative order |grad b|^2."""
    c = np.asarray(grad_b, dtype=float)
    J = np.sqrt(1.0 + np.sum(c * c, axis=-1))
    return np.asarray(H, dtype=float) / J, J


# A point mass on a bed profile z(x) (``dynamics.thalweg_profile``): speed V along the bed,
#     dV/dt = g sin(phi) - mu_f (g cos(phi) + kappa V^2) sgn(V),   dx/dt = V cos(phi).
# From rest at x0 its kinetic energy E = V^2 / 2 obeys, in x (J = sqrt(1 + z'^2)),
#     dE/dx = -g z' - mu_f g - 2 mu_f kappa J E,
# so without the centripetal term E = g (z(x0) - z(x)) - mu_f g (x - x0): it stops on the
# energy line, at a horizontal travel L = H / mu_f for a drop H. The centripetal term (kappa > 0
# where the bed flattens) shortens the travel.


def point_mass_runout(profile, x0: float, friction: float, gravity: float, curvature: bool = True, x_max=1e4) -> float:
    """The horizontal position (m) where a point mass released at rest at x0 (where the bed is
    steeper than the friction) stops, from the energy equation above (DOP853, rtol 1e-12)."""
    from scipy.integrate import solve_ivp

    def rhs(x, E):
        d = profile.dz(np.array([x]))[0]
        k = profile.d2z(np.array([x]))[0] / (1.0 + d * d) if curvature else 0.0
        return [-gravity * d - friction * gravity - 2.0 * friction * k * E[0]]

    stop = lambda x, E: E[0]  # noqa: E731
    stop.terminal, stop.direction = True, -1
    eps = 1e-9
    E0 = [gravity * (-profile.dz(np.array([x0]))[0] - friction) * eps]  # one step of size eps from rest
    sol = solve_ivp(rhs, (x0 + eps, x_max), E0, method="DOP853", rtol=1e-12, atol=1e-14, events=stop)
    if not len(sol.t_events[0]):
        raise ValueError("the point mass does not stop before x_max")
    return float(sol.t_events[0][0])


def _point_mass_ode(profile, friction: float, gravity: float, curvature: bool, x0: float, speed: float, t_end: float):
    """solve_ivp of (x, V) from (x0, speed > 0) to its first stop (event V = 0) or t_end."""
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        x, V = y
        sn, cs = (float(a[0]) for a in profile.angles(np.array([x])))
        N = gravity * cs + (float(profile.curvature(np.array([x]))[0]) * V * V if curvature else 0.0)
        return [V * cs, gravity * sn - friction * max(N, 0.0) * math.copysign(1.0, V)]

    stop = lambda t, y: y[1]  # noqa: E731
    stop.terminal = True
    return solve_ivp(
        rhs, (0.0, t_end), [x0, speed], method="DOP853", rtol=1e-12, atol=1e-13, events=stop, dense_output=True
    )


def point_mass_path(profile, x0: float, speed: float, friction: float, gravity: float, times, curvature: bool = True):
    """(x (m), V (m/s)) at ``times`` (s, increasing) of a point mass started at x0 with the speed
    ``speed`` > 0, until its first stop (after it: nan). DOP853, rtol 1e-12."""
    times = np.asarray(times, dtype=float)
    sol = _point_mass_ode(profile, friction, gravity, curvature, x0, speed, float(times[-1]))
    t_stop = sol.t_events[0][0] if len(sol.t_events[0]) else math.inf
    xv = sol.sol(np.minimum(times, sol.t[-1]))
    late = times > t_stop
    return np.where(late, np.nan, xv[0]), np.where(late, np.nan, xv[1])


def point_mass_stop(profile, x0: float, speed: float, friction: float, gravity: float, curvature: bool = True):
    """(time (s), x (m)) of the first stop of a point mass started at x0 with the speed > 0."""
    sol = _point_mass_ode(profile, friction, gravity, curvature, x0, speed, 1e4)
    if not len(sol.t_events[0]):
        raise ValueError("the point mass does not stop")
    return float(sol.t_events[0][0]), float(sol.y_events[0][0][0])


def thacker_lens(radius: float, slope: float) -> tuple[float, float]:
    """The planar lens whose slope scale is ``slope`` = eps in the bowl of radius R: the amplitude
    X0 and the lens radius r0 both eps R / 2 (the bed's slope over the wet region stays <= eps),
    h_c = r0^2 / (2 R). Returns (X0 = r0, h_c) (m)."""
    r0 = 0.5 * slope * radius
    return r0, r0 * r0 / (2.0 * radius)


def thacker_problem(mesh_size: float, radius: float = 1000.0, slope: float = 0.05, t_end: float = 10.0, order: int = 1):
    """Thacker's planar lens (Y0 = 0, at rest at t = 0 at x_c = X0, ``thacker_lens``) as a flow
    problem on a bed (``_bowl_problem``) in a rectangle 20 % larger than the lens's path.
    Thacker's solution is the model's to the relative order slope^2 (docs/bed.md). The default
    R = 1000 m, eps = 0.05: a lens 50 m across and 0.31 m deep, period 2 pi sqrt(R / g) = 63 s."""
    X0, hc = thacker_lens(radius, slope)
    H = f"maximum({hc!r} - ((x - {X0!r})**2 + y**2) / {2.0 * radius!r}, 0.0)"
    return _bowl_problem(mesh_size, radius, 1.2 * 2.0 * X0, 1.2 * X0, H, t_end, order)


def thacker_radial_lens(radius: float, slope: float, expansion: float = 1.5) -> tuple[float, float]:
    """The breathing lens of ``thacker_radial`` with q0 R = ``expansion`` (> 1: it first spreads)
    whose widest shoreline is at r = slope R: returns (h0 (m), q0 (1/m)). Its shoreline is
    r_s = sqrt(2 h0 m(t) / q0), widest at m = max(1, q0 R)."""
    q0 = expansion / radius
    r0 = slope * radius / math.sqrt(max(1.0, expansion))
    return 0.5 * q0 * r0 * r0, q0


def thacker_radial_problem(
    mesh_size: float, radius: float = 1000.0, slope: float = 0.05, t_end: float = 10.0, order: int = 1
):
    """Thacker's breathing lens (``thacker_radial_lens``, at rest at t = 0) as a flow problem on
    the bowl (``_bowl_problem``), in a square 20 % larger than its widest shoreline."""
    h0, q0 = thacker_radial_lens(radius, slope)
    H = f"maximum({h0!r} - {0.5 * q0!r} * (x**2 + y**2), 0.0)"
    return _bowl_problem(mesh_size, radius, 1.2 * slope * radius, 1.2 * slope * radius, H, t_end, order)


def _bowl_problem(mesh_size: float, radius: float, half_x: float, half_y: float, H: str, t_end: float, order: int):
    """A flow problem on the bowl b = (x^2 + y^2) / (2 R) over a horizontal reference plane, in
    the rectangle [-half_x, half_x] x [-half_y, half_y] (m), with the classical depth H (an
    expression) as h = H / J normal to the bed; no friction, no yield stress, no viscosity."""
    import dataclasses

    from onset.model import parse_problem
    from onset.model.bed import Bed

    problem = parse_problem(
        {
            "slope": {"angle": 0.0},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": 0.0, "viscosity": 0.0},
            "base": {"friction": 0.0},
            "domain": {
                "shape": "rectangle",
                "origin": [-half_x, -half_y],
                "length": 2 * half_x,
                "width": 2 * half_y,
                "mesh_size": mesh_size,
            },
            "thickness": {"kind": "expression", "expression": f"{H} / sqrt(1 + (x**2 + y**2) / {radius * radius!r})"},
            "dynamics": _reference_run(t_end, order),
        }
    )
    return dataclasses.replace(problem, bed=Bed(expression=f"(x**2 + y**2) / {2.0 * radius!r}"))


def thacker_errors(result, radius: float = 1000.0, slope: float = 0.05, kind: str = "planar") -> dict:
    """Errors of a run of ``thacker_problem`` (``kind`` "planar") or ``thacker_radial_problem``
    ("radial") at its final time t against Thacker's solution in the model's variables: the L1
    error of the mass per projected area J h against H over the cells relative to the volume
    (-); the mass-weighted L1 error of the projected velocity over the nodes where the exact H
    > 1 % of its maximum, relative to the speed scale (X0 omega; slope R omega) (-); and
    "centre": the centre of mass's x minus X0 cos(omega t), relative to X0 (planar), or the
    mass-weighted root mean square radius against the exact r_s / sqrt(3), relative (radial) (-)."""
    from onset.fem.bed import problem_facets

    setup, st = result.setup, result.state
    g = setup.problem.slope.gravity
    w = bowl_frequency(radius, g)
    if kind == "planar":
        X0, hc = thacker_lens(radius, slope)
        exact = lambda x, y: thacker_planar(x, y, st.t, radius, hc, (X0, 0.0), g)  # noqa: E731
        scale = X0 * w
    else:
        h0, q0 = thacker_radial_lens(radius, slope)
        exact = lambda x, y: thacker_radial(x, y, st.t, radius, h0, q0, g)  # noqa: E731
        scale = slope * radius * w
    mesh, area = setup.mesh, setup.ops.area
    J = problem_facets(setup.problem, mesh).area_factor
    xc, yc = (mesh.p[k][mesh.t].mean(axis=0) for k in (0, 1))
    He = exact(xc, yc)[0]
    Hn, un, vn = exact(mesh.p[0], mesh.p[1])
    mass = J * st.h * area
    w_nodes = np.bincount(mesh.t.ravel(), weights=np.tile(mass / 3.0, 3), minlength=mesh.p.shape[1])
    wet = Hn > 0.01 * Hn.max()
    du = np.hypot(st.u[:, 0] - un, st.u[:, 1] - vn)
    if kind == "planar":
        centre = (mass @ xc / mass.sum() - X0 * math.cos(w * st.t)) / X0
    else:
        m = 0.5 * ((1.0 + q0 * radius) + (1.0 - q0 * radius) * math.cos(2.0 * w * st.t))
        r_rms = math.sqrt(float(mass @ (xc * xc + yc * yc)) / mass.sum())
        centre = r_rms / math.sqrt(2.0 * h0 * m / q0 / 3.0) - 1.0
    return {
        "h_l1": float(np.sum(np.abs(J * st.h - He) * area) / np.sum(He * area)),
        "u_l1": float(np.sum((du * w_nodes)[wet]) / np.sum(w_nodes[wet]) / scale),
        "centre": float(centre),
    }


def thacker_channel_problem(
    mesh_size: float, radius: float = 10.0, slope: float = 0.1, t_end: float = 1.0, order: int = 1
):
    """Thacker's lens across the parabolic channel b = x^2 / (2 R) as an interval problem (the
    mesh's x = 0 at the profile's x = -length / 2, ``thacker_channel_shift``), at rest at t = 0
    at x_c = X0 (``thacker_lens``), h = H / J, no friction. Its reference in the model's own
    variables is dynamics.thalweg_reference on ``thalweg_profile.parabola_profile(R)``."""
    import dataclasses

    from onset.model import parse_problem
    from onset.model.bed import Bed

    X0, hc = thacker_lens(radius, slope)
    shift = thacker_channel_shift(radius, slope)
    X = f"(x + {shift!r})"
    H = f"maximum({hc!r} - ({X} - {X0!r})**2 / {2.0 * radius!r}, 0.0)"
    problem = parse_problem(
        {
            "slope": {"angle": 0.0},
            "material": {"law": "bingham", "density": 1000.0, "yield_stress": 0.0, "viscosity": 0.0},
            "base": {"friction": 0.0},
            "domain": {"shape": "interval", "length": -2.0 * shift, "mesh_size": mesh_size},
            "thickness": {"kind": "expression", "expression": f"{H} / sqrt(1 + {X}**2 / {radius * radius!r})"},
            "dynamics": _reference_run(t_end, order, dry_threshold=1e-8),
        }
    )
    return dataclasses.replace(problem, bed=Bed(expression=f"{X}**2 / {2.0 * radius!r}"))


def thacker_channel_shift(radius: float = 10.0, slope: float = 0.1) -> float:
    """The profile's x at the mesh's x = 0 in ``thacker_channel_problem`` (m): -1.2 (X0 + r0)."""
    return -1.2 * 2.0 * thacker_lens(radius, slope)[0]
