"""A thickness on a mesh: its values at quadrature points, nodes and facets, and its range per cell.

A thickness is a ``ThicknessFunction`` of position or a ``MeshThickness`` attached to the mesh
(one value per cell, P0, or per node, P1); every solver reads it through these functions.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from onset.mesh.generate import build_mesh
from onset.mesh.geometry import Facets, Mesh, cell_measures, cell_vertices
from onset.model import ProblemError
from onset.model.thickness import MeshThickness, ThicknessFunction, thickness_from_spec

from .quadrature import cell_quadrature


def thickness_at_cells(mesh: Mesh, thickness, pts: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """h at the cell quadrature points (m, nq)."""
    if isinstance(thickness, ThicknessFunction):
        return thickness(pts)
    loc, vals = mesh_values(mesh, thickness)
    if loc == "cell":
        return np.repeat(vals[:, None], pts.shape[1], axis=1)
    return vals[mesh.t].T @ lam.T


def thickness_at_nodes(mesh: Mesh, thickness) -> np.ndarray:
    """h at the nodes (m): exact for a function and node values, area-weighted mean of the cells for P0."""
    if isinstance(thickness, ThicknessFunction):
        return thickness(mesh.p.T)
    loc, vals = mesh_values(mesh, thickness)
    if loc == "node":
        return vals
    # area-weighted average of the adjacent cells
    meas = cell_measures(mesh)
    nv, n = mesh.t.shape[0], mesh.p.shape[1]
    num = np.bincount(mesh.t.ravel(), weights=np.tile(meas * vals, nv), minlength=n)
    den = np.bincount(mesh.t.ravel(), weights=np.tile(meas, nv), minlength=n)
    return num / np.maximum(den, 1e-300)


def thickness_at_facets(mesh, thickness, fac: Facets, pts, lam):
    if isinstance(thickness, ThicknessFunction):
        return thickness(pts)
    loc, vals = mesh_values(mesh, thickness)
    if loc == "cell":
        c0, c1 = fac.cells[:, 0], fac.cells[:, 1]
        v = np.where(c1 >= 0, 0.5 * (vals[c0] + vals[np.maximum(c1, 0)]), vals[c0])
        return np.repeat(v[:, None], pts.shape[1], axis=1)
    return vals[fac.nodes] @ lam.T


def mesh_values(mesh: Mesh, thickness: MeshThickness):
    """("cell" | "node", values) of a thickness attached to the mesh; a count that fits neither is an error."""
    vals = np.asarray(thickness.values, dtype=float)
    n_cells, n_nodes = mesh.t.shape[1], mesh.p.shape[1]
    loc = thickness.location
    if loc == "auto":
        if len(vals) == n_cells:
            loc = "cell"
        elif len(vals) == n_nodes:
            loc = "node"
    expected = {"cell": n_cells, "node": n_nodes}.get(loc)
    if expected is None or len(vals) != expected:
        raise ProblemError(f"thickness.file: {len(vals)} values, but the mesh has {n_cells} cells and {n_nodes} nodes")
    return loc, vals


def sheet_thickness(problem, thickness=None) -> Callable[[np.ndarray], np.ndarray]:
    """h(x1) (m) of an interval-domain problem as a vectorised function of x1.

    Values attached to the mesh (a thickness file) are interpolated linearly between the nodes, or
    between the cell centres, of the problem's interval mesh, whichever count they match.
    """
    dom = problem.domain
    if dom.shape != "interval":
        raise ProblemError("thickness: a sheet needs domain.shape = 'interval'")
    th = thickness or thickness_from_spec(problem.thickness, 1, resolve=problem.resolve)
    if isinstance(th, ThicknessFunction):
        return lambda x: th(np.asarray(x, dtype=float)[..., None])
    mesh = build_mesh(dom, problem.walls, resolve=problem.resolve)
    vals = np.asarray(th.values, dtype=float)
    nodes = np.sort(mesh.p[0])
    centres = np.sort(mesh.p[0, mesh.t].mean(axis=0))
    if len(vals) == len(nodes) and th.location in ("node", "auto"):
        xs = nodes
    elif len(vals) == len(centres) and th.location in ("cell", "auto"):
        xs = centres
    else:
        raise ProblemError(
            f"thickness.file: {len(vals)} values, but the interval mesh has {len(centres)} cells and {len(nodes)} nodes"
        )
    return lambda x: np.interp(np.asarray(x, dtype=float), xs, vals)


def cell_thickness_range(mesh: Mesh, thickness) -> tuple[np.ndarray, np.ndarray]:
    """(h_min, h_max) of the thickness on every cell (m): exact for P0 / P1 values, proved for a
    function that knows its ``cell_range`` (uniform, dome, raster, points), sampled at vertices,
    edge midpoints and quadrature points for any other function (an expression)."""
    dim = mesh.p.shape[0]
    if isinstance(thickness, MeshThickness):
        loc, vals = mesh_values(mesh, thickness)
        if loc == "cell":
            return vals.copy(), vals.copy()
        hv = vals[mesh.t]
        return hv.min(axis=0), hv.max(axis=0)
    if thickness.cell_range is not None:
        lo, hi = thickness.cell_range(cell_vertices(mesh))
        return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    pts, _, lam = cell_quadrature(mesh)
    hq = thickness_at_cells(mesh, thickness, pts, lam)
    verts = mesh.p[:, mesh.t]  # (dim, nv, m)
    samples = [hq, thickness(np.moveaxis(verts, 0, -1).transpose(1, 0, 2))]  # (m, nv)
    if dim == 2:
        mids = 0.5 * (verts + np.roll(verts, 1, axis=1))
        samples.append(thickness(np.moveaxis(mids, 0, -1).transpose(1, 0, 2)))
    else:
        samples.append(thickness(verts.mean(axis=1).T[:, None, :]))
    allh = np.concatenate([np.asarray(s).reshape(mesh.t.shape[1], -1) for s in samples], axis=1)
    return allh.min(axis=1), allh.max(axis=1)


def local_vertex_thickness(mesh: Mesh, thickness) -> np.ndarray:
    """h at the vertices of every cell as seen from that cell (m, nv): cell value for P0 data."""
    if isinstance(thickness, MeshThickness):
        loc, vals = mesh_values(mesh, thickness)
        if loc == "cell":
            return np.repeat(vals[:, None], mesh.t.shape[0], axis=1)
        return vals[mesh.t].T
    return np.asarray(thickness(cell_vertices(mesh)), dtype=float)
