"""The lake at rest of the P0 thickness, and each node's reference lake: a well-balanced load.

A layer of normal thickness h on a flat facet T (normal gravity g_n,T, docs/bed.md) has its free
surface at the bed point's height plus h g_n,T / g (the normal offset h n_T rises by h n_T . e_z),
so with the potential of gravity Phi(X) = -g . X of a bed point X (J/kg; Phi = -g sin(theta) x1
+ g cos(theta) b in the reference frame, linear on every facet) the free surface is horizontal on
T exactly when the head

    eta = Phi + g_n,T h      (J/kg = m2/s2)

is constant there. A cell's water at rest lies flat at a head eta_T over the part of the cell
below it; its P0 thickness is the mean (``LakeHeads.lake``, closed form ``wet_mean``)

    h_T = L_T(eta_T) = mean over T of max(0, eta_T - Phi(x)) / g_n,T

(= (eta_T - Phi_T) / g_n,T, Phi_T at the centroid, on a cell wet all over), and the head of a
cell thickness is the root of L_T(eta_T) = h_T (``LakeHeads.head``). The discrete lake at rest is
the P0 thickness of one head eta on every cell, h_T = L_T(eta): the cell means of the flat lake,
its shoreline cells partly wet (docs/bed.md, "A lake at rest"). Its load (the step's
l = C^T (G, G2) + div^T P + w_n^T Pe, or the plane's) does not vanish: P0 h and the vertex rule
only approximate the balance rho g_n h grad h = rho h a.

Node i's *reference lake* is the lake of the node's own head eta_i (the area-weighted mean head
of its wet cells) on the cells of the node:

    h(i)_T = L_T(eta_i)    (0 where it is not above the dry threshold)

and ``lake_load`` is the load of the reference lakes, node by node: R_i = l_i(h(i)), the part of
node i's load that the cells around it give with h(i) in place of h (their gravity and pressure,
and on a bed the pressure at the jumps of its edges). The well-balanced load is l - R:

  - for the lake at rest h(i)_T = h_T on every cell of every node (to round-off), so l - R = 0:
    the lake stays at rest to round-off, at its shoreline too (a dry cell of a lake is one whose
    h(i) is 0);
  - R_i is the discrete load of the cell means of a smooth lake (linear on each facet, h -> 0
    continuously at its shoreline): its continuous counterpart vanishes, so R is of the size of
    the scheme's own error on a lake, and l - R is consistent with the same loads;
  - omega_i (``lake_weight``) takes the correction off where the node's cells are far from their
    reference lake (beyond ``LAKE_BAND`` of the node's depth: a thin sheet on a slope, whose
    reference lake would be a pool in its downhill cells, its residual not small against the
    node's own load), continuously in h; the load is l - omega R;
  - R_i is 0 on a horizontal plane (h(i) is constant) at every interior node, to round-off: the
    plane's flows on a horizontal bed are unchanged;
  - on the nodes of the mesh boundary R = 0 (the domain's edge is open: water there leaves, a
    lake against it is not at rest) and walls hold their nodes anyway.

The difference of h and h(i) is the deviation of the cells' heads from the node's: near a lake,
l - R ~ sum_T (dl_i / dh_T) (eta_T - eta_i) / g_n,T, a gradient of the free surface (the surface
gradient method of Zhou et al. 2001, in the form of a subtracted equilibrium).
"""

from __future__ import annotations

import dataclasses as dc
import math
from dataclasses import dataclass

import numpy as np

from onset.mesh import Mesh
from onset.model import ShallowLaw

from .bed import FacetGeometry
from .layer import _EdgeWeights
from .p1 import barycentric_gradients

LAKE_BAND = 0.05  # omega = 1 within 5 % of the node's depth of its reference lake, 0 beyond 10 %


NEWTON_STEPS = 60  # at most; Newton on a convex increasing function converges monotonically


