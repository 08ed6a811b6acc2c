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
from onset.model.mesh_function import mesh_function
from onset.model.thickness import MeshThickness, ThicknessFunction, problem_thickness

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
    return cell_to_node_mean(mesh, vals)


def cell_to_node_mean(mesh: Mesh, vals: np.ndarray) -> np.ndarray:
    """The area-weighted mean at every node of the values of its cells (the lumped P0 -> P1 map)."""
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
    """("cell" | "node", values) of a thickness attached to the mesh ("cell-to-node": the nodes' means of
    the cell values); a count that fits neither is an error."""
    vals = np.asarray(thickness.values, dtype=float)
    n_cells, n_nodes = mesh.t.shape[1], mesh.p.shape[1]
    loc = thickness.location
    if loc == "cell-to-node":  # per cell, read as the mean at the nodes
        if len(vals) != n_cells:
            raise ProblemError(
                f"thickness.file: {len(vals)} values per cell (a flow's output), but the mesh has {n_cells} cells: "
                "the problem must have the domain, mesh size and walls of the run"
            )
        return "node", cell_to_node_mean(mesh, vals)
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
    th = thickness or problem_thickness(problem, 1)
    if isinstance(th, ThicknessFunction):
        return lambda x: th(np.asarray(x, dtype=float)[..., None])
    mesh = build_mesh(dom, problem.walls, resolve=problem.resolve)
    vals = np.asarray(th.values, dtype=float)
    if th.location == "cell-to-node":  # a flow's output: values per cell, read at the nodes
        loc, node_vals = mesh_values(mesh, th)
        order = np.argsort(mesh.p[0])
        return lambda x: np.interp(np.asarray(x, dtype=float), mesh.p[0, order], node_vals[order])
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
    return values_in_cells(mesh, thickness, np.eye(mesh.t.shape[0]))


INWARD = 1e-7  # how far a discontinuous thickness is evaluated inside the cell (share of the way to its centre)


def values_in_cells(mesh: Mesh, thickness: ThicknessFunction, bary: np.ndarray) -> np.ndarray:
    """h (m, nq) at barycentric points bary (nq, nv) of every cell, as seen from the cell: a
    ``discontinuous`` thickness (values per cell of a data mesh) is evaluated INWARD of the way
    towards the cell's centre, so that a point on an edge of the data mesh takes the value of the
    data cell the cell lies in (any values are admissible there: h has none of its own)."""
    b = np.asarray(bary, dtype=float)
    if thickness.discontinuous:
        b = (1.0 - INWARD) * b + INWARD / b.shape[1]
    return np.asarray(thickness(np.einsum("qv,dvm->mqd", b, mesh.p[:, mesh.t])), dtype=float)


def as_function(mesh: Mesh, thickness):
    """A thickness attached to ``mesh`` (MeshThickness) as a function of position on that mesh
    (``onset.model.mesh_function``: piecewise constant or linear, with proved ranges on the cells of
    any other mesh, so that a refinement can follow it); a function is returned as it is."""
    if not isinstance(thickness, MeshThickness):
        return thickness
    loc, vals = mesh_values(mesh, thickness)
    return mesh_function(mesh.p.T, mesh.t.T, vals, loc)
