"""Finite-volume geometry, boundary facets, inflow edges and the CFL step of the transport
(docs/model.md, section 5, step 0; the fluxes themselves: ``dynamics.transport``).

h is piecewise constant per cell (triangles, or intervals in 1D). For every facet e
with unit normal n (from cells[:,0] to cells[:,1], outward on the boundary), length |e|
(1 in 1D) and u_e the mean of the P1 velocity u^n at its nodes the volume rate is
F_e = h_up (u_e . n) |e| (``dynamics.transport.facet_fluxes``). Facet kinds on the boundary:

- wall facets (both nodes on a wall): F = 0; on a wall with a height only the part of the layer
  above its crest H passes, F = (h_up - H)_+ (u_e . n) |e| (``dynamics.overtopping``);
- inflow facets (on an [[inflow]] segment) while the inflow is *active* on the step (its entering
  volume over the step is > 0): only the prescribed inflow enters, the volume
  int_t^{t+dt} q(s) ds |e| with q = discharge, or h_in(s) max(0, -u_in(s) . n)
  (``inflow_volumes``: integrated exactly for the piecewise-linear series: the step is cut at the
  series' breakpoints and at the sign change of u_in . n, and Simpson's rule is exact for the
  product of two linear functions); an inflow facet that is not active on the step (the series
  has reached zero) is an open facet like the others;
- every other boundary facet is open: mass leaves where u.n > 0 (counted as outflow) and
  nothing enters where u.n < 0 (the ground outside is dry).

While an inflow is active its nodes carry a prescribed velocity (``inflow_velocity``, an
inhomogeneous Dirichlet condition of the velocity step, see ``onset.fem.velocity_step``).

The update is conservative (each interior flux is added to one cell and removed from the
other), so sum |T| h_T changes only by inflow - outflow, to round-off; the step proposal
``cfl_time_step`` uses the wave speed |u| + sqrt(g cos(theta) h).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from onset.mesh import Mesh, cell_measures, mesh_facets, wall_facet_lists, wall_facets, wall_nodes
from onset.model import Inflow, Wall


@dataclass(frozen=True)
class FVGeometry:
    nodes: np.ndarray  # (nf, 2 or 1) facet nodes
    c0: np.ndarray  # (nf,) first cell (always real)
    c1: np.ndarray  # (nf,) second cell, -1 on the boundary
    normal: np.ndarray  # (nf, dim)
    measure: np.ndarray  # (nf,)
    area: np.ndarray  # (m,)
    wall: np.ndarray  # (nf,) bool facets of full walls (no height; boundary or interior): F = 0
    open: np.ndarray  # (nf,) bool open boundary facets
    inflow: np.ndarray  # (nf,) index of the inflow table, -1 elsewhere
    cell_length: np.ndarray  # (m,) |T| / sum of its facet lengths (m): the CFL length
    crest: np.ndarray | None = None  # (nf,) the crest H of a wall with a height on the facet, 0 elsewhere (m)


def fv_geometry(mesh: Mesh, walls: tuple[Wall, ...] = (), inflow: tuple[Inflow, ...] = ()) -> FVGeometry:
    fac = mesh_facets(mesh)
    nf = len(fac.nodes)
    full = tuple(w for w in walls if w.height is None)
    wall = wall_facets(mesh, full) if full else np.zeros(nf, dtype=bool)
    crest = None
    if len(full) < len(walls):  # the walls with a height: the excess over the crest passes
        crest = np.zeros(nf)
        for w, f in zip(walls, wall_facet_lists(mesh, walls)):
            if w.height is not None:
                crest[f] = np.maximum(crest[f], w.height)
        crest[wall] = 0.0
    boundary = fac.cells[:, 1] < 0
    which = -np.ones(nf, dtype=int)
    for k, f in enumerate(inflow):
        on = wall_nodes(mesh, (Wall(*f.segment),))  # the nodes on the segment
        sel = boundary & np.all(on[fac.nodes], axis=1) & ~wall
        which[sel & (which < 0)] = k
    area = cell_measures(mesh)
    perim = np.bincount(fac.cells[:, 0], weights=fac.measure, minlength=len(area))
    inner = fac.cells[:, 1] >= 0
    perim += np.bincount(fac.cells[inner, 1], weights=fac.measure[inner], minlength=len(area))
    return FVGeometry(
        nodes=fac.nodes,
        c0=fac.cells[:, 0],
        c1=fac.cells[:, 1],
        normal=fac.normal,
        measure=fac.measure,
        area=area,
        wall=wall,
        open=boundary & ~wall & (which < 0),
        inflow=which,
        cell_length=area / perim,
        crest=crest,
    )


def inflow_rates(geom: FVGeometry, inflow: tuple[Inflow, ...], t: float) -> np.ndarray:
    """Prescribed volume rate entering through every facet at time t (m3/s; 0 off inflow facets).

    Instantaneous; the time loop uses the exact step integral ``inflow_volumes`` instead."""
    rate = np.zeros(len(geom.c0))
    for k, f in enumerate(inflow):
        sel = geom.inflow == k
        if not np.any(sel):
            continue
        if f.discharge is not None:
            q = _value(f, "discharge", t)
            rate[sel] = q * geom.measure[sel]
        else:
            hin = _value(f, "thickness", t)
            un = -(geom.normal[sel] @ _inflow_vector(f, t)[: geom.normal.shape[1]])
            rate[sel] = hin * np.maximum(un, 0.0) * geom.measure[sel]
    return rate


_SERIES: dict[int, tuple] = {}


def _arrays(f: Inflow) -> dict:
    """The series of ``f`` as numpy arrays (times (n,), discharge / thickness (n,), velocity
    (n, k)) and the suffix maxima of the values at the breakpoints (``<key>_after``[i]: the
    largest value at breakpoints i, i+1, ...), made once per inflow: a step then costs O(log n)
    in the length n of the series, not O(n) (or O(n^2)) as converting the tuples every time did."""
    hit = _SERIES.get(id(f))
    if hit is not None and hit[0] is f:
        return hit[1]
    a = {"times": None if f.times is None else np.asarray(f.times, dtype=float)}
    for key in ("discharge", "thickness"):
        v = getattr(f, key)
        a[key] = None if v is None else np.asarray(v, dtype=float)
    a["velocity"] = None if f.velocity is None else np.asarray(f.velocity, dtype=float).reshape(len(f.velocity), -1)
    speed = None if a["velocity"] is None else np.linalg.norm(a["velocity"], axis=1)
    for key, v in (("discharge", a["discharge"]), ("thickness", a["thickness"]), ("speed", speed)):
        a[f"{key}_after"] = None if v is None else np.maximum.accumulate(v[::-1])[::-1]
    if len(_SERIES) > 256:
        _SERIES.clear()
    _SERIES[id(f)] = (f, a)
    return a


def _value(f: Inflow, key: str, t):
    """The piecewise-linear series ``key`` ("discharge" or "thickness") of ``f`` at t (a float,
    or an array for an array t); a constant without ``times``."""
    a = _arrays(f)
    if a["times"] is None:
        return float(a[key][0]) if np.ndim(t) == 0 else np.full(np.shape(t), a[key][0])
    v = np.interp(t, a["times"], a[key])
    return float(v) if np.ndim(t) == 0 else v


def _inflow_vector(f: Inflow, t) -> np.ndarray:
    """u_in(t) (k,) of a thickness + velocity inflow (piecewise linear in t); (m, k) for m times."""
    a = _arrays(f)
    V = a["velocity"]
    if a["times"] is None:
        return V[0].copy() if np.ndim(t) == 0 else np.broadcast_to(V[0], (*np.shape(t), V.shape[1])).copy()
    return np.stack([np.interp(t, a["times"], V[:, c]) for c in range(V.shape[1])], axis=-1)


def _later_max(f: Inflow, key: str, t: float, now: float) -> float:
    """max(now, the series' values at the breakpoints after t) (``key``: discharge, thickness, speed)."""
    a = _arrays(f)
    if a["times"] is None:
        return now
    i = int(np.searchsorted(a["times"], t, side="right"))
    return max(now, float(a[f"{key}_after"][i])) if i < len(a["times"]) else now


def inflow_volumes(geom: FVGeometry, inflow: tuple[Inflow, ...], t0: float, t1: float) -> np.ndarray:
    """Volume entering through every facet during [t0, t1] (m3, m2 in 1D; 0 off inflow facets).

    discharge:             int q(t) dt |e|                       (q piecewise linear: trapezoids)
    thickness + velocity:  int h_in(t) max(0, -u_in(t) . n) dt |e|

    exact for the piecewise-linear series: [t0, t1] is cut at the breakpoints of ``times``
    inside it, each piece at the zero of the (linear) w = -u_in . n, and on the part where
    w > 0 Simpson's rule integrates the quadratic h_in w exactly.
    """
    vol = np.zeros(len(geom.c0))
    for k, f in enumerate(inflow):
        sel = geom.inflow == k
        if not np.any(sel) or t1 <= t0:
            continue
        T = _arrays(f)["times"]
        inner = T[np.searchsorted(T, t0, side="right") : np.searchsorted(T, t1, side="left")] if T is not None else ()
        cuts = np.concatenate([[t0], inner, [t1]])
        a, b = cuts[:-1], cuts[1:]
        L = b - a
        meas = geom.measure[sel]
        if f.discharge is not None:
            q = _value(f, "discharge", cuts)
            vol[sel] += float(np.sum(0.5 * (q[:-1] + q[1:]) * L)) * meas
            continue
        normal = geom.normal[sel]
        dim = normal.shape[1]
        h = _value(f, "thickness", cuts)
        w = -(_inflow_vector(f, cuts)[:, :dim] @ normal.T)  # (pieces + 1, facets)
        pieces = _positive_product_integral(h[:-1, None], h[1:, None], w[:-1], w[1:]) * L[:, None]
        vol[sel] += pieces.sum(axis=0) * meas
    return vol


def inflow_pending(geom: FVGeometry, inflow: tuple[Inflow, ...], t: float) -> bool:
    """Whether any inflow still brings fluid in after time t: ``inflow_volumes`` over [t, T] > 0
    with T one second past the last breakpoint (after it every series is constant)."""
    last = max([t] + [float(f.times[-1]) for f in inflow if f.times is not None])
    return bool(np.any(inflow_volumes(geom, inflow, t, last + 1.0) > 0))


def _positive_product_integral(ha, hb, wa, wb):
    """int_0^1 h(s) max(0, w(s)) ds for h, w linear in s (h(0)=ha, h(1)=hb; w per facet), exact."""
    wa, wb = np.asarray(wa, float), np.asarray(wb, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(wa != wb, wa / (wa - wb), 0.0)  # zero of w (used only where w changes sign)
    s0 = np.where((wa >= 0) & (wb >= 0), 0.0, np.where(wa > 0, 0.0, c))
    s1 = np.where((wa >= 0) & (wb >= 0), 1.0, np.where(wa > 0, c, 1.0))
    none = (wa <= 0) & (wb <= 0)
    s0, s1 = np.where(none, 0.0, s0), np.where(none, 0.0, s1)

    def f(s):
        return (ha + (hb - ha) * s) * np.maximum(wa + (wb - wa) * s, 0.0)

    return (s1 - s0) / 6.0 * (f(s0) + 4.0 * f(0.5 * (s0 + s1)) + f(s1))


def critical_thickness(q: float, gravity_normal: float) -> float:
    """h_c = (q^2 / (g cos theta))^(1/3) (m): the thickness at which q / h = sqrt(g cos theta h)."""
    return float((q * q / gravity_normal) ** (1.0 / 3.0))


def inflow_velocity(
    geom: FVGeometry,
    inflow: tuple[Inflow, ...],
    t: float,
    active: np.ndarray,
    h: np.ndarray,
    n_nodes: int,
    gravity_normal: float,
):
    """The prescribed velocity on the nodes of the active inflow facets at time t.

    Returns (prescribed (n,) bool, velocity (n, dim) m/s, zero off the prescribed nodes).
    ``active`` (nf,) marks the facets whose inflow is on during the step (entering volume > 0).

    - thickness + velocity:  u = u_in(t) (the given vector; in 1D its first component);
    - discharge q(t) (m2/s, no thickness given): u = q / h_ref along the inward normal -n, with
      h_ref = max(h_T, h_c), h_T the thickness of the cell adjacent to the facet (m) and
      h_c = (q^2 / (g cos theta))^(1/3) the critical thickness. A discharge alone is one
      condition; it fixes u only together with a thickness. Taking the inside thickness h_T is
      the subcritical (Froude q/(h sqrt(g' h)) <= 1) choice: the entering layer continues the
      layer that is there. Where the inside is thinner than h_c (dry ground, start of the
      feeding) that would be a supercritical inflow with an unbounded speed q/h_T; the
      reservoir then discharges at critical flow, h_ref = h_c, u = sqrt(g cos theta h_c) —
      the speed stays bounded by (g cos theta q)^(1/3) and the CFL step with it.
    A node shared by several active inflow facets gets the mean of their velocities.
    The mass entering is ``inflow_volumes`` (the prescribed q |e| dt or h_in max(0, -u_in.n) |e| dt),
    not h_ref u |e| dt: the two agree when h_ref = h_T (the upwind thickness of the facet).
    """
    dim = geom.normal.shape[1]
    total = np.zeros((n_nodes, dim))
    count = np.zeros(n_nodes)
    for k, f in enumerate(inflow):
        sel = np.flatnonzero((geom.inflow == k) & active)
        if len(sel) == 0:
            continue
        if f.discharge is not None:
            q = _value(f, "discharge", t)
            h_ref = np.maximum(h[geom.c0[sel]], critical_thickness(q, gravity_normal))
            speed = np.divide(q, h_ref, out=np.zeros_like(h_ref), where=h_ref > 0)
            uf = -geom.normal[sel] * speed[:, None]
        else:
            uf = np.broadcast_to(_inflow_vector(f, t)[:dim], (len(sel), dim))
        nodes = geom.nodes[sel]
        for j in range(nodes.shape[1]):
            np.add.at(total, nodes[:, j], uf)
            np.add.at(count, nodes[:, j], 1.0)
    prescribed = count > 0
    velocity = np.zeros((n_nodes, dim))
    velocity[prescribed] = total[prescribed] / count[prescribed, None]
    return prescribed, velocity


def inflow_wave_speed(
    geom: FVGeometry, inflow: tuple[Inflow, ...], t: float, gravity_normal: float, n_cells: int
) -> np.ndarray:
    """An upper bound (m/s) of |u| + sqrt(g cos theta h) of the fluid entering the cells next to
    the inflow facets, from time t on (0 elsewhere, and where the inflow has stopped for good):

    - thickness + velocity: max |u_in| + sqrt(g' max h_in), both maxima over the series values at
      t and later. Between breakpoints |u_in(s)| is convex and h_in(s) linear, so each maximum is
      at a breakpoint; the maximum of the sum need not be (h rising while |u| falls), hence the
      sum of the two maxima;
    - discharge: 2 (g' q)^(1/3) with q the largest value from t on (u = q / h_ref <= q / h_c =
      sqrt(g' h_c) = (g' q)^(1/3)).

    Used by the CFL step so that a feeding onto dry ground gets a finite step."""
    speed = np.zeros(n_cells)
    for k, f in enumerate(inflow):
        sel = geom.inflow == k
        if not np.any(sel):
            continue
        if f.discharge is not None:
            q = _later_max(f, "discharge", t, _value(f, "discharge", t))
            c = 2.0 * (gravity_normal * q) ** (1.0 / 3.0) if q > 0 else 0.0
        else:
            h_max = _later_max(f, "thickness", t, _value(f, "thickness", t))
            u_max = _later_max(f, "speed", t, float(np.linalg.norm(_inflow_vector(f, t))))
            c = u_max + math.sqrt(gravity_normal * h_max) if h_max > 0 else 0.0
        np.maximum.at(speed, geom.c0[sel], c)
    return speed


def normal_velocity(geom: FVGeometry, u: np.ndarray) -> np.ndarray:
    """u_e . n with u_e the mean of the nodal velocities of the facet (m/s)."""
    ue = u[geom.nodes].mean(axis=1)  # (nf, dim)
    return np.einsum("fd,fd->f", ue, geom.normal)


def open_facets(geom: FVGeometry, inflow_active: np.ndarray | None = None) -> np.ndarray:
    """Boundary facets through which mass may leave: the open ones, and the inflow facets whose
    inflow is off during the step (None: every inflow facet is closed)."""
    if inflow_active is None:
        return geom.open
    return geom.open | ((geom.inflow >= 0) & ~np.asarray(inflow_active, bool))


def cfl_time_step(
    geom: FVGeometry,
    h: np.ndarray,
    u: np.ndarray,
    cfl: float,
    gravity_normal: float,
    dry_threshold: float,
    cells_nodes: np.ndarray,
    inflow_speed: np.ndarray | None = None,
) -> float:
    """cfl * min_T l_T / (max |u| at its nodes + sqrt(g cos(theta) h_T)) (s) over the cells that
    take part in the transport: wet ones (h > dry_threshold), those with a moving node, and
    those fed by an inflow. inf when none does (no wet cell, nothing moves, no inflow).

    inflow_speed (m,): ``inflow_wave_speed`` of the cells fed by an inflow (added to c_T)."""
    wet = h > dry_threshold
    fed = np.zeros(len(h), dtype=bool) if inflow_speed is None else inflow_speed > 0
    if not np.any(wet | fed):
        return np.inf
    speed = np.linalg.norm(u, axis=1)[cells_nodes].max(axis=0)
    c = speed + np.sqrt(gravity_normal * np.maximum(h, 0.0))
    c = np.where(wet | fed | (speed > 0), c, 0.0)
    if inflow_speed is not None:
        c = c + inflow_speed
    with np.errstate(divide="ignore"):
        dt = np.where(c > 0, geom.cell_length / c, np.inf)
    return float(cfl * dt.min())
