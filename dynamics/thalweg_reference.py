"""An independent fine 1D reference for a shallow Coulomb flow along a curved bed profile z(x):
a Lagrangian finite-volume scheme in arc length (docs/bed.md, "Flow on a bed: reference
solutions"). It shares no code with the project's flow solver (Eulerian, staggered, P1 + ALG2).

The model (Savage-Hutter along the thalweg, h normal to the bed, V the speed along it, s the arc
length, phi the downslope angle and kappa the curvature of ``dynamics.thalweg_profile``):

    d/dt h + d/ds (h V) = 0
    d/dt (h V) + d/ds (h V^2 + g cos(phi) h^2 / 2) = g sin(phi) h - mu_f (g cos(phi) + kappa V^2) h sgn(V)

(|friction| <= mu_f N h at rest, N = g cos(phi) + kappa V^2 the normal force per unit mass with
the centripetal term). The pressure is g_n h^2 / 2 with the bed's own normal gravity, as in the
project's model.

Scheme: the layer is cut into n Lagrangian cells of fixed volume m_k (per unit width, m2) between
nodes at horizontal positions x_0 < ... < x_n; a cell's thickness is h_k = m_k / ds_k (ds_k its arc
length). The nodes carry the speed V and half of each neighbouring cell's volume, M_k, so mass is
conserved exactly and the fronts are the end nodes (no dry threshold, no film). Per node

    M_k dV_k/dt = P_{k-1} - P_k + M_k g sin(phi_k) - friction,   P_k = g cos(phi_k) h_k^2 / 2 + Q_k
    dx_k/dt = V_k cos(phi(x_k))

(P = 0 beyond the free ends; Q_k = h_k (c2 dV^2 + c1 c_k |dV|) in cells under compression, dV =
V_{k+1} - V_k < 0, the von Neumann-Richtmyer viscosity that carries the bores). Time: velocity
Verlet (kick-drift-kick); each half kick adds the conservative forces and then applies the
friction implicitly, V <- sgn(V*) max(0, |V*| - dt/2 mu_f N): a node at rest whose other forces
stay within mu_f N M stays exactly at rest (exact Coulomb arrest). dt = cfl * min ds_k / (c_k (1
+ c1) + 2 c2 |dV_k|), at most ``max_step``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .thalweg_profile import BedProfile

G_DEFAULT = 9.81


@dataclass(frozen=True)
class ThalwegFlow:
    """The flow's data: bed profile, basal friction mu_f (-), gravity (m/s2); ``pressure`` and
    ``curvature`` switch those terms off (False: independent point masses; no centripetal term);
    CFL number and the viscosity coefficients c2, c1 (-); ``max_step`` (s)."""

    profile: BedProfile
    friction: float
    gravity: float = G_DEFAULT
    pressure: bool = True
    curvature: bool = True
    cfl: float = 0.4
    viscosity_quadratic: float = 1.0
    viscosity_linear: float = 0.3
    max_step: float = 0.01


@dataclass(frozen=True)
class ThalwegState:
    """Time t (s), node positions x (n+1,) (m, horizontal), node speeds V (n+1,) along the bed
    (m/s, > 0 downstream), cell volumes m (n,) per unit width (m2)."""

    t: float
    x: np.ndarray
    V: np.ndarray
    m: np.ndarray

    def arc_lengths(self, profile: BedProfile) -> np.ndarray:
        return profile.arc_length(self.x[:-1], self.x[1:])

    def thickness(self, profile: BedProfile) -> tuple[np.ndarray, np.ndarray]:
        """(cell midpoints x (m), cell thickness h normal to the bed (m))."""
        return 0.5 * (self.x[:-1] + self.x[1:]), self.m / self.arc_lengths(profile)

    def centre_of_mass(self, profile: BedProfile) -> tuple[float, float]:
        """(x, z) of the centre of mass (m): the cells' volumes at their midpoints."""
        xm = 0.5 * (self.x[:-1] + self.x[1:])
        total = float(self.m.sum())
        return float(self.m @ xm) / total, float(self.m @ profile.z(xm)) / total


