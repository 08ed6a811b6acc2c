"""Proved ranges of a thickness over convex cells: h_min <= h(x) <= h_max for every x of the cell.

The static lower bound imposes its cones at the corners of cell x [h_min, h_max]; the bound is a
proof only when that interval holds the thickness everywhere on the cell, not only at samples.
Every function here takes the vertices of convex cells, ``verts`` of shape (m, nv, dim) (an
interval: nv = 2, dim = 1; a triangle: nv = 3, dim = 2), and returns (h_min, h_max), each (m,):

- ``dome_range``: h = H max(0, 1 - |x - c|^2 / R^2) is a decreasing function of |x - c|^2,
  which is convex: its largest value on the cell is at a vertex (h_min, exact), its smallest is the
  squared distance from c to the cell (h_max, exact).
- ``grid_range``: the bilinear interpolant of a raster (clamped beyond the outer centres, nodata
  as 0) is bilinear on every rectangle between grid lines, so its extremes on a box are at the
  corners of the box's pieces: the exact range on the cell's bounding box, 0 included where a
  vertex is off the raster. Wider than the cell's range by at most the box's overhang.
- ``points_range``: the linear interpolant on a Delaunay triangulation is linear on every piece
  of the cell cut by the data triangles, so its extremes are at the pieces' vertices (the cell's
  vertices, data points inside it, crossings of its edges with the triangles' edges): exact, 0
  included where a vertex is outside the convex hull (the hull is convex, so the cell is inside
  it iff its vertices are).

Both shrink with the cell (they tend to the values of h as the mesh is refined), as the static
bound's convergence needs.

These ranges are enclosures, not estimates: wider than the true range where the data vary inside
a cell, never narrower.
"""

from __future__ import annotations

import functools

import numpy as np

from .survey import GridData, PointData, bilinear, delaunay, scattered_linear


