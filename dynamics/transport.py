"""Conservative transport of mass and momentum (docs/model.md, section 5, step 0;
derivation in docs/dynamics_scheme.md).

h is P0 on the cells T (triangles, or intervals in 1D), the velocity P1 at the nodes. With
``F_e`` the volume rate across facet e (m3/s, m2/s in 1D, from cells[:, 0] to cells[:, 1]):

    h_T^{n+1} = h_T^n - dt / |T| sum_{e of T} (+-) F_e                          (primal, cells)

The momentum lives on the median-dual cells of the nodes: node i of T owns the sub-cell of
measure |T| / nv (nv = 3 vertices, 2 in 1D), so its volume is ``V_i = sum_T |T| / nv h_T`` (the
lumped P1 mass over rho, ``onset.fem.p1.lumping_matrix``). Each sub-cell must change by its
share |T| / nv of the cell's change. A primal facet flux is split equally among the facet's
nv - 1 nodes (the parts of the facet that bound the sub-cells of those nodes); inside T the
sub-cells exchange across the dual faces (the segments from the edge midpoints to the centroid,
the centre of the interval in 1D) the volume rates

    G^T_ij = (f^T_i - f^T_j) / (nv (nv - 1))        (from the sub-cell of i to that of j)

with f^T_i the outward flux of T through the facet opposite vertex i. Then the sub-cell of i
changes by -(dt / nv) sum_e f^T_e, exactly its share, for any fluxes; the split of a primal
flux between the two sub-cells of the same node on either side of a facet is internal to that
node's dual cell. In 1D this is the momentum-conservative staggered scheme of Stelling and
Duinmeijer (2003): G = (q_i + q_{i+1}) / 2 at the cell centre. For a constant velocity in T,
G^T_ij is exactly h u . N_ij with N_ij the dual-face normal, (grad phi_j - grad phi_i) |T| / 3.

The same volume rates carry the momentum (upwind: the velocity of the node the rate leaves):

    (V u)_i^* = V_i^n u_i^n - dt sum_faces G u_up - dt sum_{open facets of i} F_e / (nv - 1) u_i
                + (entering volume of the inflow facets of i) / (nv - 1) u_in,i

and u*_i = (V u)_i^* / V_i^{n+1} where V_i^{n+1} > 0; the transported volumes equal
``lumping @ h^{n+1}`` to round-off (the consistency the scheme is built on). A node without
mass has no momentum. u* is a convex combination of the velocities of the node and of its
upwind neighbours (and u_in) iff dt sum_{out of i} <= V_i^n (``node_ratio`` <= 1), and h^{n+1}
>= 0 iff dt sum_{out of T} F <= h_T |T| (``cell_ratio`` <= 1): the time loop halves dt otherwise.

Order 2 (``reconstruction``): the facet thickness is the upwind cell's limited linear
reconstruction at the facet midpoint and the velocity carried across a dual face is the upwind
node's limited linear reconstruction at the face midpoint (``dynamics.reconstruction``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from onset.fem.bed import FacetGeometry
from onset.fem.p1 import lumping_matrix
from onset.fem.velocity_step import node_blocks
from onset.mesh import Mesh

from .fv import FVGeometry, normal_velocity


@dataclass(frozen=True)
class DualCells:
    """The median-dual cells of the nodes, seen cell by cell."""

    nv: int  # vertices per cell (3, or 2 in 1D)
    cell_nodes: np.ndarray  # (nv, m) = mesh.t
    opposite: np.ndarray  # (nv, m) facet index opposite local vertex i
    sign: np.ndarray  # (nv, m) +1 where that facet's normal points out of T, -1 otherwise
    pairs: tuple  # local vertex pairs (i, j), i < j: the dual faces of a cell
    lumping: sp.csr_matrix  # (n, m): |T| / nv at the vertices of T
    n_nodes: int


def dual_cells(mesh: Mesh, geom: FVGeometry) -> DualCells:
    """Facet opposite each local vertex (from ``mesh.t2f``), and the orientation of its normal."""
    t, t2f = mesh.t, mesh.t2f
    nv, m = t.shape
    opposite = np.empty((nv, m), dtype=int)
    for i in range(nv):
        found = np.zeros(m, dtype=bool)
        for k in range(t2f.shape[0]):
            f = t2f[k]
            holds_i = np.any(geom.nodes[f] == t[i][:, None], axis=1)
            pick = ~holds_i & ~found
            opposite[i, pick] = f[pick]
            found |= pick
    cells = np.arange(m)
    sign = np.where(geom.c0[opposite] == cells[None, :], 1.0, -1.0)
    pairs = tuple((i, j) for i in range(nv) for j in range(i + 1, nv))
    return DualCells(nv, t, opposite, sign, pairs, lumping_matrix(mesh), mesh.p.shape[1])


@dataclass(frozen=True)
class TransportStep:
    """One transport step: the new thickness and the transported momentum (per unit density)."""

    h: np.ndarray  # (m,) h^{n+1} (m)
    momentum: np.ndarray  # (n, dim) (V u)* (m3 m/s; m2 m/s in 1D)
    volume: np.ndarray  # (n,) V^{n+1} = lumping @ h^{n+1} (m3)
    dual_volume: np.ndarray  # (n,) V^n - dt (dual outflow): equal to ``volume`` to round-off
    fluxes: np.ndarray  # (nf,) F (m3/s), from cells[:, 0] to cells[:, 1]; inflow negative
    outflow: float  # volume that left through open facets (m3)
    inflow: float  # volume that entered through inflow facets (m3)
    boundary_outflow: np.ndarray  # (nf,) volume that left through each facet (m3, >= 0)
    cell_ratio: float  # max_T dt (outgoing) / (h_T |T|): <= 1 keeps h >= 0
    node_ratio: float  # max_i dt (outgoing) / V_i^n over nodes not fed by an inflow: <= 1 makes
    # u* a convex combination
    # on a bed (None on the plane): the nodal metric sum_k (J h |T| / nv)_k Q^T Q of h^{n+1} (n, dim,
    # dim) (m3; ``momentum`` is then covariant: the metric times the velocity) and the normal force
    # rho phi max(0, (c_L - c_K) . u_i) / J_L of the facet crossings, per cell-vertex pair (N)
    metric: np.ndarray | None = None
    curvature_force: np.ndarray | None = None


def facet_fluxes(
    geom: FVGeometry,
    h: np.ndarray,
    u: np.ndarray,
    is_open: np.ndarray,
    inflow_rate: np.ndarray | None = None,
    h_faces: np.ndarray | None = None,
) -> np.ndarray:
    """F_e = h_up (u_e . n) |e| (m3/s), u_e the mean nodal velocity on e, h_up the upwind cell's
    thickness (or its reconstruction at the facet, ``h_faces`` (nf, 2) for the sides c0, c1).
    Walls and closed boundary facets carry nothing; nothing enters through open facets; the
    inflow rate (m3/s, entering) is subtracted on its facets."""
    un = normal_velocity(geom, u)
    interior = geom.c1 >= 0
    c1 = np.where(interior, geom.c1, 0)
    if h_faces is None:
        h0, h1 = h[geom.c0], np.where(interior, h[c1], 0.0)
    else:
        h0, h1 = h_faces[:, 0], np.where(interior, h_faces[:, 1], 0.0)
    F = np.where(un > 0, h0, h1) * un * geom.measure
    F[geom.wall] = 0.0
    F[~interior & ~is_open] = 0.0
    F[is_open & (F < 0)] = 0.0
    if inflow_rate is not None:
        F = F - inflow_rate
    return F


def transport(
    geom: FVGeometry,
    dual: DualCells,
    h: np.ndarray,
    u: np.ndarray,
    dt: float,
    is_open: np.ndarray,
    inflow_rate: np.ndarray | None = None,
    inflow_velocity: np.ndarray | None = None,
    reconstruction=None,
    bed: FacetGeometry | None = None,
) -> TransportStep:
    """One explicit step of mass and momentum (module docstring). ``reconstruction``: an object
    with ``facet_thickness``, ``nodal_gradient`` and ``face_velocity`` (order 2: a
    ``dynamics.reconstruction.Reconstruction``), or None (first-order upwind). ``bed``: the
    facets of a bed (``bed_transport``; None: the plane)."""
    if bed is not None:
        return bed_transport(geom, dual, h, u, dt, is_open, bed, inflow_rate, inflow_velocity, reconstruction)
    h_faces = None if reconstruction is None else reconstruction.facet_thickness(h)
    F = facet_fluxes(geom, h, u, is_open, inflow_rate, h_faces)
    h_new, cell_ratio = _cell_update(geom, h, F, dt)
    mom, vol_change, out = _dual_exchange(dual, F, u, reconstruction)
    bmom, bvol, bout, fed = _boundary_exchange(geom, dual, F, u, inflow_velocity)
    mom, vol_change, out = mom + bmom, vol_change + bvol, out + bout
    out[fed] = 0.0  # the velocity of an inflow node is prescribed: no convexity to keep
    V0 = dual.lumping @ h
    volume = dual.lumping @ h_new
    momentum = V0[:, None] * u - dt * mom
    with np.errstate(divide="ignore", invalid="ignore"):
        node_ratio = np.where(out > 0, dt * out / np.maximum(V0, 1e-300), 0.0)
    bnd_out = np.where(is_open & (F > 0), dt * F, 0.0)
    return TransportStep(
        h=h_new,
        momentum=momentum,
        volume=volume,
        dual_volume=V0 - dt * vol_change,
        fluxes=F,
        outflow=float(bnd_out.sum()),
        inflow=dt * float(np.sum(inflow_rate)) if inflow_rate is not None else 0.0,
        boundary_outflow=bnd_out,
        cell_ratio=cell_ratio,
        node_ratio=float(node_ratio.max(initial=0.0)),
    )


def _cell_update(geom: FVGeometry, h: np.ndarray, F: np.ndarray, dt: float):
    """h^{n+1} and the positivity ratio max dt (outgoing) / (h |T|)."""
    m = len(h)
    interior = geom.c1 >= 0
    c1 = np.where(interior, geom.c1, 0)
    net = np.bincount(geom.c0, weights=F, minlength=m) - np.bincount(c1[interior], weights=F[interior], minlength=m)
    h_new = h - dt * net / geom.area
    out0 = np.where(F > 0, F, 0.0)
    out1 = np.where(interior & (F < 0), -F, 0.0)
    outgoing = np.bincount(geom.c0, weights=out0, minlength=m) + np.bincount(c1, weights=out1, minlength=m)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(outgoing > 0, dt * outgoing / np.maximum(geom.area * h, 1e-300), 0.0)
    # a cell emptied exactly may end a round-off below zero
    tiny = (h_new < 0) & (h_new > -1e-12 * max(1.0, float(h.max(initial=0.0))))
    return np.where(tiny, 0.0, h_new), float(ratio.max(initial=0.0))


def _dual_exchange(dual: DualCells, F: np.ndarray, u: np.ndarray, reconstruction, grad_b=None):
    """Rates of momentum (n, dim) and volume (n,) out of every node through the dual faces
    inside the cells, and the outgoing volume rate (n,) of every node. ``grad_b`` (m, dim): on a
    bed the momentum carried inside T is covariant, A_T u_up = u_up + c_T (c_T . u_up)."""
    n, dim = dual.n_nodes, u.shape[1]
    f = dual.sign * F[dual.opposite]  # (nv, m) outward flux of T through the facet opposite i
    c = 1.0 / (dual.nv * (dual.nv - 1))
    t = dual.cell_nodes
    grad = None if reconstruction is None else reconstruction.nodal_gradient(u)
    mom = np.zeros((n, dim))
    vol = np.zeros(n)
    out = np.zeros(n)
    for k, (i, j) in enumerate(dual.pairs):
        G = c * (f[i] - f[j])  # (m,) from the sub-cell of i to that of j
        if reconstruction is None:
            u_up = np.where((G > 0)[:, None], u[t[i]], u[t[j]])
        else:
            u_up = reconstruction.face_velocity(u, grad, k, G > 0)
        if grad_b is not None:
            u_up = _covariant(grad_b, u_up)
        Gu = G[:, None] * u_up
        for d in range(dim):
            mom[:, d] += np.bincount(t[i], weights=Gu[:, d], minlength=n)
            mom[:, d] -= np.bincount(t[j], weights=Gu[:, d], minlength=n)
        vol += np.bincount(t[i], weights=G, minlength=n) - np.bincount(t[j], weights=G, minlength=n)
        out += np.bincount(t[i], weights=np.maximum(G, 0.0), minlength=n)
        out += np.bincount(t[j], weights=np.maximum(-G, 0.0), minlength=n)
    return mom, vol, out


def _boundary_exchange(geom: FVGeometry, dual: DualCells, F: np.ndarray, u: np.ndarray, u_in, grad_b=None):
    """Boundary facets: a facet's flux is split equally among its nodes; what leaves carries the
    node's velocity, what enters (an inflow) the prescribed velocity u_in of the node (covariant
    on the facet's cell, A_T u, with ``grad_b``)."""
    n, dim = dual.n_nodes, u.shape[1]
    bnd = np.flatnonzero((geom.c1 < 0) & (F != 0))
    mom = np.zeros((n, dim))
    vol = np.zeros(n)
    out = np.zeros(n)
    fed = np.zeros(n, dtype=bool)
    if len(bnd) == 0:
        return mom, vol, out, fed
    share = F[bnd] / geom.nodes.shape[1]
    u_enter = np.zeros((n, dim)) if u_in is None else np.asarray(u_in, dtype=float)
    for a in range(geom.nodes.shape[1]):
        nodes = geom.nodes[bnd, a]
        carried = np.where((share > 0)[:, None], u[nodes], u_enter[nodes])
        if grad_b is not None:
            carried = _covariant(grad_b[geom.c0[bnd]], carried)
        for d in range(dim):
            mom[:, d] += np.bincount(nodes, weights=share * carried[:, d], minlength=n)
        vol += np.bincount(nodes, weights=share, minlength=n)
        out += np.bincount(nodes, weights=np.maximum(share, 0.0), minlength=n)
        fed[nodes[share < 0]] = True
    return mom, vol, out, fed