@dataclass(frozen=True)
class ThalwegRun:
    """The final state, whether it is at rest (every V = 0 and every node held by friction), the
    steps, and per step: times, centre-of-mass x, front and rear x (m), the friction's work and
    its centripetal part per unit width and density (m3/s2)."""

    state: ThalwegState
    arrested: bool
    steps: int
    times: np.ndarray
    centre: np.ndarray
    front: np.ndarray
    rear: np.ndarray
    friction_work: float
    centripetal_work: float


def release(
    profile: BedProfile, thickness, x_left: float, x_right: float, cells: int, speed: float = 0.0, cluster: float = 0.0
):
    """A layer of thickness ``thickness(x)`` (m, normal to the bed; a vectorised function of the
    horizontal x) on [x_left, x_right] in ``cells`` cells, all nodes at the speed ``speed`` (m/s).
    Cells of equal horizontal length, or with ``cluster`` = c in (0, 1] graded towards both ends
    (x = x_left + (x_right - x_left) (xi - c sin(2 pi xi) / (2 pi)), xi uniform: cells about
    (1 - c) times shorter at the ends), which resolves the thin tips of the fronts. Cell volumes by
    3-point Gauss of h sqrt(1 + z'^2)."""
    xi = np.linspace(0.0, 1.0, cells + 1)
    x = x_left + (x_right - x_left) * (xi - cluster * np.sin(2.0 * np.pi * xi) / (2.0 * np.pi))
    gx = np.array([0.5 - 0.5 * np.sqrt(0.6), 0.5, 0.5 + 0.5 * np.sqrt(0.6)])
    gw = np.array([5.0, 8.0, 5.0]) / 18.0
    xq = x[:-1, None] + np.diff(x)[:, None] * gx
    d = profile.dz(xq)
    m = np.diff(x) * ((np.asarray(thickness(xq), dtype=float) * np.sqrt(1.0 + d * d)) @ gw)
    return ThalwegState(t=0.0, x=x, V=np.full(cells + 1, float(speed)), m=m)


def _node_masses(m: np.ndarray) -> np.ndarray:
    M = np.zeros(len(m) + 1)
    M[:-1] += 0.5 * m
    M[1:] += 0.5 * m
    return M


def _forces(flow: ThalwegFlow, x: np.ndarray, V: np.ndarray, m: np.ndarray, M: np.ndarray):
    """(acceleration without friction (m/s2), the normal force per unit mass without the
    centripetal term g cos(phi) (m/s2), the curvature kappa (1/m; 0 without the centripetal term),
    the stable step (s)) at nodes x with speeds V."""
    prof, g = flow.profile, flow.gravity
    ds = prof.arc_length(x[:-1], x[1:])
    h = m / ds
    cos_c = prof.angles(0.5 * (x[:-1] + x[1:]))[1]
    c = np.sqrt(g * cos_c * h)
    dV = np.diff(V)
    F = np.zeros(len(x))
    dt = flow.max_step
    if flow.pressure:
        squeeze = np.minimum(dV, 0.0)
        viscous = h * (flow.viscosity_quadratic * squeeze**2 - flow.viscosity_linear * c * squeeze)
        press = 0.5 * g * cos_c * h * h + viscous
        F[1:] += press
        F[:-1] -= press
        speed = c * (1.0 + flow.viscosity_linear) + 2.0 * flow.viscosity_quadratic * np.abs(dV)
        with np.errstate(divide="ignore"):
            dt = min(dt, flow.cfl * float(np.min(ds / np.maximum(speed, 1e-300))))
    sin_n, cos_n = prof.angles(x)
    kappa = prof.curvature(x) if flow.curvature else np.zeros_like(x)
    return F / M + g * sin_n, g * cos_n, kappa, dt