def _distance_squared_to_segment(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|c - P(c)|^2 with P the projection on the segments [a, b] ((m, dim) each)."""
    ab = b - a
    t = np.clip(np.einsum("md,md->m", c - a, ab) / np.maximum(np.einsum("md,md->m", ab, ab), 1e-300), 0.0, 1.0)
    d = c - (a + t[:, None] * ab)
    return np.einsum("md,md->m", d, d)


def distance_squared_to_cells(point: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Squared distance (m^2) from one point (dim,) to every convex cell (0 inside)."""
    m, nv, dim = verts.shape
    c = np.broadcast_to(np.asarray(point, dtype=float)[:dim], (m, dim))
    d2 = np.min([_distance_squared_to_segment(c, verts[:, i], verts[:, (i + 1) % nv]) for i in range(nv)], axis=0)
    if nv == 2:
        return d2
    # a point inside a triangle: every edge sees it on the same side
    cross = [
        (verts[:, j, 0] - verts[:, i, 0]) * (c[:, 1] - verts[:, i, 1])
        - (verts[:, j, 1] - verts[:, i, 1]) * (c[:, 0] - verts[:, i, 0])
        for i, j in ((0, 1), (1, 2), (2, 0))
    ]
    inside = np.all(np.array(cross) >= 0, axis=0) | np.all(np.array(cross) <= 0, axis=0)
    return np.where(inside, 0.0, d2)


def dome_range(verts: np.ndarray, center, radius: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact (h_min, h_max) of the dome H max(0, 1 - |x - c|^2 / R^2) on every cell."""
    dim = verts.shape[2]
    c = np.asarray(center, dtype=float)[:dim]
    far = ((verts - c) ** 2).sum(axis=2).max(axis=1)
    near = distance_squared_to_cells(c, verts)
    return (height * np.maximum(0.0, 1.0 - far / radius**2), height * np.maximum(0.0, 1.0 - near / radius**2))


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
    are (xv, yv) (m, nv), in the raster's coordinates: its exact range on the cell's bounding box
    (clipped to the raster), and 0 where a vertex is off the raster.

    On each rectangle between grid lines (the centres' x and y, and the clamped margins beyond the
    outer centres) the interpolant is bilinear, so its extremes lie at the rectangle's corners: the
    range on a box is that of the points {box sides, centres inside} x {the same in y}."""
    x0, x1, y0, y1 = grid.footprint
    xa, xb = np.clip(xv.min(axis=1), x0, x1), np.clip(xv.max(axis=1), x0, x1)
    ya, yb = np.clip(yv.min(axis=1), y0, y1), np.clip(yv.max(axis=1), y0, y1)
    bx, by = _breakpoints(grid.x, xa, xb), _breakpoints(grid.y, ya, yb)
    per_cell = bx.shape[1] * by.shape[1]
    lo, hi = np.empty(len(xa)), np.empty(len(xa))
    step = max(1, MAX_POINTS_PER_CHUNK // per_cell)
    for c in range(0, len(xa), step):
        sl = slice(c, c + step)
        v, _ = bilinear(grid, bx[sl, :, None], by[sl, None, :])
        lo[sl], hi[sl] = v.min(axis=(1, 2)), v.max(axis=(1, 2))
    off = np.any((xv < x0) | (xv > x1) | (yv < y0) | (yv > y1), axis=1)
    return np.where(off, np.minimum(lo, 0.0), lo), np.where(off, np.maximum(hi, 0.0), hi)


@functools.lru_cache(maxsize=8)
def _triangulation(pts: PointData):
    from scipy.spatial import cKDTree

    tri = delaunay(pts)
    corners = pts.xy[tri.simplices]  # (nt, 3, 2)
    centre = corners.mean(axis=1)
    reach = np.linalg.norm(corners - centre[:, None], axis=2).max(axis=1)
    return tri, cKDTree(centre), corners, float(reach.max()), pts.h[tri.simplices]


def _candidate_pairs(pts: PointData, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cell, triangle) index pairs whose bounding boxes meet: every data triangle that can meet
    a cell is in a pair with it."""
    tri, tree, corners, reach, _ = _triangulation(pts)
    cmin, cmax = verts.min(axis=1), verts.max(axis=1)
    near = tree.query_ball_point(0.5 * (cmin + cmax), 0.5 * np.linalg.norm(cmax - cmin, axis=1) + reach)
    cell = np.repeat(np.arange(len(near)), [len(n) for n in near])
    cand = np.concatenate([np.asarray(n, dtype=int) for n in near]) if len(cell) else np.zeros(0, int)
    meets = np.all((corners[cand].min(axis=1) <= cmax[cell]) & (corners[cand].max(axis=1) >= cmin[cell]), axis=1)
    return cell[meets], cand[meets]


def _edge_crossings(a, b, p, q) -> tuple[np.ndarray, np.ndarray]:
    """Points where the segments [a, b] and [p, q] ((n, 2) each) cross, and whether they do."""
    r, s, d = b - a, q - p, p - a
    den = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    safe = np.where(den == 0.0, 1.0, den)
    t = (d[:, 0] * s[:, 1] - d[:, 1] * s[:, 0]) / safe
    u = (d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0]) / safe
    return a + t[:, None] * r, (den != 0.0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)


def _in_cells(x: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Whether points x (n, 2) lie in (or on) cells verts (n, nv, 2): triangles, or segments
    (nv = 2: within 1e-12 of the segment's length)."""
    if verts.shape[1] == 2:
        a, b = verts[:, 0], verts[:, 1]
        d2 = _distance_squared_to_segment(x, a, b)
        return d2 <= (1e-12 * np.linalg.norm(b - a, axis=1)) ** 2
    cross = [
        (verts[:, j, 0] - verts[:, i, 0]) * (x[:, 1] - verts[:, i, 1])
        - (verts[:, j, 1] - verts[:, i, 1]) * (x[:, 0] - verts[:, i, 0])
        for i, j in ((0, 1), (1, 2), (2, 0))
    ]
    return np.all(np.array(cross) >= 0, axis=0) | np.all(np.array(cross) <= 0, axis=0)


def points_range(pts: PointData, xv: np.ndarray, yv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(h_min, h_max) of the Delaunay linear interpolant (``survey.scattered_linear``) on convex cells
    with vertices (xv, yv) (m, nv): exact (to round-off), and 0 included where a vertex is outside
    the points' convex hull (h = 0 there).

    The cell is cut by the data triangles into convex pieces on which h is linear: its extremes are
    at the pieces' vertices, which are the cell's vertices, data points inside the cell and the
    crossings of the cell's edges with the triangles' edges."""
    verts = np.stack([xv, yv], axis=-1)
    m, nv = xv.shape
    vals, missing = scattered_linear(pts, xv, yv)
    lo, hi = vals.min(axis=1), vals.max(axis=1)
    cell, cand = _candidate_pairs(pts, verts)
    _, _, corners, _, tvals = _triangulation(pts)
    found = [(_in_cells(corners[cand, k], verts[cell]), tvals[cand, k]) for k in range(3)]  # data points
    for i in range(nv):
        for k in range(3):
            p, q = corners[cand, k], corners[cand, (k + 1) % 3]
            x, hit = _edge_crossings(verts[cell, i], verts[cell, (i + 1) % nv], p, q)
            t = np.clip(_along(x, p, q), 0.0, 1.0)
            found.append((hit, (1 - t) * tvals[cand, k] + t * tvals[cand, (k + 1) % 3]))
    for ok, v in found:
        np.minimum.at(lo, cell[ok], v[ok])
        np.maximum.at(hi, cell[ok], v[ok])
    off = missing.any(axis=1)
    return np.where(off, np.minimum(lo, 0.0), lo), np.where(off, np.maximum(hi, 0.0), hi)


def _along(x, p, q) -> np.ndarray:
    """Parameter t of the points x on the segments p + t (q - p)."""
    s = q - p
    return np.einsum("nd,nd->n", x - p, s) / np.maximum(np.einsum("nd,nd->n", s, s), 1e-300)
