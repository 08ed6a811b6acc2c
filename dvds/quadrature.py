"""Thickness-weighted integrals over the pieces of a split and along its cuts.

For a split into pieces moving rigidly (``dvds.rigid``), ``SplitQuadrature.system``
returns the linear data of the small SOCP. With phi_a the linear hat functions
of a triangulation of each piece (and of a subdivision of each straight cut
segment), and since a rigid motion v is affine,

    int_P tf(h) |v| dx  <=  sum_a F_a |v(x_a)|,        F_a = int tf(h) phi_a dx      (N s/m)
    int_S kbar(h) |M w| ds <= sum_a Ke_a |M w(x_a)|,   Ke_a = int_S kbar(h) phi_a ds (N)

(|.| convex, tf, kbar >= 0: Jensen on each triangle / sub-segment), with
M w = (2 w.n, w.t): the jump dissipation density of docs/model.md, section 2. The
linear terms are integrated exactly:

    int_P f(h) . v dx = sum_a G_a v1(x_a),             G_a = int rho g sin(theta) h phi_a dx
    int_S pbar(h) (w.n) ds = sum_a Pe_a w(x_a).n,      Pe_a = int_S pbar(h) phi_a ds

The triangulation of a piece is the mesh itself, clipped exactly against the
piece (shapely): cells inside a piece keep the weights of
``onset.fem.layer_integrals`` (the ones the P1 method uses), cells
crossed by a cut are clipped, the clipped parts are triangulated
(constrained Delaunay) and integrated with the same quadrature order and the
same thickness field (function, or P0/P1 values of the parent cell). Cut
segments are subdivided at about the mesh size and integrated with Gauss
points. So the SOCP value is an upper bound of the exact lambda(split) up to
the quadrature of h, as for the finite-element factor.

Walls: v = 0 on a wall. A wall part inside a moving piece is charged on both of
its faces (the jump v_k -> 0 -> v_k; the pressure work of the two faces cancels),
a wall part on the boundary of a piece on its one face; a cut along a wall is
not charged as a cut between pieces.

On an interval (1D) pieces are sub-intervals moving with constant velocities:
friction int tf(h) |v_k| = |v_k| int tf(h) is exact, jumps sit at cut points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString
from skfem.quadrature import get_quadrature
from skfem.refdom import RefLine, RefTri

from onset.fem.quadrature import QUADRATURE_ORDER, barycentric_coordinates
from onset.fem.thickness import mesh_values
from onset.model import ThicknessFunction

from .geometry import PlanDomain
from .rigid import SplitSystem


class SplitGeometryError(ValueError):
    """The pieces of a split do not meet along their cuts (round-off in the clipping)."""


@dataclass(frozen=True)
class PieceMotion:
    """Rigid motion of the pieces: v(x) = a + w e3 x (x - x0) / ell (m/s per unit load power)."""

    pieces: list  # shapely polygons (2D) or (a, b) intervals (1D)
    centroids: np.ndarray  # (K, 2) or (K, 1)
    ell: float  # length scale (m)
    z: np.ndarray  # (K * dofs,)
    dofs: int
    node_velocity: np.ndarray | None = None  # on a bed: (K, n, 2) projected nodal velocity of each piece's field
    bed_motion: np.ndarray | None = None  # on a bed: (K, 6 or 3) each piece's rigid motion (A, Omega) in space

    def velocity(self, k: int, x: np.ndarray) -> np.ndarray:
        """Velocity of piece k at points x (n, dim)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        zk = self.z[k * self.dofs : (k + 1) * self.dofs]
        if x.shape[1] == 1:
            return np.full((len(x), 1), zk[0])
        w = zk[2] if self.dofs == 3 else 0.0
        d = (x - self.centroids[k]) / self.ell
        return np.stack([zk[0] - w * d[:, 1], zk[1] + w * d[:, 0]], axis=1)


