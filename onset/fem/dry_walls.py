"""Walls on dry ground: the walls that provably cannot change the safety factor on a mesh.

A wall is *dry* on a mesh when every cell whose closure meets the wall (a segment in 2D, a point in
1D) has a proved thickness range h_max = 0 on the whole closed cell. Such a wall can be left out of
the mesh and of the discrete problems without changing any bound:

* static (lower) bound: a field admissible without the wall is admissible with it (the wall only
  removes traction conditions), so leaving the wall out can only lower the bound, never make it
  wrong; and on the dry cells the field is zero anyway;
* kinematic (upper) bound: for a velocity v of the mesh without the wall, let v' = v outside the
  union U of the cells that meet the wall and v' = 0 on U. v' vanishes on the wall; it jumps on the
  boundary of U, where h = 0, so the jumps dissipate kbar(0) |[v]| = 0, and on U both the
  dissipation and the load (kbar, tf, pbar and f all vanish with h) are zero. So j(v') / L(v') =
  j(v) / L(v): every mechanism of the mesh without the wall is a mechanism with the wall, of the
  same factor.

Values attached to a mesh are exact; a thickness function counts only with its proved
``cell_range`` (uniform, dome, raster, points); an expression (sampled ranges) is never dry.
"""

from __future__ import annotations

import numpy as np

from onset.mesh.geometry import Mesh, cell_vertices
from onset.model import MeshThickness

from .thickness import cell_thickness_range


def cells_meeting_wall(mesh: Mesh, wall, tol: float | None = None) -> np.ndarray:
    """Boolean mask of the cells whose closure meets the wall (within ``tol``, default 1e-9 x the
    mesh's size: a cell that nearly touches counts as touching). 2D: the separating-axis test of a
    triangle against a segment (axes: the segment's normal and direction, the triangle's edge
    normals); 1D: the interval contains the wall's point."""
    V = cell_vertices(mesh)  # (m, nv, dim)
    scale = max(1.0, float(np.ptp(mesh.p)))
    tol = 1e-9 * scale if tol is None else tol
    a, b = np.asarray(wall.start, dtype=float), np.asarray(wall.end, dtype=float)
    if mesh.p.shape[0] == 1:
        x = a[0]
        return (V[:, :, 0].min(axis=1) <= x + tol) & (V[:, :, 0].max(axis=1) >= x - tol)
    d = b - a
    edges = np.roll(V, -1, axis=1) - V  # (m, 3, 2)
    axes = [np.broadcast_to(np.array([-d[1], d[0]]), (V.shape[0], 2)), np.broadcast_to(d, (V.shape[0], 2))]
    axes += [np.stack([-edges[:, k, 1], edges[:, k, 0]], axis=1) for k in range(3)]
    meets = np.ones(V.shape[0], dtype=bool)
    for ax in axes:
        n = ax / np.maximum(np.linalg.norm(ax, axis=1, keepdims=True), 1e-300)
        tri = np.einsum("mvd,md->mv", V, n)
        seg = np.stack([n @ a, n @ b], axis=1)
        gap = np.maximum(tri.min(axis=1) - seg.max(axis=1), seg.min(axis=1) - tri.max(axis=1))
        meets &= gap <= tol
    return meets


def dry_walls(mesh: Mesh, thickness, walls) -> tuple[int, ...]:
    """Indices (0-based) of the walls that are dry on ``mesh`` (module docstring)."""
    if not walls:
        return ()
    proved = isinstance(thickness, MeshThickness) or getattr(thickness, "cell_range", None) is not None
    if not proved:
        return ()
    meets = [cells_meeting_wall(mesh, w) for w in walls]
    near = np.flatnonzero(np.any(meets, axis=0))
    if isinstance(thickness, MeshThickness):
        hhi = cell_thickness_range(mesh, thickness)[1][near]
    else:  # the proved range on the cells near the walls only
        hhi = np.asarray(thickness.cell_range(cell_vertices(mesh)[near])[1], dtype=float)
    h_near = np.zeros(mesh.t.shape[1])
    h_near[near] = hhi
    return tuple(k for k, m in enumerate(meets) if m.any() and float(np.max(h_near[m])) <= 0.0)
