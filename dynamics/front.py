"""The front of a flow as a smooth curve: the contour h = h_f of the interpolated thickness.

The thickness of the scheme is one value per cell (P0). Its P1 interpolant takes at every node
the area-weighted mean of the cells around it,

    h_i = sum_{T ni i} |T| h_T / sum_{T ni i} |T|           (m)

and is linear in every cell. A wall cuts the layer in two: at a node on a wall the mean is taken
separately on each side (over the cells around the node that are connected through facets that
are not walls), so the interpolant is continuous except across walls, and a layer held by a wall
does not bleed through it. The contour lies at most about one cell beyond the last cell
thicker than h_f (the averaging spreads a cell's value to its nodes), and converges to the level
line of h as the mesh is refined. The *front* at a time is the level line {h = h_f} of that
interpolant (exactly a polyline: one segment in each triangle where h - h_f changes sign, its
end points found by linear interpolation along the edges; in 1D the crossing points), and the
*flow region* is {h > h_f}. The *front position* is the furthest downslope point of the flow
region, max x1 over {h > h_f}: since h is linear in each cell that maximum is at a node with
h_i > h_f or at a crossing point. It moves continuously with the cell values, not cell by cell
like the furthest vertex of a wet cell.

The level is ``front_thickness(settings) = max(10 dry_threshold, 1 mm)`` (1 cm for the usual
dry threshold of 1 mm): well above the film of near-dry cells that the dry threshold leaves
ahead of a front, and small against the thickness of any flow worth a hazard map. The same level
gives the arrival time of the envelopes (``dynamics.envelopes``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from onset.fem.p1 import local_vertex_index, lumping_matrix
from onset.mesh import Mesh, cell_measures, mesh_facets, wall_facets
from onset.model import Wall

DOWNSLOPE_END = 0.5  # an open boundary edge ends the flow downslope where its outward n1 > 0.5
FRONT_FACTOR = 10.0  # h_f = FRONT_FACTOR * dry_threshold ...
FRONT_MINIMUM = 1e-3  # ... and at least 1 mm (m)


def front_thickness(settings) -> float:
    """h_f = max(10 dry_threshold, 1 mm) (m): the level of the front and of the arrival time."""
    return max(FRONT_FACTOR * float(settings.dry_threshold), FRONT_MINIMUM)


@dataclass(frozen=True)
class FrontGeometry:
    """What the contour needs of a mesh, computed once: the averaging on either side of walls."""

    averaging: sp.csr_matrix  # (n_groups, n_cells): |T| / sum |T| over each group of cells around a node
    vertex_group: np.ndarray  # (n_cells, nv): the group of every cell vertex
    node_averaging: sp.csr_matrix  # (n_nodes, n_cells): plain nodal mean (walls ignored)
    boundary_node: np.ndarray  # (n_nodes,) bool: on an open boundary edge facing downslope
    boundary_edge: np.ndarray  # (n_cells, 3) bool: edge k (vertices k, k+1) of cell T is such an edge (2D)


@dataclass(frozen=True)
class Front:
    """The front at one time. segments: (k, 2, dim) end points (m); position: max x1 of the flow
    region (m; -inf when nothing is thicker than the level); at_boundary: that furthest point
    lies on an open boundary edge facing downslope (outward n1 > 0.5, not a wall): the runout is
    then only where the domain ends."""

    level: float
    segments: np.ndarray
    position: float
    at_boundary: bool
    point: tuple[float, ...] | None = None  # the furthest point itself (x1[, x2]) (m); None: no flow region


def front_geometry(mesh: Mesh, walls: tuple[Wall, ...] = ()) -> FrontGeometry:
    L = lumping_matrix(mesh)
    wsum = np.asarray(L.sum(axis=1)).ravel()
    node_avg = (sp.diags(1.0 / np.maximum(wsum, 1e-300)) @ L).tocsr()
    groups = vertex_groups(mesh, walls)
    m, nv = mesh.t.shape[1], mesh.t.shape[0]
    area = np.repeat(cell_measures(mesh), nv)
    G = sp.csr_matrix((area, (groups, np.repeat(np.arange(m), nv))), shape=(groups.max() + 1, m))
    gsum = np.asarray(G.sum(axis=1)).ravel()
    fac = mesh_facets(mesh)
    wall = wall_facets(mesh, walls) if walls else np.zeros(len(fac.nodes), dtype=bool)
    ends = fac.boundary & ~wall & (fac.normal[:, 0] > DOWNSLOPE_END)  # open boundary facing downslope
    bnode = np.zeros(mesh.p.shape[1], dtype=bool)
    bnode[fac.nodes[ends].ravel()] = True
    bedge = np.zeros((m, 3), dtype=bool)
    if mesh.p.shape[0] == 2:
        t = mesh.t.T
        n = mesh.p.shape[1]
        a, b = t, np.roll(t, -1, axis=1)  # edge k joins vertices k and k+1
        bf = np.sort(fac.nodes[ends], axis=1)
        keys = np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)
        bedge = np.isin(keys, bf[:, 0].astype(np.int64) * n + bf[:, 1])
    return FrontGeometry(
        averaging=(sp.diags(1.0 / gsum) @ G).tocsr(),
        vertex_group=groups.reshape(m, nv),
        node_averaging=node_avg,
        boundary_node=bnode,
        boundary_edge=bedge,
    )


def vertex_groups(mesh: Mesh, walls) -> np.ndarray:
    """Group label of every cell vertex (index T * nv + k): the vertices of one node joined
    through the facets of the node that are not walls."""
    m, nv = mesh.t.shape[1], mesh.t.shape[0]
    fac = mesh_facets(mesh)
    wall = wall_facets(mesh, walls) if walls else np.zeros(len(fac.nodes), dtype=bool)
    inner = np.flatnonzero(fac.interior & ~wall)
    c0, c1 = fac.cells[inner, 0], fac.cells[inner, 1]
    rows, cols = [], []
    for a in range(fac.nodes.shape[1]):  # the facet's end points (1 or 2), not a loop over cells
        node = fac.nodes[inner, a]
        rows.append(c0 * nv + local_vertex_index(mesh, c0, node))
        cols.append(c1 * nv + local_vertex_index(mesh, c1, node))
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(m * nv, m * nv))
    return connected_components(graph, directed=False)[1]


def nodal_thickness(geom: FrontGeometry, h: np.ndarray) -> np.ndarray:
    """h_i: the area-weighted mean of the cell thickness around every node, walls ignored (m)."""
    return geom.node_averaging @ np.asarray(h, dtype=float)


def vertex_thickness(geom: FrontGeometry, h: np.ndarray) -> np.ndarray:
    """(n_cells, nv): the interpolant at the vertices of every cell, taken on the cell's side of walls (m)."""
    return (geom.averaging @ np.asarray(h, dtype=float))[geom.vertex_group]


