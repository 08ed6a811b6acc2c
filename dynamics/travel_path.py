"""The travel distance of the run-out point along the flow: the shortest path from the release to the
point inside the region the flow reached, around walls and holes (docs/flow_outputs.md, "Run-out").

The path is searched on a graph (Dijkstra, ``scipy.sparse.csgraph``) whose vertices are the mesh's
cell vertices joined across every facet that is not a barrier (``dynamics.front.vertex_groups``: a
node on a wall is one vertex on each side of it), restricted to the cells that meet the region
reached (the front's interpolant of the maximum thickness above h_f at one of their vertices); its
edges are

- the cells' edges, of their lengths;
- across every facet that is not a barrier, the segment between the two vertices opposite it when
  the quadrilateral of the two cells is convex (the segment then stays in the two cells).

Every graph path is a path in the cells reached that crosses no barrier, so its length is at least
the shortest such path; with edge directions at most 15 degrees from any direction on a regular mesh
it is at most about 1 / cos(15 deg) - 1 = 3.5 % longer (plus a cell size). The release enters with
the straight distance of each vertex of the cells that meet it (0 inside); the point is reached from
the vertices of its cell. The barriers are the full walls and the walls with a height that the flow
did not overtop; an overtopped crest is crossed. In 1D the path is the straight distance.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from onset.mesh import Mesh, cell_vertices, mesh_facets, wall_facets


def path_length(mesh: Mesh, groups: np.ndarray, allowed: np.ndarray, barriers, release, point) -> float | None:
    """The graph length (m) from ``release`` (a shapely geometry in the slope plane) to ``point``
    (x1, x2) (m) through the ``allowed`` cells (m,) bool, ``groups`` (m, 3) the vertex groups of
    ``dynamics.front.vertex_groups`` with the ``barriers`` (walls); None when no path exists."""
    import shapely

    P, t = mesh.p.T, mesh.t.T
    V = cell_vertices(mesh)
    p = np.asarray(point, dtype=float)[:2]
    if release.is_empty:
        return None
    if release.covers(shapely.Point(*p)):
        return 0.0
    n = int(groups.max()) + 1
    a, b, w = _edges(mesh, groups, allowed, barriers)
    src = n  # a source joined to the release's vertices by their straight distance to it
    near = np.flatnonzero(allowed & shapely.intersects(shapely.polygons(V), release))
    d0 = np.full(n, np.inf)
    np.minimum.at(d0, groups[near].ravel(), shapely.distance(shapely.points(P[t[near].ravel()]), release))
    seeds = np.flatnonzero(np.isfinite(d0))
    rows, cols = np.concatenate([a, np.full(len(seeds), src)]), np.concatenate([b, seeds])
    weights = np.concatenate([w, d0[seeds] + 1e-300])  # csgraph drops zero weights: a tiny one is kept
    graph = sp.csr_matrix((weights, (rows, cols)), shape=(n + 1, n + 1))
    dist, pred = dijkstra(graph, directed=False, indices=src, return_predecessors=True)
    cells = _cells_holding(V, p) & allowed
    if not np.any(cells):
        return None
    g = groups[cells]  # (k, 3)
    total = dist[g] + np.linalg.norm(V[cells] - p[None, None, :], axis=2)
    if not np.isfinite(total.min()):
        return None
    k = np.unravel_index(int(np.argmin(total)), total.shape)
    chain = [int(g[k])]
    while pred[chain[-1]] != src:
        chain.append(int(pred[chain[-1]]))
    node_of = np.zeros(n, dtype=int)
    node_of[groups.ravel()] = t.ravel()
    pts = np.vstack([P[node_of[chain[::-1]]], p[None, :]])
    free = shapely.coverage_union_all(shapely.polygons(V[allowed]))  # the cells do not overlap
    walls = shapely.multilinestrings([[w.start, w.end] for w in barriers]) if barriers else None
    return min(float(total.min()), _taut_length(pts, release, free, walls))


def _taut_length(pts: np.ndarray, release, free, walls) -> float:
    """The length (m) of the graph path ``pts`` (k, 2) (from a vertex near the release to the point)
    pulled taut: from the release's point nearest to the furthest path vertex it sees straight, then
    from every kept vertex to the furthest one it sees (a segment inside ``free`` that crosses no
    barrier line ``walls``). A path in the region still, so never shorter than the shortest one."""
    import shapely
    import shapely.ops

    shapely.prepare(free)

    def seen(a: np.ndarray, bs: np.ndarray) -> np.ndarray:
        lines = shapely.linestrings(np.stack([np.broadcast_to(a, bs.shape), bs], axis=1))
        ok = shapely.covers(free, lines)
        if walls is not None:
            ok &= ~shapely.crosses(walls, lines)
        return ok | (np.linalg.norm(bs - a, axis=1) == 0)

    starts = np.array([np.asarray(shapely.ops.nearest_points(release, shapely.Point(*q))[0].coords[0]) for q in pts])
    ok = [bool(seen(s, q[None, :])[0]) for s, q in zip(starts, pts)]
    i = max(j for j in range(len(pts)) if ok[j]) if any(ok) else 0
    length = float(np.linalg.norm(pts[i] - starts[i]))
    while i < len(pts) - 1:
        vis = np.flatnonzero(seen(pts[i], pts[i + 1 :]))
        j = i + 1 + (int(vis.max()) if len(vis) else 0)
        length += float(np.linalg.norm(pts[j] - pts[i]))
        i = j
    return length


def _edges(mesh: Mesh, groups: np.ndarray, allowed: np.ndarray, barriers):
    """(a, b, length) of the graph (module docstring), each pair once: the allowed cells' edges and
    the diagonals of pairs of allowed cells across facets that are not barriers (convex only)."""
    P, t = mesh.p.T, mesh.t.T
    cells = np.flatnonzero(allowed)
    loc = [(0, 1), (1, 2), (2, 0)]
    ga = [groups[cells, i] for i, _ in loc]
    gb = [groups[cells, j] for _, j in loc]
    na = [t[cells, i] for i, _ in loc]
    nb = [t[cells, j] for _, j in loc]
    fac = mesh_facets(mesh)
    wall = wall_facets(mesh, tuple(barriers)) if barriers else np.zeros(len(fac.nodes), dtype=bool)
    f = np.flatnonzero(fac.interior & ~wall)
    c0, c1 = fac.cells[f, 0], fac.cells[f, 1]
    ok = allowed[c0] & allowed[c1]
    f, c0, c1 = f[ok], c0[ok], c1[ok]
    o0, o1 = _opposite(t, c0, fac.nodes[f]), _opposite(t, c1, fac.nodes[f])
    q0, q1 = P[t[c0, o0]], P[t[c1, o1]]
    e0, e1 = P[fac.nodes[f, 0]], P[fac.nodes[f, 1]]
    convex = (_side(q0, q1, e0) * _side(q0, q1, e1) < 0) & (_side(e0, e1, q0) * _side(e0, e1, q1) < 0)
    ga.append(groups[c0, o0][convex])
    gb.append(groups[c1, o1][convex])
    na.append(t[c0, o0][convex])
    nb.append(t[c1, o1][convex])
    A, B = np.concatenate(ga), np.concatenate(gb)
    L = np.linalg.norm(P[np.concatenate(na)] - P[np.concatenate(nb)], axis=1)
    lo, hi = np.minimum(A, B), np.maximum(A, B)
    _, first = np.unique(lo.astype(np.int64) * (int(groups.max()) + 2) + hi, return_index=True)
    return lo[first], hi[first], L[first]


def _opposite(t: np.ndarray, cells: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """The local vertex of each cell that is not on its facet (``nodes`` (k, 2))."""
    tt = t[cells]
    on = (tt == nodes[:, :1]) | (tt == nodes[:, 1:2])
    return np.argmin(on, axis=1)


def _side(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The sign of the turn a -> b -> c (row by row)."""
    return np.sign((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _cells_holding(V: np.ndarray, p: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """(m,) bool: the triangles (vertices V (m, 3, 2)) whose closure holds the point p (barycentric
    coordinates >= -tol)."""
    a, b, c = V[:, 0], V[:, 1], V[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    l1 = ((p[0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (p[1] - a[:, 1])) / det
    l2 = ((b[:, 0] - a[:, 0]) * (p[1] - a[:, 1]) - (p[0] - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
    return (l1 >= -tol) & (l2 >= -tol) & (1.0 - l1 - l2 >= -tol)


def runout_path(recorder, release, report: dict, runout: dict | None) -> float | None:
    """The path length (m) of a run's run-out point (``flow_vectors.runout_point``) from the release
    (module docstring; None in 1D, without a run-out point or without a path)."""
    from .front import vertex_groups, vertex_thickness

    setup = recorder.setup
    mesh = setup.mesh
    if runout is None or mesh.p.shape[0] != 2 or runout.get("travel_m") is None:
        return None
    walls = setup.problem.walls
    per = (report.get("walls") or {}).get("per_wall", [])
    crossed = {e["wall"] - 1 for e in per if (e.get("overtopping") or {}).get("overtopped")}
    barriers = tuple(w for k, w in enumerate(walls) if k not in crossed)
    reach = vertex_thickness(recorder.front_geom, recorder.envelopes.max_thickness).max(axis=1) > recorder.level
    groups = vertex_groups(mesh, barriers).reshape(mesh.t.shape[1], mesh.t.shape[0])
    return path_length(mesh, groups, reach, barriers, release, (runout["x1_m"], runout["x2_m"]))