def _motion_rows(pts, piece, centroids, ell, dofs, nz):
    """(2, R, nz): v(x_r) = R(x_r) z for the pieces ``piece`` (rows with piece < 0 are zero)."""
    R = len(pts)
    out = np.zeros((2, R, nz))
    ok = piece >= 0
    r = np.flatnonzero(ok)
    k = piece[ok]
    base = k * dofs
    out[0, r, base] = 1.0
    out[1, r, base + 1] = 1.0
    if dofs == 3:
        d = (pts[ok] - centroids[k]) / ell
        out[0, r, base + 2] = -d[:, 1]
        out[1, r, base + 2] = d[:, 0]
    return out


class SplitQuadrature:
    """Everything about the mesh and the layer that a split evaluation needs, computed once.

    disc: an ``onset.fem.Discretisation``; domain: the ``PlanDomain`` (2D).
    """

    def __init__(
        self, disc, domain: PlanDomain | None = None, order: int = QUADRATURE_ORDER, friction_cells: int | None = None
    ):
        self.disc = disc
        self.friction_grid = None
        self.mesh, self.law, self.layer = disc.mesh, disc.law, disc.layer
        self.thickness = disc.thickness
        # (location, values) of a thickness given on the mesh; None for a function of x
        self.mesh_thickness = (
            None if isinstance(self.thickness, ThicknessFunction) else mesh_values(self.mesh, self.thickness)
        )
        self.walls = disc.problem.walls
        self.dim = self.mesh.p.shape[0]
        self.order = order
        if self.dim == 1:
            self._init_1d()
            return
        self.domain = domain
        self.ell = domain.diameter
        self.tol = 1e-9 * domain.diameter
        verts = np.moveaxis(self.mesh.p[:, self.mesh.t], 0, -1).transpose(1, 0, 2)  # (m, 3, 2)
        self.cell_vertices = verts
        self.cells = shapely.polygons(verts)
        shapely.prepare(self.cells)
        self.tree = shapely.STRtree(self.cells)
        self.cell_measure = self.layer.area
        X, W = get_quadrature(RefTri, order)
        self.tri_lam = np.stack([1 - X[0] - X[1], X[0], X[1]], axis=1)  # (nq, 3)
        self.tri_w = W / W.sum()
        Xl, Wl = get_quadrature(RefLine, order)
        self.line_lam = np.stack([1 - Xl[0], Xl[0]], axis=1)
        self.line_w = Wl / Wl.sum()
        from onset.mesh import max_edge_length as mesh_size

        self.segment_length = 0.5 * mesh_size(self.mesh)
        if friction_cells:
            self.friction_grid = FrictionGrid.covering(domain.bounds, int(friction_cells))
        self.wall_lines = [LineString([w.start, w.end]) for w in self.walls]
        self.wall_union = (
            shapely.union_all([wl.buffer(10 * self.tol) for wl in self.wall_lines]) if self.walls else None
        )

    # ------------------------------------------------------------------ thickness
    def thickness_at(self, pts: np.ndarray, parent: np.ndarray | None = None) -> np.ndarray:
        """h at points (..., dim); for mesh values, ``parent`` cells (same leading shape) or located."""
        pts = np.asarray(pts, dtype=float)
        if self.mesh_thickness is None:
            return self.thickness(pts)
        shape = pts.shape[:-1]
        flat = pts.reshape(-1, self.dim)
        if parent is None:
            parent = self._locate(flat)
        else:
            parent = np.broadcast_to(np.asarray(parent), shape).reshape(-1)
        loc, vals = self.mesh_thickness
        if loc == "cell":
            return vals[parent].reshape(shape)
        lam = self._barycentric(flat, parent)
        return np.sum(vals[self.mesh.t[:, parent].T] * lam, axis=1).reshape(shape)

    def _locate(self, flat):
        """The cell of each point (2D)."""
        idx = self.tree.query(shapely.points(flat), predicate="intersects")
        parent = np.full(len(flat), -1)
        parent[idx[0][::-1]] = idx[1][::-1]  # first hit per point
        if np.any(parent < 0):  # a point on the boundary that round-off put outside: nearest cell
            miss = np.flatnonzero(parent < 0)
            parent[miss] = self.tree.query_nearest(shapely.points(flat[miss]))[1]
        return parent

    def _barycentric(self, flat, parent):
        return barycentric_coordinates(
            np.moveaxis(self.mesh.p[:, self.mesh.t[:, parent]], 0, -1).transpose(1, 0, 2), flat
        )

    # ------------------------------------------------------------------ 2D
    def system(self, pieces: list, translation_only: bool = False) -> tuple[SplitSystem, np.ndarray]:
        """The SOCP data of a split (pieces: shapely polygons), and the piece centroids (K, 2)."""
        if self.dim == 1:
            return self._system_1d(pieces)
        K = len(pieces)
        dofs = 2 if translation_only else 3
        nz = K * dofs
        centroids = np.array([q.centroid.coords[0] for q in pieces]).reshape(K, 2)
        for q in pieces:
            shapely.prepare(q)
        owner = np.full(len(self.cells), -1)  # the piece holding each whole cell; -1: crossed by a cut
        for k, q in enumerate(pieces):
            owner[shapely.contains(q, self.cells)] = k
        rows = [self._inside_rows(owner)] + self._clipped_rows(pieces, np.flatnonzero(owner < 0))
        # rows of one piece at one point may appear twice (a mesh node that is also a vertex
        # of a clipped part): harmless, F|v| + F'|v| = (F + F')|v|
        Pm, Fm, Gm = (np.concatenate([r[i] for r in rows]) for i in range(3))
        prm = np.concatenate([r[3] for r in rows]).astype(int)
        Mrows = _motion_rows(Pm, prm, centroids, self.ell, dofs, nz)
        friction = self._friction(Pm, prm, Fm, Mrows, centroids, K, dofs, nz, translation_only)
        wn, wt, jK, jP = self._jump_rows(pieces, centroids, dofs, nz)
        good = jK > 0
        jump = np.stack([2.0 * jK[good, None] * wn[good], jK[good, None] * wt[good]])
        load = Gm @ Mrows[0] + jP @ wn
        gross = float(np.abs(Gm).sum()) + float(np.abs(jP).sum())
        return SplitSystem(friction=friction, jump=jump, load=load, gross=gross, n_pieces=K, dofs=dofs), centroids

    def _inside_rows(self, owner):
        """Rows (points, F, G, piece) of the cells inside a piece: their vertex weights, merged per
        (piece, mesh node)."""
        inside = np.flatnonzero(owner >= 0)
        n_nodes = self.mesh.p.shape[1]
        node_key = np.repeat(owner[inside], 3) * n_nodes + self.mesh.t[:, inside].T.ravel()
        uk, inv = np.unique(node_key, return_inverse=True)
        inv = inv.ravel()
        return (
            self.mesh.p[:, uk % n_nodes].T,
            np.bincount(inv, weights=self.layer.F[inside].ravel(), minlength=len(uk)),
            np.bincount(inv, weights=self.layer.G[inside].ravel(), minlength=len(uk)),
            uk // n_nodes,
        )

    def _clipped_parts(self, pieces, crossed):
        """The parts of the crossed cells in each piece, re-triangulated: vertices (t, 3, 2), parent
        cell, piece and area of every triangle."""
        parts = clip_cells(self.cells, pieces, crossed)
        if parts is None:
            return None
        clipped, parent, pk = parts
        tris, idx = shapely.get_parts(shapely.constrained_delaunay_triangles(clipped), return_index=True)
        if not len(tris):
            return None
        tv = shapely.get_coordinates(tris).reshape(-1, 4, 2)[:, :3]
        area = 0.5 * np.abs(
            (tv[:, 1, 0] - tv[:, 0, 0]) * (tv[:, 2, 1] - tv[:, 0, 1])
            - (tv[:, 2, 0] - tv[:, 0, 0]) * (tv[:, 1, 1] - tv[:, 0, 1])
        )
        keep = area > 1e-14 * self.ell**2
        return tv[keep], parent[idx][keep], pk[idx][keep], area[keep]

    def _clipped_rows(self, pieces, crossed) -> list:
        """Rows (points, F, G, piece) of the cells crossed by a cut: quadrature on the clipped parts
        with the same thickness field, vertex weights merged per (piece, point)."""
        parts = self._clipped_parts(pieces, crossed) if len(crossed) else None
        if parts is None:
            return []
        tv, tpar, tpk, area = parts
        qp = np.einsum("qa,tad->tqd", self.tri_lam, tv)
        h = self.thickness_at(qp, np.repeat(tpar[:, None], qp.shape[1], axis=1))
        wq = area[:, None] * self.tri_w[None, :]
        Fs = np.einsum("tq,qa->ta", wq * self.law.basal_friction_threshold(h), self.tri_lam)
        Gs = np.einsum("tq,qa->ta", wq * self.law.driving_force(h), self.tri_lam)
        Ps, ps = tv.reshape(-1, 2), np.repeat(tpk, 3)
        key = np.column_stack([ps, np.round(Ps / self.tol).astype(np.int64)])
        _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inv = inv.ravel()
        return [
            (
                Ps[first],
                np.bincount(inv, weights=Fs.ravel(), minlength=len(first)),
                np.bincount(inv, weights=Gs.ravel(), minlength=len(first)),
                ps[first],
            )
        ]

    def _friction(self, Pm, prm, Fm, Mrows, centroids, K, dofs, nz, translation_only):
        """Friction rows (2, rows, nz): one exact cone per translating piece, the coarse grid, or one
        row per point with a positive weight."""
        if translation_only:
            fk = np.bincount(prm, weights=Fm, minlength=K)
            friction = np.zeros((2, K, nz))
            friction[0, np.arange(K), np.arange(K) * dofs] = fk
            friction[1, np.arange(K), np.arange(K) * dofs + 1] = fk
            return friction
        if self.friction_grid is not None:
            Q, qk, Fq = self.friction_grid.coarsen(Pm, prm, Fm)
            return Fq[None, :, None] * _motion_rows(Q, qk, centroids, self.ell, dofs, nz)
        nzr = Fm > 0
        return Fm[None, nzr, None] * Mrows[:, nzr]

    def _jump_rows(self, pieces, centroids, dofs, nz):
        """Normal and tangential jump maps (R, nz) on the cuts between pieces and against walls,
        with the yield and pressure weights Ke, Pe of each row."""
        jp, jn, jk, jl, jK, jP = self._cut_rows(pieces)
        Mk = _motion_rows(jp, jk, centroids, self.ell, dofs, nz)
        Ml = _motion_rows(jp, jl, centroids, self.ell, dofs, nz)
        Wj = Ml - Mk  # (2, R, nz): w = v_l - v_k
        wn = jn[:, 0, None] * Wj[0] + jn[:, 1, None] * Wj[1]
        wt = -jn[:, 1, None] * Wj[0] + jn[:, 0, None] * Wj[1]
        return wn, wt, jK, jP

    def _interface_segments(self, pieces):
        """Segments of the cuts between pieces (not on walls), with their pieces (k, l)."""
        segs, ks, ls = [], [], []
        interface_length = 0.0
        for k in range(len(pieces)):
            for l in range(k + 1, len(pieces)):
                inter = shapely.intersection(pieces[k].boundary, pieces[l].boundary)
                if inter.is_empty:
                    continue
                interface_length += inter.length
                if self.wall_union is not None:
                    inter = inter.difference(self.wall_union)
                s = _segments(inter)
                if len(s):
                    segs.append(s)
                    ks.append(np.full(len(s), k))
                    ls.append(np.full(len(s), l))
        # every cut must be seen from both of its sides: sum of perimeters = domain perimeter
        # + 2 x cuts. A cut lost to round-off would cost nothing and break the bound.
        expected = 0.5 * (sum(q.length for q in pieces) - self.domain.polygon.length)
        if abs(interface_length - expected) > 1e-7 * self.ell:
            raise SplitGeometryError(f"cuts of length {expected:.12g} m found as {interface_length:.12g} m")
        return segs, ks, ls

    def _wall_segments(self, pieces):
        """Segments of the walls inside each piece, with the side (+-1) of the wall the piece is on."""
        segs, ks, sides = [], [], []
        eps = 1e3 * self.tol
        for wl in self.wall_lines:
            for k in range(len(pieces)):
                s = _segments(shapely.intersection(wl, pieces[k]))
                if len(s) == 0:
                    continue
                n, mid = _normals(s), 0.5 * (s[:, 0] + s[:, 1])
                for side, sign in ((1.0, 1.0), (-1.0, -1.0)):
                    ins = shapely.contains_xy(pieces[k], *(mid + sign * eps * n).T)
                    if np.any(ins):
                        segs.append(s[ins])
                        ks.append(np.full(int(ins.sum()), k))
                        sides.append(np.full(int(ins.sum()), side))
        return segs, ks, sides

    def _oriented_normals(self, pieces, S, k, l, side):
        """Unit normals of the segments from piece k to piece l (interfaces) or to the wall."""
        n = _normals(S)
        mid = 0.5 * (S[:, 0] + S[:, 1])
        eps = 1e3 * self.tol
        flip = np.zeros(len(S), dtype=bool)
        inter = l >= 0
        for kk in np.unique(k[inter]):
            sel = np.flatnonzero(inter & (k == kk))
            flip[sel] = shapely.contains_xy(pieces[kk], *(mid[sel] + eps * n[sel]).T)
        # wall rows: the piece is on side s (at mid + s eps n); n from piece to wall is -s n
        flip[~inter] = side[~inter] > 0
        n[flip] *= -1
        return n

    def cut_segments(self, pieces):
        """The straight segments of the cuts between pieces and of the walls inside pieces: (S (s, 2, 2),
        unit normals n from piece k to piece l (or to the wall), k, l (-1: a wall)); None without any."""
        isegs, iks, ils = self._interface_segments(pieces)
        wsegs, wks, wsides = self._wall_segments(pieces)
        if not isegs and not wsegs:
            return None
        S = np.concatenate(isegs + wsegs)
        k = np.concatenate(iks + wks)
        l = np.concatenate(ils + [np.full(len(s), -1) for s in wsegs])
        side = np.concatenate([np.zeros(len(s)) for s in isegs] + wsides)
        return S, self._oriented_normals(pieces, S, k, l, side), k, l

    def _cut_rows(self, pieces):
        """Jump rows: points (R, 2), normals n (from piece k to l), k, l (-1: wall), Ke, Pe."""
        cuts = self.cut_segments(pieces)
        if cuts is None:
            z2, zi = np.zeros((0, 2)), np.zeros(0, dtype=int)
            return z2, z2, zi, zi, np.zeros(0), np.zeros(0)
        S, n, k, l = cuts
        pts, row_seg, Kr, Pr = self._segment_weights(S)
        return pts, n[row_seg], k[row_seg], l[row_seg], Kr, Pr

    def _segment_weights(self, S):
        """Each segment subdivided at about the mesh size, with hat weights Ke = int kbar phi,
        Pe = int pbar phi at the subdivision nodes: (points, segment of each row, Ke, Pe)."""
        L = np.linalg.norm(S[:, 1] - S[:, 0], axis=1)
        nsub = np.maximum(1, np.ceil(L / self.segment_length).astype(int))
        seg_id = np.repeat(np.arange(len(S)), nsub)
        start = np.concatenate([[0], np.cumsum(nsub + 1)[:-1]])  # first row (node) of each segment
        j = np.arange(int(nsub.sum())) - np.repeat(np.cumsum(nsub) - nsub, nsub)  # sub-segment number
        t0, t1 = j / nsub[seg_id], (j + 1) / nsub[seg_id]
        a = S[seg_id, 0] + t0[:, None] * (S[seg_id, 1] - S[seg_id, 0])
        b = S[seg_id, 0] + t1[:, None] * (S[seg_id, 1] - S[seg_id, 0])
        qp = self.line_lam[None, :, 0, None] * a[:, None, :] + self.line_lam[None, :, 1, None] * b[:, None, :]
        h = self.thickness_at(qp)
        wq = (L[seg_id] / nsub[seg_id])[:, None] * self.line_w[None, :]
        Ks = np.einsum("sq,qa->sa", wq * self.law.shallow_yield_limit(h), self.line_lam)
        Ps = np.einsum("sq,qa->sa", wq * self.law.depth_integrated_pressure(h), self.line_lam)
        # node i of segment s gets Ks[sub i-1, 1] + Ks[sub i, 0]
        node_of_a = start[seg_id] + j
        nrow = int((nsub + 1).sum())
        Kr = np.bincount(node_of_a, Ks[:, 0], nrow) + np.bincount(node_of_a + 1, Ks[:, 1], nrow)
        Pr = np.bincount(node_of_a, Ps[:, 0], nrow) + np.bincount(node_of_a + 1, Ps[:, 1], nrow)
        row_seg = np.repeat(np.arange(len(S)), nsub + 1)
        tt = (np.arange(nrow) - start[row_seg]) / nsub[row_seg]
        return S[row_seg, 0] + tt[:, None] * (S[row_seg, 1] - S[row_seg, 0]), row_seg, Kr, Pr

    # ------------------------------------------------------------------ 1D
    def _init_1d(self):
        self.node_order = np.argsort(self.mesh.p[0])
        x = self.mesh.p[0][self.node_order]
        self.nodes_1d = x
        self.x0, self.x1 = float(x[0]), float(x[-1])
        self.ell = self.x1 - self.x0
        self.tol = 1e-9 * self.ell
        self.wall_x = np.array(sorted(w.start[0] for w in self.walls))
        # cell i of the sorted nodes' intervals [x_i, x_i+1] (the cells partition the interval)
        self.interval_cells = np.argsort(self.mesh.p[0][self.mesh.t].mean(axis=0))
        X, W = get_quadrature(RefLine, max(self.order, 15))
        self.gauss_x, self.gauss_w = X[0], W / W.sum()

    def _interval_integral(self, a: float, b: float, fn) -> float:
        """int_a^b fn(h(x), cell) dx, Gauss on the mesh cells clipped to [a, b] (cell: the mesh cell
        of each quadrature point, for coefficients that depend on it)."""
        x = self.nodes_1d
        lo = np.maximum(x[:-1], a)
        hi = np.minimum(x[1:], b)
        ok = hi > lo
        lo, hi = lo[ok], hi[ok]
        qp = lo[:, None] + (hi - lo)[:, None] * self.gauss_x[None, :]
        cells = np.broadcast_to(self.interval_cells[ok][:, None], qp.shape)
        h = self.thickness_at(qp[..., None], cells)
        return float(np.sum((hi - lo)[:, None] * self.gauss_w[None, :] * fn(h, cells)))

    def _cells_at_point(self, x: float) -> np.ndarray:
        """The cell that contains x; on a node, the cells that meet there (one or two)."""
        xs = self.nodes_1d
        i = int(np.searchsorted(xs, x))  # xs[i - 1] < x <= xs[i]
        near = [k for k in (i - 1, i) if 0 <= k < len(xs) and abs(xs[k] - x) <= self.tol]
        if near:  # a node: the intervals on both of its sides
            return self.interval_cells[[k for k in (near[0] - 1, near[0]) if 0 <= k < len(xs) - 1]]
        return self.interval_cells[[min(max(i - 1, 0), len(xs) - 2)]]

    def _point_coefficients(self, x: float, h: float, side: int = 0) -> tuple[float, float]:
        """(kbar, pbar) of the layer at a cut point x of thickness h (N/m); side: the face of a wall
        the moving piece is on (+1: to the right of x, -1: to the left, 0: both sides)."""
        return float(self.law.shallow_yield_limit(h)), float(self.law.depth_integrated_pressure(h))

    def _interval_densities(self):
        """(friction, load) densities per unit mesh length as functions of (h, cell): on the plane
        tf(h) and f(h) = rho g sin(theta) h."""
        law = self.law
        return (lambda h, c: law.basal_friction_threshold(h)), (lambda h, c: law.driving_force(h))

    def _h_point(self, x: float) -> float:
        """h at a cut point: the value of the cell that contains x; on a node, the mean of the
        two cells that meet there (as on facets)."""
        if self.mesh_thickness is None:
            return float(self.thickness(np.array([[x]]))[0])
        loc, vals = self.mesh_thickness
        if loc == "node":
            return float(np.interp(x, self.nodes_1d, vals[self.node_order]))
        return float(vals[self._cells_at_point(x)].mean())

    def _system_1d(self, intervals):
        K = len(intervals)
        nz = K
        friction_density, load_density = self._interval_densities()
        Ff = np.array([self._interval_integral(a, b, friction_density) for a, b in intervals])
        Gf = np.array([self._interval_integral(a, b, load_density) for a, b in intervals])
        friction = np.zeros((1, K, nz))
        friction[0, np.arange(K), np.arange(K)] = Ff
        load = Gf.copy()
        gross = float(np.abs(Gf).sum())
        rows, wts = [], []  # jump rows: coefficient vectors (nz,) and weights 2 kbar

        def is_wall(x):
            return len(self.wall_x) and np.min(np.abs(self.wall_x - x)) <= self.tol

        def add(x, coef, weight, side=0):
            nonlocal load, gross
            kb, pb = self._point_coefficients(x, self._h_point(x), side)
            rows.append(coef)
            wts.append(weight * 2 * kb)
            load = load + pb * coef * (weight if weight == 1 else 0.0)
            gross += pb

        for k, (a, b) in enumerate(intervals):
            e = np.zeros(nz)
            e[k] = 1.0
            if is_wall(a):  # the wall to the left of piece k: w = v_k - 0, n = +1
                add(a, e, 1, +1)
            if is_wall(b):  # the wall to its right: w = 0 - v_k
                add(b, -e, 1, -1)
            elif k < K - 1:
                c = np.zeros(nz)
                c[k + 1], c[k] = 1.0, -1.0
                add(b, c, 1)  # w = v_{k+1} - v_k, n = +1
            for xw in self.wall_x:  # a wall strictly inside the piece: both faces
                if a + self.tol < xw < b - self.tol:
                    add(xw, e, 2)
        jump = np.array(rows).reshape(1, -1, nz) * np.array(wts)[None, :, None] if rows else np.zeros((1, 0, nz))
        cent = np.array([[0.5 * (a + b)] for a, b in intervals])
        return SplitSystem(friction=friction, jump=jump, load=load, gross=gross, n_pieces=K, dofs=1), cent


