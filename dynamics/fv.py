"""Thickness update by first-order upwind finite volumes (MODEL.md section 5, step 2).

h is piecewise constant per cell (triangles, or intervals in 1D). For every facet e
with unit normal n (from cells[:,0] to cells[:,1], outward on the boundary), length |e|
(1 in 1D) and u_e the mean of the P1 velocity u^{n+1} at its nodes:

    F_e = h_up (u_e . n) |e|         (m3/s, or m2/s in 1D; positive from cells[:,0] to cells[:,1])
    h_T^{n+1} = h_T^n - dt / |T| sum_{e of T} (+-) F_e

with h_up the thickness of the upwind cell, except that a dry cell (h <= dry_threshold)
sends nothing out. Facet kinds on the boundary:

- wall facets (both nodes on a wall): F = 0;
- inflow facets (on an [[inflow]] segment): only the prescribed inflow q(t) |e| enters
  (q = discharge, or thickness * max(0, -u_in . n)), evaluated at mid-step t + dt/2;
- every other boundary facet is open: mass leaves where u.n > 0 (counted as outflow) and
  nothing enters where u.n < 0 (the ground outside is dry).

The update is conservative (each interior flux is added to one cell and removed from the
other), so sum |T| h_T changes only by inflow - outflow, to round-off. It keeps h >= 0 when
dt sum_{e out of T} (u_e . n) |e| <= |T| for every wet cell (``outflow_ratio`` <= 1); the
step proposal ``cfl_time_step`` uses the wave speed |u| + sqrt(g cos(theta) h).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onset.mesh import Mesh, cell_measures, facets, wall_facets
from onset.problem import Inflow, Wall


@dataclass(frozen=True)
class FVGeometry:
    nodes: np.ndarray        # (nf, 2 or 1) facet nodes
    c0: np.ndarray           # (nf,) first cell (always real)
    c1: np.ndarray           # (nf,) second cell, -1 on the boundary
    normal: np.ndarray       # (nf, dim)
    measure: np.ndarray      # (nf,)
    area: np.ndarray         # (m,)
    wall: np.ndarray         # (nf,) bool wall facets (boundary or interior)
    open: np.ndarray         # (nf,) bool open boundary facets
    inflow: np.ndarray       # (nf,) index of the inflow table, -1 elsewhere
    cell_length: np.ndarray  # (m,) |T| / sum of its facet lengths (m): the CFL length


def fv_geometry(mesh: Mesh, walls: tuple[Wall, ...] = (), inflow: tuple[Inflow, ...] = ()) -> FVGeometry:
    fac = facets(mesh)
    nf = len(fac.nodes)
    wall = wall_facets(mesh, walls) if walls else np.zeros(nf, dtype=bool)
    boundary = fac.cells[:, 1] < 0
    which = -np.ones(nf, dtype=int)
    P = mesh.p.T
    for k, f in enumerate(inflow):
        on = _on_segment(P, np.asarray(f.segment[0], float), np.asarray(f.segment[1], float),
                         1e-9 * max(1.0, float(np.ptp(P))))
        sel = boundary & np.all(on[fac.nodes], axis=1) & ~wall
        which[sel & (which < 0)] = k
    area = cell_measures(mesh)
    perim = np.bincount(fac.cells[:, 0], weights=fac.measure, minlength=len(area))
    inner = fac.cells[:, 1] >= 0
    perim += np.bincount(fac.cells[inner, 1], weights=fac.measure[inner], minlength=len(area))
    return FVGeometry(nodes=fac.nodes, c0=fac.cells[:, 0], c1=fac.cells[:, 1], normal=fac.normal,
                      measure=fac.measure, area=area, wall=wall,
                      open=boundary & ~wall & (which < 0), inflow=which,
                      cell_length=area / perim)


def inflow_rates(geom: FVGeometry, inflow: tuple[Inflow, ...], t: float) -> np.ndarray:
    """Prescribed volume rate entering through every facet at time t (m3/s; 0 off inflow facets)."""
    rate = np.zeros(len(geom.c0))
    for k, f in enumerate(inflow):
        sel = geom.inflow == k
        if not np.any(sel):
            continue
        if f.discharge is not None:
            q = _series(f.times, f.discharge, t)
            rate[sel] = q * geom.measure[sel]
        else:
            hin = _series(f.times, f.thickness, t)
            vel = np.array([_series(f.times, [v[c] for v in f.velocity], t) for c in range(2)])
            un = -(geom.normal[sel] @ vel[: geom.normal.shape[1]])
            rate[sel] = hin * np.maximum(un, 0.0) * geom.measure[sel]
    return rate


def _series(times, values, t):
    if times is None:
        return float(values[0])
    return float(np.interp(t, times, values))


def normal_velocity(geom: FVGeometry, u: np.ndarray) -> np.ndarray:
    """u_e . n with u_e the mean of the nodal velocities of the facet (m/s)."""
    ue = u[geom.nodes].mean(axis=1)  # (nf, dim)
    return np.einsum("fd,fd->f", ue, geom.normal)


@dataclass(frozen=True)
class FluxBalance:
    h: np.ndarray          # new thickness (m)
    outflow: float         # volume that left through open facets during the step (m3, m2 in 1D)
    inflow: float          # volume that entered through inflow facets (m3)
    outflow_ratio: float   # max over wet cells of dt sum_out (u.n)|e| / |T|  (<= 1 keeps h >= 0)


def upwind_update(geom: FVGeometry, h: np.ndarray, u: np.ndarray, dt: float, dry_threshold: float,
                  inflow_rate: np.ndarray | None = None) -> FluxBalance:
    """One upwind step of dh/dt + div(h u) = 0 (see the module docstring)."""
    un = normal_velocity(geom, u)
    c0, c1 = geom.c0, geom.c1
    interior = c1 >= 0
    wet = h > dry_threshold
    c1s = np.where(interior, c1, 0)
    # upwind thickness (a dry cell sends nothing out)
    h0 = np.where(wet[c0], h[c0], 0.0)
    h1 = np.where(interior & wet[c1s], h[c1s], 0.0)
    h_up = np.where(un > 0, h0, h1)
    F = h_up * un * geom.measure
    F[geom.wall] = 0.0
    bnd = ~interior
    F[bnd & ~geom.open] = 0.0          # walls and inflow facets: no free exchange
    F[geom.open & (F < 0)] = 0.0       # nothing enters through open facets
    if inflow_rate is not None:
        F = F - inflow_rate             # entering = negative flux out of c0
    m = len(h)
    net = np.bincount(c0, weights=F, minlength=m) - np.bincount(c1s[interior], weights=F[interior],
                                                                minlength=m)
    h_new = h - dt * net / geom.area
    # positivity check: outgoing fluxes of each cell
    out0 = np.where((F > 0), F, 0.0)
    out1 = np.where(interior & (F < 0), -F, 0.0)
    outgoing = np.bincount(c0, weights=out0, minlength=m) + np.bincount(c1s, weights=out1, minlength=m)
    ratio = dt * outgoing / np.maximum(geom.area * np.where(wet, h, np.inf), 1e-300)
    outflow = dt * float(np.sum(F[geom.open]))
    inflow = dt * float(np.sum(inflow_rate)) if inflow_rate is not None else 0.0
    # round-off below zero (a cell emptied exactly) is set to 0 only when |value| is at round-off
    tiny = (h_new < 0) & (h_new > -1e-12 * max(1.0, float(h.max(initial=0.0))))
    h_new = np.where(tiny, 0.0, h_new)
    return FluxBalance(h=h_new, outflow=outflow, inflow=inflow,
                       outflow_ratio=float(ratio.max(initial=0.0)))


def cfl_time_step(geom: FVGeometry, h: np.ndarray, u: np.ndarray, cfl: float, gravity_normal: float,
                  dry_threshold: float, cells_nodes: np.ndarray) -> float:
    """cfl * min over wet cells of l_T / (max |u| at its nodes + sqrt(g cos(theta) h_T)) (s)."""
    wet = h > dry_threshold
    if not np.any(wet):
        return np.inf
    speed = np.linalg.norm(u, axis=1)[cells_nodes].max(axis=0)
    c = speed + np.sqrt(gravity_normal * np.maximum(h, 0.0))
    c = np.where(wet, c, 0.0)
    with np.errstate(divide="ignore"):
        dt = np.where(c > 0, geom.cell_length / c, np.inf)
    return float(cfl * dt.min())


def _on_segment(P, a, b, tol):
    if P.shape[1] == 1:
        return np.abs(P[:, 0] - a[0]) <= tol
    ab = b - a
    L2 = float(ab @ ab)
    t = np.clip(((P - a) @ ab) / max(L2, 1e-300), 0.0, 1.0)
    d = P - (a + t[:, None] * ab)
    return np.hypot(d[:, 0], d[:, 1]) <= tol
