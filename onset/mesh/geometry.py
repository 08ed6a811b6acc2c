"""Geometry of a mesh, as whole arrays (no loops over cells): cell measures and facets.

Nothing here knows about materials. A mesh is a scikit-fem ``MeshLine`` (intervals) or
``MeshTri`` (triangles); ``mesh.p`` is (dim, n_nodes), ``mesh.t`` (nv, n_cells).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import skfem

Mesh = skfem.Mesh


def cell_vertices(mesh: Mesh) -> np.ndarray:
    """The vertices of every cell, (m, nv, dim) (m)."""
    return np.moveaxis(mesh.p[:, mesh.t], 0, -1).transpose(1, 0, 2)


def cell_measures(mesh: Mesh) -> np.ndarray:
    """Area (2D) or length (1D) of every cell (> 0)."""
    return np.abs(signed_measures(mesh))


def signed_measures(mesh: Mesh) -> np.ndarray:
    p, t = mesh.p, mesh.t
    if p.shape[0] == 1:
        return p[0, t[1]] - p[0, t[0]]
    a, b, c = p[:, t[0]], p[:, t[1]], p[:, t[2]]
    return 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]))


@dataclass(frozen=True)
class Facets:
    """Facets (edges in 2D, points in 1D) with the two cells they separate.

    ``nodes`` (n_f, 2 or 1), ``cells`` (n_f, 2) with -1 on the boundary (cells[:,0]
    is always a real cell), ``normal`` (n_f, dim) pointing from cells[:,0] to
    cells[:,1] (outward on the boundary), ``measure`` (n_f,) length (1 in 1D).
    """

    nodes: np.ndarray
    cells: np.ndarray
    normal: np.ndarray
    measure: np.ndarray

    @property
    def interior(self) -> np.ndarray:
        return self.cells[:, 1] >= 0

    @property
    def boundary(self) -> np.ndarray:
        return self.cells[:, 1] < 0


def mesh_facets(mesh: Mesh) -> Facets:
    """The facets of a mesh, oriented from cells[:, 0] to cells[:, 1] (see ``Facets``)."""
    p = mesh.p
    f2t = mesh.f2t.T.copy()
    nodes = mesh.facets.T.copy()
    swap = f2t[:, 0] < 0
    f2t[swap] = f2t[swap][:, ::-1]
    centroid = p[:, mesh.t].mean(axis=1).T  # (m, dim)
    if p.shape[0] == 1:
        normal = np.ones((len(nodes), 1))
        measure = np.ones(len(nodes))
        xf = p[0, nodes[:, 0]]
    else:
        a, b = p[:, nodes[:, 0]].T, p[:, nodes[:, 1]].T
        tvec = b - a
        measure = np.linalg.norm(tvec, axis=1)
        normal = np.stack([tvec[:, 1], -tvec[:, 0]], axis=1) / measure[:, None]
        xf = 0.5 * (a + b)
    # orient from cells[:,0] to cells[:,1]: normal must point away from the centroid of cells[:,0]
    d = (xf - centroid[f2t[:, 0]]) if p.shape[0] > 1 else (xf - centroid[f2t[:, 0], 0])[:, None]
    flip = np.sum(d * normal, axis=1) < 0
    normal[flip] *= -1
    return Facets(nodes=nodes, cells=f2t, normal=normal, measure=measure)


def max_edge_length(mesh: Mesh) -> float:
    """Largest edge length."""
    f = mesh_facets(mesh)
    if mesh.p.shape[0] == 1:
        return float(np.max(np.abs(cell_measures(mesh))))
    return float(f.measure.max())