def front_contour(mesh: Mesh, geom: FrontGeometry, h: np.ndarray, level: float) -> Front:
    """The level line {h = level} of the interpolant of the cell thickness h (module docstring)."""
    hv = vertex_thickness(geom, h)  # (m, nv)
    above = hv > level
    t = mesh.t.T
    x1 = mesh.p[0]
    cand = [mesh.p.T[t[above]]]
    on_b = [geom.boundary_node[t[above]]]
    if mesh.p.shape[0] == 1:
        ha, hb = hv[:, 0], hv[:, 1]
        cross = (ha > level) != (hb > level)
        s = (level - ha[cross]) / (hb[cross] - ha[cross])
        xa, xb = x1[t[cross, 0]], x1[t[cross, 1]]
        pts = (xa + s * (xb - xa))[:, None]
        segs = np.stack([pts, pts], axis=1)
        cand.append(pts)
        on_b.append(np.zeros(len(pts), dtype=bool))
    else:
        segs, pts, pb = _marching_triangles(mesh, geom, hv, level)
        cand.append(pts)
        on_b.append(pb)
    ps, bs = np.concatenate(cand), np.concatenate(on_b)
    if ps.size == 0:
        return Front(level, segs, -math.inf, False)
    k = int(np.argmax(ps[:, 0]))
    return Front(level, segs, float(ps[k, 0]), bool(bs[k]), tuple(float(c) for c in ps[k]))


def _marching_triangles(mesh: Mesh, geom: FrontGeometry, hv: np.ndarray, level: float):
    """Segments (k, 2, 2) of the level line, all crossing points (j, 2) and whether each lies on
    a boundary edge (j,), from the vertex values hv (m, 3). Each triangle whose vertex values
    straddle the level has exactly two crossing edges (a value equal to the level counts as below)."""
    t = mesh.t.T
    va, vb = hv, np.roll(hv, -1, axis=1)  # edge k: vertices k and k+1
    cross = (va > level) != (vb > level)  # (m, 3)
    cells = np.flatnonzero(cross.sum(axis=1) == 2)
    if len(cells) == 0:
        return np.zeros((0, 2, 2)), np.zeros((0, 2)), np.zeros(0, dtype=bool)
    k = np.argsort(~cross[cells], axis=1, kind="stable")[:, :2]  # the two crossing edges of each cell
    rows = cells[:, None]
    fa, fb = va[rows, k] - level, vb[rows, k] - level
    s = fa / (fa - fb)
    P = mesh.p.T
    pa, pb = P[t[rows, k]], P[t[rows, (k + 1) % 3]]
    pts = pa + s[..., None] * (pb - pa)  # (j, 2, 2): two end points per cell
    onb = geom.boundary_edge[rows, k]
    return pts, pts.reshape(-1, 2), onb.ravel()
