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

from onset.fem.bed_field import BedField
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
    facet_local: np.ndarray | None = (
        None  # (nf, ne, 2) local vertex of facet node a in cells c0, c1 (c0 on the boundary)
    )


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
    c1 = np.where(geom.c1 >= 0, geom.c1, geom.c0)
    local = np.stack(
        [
            np.stack([np.argmax(t[:, c] == geom.nodes[:, a][None, :], axis=0) for c in (geom.c0, c1)], axis=-1)
            for a in range(geom.nodes.shape[1])
        ],
        axis=1,
    )
    return DualCells(nv, t, opposite, sign, pairs, lumping_matrix(mesh), mesh.p.shape[1], local)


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
    # on a bed (None on the plane): the nodal metric V_i (I + c_i c_i^T) of h^{n+1} (n, dim, dim) (m3;
    # ``momentum`` is then covariant: the metric times the velocity) and the normal force per unit
    # density phi max(0, (c_L - c_K) . v_Ki) / J_L of the facet crossings at the nodes (m4/s2)
    metric: np.ndarray | None = None
    curvature_force: np.ndarray | None = None


def facet_fluxes(
    geom: FVGeometry,
    h: np.ndarray,
    u: np.ndarray,
    is_open: np.ndarray,
    inflow_rate: np.ndarray | None = None,
    h_faces: np.ndarray | None = None,
    area_factor: np.ndarray | None = None,
) -> np.ndarray:
    """F_e = h_up (u_e . n) |e| (m3/s), u_e the mean nodal velocity on e, h_up the upwind cell's
    thickness (or its reconstruction at the facet, ``h_faces`` (nf, 2) for the sides c0, c1),
    (h_up - H)_+ on the facets of a wall with a height H (``geom.crest``, ``dynamics.overtopping``).
    On a bed h is the mass per projected area J h, and the crest is J_up H (``area_factor`` J per
    cell). Full walls and closed boundary facets carry nothing; nothing enters through open facets; the
    inflow rate (m3/s, entering) is subtracted on its facets."""
    un = normal_velocity(geom, u)
    interior = geom.c1 >= 0
    c1 = np.where(interior, geom.c1, 0)
    if h_faces is None:
        h0, h1 = h[geom.c0], np.where(interior, h[c1], 0.0)
    else:
        h0, h1 = h_faces[:, 0], np.where(interior, h_faces[:, 1], 0.0)
    h_up = np.where(un > 0, h0, h1)
    if geom.crest is not None:  # walls with a height: the part above the crest passes
        crest = geom.crest
        if area_factor is not None:  # J_up (h - H): the crest in the mass per projected area
            crest = crest * area_factor[np.where((un > 0) | ~interior, geom.c0, c1)]
        h_up = np.where(geom.crest > 0, np.maximum(h_up - crest, 0.0), h_up)
    F = h_up * un * geom.measure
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
    bed: BedField | None = None,
) -> TransportStep:
    """One explicit step of mass and momentum (module docstring). ``reconstruction``: an object
    with ``facet_thickness``, ``nodal_gradient`` and ``face_velocity`` (order 2: a
    ``dynamics.reconstruction.Reconstruction``), or None (first-order upwind). ``bed``: the
    field along a bed (``onset.fem.bed_field``; ``bed_transport``; None: the plane)."""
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
    return TransportStep(
        h=h_new,
        momentum=momentum,
        volume=volume,
        dual_volume=V0 - dt * vol_change,
        fluxes=F,
        cell_ratio=cell_ratio,
        **_exchanges(F, out, V0, dt, is_open, inflow_rate),
    )


def _exchanges(F: np.ndarray, out: np.ndarray, V0: np.ndarray, dt: float, is_open: np.ndarray, inflow_rate) -> dict:
    """The step's boundary volumes and its node ratio (``TransportStep`` fields ``outflow``,
    ``inflow``, ``boundary_outflow``, ``node_ratio``) from the fluxes F, the nodes' outgoing rates
    ``out`` and volumes V0: the same on the plane and on a bed."""
    with np.errstate(divide="ignore", invalid="ignore"):
        node_ratio = np.where(out > 0, dt * out / np.maximum(V0, 1e-300), 0.0)
    bnd_out = np.where(is_open & (F > 0), dt * F, 0.0)
    return {
        "outflow": float(bnd_out.sum()),
        "inflow": dt * float(np.sum(inflow_rate)) if inflow_rate is not None else 0.0,
        "boundary_outflow": bnd_out,
        "node_ratio": float(node_ratio.max(initial=0.0)),
    }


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