def transported_velocity(step: TransportStep, active: np.ndarray) -> np.ndarray:
    """u* = (V u)* / V^{n+1} on the active nodes with V^{n+1} > 0, 0 elsewhere (m/s); on a bed
    u* = (metric^{n+1})^-1 p* (the covariant momentum p*)."""
    ok = active & (step.volume > 0)
    us = np.zeros_like(step.momentum)
    if step.metric is None:
        us[ok] = step.momentum[ok] / step.volume[ok, None]
    else:
        us[ok] = np.linalg.solve(step.metric[ok], step.momentum[ok][:, :, None])[:, :, 0]
    return us


def _covariant(grad_b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """A u = (M^T M) u = u + c (c . u) row by row (c = grad b of the facet): the covariant
    components of the bed-tangent velocity M u (m/s)."""
    return u + grad_b * np.einsum("kd,kd->k", grad_b, u)[:, None]


def nodal_metric(dual: DualCells, grad_b: np.ndarray, H: np.ndarray, area: np.ndarray) -> np.ndarray:
    """(n, dim, dim) sum over the cells T at node i of (H_T |T| / nv) (I + c_T c_T^T) (m3): the
    lumped facet mass over rho of H = J h (``P1Operators.frame_blocks``, per unit density)."""
    w = np.tile(H * area / dual.nv, dual.nv)
    c = np.tile(grad_b, (dual.nv, 1))
    return node_blocks(dual.cell_nodes.ravel(), w, c, dual.n_nodes)


def bed_transport(
    geom: FVGeometry,
    dual: DualCells,
    h: np.ndarray,
    u: np.ndarray,
    dt: float,
    is_open: np.ndarray,
    bed: FacetGeometry,
    inflow_rate=None,
    inflow_velocity=None,
    reconstruction=None,
) -> TransportStep:
    """The transport on a bed (docs/bed.md, "Flow on a bed: the scheme"): the plane scheme on the
    mass per projected area H = J h (so conservative in it, positive, of order 1 or 2 as on the
    plane) and on the covariant momentum p_i = sum_T (H_T |T| / nv) A_T u_i (A_T = I + c_T c_T^T),
    carried inside each cell T as A_T u_up. A facet crossing from K to L (volume rate phi =
    |F_e| / (nv - 1) at each of the facet's nodes i) moves the 3D momentum M_K u_i into L, whose
    covariant components are M_L^T M_K u_i: node i gains phi (c_L - c_K)(c_K . u_i) (zero on a
    plane), the component normal to L being taken by the bed, with the normal force
    rho phi max(0, (c_L - c_K) . u_i) / J_L on the pair (L, i) (``curvature_force`` per unit
    density here: the time loop multiplies by rho)."""
    J, c = bed.area_factor, bed.grad_b
    H = h * J
    h_faces = None if reconstruction is None else reconstruction.facet_thickness(H)
    F = facet_fluxes(geom, H, u, is_open, inflow_rate, h_faces)
    H_new, cell_ratio = _cell_update(geom, H, F, dt)
    mom, vol_change, out = _dual_exchange(dual, F, u, reconstruction, c)
    bmom, bvol, bout, fed = _boundary_exchange(geom, dual, F, u, inflow_velocity, c)
    cmom, normal = _crossings(geom, dual, bed, F, u)
    mom, vol_change, out = mom + bmom + cmom, vol_change + bvol, out + bout
    out[fed] = 0.0
    V0 = dual.lumping @ H
    metric0 = nodal_metric(dual, c, H, geom.area)
    momentum = np.einsum("nij,nj->ni", metric0, u) - dt * mom
    with np.errstate(divide="ignore", invalid="ignore"):
        node_ratio = np.where(out > 0, dt * out / np.maximum(V0, 1e-300), 0.0)
    bnd_out = np.where(is_open & (F > 0), dt * F, 0.0)
    return TransportStep(
        h=h + (H_new - H) / J,  # exactly h where nothing flows (H_new / J would round it)
        momentum=momentum,
        volume=dual.lumping @ H_new,
        dual_volume=V0 - dt * vol_change,
        fluxes=F,
        outflow=float(bnd_out.sum()),
        inflow=dt * float(np.sum(inflow_rate)) if inflow_rate is not None else 0.0,
        boundary_outflow=bnd_out,
        cell_ratio=cell_ratio,
        node_ratio=float(node_ratio.max(initial=0.0)),
        metric=nodal_metric(dual, c, H_new, geom.area),
        curvature_force=normal,
    )


def _crossings(geom: FVGeometry, dual: DualCells, bed: FacetGeometry, F: np.ndarray, u: np.ndarray):
    """The covariant momentum rate out of every node (n, dim) of the facet crossings K -> L
    (``bed_transport``) and the crossings' normal force per unit density per cell-vertex pair
    (nv m,) (m4/s2, times rho: N)."""
    n, dim = dual.n_nodes, u.shape[1]
    nv, m = dual.cell_nodes.shape
    e = np.flatnonzero((geom.c1 >= 0) & (F != 0))
    mom = np.zeros((n, dim))
    normal = np.zeros(nv * m)
    if len(e) == 0:
        return mom, normal
    K = np.where(F[e] > 0, geom.c0[e], geom.c1[e])
    L = np.where(F[e] > 0, geom.c1[e], geom.c0[e])
    phi = np.abs(F[e]) / (nv - 1)
    cK, cL = bed.grad_b[K], bed.grad_b[L]
    for a in range(geom.nodes.shape[1]):
        i = geom.nodes[e, a]
        ui = u[i]
        gain = phi[:, None] * (cL - cK) * np.einsum("kd,kd->k", cK, ui)[:, None]
        for d in range(dim):
            mom[:, d] -= np.bincount(i, weights=gain[:, d], minlength=n)
        press = phi * np.maximum(np.einsum("kd,kd->k", cL - cK, ui), 0.0) / bed.area_factor[L]
        local = np.argmax(dual.cell_nodes[:, L] == i[None, :], axis=0)
        normal += np.bincount(local * m + L, weights=press, minlength=nv * m)
    return mom, normal
