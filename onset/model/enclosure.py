"""Proved ranges of a thickness over convex cells: h_min <= h(x) <= h_max for every x of the cell.

The static lower bound imposes its cones at the corners of cell x [h_min, h_max]; the bound is a
proof only when that interval holds the thickness everywhere on the cell, not only at samples.
Every function here takes the vertices of convex cells, ``verts`` of shape (m, nv, dim) (an
interval: nv = 2, dim = 1; a triangle: nv = 3, dim = 2), and returns (h_min, h_max), each (m,):

- ``dome_range``: h = H max(0, 1 - |x - c|^2 / R^2) is a decreasing function of |x - c|^2,
  which is convex: its largest value on the cell is at a vertex (h_min, exact), its smallest is the
  squared distance from c to the cell (h_max, exact).
- ``grid_range``: the bilinear interpolant of a raster (clamped beyond the outer centres, nodata
  as 0) is bilinear on every piece of the cell between grid lines: no interior extremum, linear
  along the grid lines, quadratic along the cell's edges; the exact range on the cell, 0 included
  where a vertex is off the raster (``_grid_extremes``).
- ``points_range``: the linear interpolant on a Delaunay triangulation is linear on every piece
  of the cell cut by the data triangles, so its extremes are at the pieces' vertices (the cell's
  vertices, data points inside it, crossings of its edges with the triangles' edges): exact, 0
  included where a vertex is outside the convex hull (the hull is convex, so the cell is inside
  it iff its vertices are).

For the static bound's quadratic elements the same reasoning gives the ranges of the remainders
e = h - h_I (h_I the affine interpolant of the vertex values): ``dome_remainder_range`` (a concave
quadratic: exact), ``grid_remainder_range`` and ``points_remainder_range`` (bilinear minus affine,
affine minus affine: the same candidate points), and of r = h - h_Q (h_Q the quadratic
interpolant) for the dome (``dome_quadratic_remainder_range``, by Bernstein coefficients).

The ranges shrink with the cell (they tend to the values of h as the mesh is refined), as the static
bound's convergence needs.

These ranges are enclosures, not estimates: exact up to round-off where said so, wider where an
interval bound is used, never narrower than the true range.
"""

from __future__ import annotations

import functools

import numpy as np

from .survey import GridData, PointData, bilinear, delaunay