def _dual_exchange(dual: DualCells, F: np.ndarray, u: np.ndarray, reconstruction, field=None):
    """Rates of momentum (n, dim) and volume (n,) out of every node through the dual faces
    inside the cells, and the outgoing volume rate (n,) of every node. ``field`` (a bed's
    ``BedField``): the momentum carried inside T is the facet's covariant one, p = (I + c_T c_T^T)
    v_T,up with v_T,up = A_T,up u_up the facet's vertex velocity, and node k of T books A_Tk^T p."""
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
        if field is None:
            Gu_i = Gu_j = G[:, None] * u_up
        else:
            Ai, Aj = field.vertex_blocks[i], field.vertex_blocks[j]
            v = np.where((G > 0)[:, None], _apply(Ai, u_up), _apply(Aj, u_up))  # the upwind vertex's A u_up
            p = _covariant(field.facets.grad_b, v)
            Gu_i = G[:, None] * _apply(Ai, p, transpose=True)
            Gu_j = G[:, None] * _apply(Aj, p, transpose=True)
        for d in range(dim):
            mom[:, d] += np.bincount(t[i], weights=Gu_i[:, d], minlength=n)
            mom[:, d] -= np.bincount(t[j], weights=Gu_j[:, d], minlength=n)
        vol += np.bincount(t[i], weights=G, minlength=n) - np.bincount(t[j], weights=G, minlength=n)
        out += np.bincount(t[i], weights=np.maximum(G, 0.0), minlength=n)
        out += np.bincount(t[j], weights=np.maximum(-G, 0.0), minlength=n)
    return mom, vol, out


def _boundary_exchange(geom: FVGeometry, dual: DualCells, F: np.ndarray, u: np.ndarray, u_in, node_grad=None):
    """Boundary facets: a facet's flux is split equally among its nodes; what leaves carries the
    node's velocity, what enters (an inflow) the prescribed velocity u_in of the node (covariant
    in the node's tangent plane, (I + c_i c_i^T) u, with the bed's ``node_grad``)."""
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
        if node_grad is not None:
            carried = _covariant(node_grad[nodes], carried)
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


def _apply(A: np.ndarray, u: np.ndarray, transpose: bool = False) -> np.ndarray:
    """A_k u_k (or A_k^T u_k) for stacks of small matrices A (k, d, d) and vectors u (k, d)
    (einsum: a matmul of stacked 2 x 2 blocks costs 4x more)."""
    return np.einsum("kji,kj->ki" if transpose else "kij,kj->ki", A, u)


