"""The SOCP data of a split on a bed: each piece's field lifted to the facets, every term counted.

On a bed (``onset.fem.bed``: every cell T a flat facet with gradient c_T, area factor J_T, frame
Q_T, normal gravity g_n,T, load coefficients a_T) no piece has a rigid motion along the bed, so
each piece k carries the field built as p1 on a bed builds its own (docs/bed.md):

    nodal velocity   V_i = P_i (A_k + Omega_k x (X_i - X_k) / ell)      (m/s, in the node's tangent plane)
    facet field      u_kT(x) = sum_j lambda_j(x) A_Tj v_j               (projected, affine on T)

X_i = (x_i, b_i) the node on the bed, P_i the projection onto the node's tangent plane, v_i the
projected part of V_i (V_i = M_i v_i), A_Tj the least rotation of node j's tangent plane onto
facet T (``bed_continuous_blocks``). The unknowns of a piece are the six numbers of a rigid
motion in space (A_k, Omega_k), three with ``translation_only``, reduced to the directions that
move the piece's nodes (a plane given as a bed keeps the plane's three). On a plane the field is
the piece's rigid motion. Its power, with the vertex (Jensen) rule on every part as on the plane:

    strain      sum_(k,T) 2 K_kT ||D_T(u_kT)||_s         K_kT = int_(T in piece k) kbar J    (3 comps)
    friction    sum F_i |W_i v_i| at the nodes (W_i = Q_T A_Ti: |V_i|), F_a |Q_T u_kT(x_a)| at the
                vertices of the clipped parts of the cells a cut crosses
    facet jumps inside a piece: Ke s_max(S U) |V_i| for every interior edge the piece touches
                (``edge_jump_bounds``), and their pressure Pe w_n over the part of the edge in the piece
    cuts        Ke_a |(2 w_n, w_t)(x_a)| on every cut, split where it crosses a cell edge, w the jump
                V_l - V_k in the unfolded frame of the two facets on its sides (``facet_jumps``' formula:
                w_n = (J_L n.u_L - J_K n.u_K) / s, w_t = ((t + beta c_L).u_L - (t + beta c_K).u_K) / s),
                a wall a side that does not move; pressure Pe_a w_n
    load        (G, G2) . u + P div u + the pressures above

every integral on the bed (J, lengths on the bed, the facet's g_n). On an interval (1D) a piece
slides along the bed at one speed U_k (v = U_k / J_T): that is rigid along the bed, so the
friction U_k int tf J and the load U_k int rho h a_T1 are exact and only the cuts dissipate.
"""

from __future__ import annotations

import numpy as np
import shapely

from onset.fem.bed_field import edge_jump_bounds
from onset.fem.bed_operators import (
    bed_continuous_blocks,
    edge_slopes,
    facet_strain_blocks,
    local_block_map,
    node_gradients,
)
from onset.fem.p1 import divergence_matrix
from onset.fem.quadrature import QUADRATURE_ORDER
from onset.mesh.walls import wall_facets

from .quadrature import SplitQuadrature, clip_cells
from .rigid import SplitSystem

ROUNDOFF = 1e-11  # a coefficient this small against the terms it sums is round-off of a zero
BASIS_TOLERANCE = 1e-9  # motions that move a piece's nodes less than this (relative) are left out