def _distance_squared_to_segment(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|c - P(c)|^2 with P the projection on the segments [a, b] ((m, dim) each)."""
    ab = b - a
    t = np.clip(np.einsum("md,md->m", c - a, ab) / np.maximum(np.einsum("md,md->m", ab, ab), 1e-300), 0.0, 1.0)
    d = c - (a + t[:, None] * ab)
    return np.einsum("md,md->m", d, d)


def distance_squared_to_cells(point: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Squared distance (m^2) from a point (dim,), or one point per cell (m, dim), to every convex
    cell (0 inside)."""
    m, nv, dim = verts.shape
    c = np.broadcast_to(np.asarray(point, dtype=float)[..., :dim], (m, dim))
    d2 = np.min([_distance_squared_to_segment(c, verts[:, i], verts[:, (i + 1) % nv]) for i in range(nv)], axis=0)
    if nv == 2:
        return d2
    return np.where(_in_triangles(verts, c[:, 0:1], c[:, 1:2])[:, 0], 0.0, d2)


def dome_range(verts: np.ndarray, center, radius: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact (h_min, h_max) of the dome H max(0, 1 - |x - c|^2 / R^2) on every cell."""
    dim = verts.shape[2]
    c = np.asarray(center, dtype=float)[:dim]
    far = ((verts - c) ** 2).sum(axis=2).max(axis=1)
    near = distance_squared_to_cells(c, verts)
    return (height * np.maximum(0.0, 1.0 - far / radius**2), height * np.maximum(0.0, 1.0 - near / radius**2))


def dome_remainder_range(verts: np.ndarray, center, radius: float, height: float, hv: np.ndarray):
    """(e_min, e_max) of e = h - h_I on every cell, h the dome, h_I the affine interpolant of hv.

    With q = H (1 - |x - c|^2 / R^2) (so h = max(q, 0)), f = q - h_I is a concave quadratic:
    its minimum on a cell is at a vertex, its maximum at x* = c - R^2 grad h_I / (2 H) if the cell
    holds it, else on an edge (a concave parabola per edge). Where the cell is wet (h_min > 0),
    e = f; elsewhere max(f, -h_I) >= e's lower bound max(min f, -max hv) and e <= max(max f, -min hv)."""
    m, nv, dim = verts.shape
    c = np.asarray(center, dtype=float)[:dim]
    k = height / radius**2
    g, b = _affine_coefficients(verts, hv)  # h_I = g . x + b

    def f(x):  # (m, ..., dim) -> (m, ...)
        shape = (m,) + (1,) * (x.ndim - 2)
        return (
            height - k * ((x - c) ** 2).sum(axis=-1) - (g.reshape(shape + (dim,)) * x).sum(axis=-1) - b.reshape(shape)
        )

    f_min = f(verts).min(axis=1)
    star = c - g / (2.0 * k)
    f_max = np.where(distance_squared_to_cells(star, verts) == 0.0, f(star[:, None, :])[:, 0], -np.inf)
    edges = [(0, 1)] if nv == 2 else [(0, 1), (1, 2), (2, 0)]
    for i, j in edges:
        a, d = verts[:, i], verts[:, j] - verts[:, i]
        slope = np.einsum("md,md->m", -2.0 * k * (a - c) - g, d)
        t = np.clip(slope / np.maximum(2.0 * k * np.einsum("md,md->m", d, d), 1e-300), 0.0, 1.0)
        f_max = np.maximum(f_max, f((a + t[:, None] * d)[:, None, :])[:, 0])
    wet = dome_range(verts, center, radius, height)[0] > 0
    lo = np.where(wet, f_min, np.maximum(f_min, -hv.max(axis=1)))
    hi = np.where(wet, f_max, np.maximum(f_max, -hv.min(axis=1)))
    return lo, hi


EDGE_PAIRS = {2: ((0, 1),), 3: ((0, 1), (1, 2), (0, 2))}  # the edges of the quadratic control nets


def quadratic_control_net(vertex_values: np.ndarray, midpoint_values: np.ndarray) -> np.ndarray:
    """Bernstein coefficients (m, nv + ne) of the quadratic interpolant of the values at the
    vertices (m, nv) and the edge midpoints (m, ne, in ``EDGE_PAIRS`` order): the vertex values,
    then 2 f(mid) - (f_i + f_j) / 2 per edge."""
    pairs = EDGE_PAIRS[vertex_values.shape[1]]
    mean = np.stack([0.5 * (vertex_values[:, i] + vertex_values[:, j]) for i, j in pairs], axis=1)
    return np.concatenate([vertex_values, 2.0 * midpoint_values - mean], axis=1)


def dome_paraboloid(verts: np.ndarray, center, radius: float, height: float):
    """The paraboloid q = H (1 - |x - c|^2 / R^2) of a dome (h = max(q, 0)) at the cells' vertices
    (m, nv) and edge midpoints (m, ne, in ``EDGE_PAIRS`` order)."""
    c = np.asarray(center, dtype=float)[: verts.shape[2]]
    mids = np.stack([0.5 * (verts[:, i] + verts[:, j]) for i, j in EDGE_PAIRS[verts.shape[1]]], axis=1)
    return tuple(height * (1.0 - ((x - c) ** 2).sum(axis=-1) / radius**2) for x in (verts, mids))


def dome_quadratic_remainder_range(verts: np.ndarray, center, radius: float, height: float, hv, h_mid):
    """(r_min, r_max) of r = h - h_Q on every cell, h the dome and h_Q the quadratic interpolant of
    h at the vertices (hv (m, nv)) and the edge midpoints (h_mid (m, ne), the edges (0, 1) of an
    interval, (0, 1), (1, 2), (0, 2) of a triangle). With q the paraboloid (h = max(q, 0)),
    r = max(q - h_Q, -h_Q): both are quadratics, enclosed by their Bernstein coefficients (q's
    interpolant is q itself, so on a wet cell q - h_Q = 0 and r = 0 exactly)."""
    eta = quadratic_control_net(hv, h_mid)  # Bernstein coefficients of h_Q
    a = quadratic_control_net(*dome_paraboloid(verts, center, radius, height)) - eta  # ... of q - h_Q
    return np.maximum(a.min(axis=1), -eta.max(axis=1)), np.maximum(a.max(axis=1), -eta.min(axis=1))


def _affine_coefficients(verts: np.ndarray, hv: np.ndarray):
    """(g (m, dim), b (m,)) of the affine functions g . x + b through the cells' vertex values."""
    m, nv, dim = verts.shape
    if nv == 2:  # an interval (dim 1)
        dx = verts[:, 1, 0] - verts[:, 0, 0]
        g = ((hv[:, 1] - hv[:, 0]) / np.where(dx == 0, 1.0, dx))[:, None]
        return g, hv[:, 0] - g[:, 0] * verts[:, 0, 0]
    A = np.concatenate([verts, np.ones((m, nv, 1))], axis=2)
    coef = np.linalg.solve(A, hv[:, :, None])[:, :, 0]
    return coef[:, :dim], coef[:, dim]


MAX_POINTS_PER_CHUNK = 2_000_000  # raster evaluations held at once (memory: a few tens of MB)


def _breakpoints(centres: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per cell (m, k): lo, the centres strictly inside (lo, hi), hi; padded with hi."""
    first = np.searchsorted(centres, lo, side="right")
    count = np.searchsorted(centres, hi, side="left") - first
    k = int(count.max(initial=0))
    idx = first[:, None] + np.arange(k)[None, :]
    inner = np.where(np.arange(k)[None, :] < count[:, None], centres[np.minimum(idx, len(centres) - 1)], hi[:, None])
    return np.concatenate([lo[:, None], inner, hi[:, None]], axis=1)


def grid_range(grid: GridData, xv: np.ndarray, yv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(h_min, h_max) of the bilinear interpolant (``survey.bilinear``) on convex cells whose vertices
    are (xv, yv) (m, nv), in the raster's coordinates: exact on the cell (``_grid_extremes``), and 0
    included where a vertex is off the raster (h = 0 there)."""
    verts = np.stack([xv, yv], axis=-1)
    lo, hi, off = _grid_extremes(grid, verts, None)
    return np.where(off, np.minimum(lo, 0.0), lo), np.where(off, np.maximum(hi, 0.0), hi)


def linear_interpolant(verts: np.ndarray, hv: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """h_I(x, y) (m, ...): the affine function through the cells' vertices (m, nv, 2) with values
    hv (m, nv), extended beyond the cell; on a segment (nv = 2) it varies along the segment only."""
    m, nv = hv.shape
    shape = (m,) + (1,) * (np.ndim(x) - 1)
    if nv == 2:
        d = verts[:, 1] - verts[:, 0]
        d = d / np.maximum(np.einsum("md,md->m", d, d), 1e-300)[:, None]
        t = (x - verts[:, 0, 0].reshape(shape)) * d[:, 0].reshape(shape) + (y - verts[:, 0, 1].reshape(shape)) * d[
            :, 1
        ].reshape(shape)
        return hv[:, 0].reshape(shape) + t * (hv[:, 1] - hv[:, 0]).reshape(shape)
    g, b = _affine_coefficients(verts, hv)  # h_I = g . x + b
    return g[:, 0].reshape(shape) * x + g[:, 1].reshape(shape) * y + b.reshape(shape)


def grid_remainder_range(grid: GridData, verts: np.ndarray, hv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(e_min, e_max) of e = h - h_I on the cells (raster coordinates, verts (m, nv, 2)), h the
    bilinear raster and h_I the affine function through the vertex values hv: exact on the cell
    (``_grid_extremes``); off the raster h = 0 and e = -h_I, within -hv's range."""
    lo, hi, off = _grid_extremes(grid, verts, hv)
    return np.where(off, np.minimum(lo, -hv.max(axis=1)), lo), np.where(off, np.maximum(hi, -hv.min(axis=1)), hi)


def _grid_extremes(grid: GridData, verts: np.ndarray, hv):
    """(min, max, off) on every convex cell of f = h (hv None) or f = h - h_I, h the bilinear raster.

    The grid lines (the centres' x and y, and the footprint's sides) cut the cell into convex
    pieces on which f is bilinear minus affine: no interior extremum (a saddle at most), linear
    along the grid lines, quadratic along the cell's edges. So the extremes are at the cell's
    vertices, the grid nodes inside the cell, the crossings of its edges with grid lines, and the
    vertices of those quadratics between consecutive crossings. ``off``: a vertex off the raster."""
    m = len(verts)
    lo, hi = np.full(m, np.inf), np.full(m, -np.inf)
    per_cell = _grid_work(grid, verts)
    step = max(1, MAX_POINTS_PER_CHUNK // max(per_cell, 1))
    for c in range(0, m, step):
        sl = slice(c, c + step)
        for vals in (
            _edge_values(grid, verts[sl], None if hv is None else hv[sl]),
            _node_values(grid, verts[sl], None if hv is None else hv[sl]),
        ):
            lo[sl] = np.fmin(lo[sl], np.nanmin(vals, axis=1, initial=np.inf))
            hi[sl] = np.fmax(hi[sl], np.nanmax(vals, axis=1, initial=-np.inf))
    x0, x1, y0, y1 = grid.footprint
    xv, yv = verts[..., 0], verts[..., 1]
    off = np.any((xv < x0) | (xv > x1) | (yv < y0) | (yv > y1), axis=1)
    return lo, hi, off


def _lines(grid: GridData):
    """The grid lines in x and in y: the centres and the footprint's sides."""
    x0, x1, y0, y1 = grid.footprint
    return np.unique(np.concatenate([grid.x, [x0, x1]])), np.unique(np.concatenate([grid.y, [y0, y1]]))


def _grid_work(grid: GridData, verts: np.ndarray) -> int:
    """Points per cell that ``_grid_extremes`` evaluates (for the chunk size)."""
    gx, gy = _lines(grid)
    nx = np.searchsorted(gx, verts[..., 0].max(axis=1)) - np.searchsorted(gx, verts[..., 0].min(axis=1))
    ny = np.searchsorted(gy, verts[..., 1].max(axis=1)) - np.searchsorted(gy, verts[..., 1].min(axis=1))
    return int(
        (nx.max(initial=0) + 2) * (ny.max(initial=0) + 2)
        + 4 * verts.shape[1] * (nx.max(initial=0) + ny.max(initial=0) + 2)
    )


def _crossings(lines: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Parameters t in (0, 1) (m, k, padded with 1) where the segments a + t (b - a) cross the lines."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    first = np.searchsorted(lines, lo, side="right")
    count = np.searchsorted(lines, hi, side="left") - first
    k = int(count.max(initial=0))
    idx = np.minimum(first[:, None] + np.arange(k)[None, :], len(lines) - 1)
    d = np.where(b == a, 1.0, b - a)
    t = (lines[idx] - a[:, None]) / d[:, None]
    return np.where(np.arange(k)[None, :] < count[:, None], t, 1.0)


def _edge_values(grid: GridData, verts: np.ndarray, hv) -> np.ndarray:
    """f at the edges' ends, grid-line crossings and the vertices of f's quadratics between them."""
    gx, gy = _lines(grid)
    nv, out = verts.shape[1], []
    edges = [(0, 1)] if nv == 2 else [(0, 1), (1, 2), (2, 0)]
    for i, j in edges:
        a, b = verts[:, i], verts[:, j]
        t = np.sort(
            np.concatenate(
                [
                    np.zeros((len(a), 1)),
                    _crossings(gx, a[:, 0], b[:, 0]),
                    _crossings(gy, a[:, 1], b[:, 1]),
                    np.ones((len(a), 1)),
                ],
                axis=1,
            ),
            axis=1,
        )
        tm = 0.5 * (t[:, :-1] + t[:, 1:])
        f = _values_on_segment(grid, verts, hv, a, b, np.concatenate([t, tm], axis=1))
        e0, e2, e1 = f[:, : t.shape[1] - 1], f[:, 1 : t.shape[1]], f[:, t.shape[1] :]
        A, B = 2.0 * (e0 - 2.0 * e1 + e2), -3.0 * e0 + 4.0 * e1 - e2
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -B / (2.0 * A)
            peak = e0 - B * B / (4.0 * A)
        inside = (np.abs(A) > 1e-14 * (np.abs(e0) + np.abs(e1) + np.abs(e2) + 1e-300)) & (s > 0.0) & (s < 1.0)
        out += [f[:, : t.shape[1]], np.where(inside, peak, np.nan)]
    return np.concatenate(out, axis=1)


def _values_on_segment(grid, verts, hv, a, b, t) -> np.ndarray:
    """f (m, k) at the points a + t (b - a)."""
    x = a[:, None, 0] + t * (b - a)[:, None, 0]
    y = a[:, None, 1] + t * (b - a)[:, None, 1]
    f = bilinear(grid, x, y)[0]
    return f if hv is None else f - linear_interpolant(verts, hv, x, y)


def _node_values(grid: GridData, verts: np.ndarray, hv) -> np.ndarray:
    """f at the grid nodes inside the triangles (NaN elsewhere; none for segments)."""
    if verts.shape[1] == 2:
        return np.full((len(verts), 1), np.nan)
    gx, gy = _lines(grid)
    bx = _crossings(gx, verts[..., 0].min(axis=1), verts[..., 0].max(axis=1))
    by = _crossings(gy, verts[..., 1].min(axis=1), verts[..., 1].max(axis=1))
    xa, xb = verts[..., 0].min(axis=1), verts[..., 0].max(axis=1)
    ya, yb = verts[..., 1].min(axis=1), verts[..., 1].max(axis=1)
    X = (xa[:, None] + bx * (xb - xa)[:, None])[:, :, None]
    Y = (ya[:, None] + by * (yb - ya)[:, None])[:, None, :]
    X, Y = np.broadcast_arrays(X, Y)
    X, Y = X.reshape(len(verts), -1), Y.reshape(len(verts), -1)
    f = bilinear(grid, X, Y)[0]
    if hv is not None:
        f = f - linear_interpolant(verts, hv, X, Y)
    inside = _in_triangles(verts, X, Y)
    return np.where(inside, f, np.nan)


def _in_triangles(verts, X, Y) -> np.ndarray:
    """Whether the points (X, Y) (m, k) lie in (or on) the triangles verts (m, 3, 2)."""
    cross = [
        (verts[:, j, 0, None] - verts[:, i, 0, None]) * (Y - verts[:, i, 1, None])
        - (verts[:, j, 1, None] - verts[:, i, 1, None]) * (X - verts[:, i, 0, None])
        for i, j in ((0, 1), (1, 2), (2, 0))
    ]
    c = np.stack(cross)
    return np.all(c >= 0, axis=0) | np.all(c <= 0, axis=0)


@functools.lru_cache(maxsize=8)
def _data_mesh(pts: PointData):
    """The Delaunay triangulation of the points with their values: a P1 thickness on a data mesh."""
    from .mesh_function import DataMesh

    tri = delaunay(pts)
    return DataMesh(np.asarray(pts.xy, dtype=float), np.asarray(tri.simplices, dtype=np.int64), pts.h, "node")


def points_range(pts: PointData, xv: np.ndarray, yv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(h_min, h_max) of the Delaunay linear interpolant (``survey.scattered_linear``) on convex cells
    with vertices (xv, yv) (m, nv): exact (to round-off), and 0 included where a vertex is outside
    the points' convex hull (h = 0 there).

    The cell is cut by the data triangles into convex pieces on which h is linear: its extremes are
    at the pieces' vertices, which are the cell's vertices, data points inside the cell and the
    crossings of the cell's edges with the triangles' edges (``onset.model.mesh_function``: the same
    for any triangulation)."""
    from .mesh_function import data_range

    return data_range(_data_mesh(pts), np.stack([xv, yv], axis=-1))


def points_remainder_range(pts: PointData, verts: np.ndarray, hv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(e_min, e_max) of e = h - h_I on the cells (verts (m, nv, 2)), h the Delaunay interpolant and
    h_I the affine function through the vertex values hv: e is affine on every piece of the cell cut
    by the data triangles (exact range at the pieces' vertices); outside the hull e = -h_I."""
    from .mesh_function import data_remainder_range

    return data_remainder_range(_data_mesh(pts), np.asarray(verts, dtype=float), hv)
