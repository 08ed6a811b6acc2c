"""A thickness given on a mesh of its own (a flow's state, a thickness file) as a function of position.

Values per cell (P0) make h piecewise constant on that data mesh, values per node (P1) piecewise
linear; outside the data mesh h = 0. On every data cell k the thickness is one affine function
h = g_k . x + b_k (g_k = 0 for cell values), so on any convex cell of another mesh (a refinement of
the data mesh, or any mesh of the same domain) h is affine on each piece cut out by the data cells,
and its extremes are at the pieces' vertices: the cell's vertices inside data cell k, data vertices
inside the cell, crossings of the cell's edges with the data cells' edges (``piece_extremes``). The
ranges are exact (to round-off) and proved: the same reasoning as the Delaunay points of a survey
(``onset.model.enclosure.points_range``), now for any triangulation and for jumps between cells. A
data cell counts for a cell when their interiors overlap (touching along an edge or at a vertex does
not), so a cell inside one data cell (a refinement of the data mesh) gets that cell's value alone.

Points on an edge between two data cells of different values (P0) have no single value; h there is
either side's, and the static bound evaluates a cell's vertices and edge points from inside the cell
(``ThicknessFunction.discontinuous``, ``onset.fem.thickness.values_in_cells``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .enclosure import linear_interpolant
from .errors import ProblemError

TOL = 1e-9  # barycentric and overlap tolerance, relative to a cell's size (round-off)
NEAREST = 8  # data cells tried per point before the search by radius


@dataclass(frozen=True, eq=False)
class DataMesh:
    """points (n, dim), cells (m, nv) (indices), values (m,) per cell or (n,) per node."""

    points: np.ndarray
    cells: np.ndarray
    values: np.ndarray
    location: str  # "cell" or "node"

    def __post_init__(self):
        n, m = len(self.points), len(self.cells)
        expected = {"cell": m, "node": n}.get(self.location)
        if expected is None or len(self.values) != expected:
            raise ProblemError(f"thickness.file: {len(self.values)} values, but the mesh has {m} cells and {n} nodes")

    @property
    def dim(self) -> int:
        return self.points.shape[1]

    @cached_property
    def corners(self) -> np.ndarray:
        """(m, nv, dim) vertices of the data cells."""
        return self.points[self.cells]

    @cached_property
    def affine(self) -> tuple[np.ndarray, np.ndarray]:
        """(g (m, dim), b (m,)): h = g . x + b on every data cell."""
        m = len(self.cells)
        if self.location == "cell":
            return np.zeros((m, self.dim)), np.asarray(self.values, dtype=float)
        from .enclosure import _affine_coefficients

        return _affine_coefficients(self.corners, np.asarray(self.values, dtype=float)[self.cells])

    @cached_property
    def _search(self):
        from scipy.spatial import cKDTree

        centre = self.corners.mean(axis=1)
        reach = float(np.linalg.norm(self.corners - centre[:, None], axis=2).max())
        return cKDTree(centre), reach

    @cached_property
    def _inverse(self) -> np.ndarray:
        """(m, dim, dim) inverse of the edge matrix [v1 - v0, ...] of every data cell."""
        edges = np.swapaxes(self.corners[:, 1:] - self.corners[:, :1], 1, 2)  # (m, dim, nv - 1)
        return np.linalg.inv(edges)

    def barycentric(self, cell: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Barycentric coordinates (..., nv) of points x (..., dim) in data cells ``cell`` (...)."""
        rest = np.einsum("...ij,...j->...i", self._inverse[cell], x - self.corners[cell, 0])
        return np.concatenate([1.0 - rest.sum(axis=-1, keepdims=True), rest], axis=-1)

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(data cell (k,), found (k,)) of points x (k, dim): the cell holding each point (within
        TOL; the one the point is deepest in), found False off the data mesh."""
        x = np.asarray(x, dtype=float).reshape(-1, self.dim)
        tree, reach = self._search
        k = min(NEAREST, len(self.cells))
        _, idx = tree.query(x, k=k)
        idx = np.asarray(idx).reshape(len(x), k)
        score = self.barycentric(idx, x[:, None, :]).min(axis=2)
        best = np.argmax(score, axis=1)
        rows = np.arange(len(x))
        cell, depth = idx[rows, best], score[rows, best]
        for i in np.flatnonzero(depth < -TOL):  # a large data cell far from its centre
            near = np.asarray(tree.query_ball_point(x[i], reach), dtype=int)
            if near.size:
                s = self.barycentric(near, np.broadcast_to(x[i], (near.size, self.dim))).min(axis=1)
                j = int(np.argmax(s))
                cell[i], depth[i] = near[j], s[j]
        return cell, depth >= -TOL

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """h at points x (..., dim); 0 off the data mesh. Node values are interpolated with the
        barycentric coordinates, those below TOL taken as 0: on a data edge the value is the edge's
        own (0 exactly on a dry edge, not a round-off residue)."""
        x = np.asarray(x, dtype=float)
        flat = x.reshape(-1, self.dim)
        cell, found = self.locate(flat)
        if self.location == "cell":
            h = np.asarray(self.values, dtype=float)[cell]
        else:
            bary = self.barycentric(cell, flat)
            bary = np.where(np.abs(bary) < TOL, 0.0, bary)
            h = np.einsum("kv,kv->k", bary, np.asarray(self.values, dtype=float)[self.cells[cell]])
        return np.where(found, np.maximum(h, 0.0), 0.0).reshape(x.shape[:-1])

    def pairs(self, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cell, data cell) index pairs whose interiors overlap (``overlap``), from the pairs
        whose bounding boxes meet."""
        tree, reach = self._search
        cmin, cmax = verts.min(axis=1), verts.max(axis=1)
        near = tree.query_ball_point(0.5 * (cmin + cmax), 0.5 * np.linalg.norm(cmax - cmin, axis=1) + reach)
        cell = np.repeat(np.arange(len(near)), [len(n) for n in near])
        data = np.concatenate([np.asarray(n, dtype=int) for n in near]) if len(cell) else np.zeros(0, int)
        dc = self.corners[data]
        pad = (TOL * np.linalg.norm(cmax - cmin, axis=1))[cell, None]  # round-off: the tests below decide
        meets = np.all((dc.min(axis=1) <= cmax[cell] + pad) & (dc.max(axis=1) >= cmin[cell] - pad), axis=1)
        cell, data = cell[meets], data[meets]
        keep = overlap(verts[cell], self.corners[data])
        return cell[keep], data[keep]


def overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether convex cells a and data cells b ((n, nv, dim) each) overlap: their interiors by more
    than TOL of their size (separating axes: the edges' normals) for intervals and triangles; a
    segment in the plane (a facet, nv = 2) meets the closed data cell (touching counts: a facet on a
    data edge sees both sides)."""
    size = np.maximum(np.ptp(a, axis=1).max(axis=1), np.ptp(b, axis=1).max(axis=1))
    tol = TOL * size
    if a.shape[2] == 1:
        return (np.minimum(a.max(axis=1), b.max(axis=1)) - np.maximum(a.min(axis=1), b.min(axis=1)))[:, 0] > tol
    if a.shape[1] == 2:
        tol = -tol  # closed sets
    apart = np.zeros(len(a), dtype=bool)
    for cell in (a, b):
        for i in range(cell.shape[1]):
            e = cell[:, (i + 1) % cell.shape[1]] - cell[:, i]
            n = np.stack([-e[:, 1], e[:, 0]], axis=1)
            n = n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
            pa, pb = np.einsum("nvd,nd->nv", a, n), np.einsum("nvd,nd->nv", b, n)
            apart |= (pa.max(axis=1) <= pb.min(axis=1) + tol) | (pb.max(axis=1) <= pa.min(axis=1) + tol)
    return ~apart


def _inside(data: DataMesh, which: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Whether points x (n, dim) lie in the closed data cells ``which`` (n,) (within TOL)."""
    return data.barycentric(which, x).min(axis=1) >= -TOL


def _in_cells(verts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Whether points x (n, dim) lie in the closed convex cells verts (n, nv, dim) (within TOL)."""
    dim = verts.shape[2]
    if dim == 1:
        lo, hi = verts.min(axis=1)[:, 0], verts.max(axis=1)[:, 0]
        tol = TOL * (hi - lo)
        return (x[:, 0] >= lo - tol) & (x[:, 0] <= hi + tol)
    if verts.shape[1] == 2:  # a segment in the plane
        a, d = verts[:, 0], verts[:, 1] - verts[:, 0]
        t = np.clip(np.einsum("nd,nd->n", x - a, d) / np.maximum(np.einsum("nd,nd->n", d, d), 1e-300), 0.0, 1.0)
        gap = np.linalg.norm(x - a - t[:, None] * d, axis=1)
        return gap <= TOL * np.linalg.norm(d, axis=1)
    edges = np.swapaxes(verts[:, 1:] - verts[:, :1], 1, 2)
    rest = np.linalg.solve(edges, (x - verts[:, 0])[..., None])[..., 0]
    return np.concatenate([1.0 - rest.sum(axis=1, keepdims=True), rest], axis=1).min(axis=1) >= -TOL


def _crossings(a, b, p, q) -> tuple[np.ndarray, np.ndarray]:
    """Points where the segments [a, b] and [p, q] ((n, 2) each) cross, and whether they do."""
    r, s, d = b - a, q - p, p - a
    den = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    safe = np.where(den == 0.0, 1.0, den)
    t = (d[:, 0] * s[:, 1] - d[:, 1] * s[:, 0]) / safe
    u = (d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0]) / safe
    return a + t[:, None] * r, (den != 0.0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)


def _candidates(data: DataMesh, verts: np.ndarray, cell: np.ndarray, dc: np.ndarray):
    """(pair, point) of the candidate extreme points of every overlapping pair (module docstring)."""
    nv, nd = verts.shape[1], data.cells.shape[1]
    cv, dv = verts[cell], data.corners[dc]
    found = []
    for i in range(nv):  # the cell's vertices inside the data cell
        found.append((_inside(data, dc, cv[:, i]), cv[:, i]))
    for k in range(nd):  # the data cell's vertices inside the cell
        found.append((_in_cells(cv, dv[:, k]), dv[:, k]))
    if verts.shape[2] == 2:
        for i in range(nv):
            for k in range(nd):
                x, hit = _crossings(cv[:, i], cv[:, (i + 1) % nv], dv[:, k], dv[:, (k + 1) % nd])
                found.append((hit, x))
    pair = np.concatenate([np.flatnonzero(ok) for ok, _ in found])
    point = np.concatenate([x[ok] for ok, x in found])
    return pair, point


def piece_extremes(data: DataMesh, verts: np.ndarray, hv: np.ndarray | None = None):
    """(min, max, off) per cell (verts (m, nv, dim)) of h, or of h - h_I when the vertex values hv
    (m, nv) are given (h_I their affine interpolant): over the candidate points of every piece
    (module docstring). ``off``: a vertex of the cell lies off the data mesh (h = 0 there)."""
    m, nv, dim = verts.shape
    lo, hi = np.full(m, np.inf), np.full(m, -np.inf)
    cell, dc = data.pairs(verts)
    pair, x = _candidates(data, verts, cell, dc)
    c, k = cell[pair], dc[pair]
    g, b = data.affine
    v = np.einsum("nd,nd->n", g[k], x) + b[k]
    if hv is not None:
        v = v - _interpolant(verts[c], hv[c], x)
    np.minimum.at(lo, c, v)
    np.maximum.at(hi, c, v)
    off = ~data.locate(verts.reshape(-1, dim))[1].reshape(m, nv).all(axis=1)
    return lo, hi, off


def _interpolant(verts: np.ndarray, hv: np.ndarray, x: np.ndarray) -> np.ndarray:
    """h_I at one point x (n, dim) per cell (verts (n, nv, dim), hv (n, nv))."""
    if verts.shape[2] == 1:
        a, b = verts[:, 0, 0], verts[:, 1, 0]
        t = (x[:, 0] - a) / np.where(b == a, 1.0, b - a)
        return hv[:, 0] + t * (hv[:, 1] - hv[:, 0])
    return linear_interpolant(verts, hv, x[:, 0:1], x[:, 1:2])[:, 0]


def data_range(data: DataMesh, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Proved (h_min, h_max) on every cell (0 included where the cell reaches off the data mesh)."""
    lo, hi, off = piece_extremes(data, verts)
    lo, hi = np.where(np.isfinite(lo), lo, 0.0), np.where(np.isfinite(hi), hi, 0.0)
    return np.maximum(np.where(off, np.minimum(lo, 0.0), lo), 0.0), np.where(off, np.maximum(hi, 0.0), hi)


def data_remainder_range(data: DataMesh, verts: np.ndarray, hv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Proved (e_min, e_max) of e = h - h_I on every cell (off the data mesh e = -h_I)."""
    lo, hi, off = piece_extremes(data, verts, hv)
    out = off | ~np.isfinite(lo)
    lo = np.where(np.isfinite(lo), lo, np.inf)
    hi = np.where(np.isfinite(hi), hi, -np.inf)
    return np.where(out, np.minimum(lo, -hv.max(axis=1)), lo), np.where(out, np.maximum(hi, -hv.min(axis=1)), hi)


def mesh_function(points: np.ndarray, cells: np.ndarray, values: np.ndarray, location: str, description: str = ""):
    """The ``ThicknessFunction`` of values on a data mesh (module docstring): ``points`` (n, dim),
    ``cells`` (m, nv), ``values`` per cell (location "cell") or per node ("node")."""
    from .thickness import ThicknessFunction

    data = DataMesh(
        np.asarray(points, dtype=float), np.asarray(cells, dtype=np.int64), np.asarray(values, dtype=float), location
    )

    def h(x, y):
        pts = np.stack(np.broadcast_arrays(x, y), axis=-1)[..., : data.dim]
        return data(pts)

    return ThicknessFunction(
        h,
        description or f"values per {location} of a {len(data.cells)}-cell mesh",
        lambda verts: data_range(data, np.asarray(verts, dtype=float)),
        lambda verts, hv: data_remainder_range(data, np.asarray(verts, dtype=float), hv),
        None,
        interpolates_data=True,
        discontinuous=location == "cell",
    )