def wet_mean(f: np.ndarray, presorted: bool = False) -> np.ndarray:
    """The mean over a simplex of max(0, f), f linear with vertex values f[0 .. nv-1] (axis 0;
    nv = 3 a triangle, 2 a segment), in closed form (f1 >= f2 >= f3 sorted; ``presorted``: f is
    already in that order):

        triangle  all >= 0: (f1 + f2 + f3) / 3;   f1, f2 > 0 >= f3: (f1 + f2 + f3) / 3 - f3^3 / (3 (f1 - f3) (f2 - f3));
                  f1 > 0 >= f2: f1^3 / (3 (f1 - f2) (f1 - f3));   else 0
        segment   all >= 0: (f1 + f2) / 2;   f1 > 0 >= f2: f1^2 / (2 (f1 - f2));   else 0

    (the wet part at vertex 1 is the triangle of fractions f1 / (f1 - f2), f1 / (f1 - f3) of its edges)."""
    f = np.asarray(f, dtype=float) if presorted else -np.sort(-np.asarray(f, dtype=float), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        if f.shape[0] == 2:
            f1, f2 = f
            one = f1 * f1 / (2.0 * (f1 - f2))
            return np.where(f2 >= 0, 0.5 * (f1 + f2), np.where(f1 > 0, one, 0.0))
        f1, f2, f3 = f
        two = (f1 + f2 + f3) / 3.0 - f3**3 / (3.0 * (f1 - f3) * (f2 - f3))
        one = f1**3 / (3.0 * (f1 - f2) * (f1 - f3))
        return np.where(f3 >= 0, (f1 + f2 + f3) / 3.0, np.where(f2 > 0, two, np.where(f1 > 0, one, 0.0)))


def wet_fraction(f: np.ndarray, presorted: bool = False) -> np.ndarray:
    """d wet_mean(f + s) / ds at s = 0: the part of the simplex where f > 0."""
    f = np.asarray(f, dtype=float) if presorted else -np.sort(-np.asarray(f, dtype=float), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        if f.shape[0] == 2:
            f1, f2 = f
            return np.where(f2 >= 0, 1.0, np.where(f1 > 0, f1 / (f1 - f2), 0.0))
        f1, f2, f3 = f
        two = 1.0 - f3 * f3 / ((f1 - f3) * (f2 - f3))
        one = f1 * f1 / ((f1 - f2) * (f1 - f3))
        return np.where(f3 >= 0, 1.0, np.where(f2 > 0, two, np.where(f1 > 0, one, 0.0)))


@dataclass(frozen=True)
class LakeHeads:
    """Per cell: the potential Phi at its vertices, in increasing order (J/kg, relative to the
    mean nodal Phi), and g_n,T (m/s2). A cell's water at rest lies flat at its head eta:
    h(x) = max(0, eta - Phi(x)) / g_n,T."""

    vertex_potential: np.ndarray  # (nv, m), increasing along axis 0
    normal_gravity: np.ndarray  # (m,)

    def lake(self, eta: np.ndarray) -> np.ndarray:
        """The P0 lake of head eta (per cell (m,), or per (vertex k, cell) pair (nv, m)): the mean
        over T of max(0, eta - Phi) / g_n,T (m)."""
        eta = np.asarray(eta, dtype=float)
        phi = self.vertex_potential
        f = eta[None] - (phi[:, None, :] if eta.ndim == 2 else phi)  # decreasing along axis 0
        return wet_mean(f, presorted=True) / self.normal_gravity

    def head(self, h: np.ndarray) -> np.ndarray:
        """(m,) the head eta_T of cell thickness h (m): lake(eta_T) = h_T (-inf where h = 0), by
        Newton from eta0 = mean Phi + g_n h (exact for a cell wet all over; above the root otherwise,
        and the wet mean is convex in eta, so the iterates decrease to it: stopped when they no
        longer do)."""
        h = np.asarray(h, dtype=float)
        phi, g_n = self.vertex_potential, self.normal_gravity
        eta = phi.mean(axis=0) + g_n * h
        part = np.flatnonzero((h > 0) & (eta < phi[-1]))
        e, target, ph = eta[part], g_n[part] * h[part], phi[:, part]
        for _ in range(NEWTON_STEPS):
            if not len(part):
                break
            f = e[None] - ph
            new = e - (wet_mean(f, presorted=True) - target) / wet_fraction(f, presorted=True)
            moving = new < e - 1e-15 * (np.abs(e) + target)  # still decreasing beyond round-off
            eta[part] = np.where(moving, new, e)
            part, e, target, ph = part[moving], new[moving], target[moving], ph[:, moving]
        return np.where(h > 0, eta, -np.inf)


@dataclass(frozen=True)
class LakeGeometry:
    """The fixed part of ``lake_load`` on a mesh (and its bed): built once per run."""

    cell_nodes: np.ndarray  # (nv, m)
    x1: np.ndarray  # (n,) nodal x1 minus its mean (m)
    b: np.ndarray  # (n,) nodal bed height minus its mean (m; 0 on the plane)
    grads: np.ndarray  # (m, nv, dim) barycentric gradients (1/m)
    boundary: np.ndarray  # (n,) bool: nodes on the mesh boundary
    jump_sides: tuple | None = None  # bed: (K, k_K, L, k_L) per jump row: the row's node in its two cells
    jump_length: np.ndarray | None = None  # bed: (r,) |e|_bed / ne (m)
    jump_gravity: np.ndarray | None = None  # bed: (r,) g_n,e (m/s2)
    normal_jump_t: object = None  # bed: (dim n, r) w_n^T (sparse)

    def heads(self, law: ShallowLaw, bed: FacetGeometry | None) -> LakeHeads:
        """``LakeHeads`` on the plane of ``law`` or on ``bed``: Phi = g (cos theta b - sin theta x1)."""
        phi = law.gravity * (math.cos(law.angle_radians) * self.b - math.sin(law.angle_radians) * self.x1)
        m = self.cell_nodes.shape[1]
        g_n = np.full(m, law.normal_gravity) if bed is None else bed.normal_gravity
        return LakeHeads(vertex_potential=np.sort(phi[self.cell_nodes], axis=0), normal_gravity=g_n)


def lake_geometry(mesh: Mesh, bed: FacetGeometry | None = None, field=None) -> LakeGeometry:
    """``LakeGeometry`` of a mesh; on a bed with the jump rows of its field (``BedField``)."""
    x1 = mesh.p[0] - mesh.p[0].mean()
    b = np.zeros_like(x1) if bed is None else bed.heights - bed.heights.mean()
    geo = LakeGeometry(
        cell_nodes=mesh.t,
        x1=x1,
        b=b,
        grads=barycentric_gradients(mesh),
        boundary=boundary_nodes(mesh.t, mesh.p.shape[1]),
    )
    if field is None or field.normal_jump.shape[0] == 0:
        return geo
    fac, e, node = field.mesh_facets, field.jump_edge, field.jump_node
    ew = _EdgeWeights.of(mesh, fac, bed)
    K, L = fac.cells[e, 0], fac.cells[e, 1]
    kK = np.argmax(mesh.t[:, K] == node[None, :], axis=0)
    kL = np.argmax(mesh.t[:, L] == node[None, :], axis=0)
    return dc.replace(
        geo,
        jump_sides=(K, kK, L, kL),
        jump_length=fac.measure[e] * ew.stretch[e] / fac.nodes.shape[1],
        jump_gravity=ew.g_n[e],
        normal_jump_t=field.normal_jump.T.tocsr(),
    )


def boundary_nodes(cell_nodes: np.ndarray, n_nodes: int) -> np.ndarray:
    """(n,) bool: the nodes on the boundary of a mesh of cells ``cell_nodes`` (nv, m): the ends
    of the facets (edges, or points in 1D) that only one cell has."""
    t = np.asarray(cell_nodes)
    if t.shape[0] == 2:  # 1D: a point of one cell
        return np.bincount(t.ravel(), minlength=n_nodes) == 1
    edges = np.sort(np.concatenate([t[[0, 1]], t[[1, 2]], t[[2, 0]]], axis=1), axis=0)
    uniq, count = np.unique(edges, axis=1, return_counts=True)
    out = np.zeros(n_nodes, dtype=bool)
    out[uniq[:, count == 1].ravel()] = True
    return out


def reference_thickness(cell_nodes: np.ndarray, area, heads: LakeHeads, hw: np.ndarray, dry_threshold: float):
    """(nv, m) h(i)_T of node i = t[k, T] on cell T (module docstring; 0 where the node has no wet
    cell). hw: the wet thickness (0 on the dry cells); area (m,): |T|."""
    hw = np.asarray(hw, dtype=float)
    t = cell_nodes
    n = int(t.max()) + 1
    w = np.where(hw > 0, area, 0.0)
    nodes = t.ravel()
    den = np.bincount(nodes, weights=np.tile(w, t.shape[0]), minlength=n)
    eta = np.where(hw > 0, heads.head(hw), 0.0)
    num = np.bincount(nodes, weights=np.tile(w * eta, t.shape[0]), minlength=n)
    eta_node = np.divide(num, den, out=np.zeros(n), where=den > 0)
    near = np.flatnonzero(np.any(den[t] > 0, axis=0))  # the cells with a node on a wet cell
    sub = LakeHeads(heads.vertex_potential[:, near], heads.normal_gravity[near])
    ref = np.zeros(t.shape)
    ref[:, near] = sub.lake(eta_node[t[:, near]])
    return np.where((ref > dry_threshold) & (den[t] > 0), ref, 0.0)


def lake_load(ops, law: ShallowLaw, hw: np.ndarray, dry_threshold: float) -> np.ndarray:
    """(dim n,) omega R: the load of every node's reference lake at that node (module docstring),
    in the terms of the step's load l (``onset.fem.velocity_step``; ops the step's
    ``P1Operators``, whose ``lake`` is this mesh's ``LakeGeometry``), component-major, 0 on the
    mesh boundary and the walls (N). The well-balanced load is l - omega R."""
    bed, geo = ops.bed, ops.lake
    heads = geo.heads(law, bed)
    ref = reference_thickness(geo.cell_nodes, ops.area, heads, hw, dry_threshold)  # (nv, m)
    nv, m = geo.cell_nodes.shape
    dim, n = ops.dim, ops.n_nodes
    J = np.ones(m) if bed is None else bed.area_factor
    P = law.depth_integrated_pressure(ref, heads.normal_gravity[None, :]) * (J * ops.area)[None, :]  # (nv, m) N m
    local = np.einsum("km,mkd->dmk", P, geo.grads)  # (dim, m, nv): P_T d(div)/d(v_Tk)
    if bed is None:
        local[0] += law.driving_force(ref).T * (ops.area / nv)[:, None]
        R = np.concatenate(
            [np.bincount(geo.cell_nodes.T.ravel(), weights=local[a].ravel(), minlength=n) for a in range(dim)]
        )
    else:
        mass = law.density * ref.T * (J * ops.area / nv)[:, None]  # (m, nv) kg
        local += np.einsum("mk,md->dmk", mass, bed.load_gravity)
        R = ops.field.local_t @ local.ravel() + _jump_load(geo, law, ref, dim * n)
    R *= np.tile(lake_weight(geo.cell_nodes, ref, hw), dim)
    R[np.tile(geo.boundary | ops.wall, dim)] = 0.0
    return R


def lake_weight(cell_nodes: np.ndarray, ref: np.ndarray, hw: np.ndarray) -> np.ndarray:
    """(n,) omega_i in [0, 1]: 1 where the node's cells are within ``LAKE_BAND`` of its reference
    lake, delta_i = max_T |h(i)_T - hw_T| / max_T max(h(i)_T, hw_T) <= LAKE_BAND, falling linearly
    to 0 at 2 LAKE_BAND (a continuous function of h; module docstring)."""
    order = np.argsort(cell_nodes.ravel(), kind="stable")
    nodes = cell_nodes.ravel()[order]
    starts = np.flatnonzero(np.r_[True, nodes[1:] != nodes[:-1]])
    dev = np.maximum.reduceat(np.abs(ref - hw[None, :]).ravel()[order], starts)
    scale = np.maximum.reduceat(np.maximum(ref, hw[None, :]).ravel()[order], starts)
    out = np.zeros(int(nodes[-1]) + 1)
    delta = np.divide(dev, scale, out=np.full(len(dev), np.inf), where=scale > 0)
    out[nodes[starts]] = np.clip(2.0 - delta / LAKE_BAND, 0.0, 1.0)
    return out


def _jump_load(geo: LakeGeometry, law: ShallowLaw, ref: np.ndarray, size: int) -> np.ndarray:
    """(dim n,) w_n^T Pe of the reference lakes: on row r (end a of interior edge e, node i) Pe is
    pbar of the mean h(i) of e's two cells, over e's length on the bed (``edge_layer_integrals``)."""
    if geo.jump_sides is None:
        return np.zeros(size)
    K, kK, L, kL = geo.jump_sides
    pe = law.depth_integrated_pressure(0.5 * (ref[kK, K] + ref[kL, L]), geo.jump_gravity) * geo.jump_length
    return geo.normal_jump_t @ pe