def _cross_matrices(d: np.ndarray) -> np.ndarray:
    """[d]x (n, 3, 3): [d]x w = d x w."""
    out = np.zeros((len(d), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -d[:, 2], d[:, 1], -d[:, 0]
    return out - np.transpose(out, (0, 2, 1))


class BedSplitQuadrature(SplitQuadrature):
    """``SplitQuadrature`` on a discretisation with a bed (``disc.layer.bed``; module docstring)."""

    def __init__(self, disc, domain=None, order: int = QUADRATURE_ORDER):
        super().__init__(disc, domain, order, friction_cells=None)  # |W v| is not affine: no coarse grid
        self.bed = disc.layer.bed
        if self.dim == 2:
            self._init_bed()

    # ------------------------------------------------------------------ fixed maps (2D)
    def _init_bed(self):
        mesh, bed, layer = self.mesh, self.bed, self.layer
        nv, m = mesh.t.shape
        n = mesh.p.shape[1]
        nloc = m * nv
        self.A = bed_continuous_blocks(mesh, bed)  # (m nv, 2, 2)
        C = local_block_map(mesh, self.A)
        first = np.zeros(n, dtype=int)
        first[mesh.t.T.ravel()[::-1]] = np.arange(nloc)[::-1]
        self.speed = (bed.frame[np.arange(nloc) // nv] @ self.A)[first]  # W_i (n, 2, 2)
        c = node_gradients(mesh, bed)
        nrm = np.concatenate([-c, np.ones((n, 1))], axis=1)
        nrm /= np.linalg.norm(nrm, axis=1)[:, None]
        self.tangent_projection = np.eye(3) - nrm[:, :, None] * nrm[:, None, :]
        self.node_position = np.concatenate([mesh.p.T, bed.heights[:, None]], axis=1)
        cell = np.repeat(np.arange(m), nv)
        loc = np.arange(nloc)

        def local_coefficients(M):  # (nloc, 2): the entries of M's row T on the local dofs of T
            return np.stack([np.asarray(M[cell, loc + k * nloc]).ravel() for k in range(2)], axis=-1)

        S = np.stack([local_coefficients(M) for M in facet_strain_blocks(mesh, bed, discontinuous=True)], axis=1)
        self.strain_blocks = S @ self.A  # (nloc, 3, 2): the strain rows of v_j at vertex j of T
        self.div_blocks = np.einsum(
            "rc,rcd->rd", local_coefficients(divergence_matrix(mesh, discontinuous=True)), self.A
        )
        fac = layer.facets
        jumps = edge_jump_bounds(mesh, bed, C, fac)
        on_wall = wall_facets(mesh, self.walls) if self.walls else np.zeros(len(fac.nodes), dtype=bool)
        keep = ~on_wall[jumps.edge]  # a wall's faces are charged as cuts against the wall
        rows = np.arange(len(jumps.node))
        u = np.stack([np.asarray(jumps.normal_jump[rows, jumps.node + b * n]).ravel() for b in range(2)], axis=-1)
        self.jump_node, self.jump_edge, self.jump_end = jumps.node[keep], jumps.edge[keep], jumps.end[keep]
        self.jump_weight = (layer.Ke[jumps.edge, jumps.end] * jumps.bound)[keep]
        self.jump_normal = u[keep]  # (r, 2): w_n = u . v_i at the end point
        self.on_wall = on_wall
        edges = np.arange(len(fac.nodes))
        self.edge_stretch = np.sqrt(1.0 + edge_slopes(mesh, bed, fac, edges) ** 2)
        c0, c1 = fac.cells[:, 0], fac.cells[:, 1]
        gn = bed.normal_gravity
        self.edge_gn = np.where(c1 >= 0, 0.5 * (gn[c0] + gn[np.maximum(c1, 0)]), gn[c0])
        self.bed_segment_length = 0.5 * float(np.max(fac.measure * self.edge_stretch))
        self.gauss_t, self.gauss_wt = self.line_lam[:, 1], self.line_w  # the base's rule on [0, 1]

    # ------------------------------------------------------------------ 1D: one speed along the bed
    def _interval_densities(self):
        """Per unit mesh length, for a unit speed along the bed (v = 1 / J_T): friction tf(h; g_n,T) J_T
        and load rho h a_T1."""
        law, bed = self.law, self.bed
        return (
            lambda h, c: law.basal_friction_threshold(h, bed.normal_gravity[c]) * bed.area_factor[c],
            lambda h, c: law.density * h * bed.load_gravity[c, 0],
        )

    def _point_coefficients(self, x: float, h: float, side: int = 0) -> tuple[float, float]:
        """kbar, pbar with the g_n of the cell the point is in; at a node between two pieces the mean
        of its two cells' (the traction between them is continuous, so the mean of the two sides'
        bounds holds), on a wall's face the g_n of the moving piece's side (a wall ties no sides)."""
        cells = self._cells_at_point(x)  # the cell, or a node's cells from left to right
        if side and len(cells) == 2:
            cells = cells[1:] if side > 0 else cells[:1]
        gn = float(self.bed.normal_gravity[cells].mean())
        return float(self.law.shallow_yield_limit(h, gn)), float(self.law.depth_integrated_pressure(h, gn))

    # ------------------------------------------------------------------ 2D
    def system(self, pieces: list, translation_only: bool = False) -> tuple[SplitSystem, np.ndarray]:
        """The SOCP data of a split on the bed (module docstring) and the piece centroids (K, 2)."""
        if self.dim == 1:
            return self._system_1d(pieces)
        K = len(pieces)
        dofs = 3 if translation_only else 6
        centroids = np.array([q.centroid.coords[0] for q in pieces]).reshape(K, 2)
        for q in pieces:
            shapely.prepare(q)
        owner = np.full(len(self.cells), -1)
        for k, q in enumerate(pieces):
            owner[shapely.contains(q, self.cells)] = k
        crossed = np.flatnonzero(owner < 0)
        parts = self._clipped_parts(pieces, crossed) if len(crossed) else None
        in_piece = np.zeros((K, len(self.cells)), dtype=bool)
        in_piece[owner[owner >= 0], np.flatnonzero(owner >= 0)] = True
        if parts is not None:
            in_piece[parts[2], parts[1]] = True
        maps, bases = self._node_maps(centroids, in_piece, dofs)
        sub = self._clipped_integrals(parts)
        friction = self._friction_rows(owner, sub, maps, in_piece)
        strain, cell_load, cell_gross = self._cell_rows(owner, sub, maps)
        cut, cut_load, cut_gross = self._cut_system(pieces, maps)
        inner_load, inner_gross = self._inner_pressure(pieces, owner, in_piece, maps)
        jump = np.concatenate([cut, strain], axis=1)
        system = SplitSystem(
            friction=friction,
            jump=jump,
            load=cell_load + cut_load + inner_load,
            gross=cell_gross + cut_gross + inner_gross,
            n_pieces=K,
            dofs=dofs,
            node_maps=maps,
            motion_basis=bases,
        )
        return system, centroids

    def _node_maps(self, centroids, in_piece, dofs):
        """(K, n, 2, nz) maps z -> v_i of each piece's field (module docstring), and per piece the
        basis (dofs, dofs) of (A, Omega) its unknowns are the coordinates in (zero columns: motions
        that do not move the piece's nodes, left out)."""
        K = len(centroids)
        n, nz = self.mesh.p.shape[1], K * dofs
        Xk = self.reference_points(centroids)
        out = np.zeros((K, n, 2, nz))
        bases = np.zeros((K, dofs, dofs))
        for k in range(K):  # a few pieces
            R = np.concatenate(
                [np.broadcast_to(np.eye(3), (n, 3, 3)), -_cross_matrices((self.node_position - Xk[k]) / self.ell)],
                axis=2,
            )[:, :, :dofs]
            v = (self.tangent_projection @ R)[:, :2, :]  # (n, 2, dofs)
            nodes = np.unique(self.mesh.t[:, in_piece[k]])
            if not len(nodes):
                continue
            _, s, Vt = np.linalg.svd(v[nodes].reshape(-1, dofs), full_matrices=False)
            r = int(np.sum(s > BASIS_TOLERANCE * s[0]))
            bases[k, :, :r] = Vt[:r].T
            out[k, :, :, k * dofs : k * dofs + r] = v @ Vt[:r].T
        return out, bases

    def reference_points(self, centroids: np.ndarray) -> np.ndarray:
        """X_k = (x_k, b(x_k)) (K, 3): the pieces' centroids on the bed, the points their rotations
        are about (m)."""
        cell = self._locate(centroids)
        lam = self._barycentric(centroids, cell)
        b = np.sum(self.bed.heights[self.mesh.t[:, cell].T] * lam, axis=1)
        return np.concatenate([centroids, b[:, None]], axis=1)

    def _field(self, maps, k, T, x):
        """u_kT(x) (R, 2, nz) for pieces k, cells T at points x (R, 2), extended affinely off T."""
        nv = self.mesh.t.shape[0]
        lam = self._barycentric(x, T)
        loc = T[:, None] * nv + np.arange(nv)[None, :]
        Vn = maps[k[:, None], self.mesh.t[:, T].T]  # (R, nv, 2, nz)
        return np.einsum("rj,rjab,rjbz->raz", lam, self.A[loc], Vn)

    def _clipped_parts(self, pieces, crossed):
        """The base's clipped parts, triangulated in the facet's own coordinates Q_T x (on a plane
        given as a bed, the plane's triangles)."""
        parts = clip_cells(self.cells, pieces, crossed)
        if parts is None:
            return None
        clipped, parent, pk = parts
        xy, owner = shapely.get_coordinates(clipped, return_index=True)
        eta = shapely.set_coordinates(clipped.copy(), np.einsum("rab,rb->ra", self.bed.frame[parent[owner]], xy))
        tris, idx = shapely.get_parts(shapely.constrained_delaunay_triangles(eta), return_index=True)
        if not len(tris):
            return None
        te = shapely.get_coordinates(tris).reshape(-1, 4, 2)[:, :3]
        area_bed = 0.5 * np.abs(
            (te[:, 1, 0] - te[:, 0, 0]) * (te[:, 2, 1] - te[:, 0, 1])
            - (te[:, 2, 0] - te[:, 0, 0]) * (te[:, 1, 1] - te[:, 0, 1])
        )
        keep = area_bed > 1e-14 * self.ell**2
        tpar = parent[idx][keep]
        tv = np.einsum("tab,tvb->tva", self.bed.frame_inverse[tpar], te[keep])
        return tv, tpar, pk[idx][keep], area_bed[keep] / self.bed.area_factor[tpar]

    def _clipped_integrals(self, parts):
        """Per clipped triangle (vertices tv, parent, piece): F, G, G2 at its vertices and K, P (the
        facet's J and g_n), or None."""
        if parts is None:
            return None
        tv, tpar, tpk, area = parts
        law, bed = self.law, self.bed
        qp = np.einsum("qa,tad->tqd", self.tri_lam, tv)
        h = self.thickness_at(qp, np.repeat(tpar[:, None], qp.shape[1], axis=1))
        gn = bed.normal_gravity[tpar][:, None]
        wq = (area * bed.area_factor[tpar])[:, None] * self.tri_w[None, :]
        mass = np.einsum("tq,qa->ta", wq * law.density * h, self.tri_lam)
        return {
            "tv": tv,
            "parent": tpar,
            "piece": tpk,
            "F": np.einsum("tq,qa->ta", wq * law.basal_friction_threshold(h, gn), self.tri_lam),
            "G": mass * bed.load_gravity[tpar, 0][:, None],
            "G2": mass * bed.load_gravity[tpar, 1][:, None],
            "K": np.sum(wq * law.shallow_yield_limit(h, gn), axis=1),
            "P": np.sum(wq * law.depth_integrated_pressure(h, gn), axis=1),
        }

    def _friction_rows(self, owner, sub, maps, in_piece):
        """(2, R, nz): F_i + B_i at the nodes of the cells inside a piece and of the edges a piece
        touches (|W_i v_i|), F_a at the vertices of the clipped parts (|Q_T u_kT(x_a)|)."""
        nv = self.mesh.t.shape[0]
        n = self.mesh.p.shape[1]
        inside = np.flatnonzero(owner >= 0)
        ks, nodes, w = (
            [np.repeat(owner[inside], nv)],
            [self.mesh.t[:, inside].T.ravel()],
            [self.layer.F[inside].ravel()],
        )
        c0, c1 = self.layer.facets.cells[self.jump_edge, 0], self.layer.facets.cells[self.jump_edge, 1]
        for k in range(len(in_piece)):
            sel = in_piece[k, c0] | in_piece[k, c1]
            ks.append(np.full(int(sel.sum()), k))
            nodes.append(self.jump_node[sel])
            w.append(self.jump_weight[sel])
        key = np.concatenate(ks) * n + np.concatenate(nodes)
        uk, inv = np.unique(key, return_inverse=True)
        W = np.bincount(inv.ravel(), weights=np.concatenate(w), minlength=len(uk))
        rows = [W[:, None, None] * (self.speed[uk % n] @ maps[uk // n, uk % n])]
        if sub is not None:
            T, k = np.repeat(sub["parent"], 3), np.repeat(sub["piece"], 3)
            u = self._field(maps, k, T, sub["tv"].reshape(-1, 2))
            rows.append(sub["F"].ravel()[:, None, None] * (self.bed.frame[T] @ u))
        R = np.concatenate(rows)
        R = R[np.abs(R).max(axis=(1, 2)) > 0]
        return np.transpose(R, (1, 0, 2))

    def _cell_rows(self, owner, sub, maps):
        """Strain rows (3, R, nz) of every (piece, cell) part with weight 2 K_kT (round-off rows left
        out), and the load of the cells: (G, G2) . u + P div u, with its gross size."""
        mesh, layer = self.mesh, self.layer
        nv = mesh.t.shape[0]
        inside = np.flatnonzero(owner >= 0)
        pk, pT, Kw, Pw = owner[inside], inside, layer.K[inside], layer.P[inside]
        G2 = layer.G2 if layer.G2 is not None else np.zeros_like(layer.G)
        loc = inside[:, None] * nv + np.arange(nv)
        Vn = maps[pk[:, None], mesh.t[:, inside].T]  # (p, nv, 2, nz)
        u = np.einsum("rjab,rjbz->rjaz", self.A[loc], Vn)
        load = np.einsum("rj,rjz->z", layer.G[inside], u[:, :, 0]) + np.einsum("rj,rjz->z", G2[inside], u[:, :, 1])
        gross = float(np.abs(layer.G[inside]).sum() + np.abs(G2[inside]).sum())
        if sub is not None:
            key = sub["piece"] * len(self.cells) + sub["parent"]
            uk, inv = np.unique(key, return_inverse=True)
            inv = inv.ravel()
            pk = np.concatenate([pk, uk // len(self.cells)])
            pT = np.concatenate([pT, uk % len(self.cells)])
            Kw = np.concatenate([Kw, np.bincount(inv, sub["K"], len(uk))])
            Pw = np.concatenate([Pw, np.bincount(inv, sub["P"], len(uk))])
            T, k = np.repeat(sub["parent"], 3), np.repeat(sub["piece"], 3)
            uc = self._field(maps, k, T, sub["tv"].reshape(-1, 2))
            load = load + sub["G"].ravel() @ uc[:, 0] + sub["G2"].ravel() @ uc[:, 1]
            gross += float(np.abs(sub["G"]).sum() + np.abs(sub["G2"]).sum())
        loc = pT[:, None] * nv + np.arange(nv)
        Vn = maps[pk[:, None], mesh.t[:, pT].T]
        D = np.einsum("rjsb,rjbz->rsz", self.strain_blocks[loc], Vn)
        size = np.einsum("rjsb,rjbz->rsz", np.abs(self.strain_blocks[loc]), np.abs(Vn))
        D[np.abs(D) <= ROUNDOFF * size] = 0.0
        div = np.einsum("rjb,rjbz->rz", self.div_blocks[loc], Vn)
        dsize = np.einsum("rjb,rjbz->rz", np.abs(self.div_blocks[loc]), np.abs(Vn))
        div[np.abs(div) <= ROUNDOFF * dsize] = 0.0
        load = load + Pw @ div
        gross += float(np.abs(Pw) @ np.abs(div).sum(axis=1))
        keep = (np.abs(D).max(axis=(1, 2)) > 0) & (Kw > 0)
        return np.transpose(2.0 * Kw[keep, None, None] * D[keep], (1, 0, 2)), load, gross

    # ------------------------------------------------------------------ cuts and walls
    def _cut_parts(self, S, n):
        """Each segment split where it crosses a cell edge: (segment, t0, t1, cell on the minus side,
        cell on the plus side) of every part, t the parameter along the segment."""
        lines = shapely.linestrings(S)
        si, ci = self.tree.query(lines, predicate="intersects")
        pts, idx = shapely.get_coordinates(shapely.intersection(lines[si], self.cells[ci]), return_index=True)
        seg = np.concatenate([si[idx], np.arange(len(S)), np.arange(len(S))])
        d = S[:, 1] - S[:, 0]
        t = np.concatenate([np.sum((pts - S[si[idx], 0]) * d[si[idx]], axis=1) / np.sum(d * d, axis=1)[si[idx]]])
        t = np.clip(np.concatenate([t, np.zeros(len(S)), np.ones(len(S))]), 0.0, 1.0)
        order = np.lexsort((t, seg))
        seg, t = seg[order], t[order]
        L = np.linalg.norm(d, axis=1)
        nxt = np.flatnonzero((seg[1:] == seg[:-1]) & ((t[1:] - t[:-1]) * L[seg[:-1]] > self.tol))
        ps, t0, t1 = seg[nxt], t[nxt], t[nxt + 1]
        mid = S[ps, 0] + (0.5 * (t0 + t1))[:, None] * d[ps]
        eps = 1e3 * self.tol
        return ps, t0, t1, self._locate(mid - eps * n[ps]), self._locate(mid + eps * n[ps])

    def _cut_system(self, pieces, maps):
        """Jump rows (3, R, nz) (2 w_n, w_t, 0) x Ke on the cuts and walls, their pressure's load."""
        nz = maps.shape[-1]
        cuts = self.cut_segments(pieces)
        if cuts is None:
            return np.zeros((3, 0, nz)), np.zeros(nz), 0.0
        S, n, kk, ll = cuts
        ps, t0, t1, cm, cp = self._cut_parts(S, n)
        wall = ll[ps] < 0
        cp = np.where(wall, cm, cp)
        tng = np.stack([-n[:, 1], n[:, 0]], axis=1)
        c = self.bed.grad_b
        beta = np.sum(0.5 * (c[cm] + c[cp]) * tng[ps], axis=1)
        s = np.sqrt(1.0 + beta * beta)
        Lx = np.linalg.norm(S[:, 1] - S[:, 0], axis=1)
        nsub = np.maximum(1, np.ceil(np.bincount(ps, (t1 - t0) * Lx[ps] * s, len(S)) / self.bed_segment_length))
        nsub = nsub.astype(int)
        # split the parts at the subdivision nodes j / nsub of their segment
        j0 = np.floor(t0 * nsub[ps] + 1e-9).astype(int)
        j1 = np.maximum(np.ceil(t1 * nsub[ps] - 1e-9).astype(int), j0 + 1)
        cnt = j1 - j0
        r = np.repeat(np.arange(len(ps)), cnt)
        j = j0[r] + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        seg = ps[r]
        u0 = np.maximum(t0[r], j / nsub[seg])
        u1 = np.minimum(t1[r], (j + 1) / nsub[seg])
        ok = (u1 - u0) * Lx[seg] > self.tol
        r, j, seg, u0, u1 = r[ok], j[ok], seg[ok], u0[ok], u1[ok]
        gn = self.bed.normal_gravity
        g = np.where(wall[r], gn[cm[r]], 0.5 * (gn[cm[r]] + gn[cp[r]]))[:, None]
        tq = u0[:, None] + (u1 - u0)[:, None] * self.gauss_t[None, :]
        h = self.thickness_at(S[seg, 0][:, None, :] + tq[..., None] * (S[seg, 1] - S[seg, 0])[:, None, :])
        wq = ((u1 - u0) * Lx[seg] * s[r])[:, None] * self.gauss_wt[None, :]
        phi = np.stack([(j + 1)[:, None] - tq * nsub[seg][:, None], tq * nsub[seg][:, None] - j[:, None]], axis=-1)
        Ke = np.einsum("pq,pqa->pa", wq * self.law.shallow_yield_limit(h, g), phi)
        Pe = np.einsum("pq,pqa->pa", wq * self.law.depth_integrated_pressure(h, g), phi)
        rows_wn, rows_wt, load = [], [], np.zeros(maps.shape[-1])
        for a in range(2):  # the two ends of each subdivision interval
            x = S[seg, 0] + ((j + a) / nsub[seg])[:, None] * (S[seg, 1] - S[seg, 0])
            uK = self._field(maps, kk[seg], cm[r], x)
            uL = np.where(wall[r][:, None, None], 0.0, self._field(maps, np.maximum(ll[seg], 0), cp[r], x))
            nn, tt, b = n[seg], tng[seg], beta[r][:, None]
            JK, JL = self.bed.area_factor[cm[r]][:, None], self.bed.area_factor[cp[r]][:, None]
            cK, cL = c[cm[r]], c[cp[r]]
            wn = (JL * np.einsum("pd,pdz->pz", nn, uL) - JK * np.einsum("pd,pdz->pz", nn, uK)) / s[r][:, None]
            wt = (np.einsum("pd,pdz->pz", tt + b * cL, uL) - np.einsum("pd,pdz->pz", tt + b * cK, uK)) / s[r][:, None]
            rows_wn.append(wn * Ke[:, a, None])
            rows_wt.append(wt * Ke[:, a, None])
            load = load + Pe[:, a] @ wn
        wn, wt = np.concatenate(rows_wn), np.concatenate(rows_wt)
        return np.stack([2.0 * wn, wt, np.zeros_like(wn)]), load, float(np.abs(Pe).sum())

    def _inner_pressure(self, pieces, owner, in_piece, maps):
        """The pressure's power Pe w_n of the facet jumps inside the pieces, over the part of each
        interior edge inside each piece (a whole edge between two cells of one piece: Pe)."""
        nz = maps.shape[-1]
        fac, layer = self.layer.facets, self.layer
        live = np.flatnonzero(np.abs(self.jump_normal).max(axis=1) > 0)
        if not len(live):
            return np.zeros(nz), 0.0
        e, a = self.jump_edge[live], self.jump_end[live]
        c0, c1 = fac.cells[e, 0], fac.cells[e, 1]
        whole = (owner[c0] >= 0) & (owner[c0] == owner[c1])
        rows_k, rows_w, rows_r = [owner[c0][whole]], [layer.Pe[e[whole], a[whole]]], [live[whole]]
        part = np.flatnonzero(~whole & ((owner[c0] < 0) | (owner[c1] < 0)))
        for k, q in enumerate(pieces):
            sel = part[in_piece[k, c0[part]] | in_piece[k, c1[part]]]
            if not len(sel):
                continue
            w = self._edge_part_weights(e[sel], a[sel], q)
            rows_k.append(np.full(len(sel), k))
            rows_w.append(w)
            rows_r.append(live[sel])
        k, w, r = np.concatenate(rows_k), np.concatenate(rows_w), np.concatenate(rows_r)
        wn = np.einsum("rb,rbz->rz", self.jump_normal[r], maps[k, self.jump_node[r]])
        return w @ wn, float(np.abs(w).sum())

    def _edge_part_weights(self, e, a, piece):
        """int over (edge e inside the piece) of pbar(h; g_n,e) phi_a ds on the bed (the hat of end a)."""
        fac = self.layer.facets
        P0, P1 = self.mesh.p[:, fac.nodes[e, 0]].T, self.mesh.p[:, fac.nodes[e, 1]].T
        geo = shapely.intersection(shapely.linestrings(np.stack([P0, P1], axis=1)), piece)
        geo = shapely.difference(geo, piece.boundary)  # the parts along a cut are the cut's
        parts, owner = shapely.get_parts(geo, return_index=True)
        line = (shapely.get_type_id(parts) == 1) & ~shapely.is_empty(parts)  # linear parts (not touching points)
        parts, owner = parts[line], owner[line]
        out = np.zeros(len(e))
        if not len(parts):
            return out
        xy, at = shapely.get_coordinates(parts, return_index=True)
        first = np.searchsorted(at, np.arange(len(parts)))
        last = np.searchsorted(at, np.arange(len(parts)), side="right") - 1
        a0, a1 = xy[first], xy[last]  # a part of a straight edge is a straight segment
        mid = 0.5 * (a0 + a1)
        inside = shapely.contains_xy(piece, mid[:, 0], mid[:, 1])  # not along the piece's boundary
        i, sg = owner[inside], np.stack([a0[inside], a1[inside]], axis=1)
        d = P1[i] - P0[i]
        L2 = np.sum(d * d, axis=1)
        t0 = np.sum((sg[:, 0] - P0[i]) * d, axis=1) / L2
        t1 = np.sum((sg[:, 1] - P0[i]) * d, axis=1) / L2
        tq = t0[:, None] + (t1 - t0)[:, None] * self.gauss_t[None, :]
        h = self.thickness_at(P0[i][:, None, :] + tq[..., None] * d[:, None, :])
        g = self.edge_gn[e[i]][:, None]
        wq = (np.abs(t1 - t0) * np.sqrt(L2) * self.edge_stretch[e[i]])[:, None] * self.gauss_wt[None, :]
        phi = np.where(a[i][:, None] == 0, 1.0 - tq, tq)
        np.add.at(out, i, np.sum(wq * self.law.depth_integrated_pressure(h, g) * phi, axis=1))
        return out
