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
    def corner_values(self) -> np.ndarray:
        """(m, nv) h at the corners of every data cell as seen from the cell (h is affine on it)."""
        vals = np.asarray(self.values, dtype=float)
        if self.location == "cell":
            return np.repeat(vals[:, None], self.cells.shape[1], axis=1)
        return vals[self.cells]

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
        keep = overlap(verts[cell], self.corners[data], closed=self.location == "node")
        return cell[keep], data[keep]


def overlap(a: np.ndarray, b: np.ndarray, closed: bool = False) -> np.ndarray:
    """Whether convex cells a and data cells b ((n, nv, dim) each) overlap: their interiors by more
    than TOL of their size (separating axes: the edges' normals) for intervals and triangles, or
    with ``closed`` (continuous data: a touching data cell holds the same values) and for a segment
    in the plane (a facet, nv = 2: on a data edge it sees both sides) the closed cells, within TOL."""
    size = np.maximum(np.ptp(a, axis=1).max(axis=1), np.ptp(b, axis=1).max(axis=1))
    tol = -TOL * size if closed or (a.shape[1] == 2 and a.shape[2] == 2) else TOL * size
    if a.shape[2] == 1:
        return (np.minimum(a.max(axis=1), b.max(axis=1)) - np.maximum(a.min(axis=1), b.min(axis=1)))[:, 0] > tol
    apart = np.zeros(len(a), dtype=bool)
    for cell in (a, b):
        for i in range(cell.shape[1]):
            e = cell[:, (i + 1) % cell.shape[1]] - cell[:, i]
            n = np.stack([-e[:, 1], e[:, 0]], axis=1)
            n = n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
            pa, pb = np.einsum("nvd,nd->nv", a, n), np.einsum("nvd,nd->nv", b, n)
            apart |= (pa.max(axis=1) <= pb.min(axis=1) + tol) | (pb.max(axis=1) <= pa.min(axis=1) + tol)
    return ~apart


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


def _candidates(data: DataMesh, verts: np.ndarray, cell: np.ndarray, dc: np.ndarray, hv=None):
    """(pair, value) at the candidate extreme points of every overlapping pair (module docstring):
    h, or h - h_I with the vertex values hv; h from the data cell's own corner values (at its
    corners the values themselves, along its edges their linear interpolation, inside it the
    barycentric one: no affine refit of a thin cell), h_I = hv exactly at the cell's vertices."""
    nv, nd = verts.shape[1], data.cells.shape[1]
    cv, dv, hd = verts[cell], data.corners[dc], data.corner_values[dc]
    found = []
    for i in range(nv):  # the cell's vertices inside the data cell
        bary = data.barycentric(dc, cv[:, i])
        h = np.einsum("nv,nv->n", np.clip(bary, 0.0, 1.0), hd)
        found.append((bary.min(axis=1) >= -TOL, None, h if hv is None else h - hv[cell, i]))
    for k in range(nd):  # the data cell's vertices inside the cell
        found.append((_in_cells(cv, dv[:, k]), dv[:, k], hd[:, k]))
    if verts.shape[2] == 2:
        for i in range(nv):
            for k in range(nd):
                p, q = dv[:, k], dv[:, (k + 1) % nd]
                x, hit = _crossings(cv[:, i], cv[:, (i + 1) % nv], p, q)
                s = q - p
                t = np.clip(np.einsum("nd,nd->n", x - p, s) / np.maximum(np.einsum("nd,nd->n", s, s), 1e-300), 0, 1)
                found.append((hit, x, (1.0 - t) * hd[:, k] + t * hd[:, (k + 1) % nd]))
    pairs, values = [], []
    for ok, x, v in found:
        if x is not None and hv is not None:
            v = v - _interpolant(verts[cell], hv[cell], x)
        pairs.append(np.flatnonzero(ok))
        values.append(v[ok])
    return np.concatenate(pairs), np.concatenate(values)


def piece_extremes(data: DataMesh, verts: np.ndarray, hv: np.ndarray | None = None):
    """(min, max, off) per cell (verts (m, nv, dim)) of h, or of h - h_I when the vertex values hv
    (m, nv) are given (h_I their affine interpolant): over the candidate points of every piece
    (module docstring). ``off``: a vertex of the cell lies off the data mesh (h = 0 there)."""
    m, nv, dim = verts.shape
    lo, hi = np.full(m, np.inf), np.full(m, -np.inf)
    cell, dc = data.pairs(verts)
    pair, v = _candidates(data, verts, cell, dc, hv)
    c = cell[pair]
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