@dataclass(frozen=True)
class FrictionGrid:
    """A fixed coarse triangulation (squares split along one diagonal) covering the domain.

    The rigid motion v_k of a piece, extended to the plane, is affine on every grid
    triangle C, so for a fine friction row (x_r, F_r) with x_r in C (barycentric
    coordinates lambda_a)

        F_r |v_k(x_r)| <= sum_a F_r lambda_a(x_r) |v_k(y_a)|        (y_a the vertices of C),

    whether or not C lies inside the piece: the fine rows of a piece collapse onto
    the grid vertices of the cells they fall in (weights sum_r F_r lambda_a(x_r)),
    still an upper bound (exact for translations), with far fewer cones.
    """

    origin: tuple[float, float]
    step: tuple[float, float]
    shape: tuple[int, int]  # cells along x, y

    @classmethod
    def covering(cls, bounds, cells: int) -> FrictionGrid:
        x0, y0, x1, y1 = bounds
        Lx, Ly = (x1 - x0), (y1 - y0)
        L = max(Lx, Ly)
        h = L / max(1, cells)
        nx, ny = max(1, int(math.ceil(Lx / h - 1e-9))), max(1, int(math.ceil(Ly / h - 1e-9)))
        return cls((x0, y0), (Lx / nx, Ly / ny), (nx, ny))

    def vertices(self, idx: np.ndarray) -> np.ndarray:
        nx = self.shape[0] + 1
        i, j = idx % nx, idx // nx
        return np.stack([self.origin[0] + i * self.step[0], self.origin[1] + j * self.step[1]], axis=1)

    def coarsen(self, pts: np.ndarray, piece: np.ndarray, F: np.ndarray):
        """Rows (points, piece, weight) -> grid-vertex rows (see the class docstring)."""
        nx, ny = self.shape
        u = (pts[:, 0] - self.origin[0]) / self.step[0]
        v = (pts[:, 1] - self.origin[1]) / self.step[1]
        i = np.clip(np.floor(u).astype(int), 0, nx - 1)
        j = np.clip(np.floor(v).astype(int), 0, ny - 1)
        fu, fv = u - i, v - j
        low = fu + fv <= 1.0
        V = nx + 1
        v00, v10, v01, v11 = j * V + i, j * V + i + 1, (j + 1) * V + i, (j + 1) * V + i + 1
        verts = np.where(low[:, None], np.stack([v00, v10, v01], 1), np.stack([v11, v01, v10], 1))
        lam = np.where(low[:, None], np.stack([1 - fu - fv, fu, fv], 1), np.stack([fu + fv - 1, 1 - fu, 1 - fv], 1))
        lam = np.clip(lam, 0.0, None)  # round-off at the grid's edge
        lam = lam / lam.sum(axis=1, keepdims=True)
        key = piece[:, None] * (V * (ny + 1)) + verts
        uk, inv = np.unique(key.ravel(), return_inverse=True)
        W = np.bincount(inv.ravel(), weights=(F[:, None] * lam).ravel(), minlength=len(uk))
        keep = W > 0
        uk, W = uk[keep], W[keep]
        pk = uk // (V * (ny + 1))
        return self.vertices(uk % (V * (ny + 1))), pk, W