def _half(flow: ThalwegFlow, V, acc, N0, kappa, M, dt: float, work: np.ndarray, implicit: bool):
    """Half a kick: V* = V + dt acc, then the Coulomb friction over dt with the normal force
    N = g cos(phi) + kappa V^2 at the start V (``implicit`` False) or at the end (True: for
    |V*| > dt mu_f g cos(phi), |V| = r - dt mu_f kappa V^2 with r = |V*| - dt mu_f g cos(phi), so
    |V| = 2 r / (1 + sqrt(1 + 4 dt mu_f kappa r)); kappa >= 0 there, else the start's V). The
    first half kick explicit and the second implicit make the step symmetric (second order).
    Adds the friction's work (its impulse times the mean of the speeds before and after; per
    unit width and density, m3/s2) and its centripetal share to ``work``."""
    mu = flow.friction
    Vs = V + dt * acc
    Nc = kappa * V * V
    Vn = np.sign(Vs) * np.maximum(np.abs(Vs) - dt * mu * np.maximum(N0 + Nc, 0.0), 0.0)
    if implicit and flow.curvature:
        r = np.abs(Vs) - dt * mu * N0
        ok = (kappa >= 0.0) & (r > 0.0)
        a = dt * mu * np.where(ok, kappa, 0.0)
        Vi = np.sign(Vs) * 2.0 * np.maximum(r, 0.0) / (1.0 + np.sqrt(1.0 + 4.0 * a * np.maximum(r, 0.0)))
        Vn = np.where(ok | (kappa >= 0.0), np.where(r > 0.0, Vi, 0.0), Vn)
        Nc = np.where(kappa >= 0.0, kappa * Vn * Vn, Nc)
    w = M * (Vs - Vn) * 0.5 * (V + Vn)  # the friction's impulse times the mean speed (0 at rest)
    N = np.maximum(N0 + Nc, 0.0)
    work[0] += float(w.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        work[1] += float(np.sum(np.where(N > 0.0, w * np.minimum(Nc, N) / N, 0.0)))
    return Vn


def _drift(flow: ThalwegFlow, x: np.ndarray, V: np.ndarray, dt: float) -> np.ndarray:
    """x + dt V cos(phi), cos(phi) at the midpoint of the step (second order)."""
    cos0 = flow.profile.angles(x)[1]
    return x + dt * V * flow.profile.angles(x + 0.5 * dt * V * cos0)[1]


def step(flow: ThalwegFlow, state: ThalwegState, dt: float | None = None, dt_cap: float = np.inf):
    """One kick-drift-kick step of length dt (None: the stable step, at most dt_cap). Returns
    (the new state, [the friction's work, its centripetal part] over the step (m3/s2))."""
    M = _node_masses(state.m)
    acc, N0, kappa, dt_stable = _forces(flow, state.x, state.V, state.m, M)
    dt = min(dt_stable, dt_cap) if dt is None else min(dt, dt_cap)
    work = np.zeros(2)
    Vh = _half(flow, state.V, acc, N0, kappa, M, 0.5 * dt, work, implicit=False)
    x = _drift(flow, state.x, Vh, dt)
    if flow.pressure and np.any(np.diff(x) <= 0.0):
        raise FloatingPointError("thalweg reference: cells inverted (step too large)")
    acc, N0, kappa, _ = _forces(flow, x, Vh, state.m, M)
    V = _half(flow, Vh, acc, N0, kappa, M, 0.5 * dt, work, implicit=True)
    return ThalwegState(t=state.t + dt, x=x, V=V, m=state.m), work


def held(flow: ThalwegFlow, state: ThalwegState) -> bool:
    """True when every node is at rest and the friction can hold it: |acc| <= mu_f N."""
    if np.any(state.V != 0.0):
        return False
    M = _node_masses(state.m)
    acc, N0, _, _ = _forces(flow, state.x, state.V, state.m, M)
    return bool(np.all(np.abs(acc) <= flow.friction * N0))


def run(flow: ThalwegFlow, state: ThalwegState, t_end: float, until_arrest: bool = True, dt: float | None = None):
    """Steps to t_end (the last step shortened to land on it), or until the layer is at rest
    and held (``until_arrest``). ``dt``: a fixed step instead of the stable one."""
    times, centre, front, rear = [state.t], [state.centre_of_mass(flow.profile)[0]], [state.x[-1]], [state.x[0]]
    work = np.zeros(2)
    arrested, steps = False, 0
    while state.t < t_end * (1.0 - 1e-14):
        state, w = step(flow, state, dt, dt_cap=t_end - state.t)
        work += w
        steps += 1
        times.append(state.t)
        centre.append(state.centre_of_mass(flow.profile)[0])
        front.append(state.x[-1])
        rear.append(state.x[0])
        if until_arrest and not np.any(state.V) and held(flow, state):
            arrested = True
            break
    return ThalwegRun(
        state=state,
        arrested=arrested,
        steps=steps,
        times=np.array(times),
        centre=np.array(centre),
        front=np.array(front),
        rear=np.array(rear),
        friction_work=float(work[0]),
        centripetal_work=float(work[1]),
    )
