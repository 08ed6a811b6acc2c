"""Quadrature on the cells and facets of a mesh (scikit-fem rules), and barycentric coordinates."""

from __future__ import annotations

import numpy as np
from skfem.quadrature import get_quadrature
from skfem.refdom import RefLine, RefTri

from onset.mesh.geometry import Facets, Mesh, cell_measures

QUADRATURE_ORDER = 6


def reference_rule(dim: int, order: int = QUADRATURE_ORDER, levels: int = 0):
    """Barycentric points (nq, dim + 1) and weights (nq,) summing to 1 of the order-``order`` rule
    on the reference cell, or of the composite rule on its uniform subdivision into 2^levels
    intervals (dim 1) or 4^levels triangles (dim 2): exact for the same polynomials, and accurate
    for a thickness whose gradient jumps inside the cell (a rim), where one rule is not."""
    X, W = get_quadrature(RefLine if dim == 1 else RefTri, order)
    lam = np.stack([1 - X[0], X[0]] if dim == 1 else [1 - X[0] - X[1], X[0], X[1]], axis=1)
    w = W / W.sum()
    cells = np.eye(dim + 1)[None]  # sub-cells as barycentric vertices (n, nv, nv)
    for _ in range(levels):
        cells = _subdivide(cells)
    pts = np.einsum("qv,nvk->nqk", lam, cells).reshape(-1, dim + 1)
    return pts, np.tile(w, len(cells)) / len(cells)


def _subdivide(cells: np.ndarray) -> np.ndarray:
    """Halve intervals / split triangles into 4 by their edge midpoints (barycentric vertices)."""
    if cells.shape[1] == 2:
        a, b = cells[:, 0], cells[:, 1]
        m = 0.5 * (a + b)
        return np.concatenate([np.stack([a, m], 1), np.stack([m, b], 1)])
    a, b, c = cells[:, 0], cells[:, 1], cells[:, 2]
    ab, bc, ca = 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)
    return np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])


def cell_quadrature(mesh: Mesh, order: int = QUADRATURE_ORDER, cells=None, levels: int = 0):
    """Quadrature points (m, nq, dim), weights (m, nq) and basis values (nq, nv) on every cell
    (or on ``cells``, an index array), with the composite rule of ``levels`` subdivisions."""
    lam, W = reference_rule(mesh.p.shape[0], order, levels)
    t = mesh.t if cells is None else mesh.t[:, cells]
    pts = np.einsum("qv,dvm->mqd", lam, mesh.p[:, t])
    meas = cell_measures(mesh) if cells is None else cell_measures(mesh)[cells]
    return pts, meas[:, None] * W[None, :], lam


def facet_quadrature(mesh: Mesh, fac: Facets, order: int = QUADRATURE_ORDER, facets=None, levels: int = 0):
    """Points (nf, nq, dim), weights (nf, nq) and basis values (nq, 2) on every facet (or on
    ``facets``, an index array), with the composite rule of ``levels`` subdivisions."""
    nodes = fac.nodes if facets is None else fac.nodes[facets]
    if mesh.p.shape[0] == 1:
        pts = mesh.p[:, nodes[:, 0]].T[:, None, :]
        return pts, np.ones((len(nodes), 1)), np.ones((1, 1))
    lam, W = reference_rule(1, order, levels)
    a, b = mesh.p[:, nodes[:, 0]].T, mesh.p[:, nodes[:, 1]].T
    pts = lam[None, :, 0, None] * a[:, None, :] + lam[None, :, 1, None] * b[:, None, :]
    measure = fac.measure if facets is None else fac.measure[facets]
    return pts, measure[:, None] * W[None, :], lam


def barycentric_coordinates(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (n, nv) of points (n, dim) in the cells with vertices (n, nv, dim)."""
    v = np.asarray(vertices, dtype=float)
    x = np.asarray(points, dtype=float)
    if v.shape[1] == 2:
        lam1 = (x[:, 0] - v[:, 0, 0]) / (v[:, 1, 0] - v[:, 0, 0])
        return np.stack([1 - lam1, lam1], axis=1)
    a, b, c = v[:, 0], v[:, 1], v[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    l1 = ((x[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (x[:, 1] - a[:, 1])) / det
    l2 = ((b[:, 0] - a[:, 0]) * (x[:, 1] - a[:, 1]) - (x[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
    return np.stack([1 - l1 - l2, l1, l2], axis=1)