def _segments(geom) -> np.ndarray:
    """Straight segments (n, 2, 2) of the linear parts of a geometry."""
    if geom.is_empty:
        return np.zeros((0, 2, 2))
    parts = shapely.get_parts(geom)
    out = []
    for g in parts:
        if g.geom_type == "LineString":
            c = np.asarray(g.coords)
            if len(c) >= 2:
                out.append(np.stack([c[:-1], c[1:]], axis=1))
        elif g.geom_type in ("MultiLineString", "GeometryCollection"):
            s = _segments(g)
            if len(s):
                out.append(s)
        elif g.geom_type in ("Polygon",):  # a degenerate overlap: its boundary
            s = _segments(g.boundary)
            if len(s):
                out.append(s)
    if not out:
        return np.zeros((0, 2, 2))
    S = np.concatenate(out)
    L = np.linalg.norm(S[:, 1] - S[:, 0], axis=1)
    return S[L > 0]


def _normals(S):
    t = S[:, 1] - S[:, 0]
    L = np.linalg.norm(t, axis=1)
    return np.stack([t[:, 1], -t[:, 0]], axis=1) / L[:, None]


def clip_cells(cells, pieces, crossed: np.ndarray):
    """The parts of the cells ``crossed`` (indices into the shapely polygons ``cells``) inside each
    piece: (the clipped geometries, their parent cell, their piece), or None when no piece meets
    them."""
    clipped, parent, pk = [], [], []
    for k, q in enumerate(pieces):
        cand = crossed[shapely.intersects(q, cells[crossed])]
        if len(cand):
            clipped.append(shapely.intersection(cells[cand], q))
            parent.append(cand)
            pk.append(np.full(len(cand), k))
    if not clipped:
        return None
    return np.concatenate(clipped), np.concatenate(parent), np.concatenate(pk)