def _covariant(grad_b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """A u = (M^T M) u = u + c (c . u) row by row (c = grad b of the facet): the covariant
    components of the bed-tangent velocity M u (m/s)."""
    return u + grad_b * np.einsum("kd,kd->k", grad_b, u)[:, None]


def nodal_metric(field: BedField, H: np.ndarray, lumping: sp.csr_matrix) -> np.ndarray:
    """(n, dim, dim) V_i (I + c_i c_i^T) with V_i = lumping @ H (m3): the lumped mass over rho of
    H = J h for the field along the bed (``P1Operators.metric``, per unit density)."""
    V = lumping @ H
    return node_blocks(np.arange(len(V)), V, field.node_grad, len(V))


def bed_transport(
    geom: FVGeometry,
    dual: DualCells,
    h: np.ndarray,
    u: np.ndarray,
    dt: float,
    is_open: np.ndarray,
    field: BedField,
    inflow_rate=None,
    inflow_velocity=None,
    reconstruction=None,
) -> TransportStep:
    """The transport on a bed (docs/bed.md, "Flow on a bed: the scheme"): the plane scheme on the
    mass per projected area H = J h (so conservative in it, positive, of order 1 or 2 as on the
    plane) and on the covariant momentum p_i = V_i (I + c_i c_i^T) u_i of the field along the bed
    (node i's velocity in its tangent plane, turned into each facet T as v_Ti = A_Ti u_i; the
    bed-tangent speed is the same on all of them). Inside T the momentum moves in T's plane
    (``_dual_exchange``). A facet crossing from K to L (volume rate phi = |F_e| / (nv - 1) at each
    of the facet's nodes i) moves the 3D momentum M_K v_Ki into L, whose covariant components
    there are (I + c_L c_K^T) v_Ki: the component normal to L is taken by the bed, which presses
    with phi max(0, (c_L - c_K) . v_Ki) / J_L (per unit density, ``curvature_force``; the time
    loop multiplies by rho) on node i."""
    J = field.facets.area_factor
    H = h * J
    if not np.any(u) and (inflow_rate is None or not np.any(inflow_rate)):
        return _at_rest(geom, dual, field, h, H)
    h_faces = None if reconstruction is None else reconstruction.facet_thickness(H)
    F = facet_fluxes(geom, H, u, is_open, inflow_rate, h_faces, J)
    H_new, cell_ratio = _cell_update(geom, H, F, dt)
    mom, vol_change, out = _dual_exchange(dual, F, u, reconstruction, field)
    bmom, bvol, bout, fed = _boundary_exchange(geom, dual, F, u, inflow_velocity, field.node_grad)
    cmom, normal = _crossings(geom, dual, field, F, u)
    mom, vol_change, out = mom + bmom + cmom, vol_change + bvol, out + bout
    out[fed] = 0.0
    V0 = dual.lumping @ H
    momentum = np.einsum("nij,nj->ni", nodal_metric(field, H, dual.lumping), u) - dt * mom
    return TransportStep(
        h=h + (H_new - H) / J,  # exactly h where nothing flows (H_new / J would round it)
        momentum=momentum,
        volume=dual.lumping @ H_new,
        dual_volume=V0 - dt * vol_change,
        fluxes=F,
        cell_ratio=cell_ratio,
        metric=nodal_metric(field, H_new, dual.lumping),
        curvature_force=normal,
        **_exchanges(F, out, V0, dt, is_open, inflow_rate),
    )


def _at_rest(geom: FVGeometry, dual: DualCells, field: BedField, h: np.ndarray, H: np.ndarray) -> TransportStep:
    """The transport of a layer at rest with nothing entering: nothing moves (h kept as it is)."""
    V = dual.lumping @ H
    nf = len(geom.c0)
    return TransportStep(
        h=h.copy(),
        momentum=np.zeros((dual.n_nodes, field.node_grad.shape[1])),
        volume=V,
        dual_volume=V,
        fluxes=np.zeros(nf),
        outflow=0.0,
        inflow=0.0,
        boundary_outflow=np.zeros(nf),
        cell_ratio=0.0,
        node_ratio=0.0,
        metric=nodal_metric(field, H, dual.lumping),
        curvature_force=np.zeros(dual.n_nodes),
    )


def _crossings(geom: FVGeometry, dual: DualCells, field: BedField, F: np.ndarray, u: np.ndarray):
    """The covariant momentum rate out of every node (n, dim) of the facet crossings K -> L
    (``bed_transport``): node i loses phi A_Ki^T (I + c_K c_K^T) v_Ki (what left K's sub-cell)
    and gains phi A_Li^T (I + c_L c_K^T) v_Ki, zero on a plane; and the crossings' normal force
    per unit density at the nodes (n,) (m4/s2, times rho: N)."""
    n, dim = dual.n_nodes, u.shape[1]
    nv = dual.nv
    e = np.flatnonzero((geom.c1 >= 0) & (F != 0))
    mom = np.zeros((n, dim))
    normal = np.zeros(n)
    if len(e) == 0:
        return mom, normal
    forward = F[e] > 0
    K = np.where(forward, geom.c0[e], geom.c1[e])
    L = np.where(forward, geom.c1[e], geom.c0[e])
    phi = np.abs(F[e]) / (nv - 1)
    c = field.facets.grad_b
    cK, cL, A = c[K], c[L], field.vertex_blocks
    for a in range(geom.nodes.shape[1]):
        i = geom.nodes[e, a]
        loc = dual.facet_local[e, a]  # (k, 2): the node's local vertex in c0, c1
        AK = A[np.where(forward, loc[:, 0], loc[:, 1]), K]
        AL = A[np.where(forward, loc[:, 1], loc[:, 0]), L]
        v = _apply(AK, u[i])  # the facet K's vertex velocity
        cKv = np.einsum("kd,kd->k", cK, v)
        lost = _apply(AK, v + cK * cKv[:, None], transpose=True)
        kept = _apply(AL, v + cL * cKv[:, None], transpose=True)
        gain = phi[:, None] * (kept - lost)
        for d in range(dim):
            mom[:, d] -= np.bincount(i, weights=gain[:, d], minlength=n)
        press = phi * np.maximum(np.einsum("kd,kd->k", cL - cK, v), 0.0) / field.facets.area_factor[L]
        normal += np.bincount(i, weights=press, minlength=n)
    return mom, normal
