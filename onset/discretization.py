"""The layer on a mesh: thickness-weighted integrals that every solver shares.

``LayerIntegrals`` holds, for a mesh, a thickness and a ShallowLaw, the exact
(quadrature) integrals that enter the discrete dissipation and load power
(MODEL.md sections 2 and 3), with phi_i the P1 basis function of local vertex i:

    K[T]      = int_T kbar(h) dx                     (N m)
    P[T]      = int_T pbar(h) dx                     (N m)
    G[T, i]   = int_T rho g sin(theta) h phi_i dx    (N)
    F[T, i]   = int_T tf(h) phi_i dx                 (N)
    Ke[e, a]  = int_e kbar(h) phi_a ds               (N)      (1D: kbar at the point)
    Pe[e, a]  = int_e pbar(h) phi_a ds               (N)

Because kbar, pbar, tf >= 0 and the dissipation is convex in the velocity,
vertex quadrature with these weights bounds the exact dissipation of a P1
field from above (MODEL.md section 3), so the kinematic factors stay upper
bounds for any h(x). With h given per cell (P0, as in the dynamics), h is
constant in each cell and on a facet it is the mean of the two cells.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skfem.quadrature import get_quadrature
from skfem.refdom import RefLine, RefTri

from .constitutive import ShallowLaw
from .mesh import Mesh, cell_measures, facets, Facets
from .problem import ProblemError
from .thickness import MeshThickness, ThicknessFunction

QUADRATURE_ORDER = 6


@dataclass(frozen=True)
class LayerIntegrals:
    K: np.ndarray
    P: np.ndarray
    G: np.ndarray
    F: np.ndarray
    Ke: np.ndarray
    Pe: np.ndarray
    h_mean: np.ndarray   # mean thickness per cell (m); a certified range per cell: static.cell_thickness_range
    h_nodes: np.ndarray  # thickness at the nodes (m)
    area: np.ndarray     # cell measures (m2, or m in 1D)
    facets: Facets


def cell_quadrature(mesh: Mesh, order: int = QUADRATURE_ORDER):
    """Quadrature points (m, nq, dim), weights (m, nq) and basis values (nq, nv) on every cell."""
    dim = mesh.p.shape[0]
    ref = RefLine if dim == 1 else RefTri
    X, W = get_quadrature(ref, order)
    if dim == 1:
        lam = np.stack([1 - X[0], X[0]], axis=1)  # (nq, 2)
    else:
        lam = np.stack([1 - X[0] - X[1], X[0], X[1]], axis=1)  # (nq, 3)
    verts = mesh.p[:, mesh.t]  # (dim, nv, m)
    pts = np.einsum("qv,dvm->mqd", lam, verts)
    meas = cell_measures(mesh)
    w = meas[:, None] * (W / W.sum())[None, :]
    return pts, w, lam


def facet_quadrature(mesh: Mesh, fac: Facets, order: int = QUADRATURE_ORDER):
    """Points (nf, nq, dim), weights (nf, nq) and basis values (nq, 2) on every facet."""
    if mesh.p.shape[0] == 1:
        pts = mesh.p[:, fac.nodes[:, 0]].T[:, None, :]
        return pts, np.ones((len(fac.nodes), 1)), np.ones((1, 1))
    X, W = get_quadrature(RefLine, order)
    lam = np.stack([1 - X[0], X[0]], axis=1)
    a, b = mesh.p[:, fac.nodes[:, 0]].T, mesh.p[:, fac.nodes[:, 1]].T
    pts = lam[None, :, 0, None] * a[:, None, :] + lam[None, :, 1, None] * b[:, None, :]
    w = fac.measure[:, None] * (W / W.sum())[None, :]
    return pts, w, lam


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


def _thickness_at_facets(mesh, thickness, fac: Facets, pts, lam):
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
        raise ProblemError(f"thickness.file: {len(vals)} values, but the mesh has "
                           f"{n_cells} cells and {n_nodes} nodes")
    return loc, vals


def layer_integrals(mesh: Mesh, thickness, law: ShallowLaw, order: int = QUADRATURE_ORDER) -> LayerIntegrals:
    """All thickness-weighted integrals of the layer on this mesh (see module docstring)."""
    pts, w, lam = cell_quadrature(mesh, order)
    hq = thickness_at_cells(mesh, thickness, pts, lam)  # (m, nq)
    K = np.sum(w * law.shallow_yield_limit(hq), axis=1)
    P = np.sum(w * law.depth_integrated_pressure(hq), axis=1)
    G = np.einsum("mq,qv->mv", w * law.driving_force(hq), lam)
    F = np.einsum("mq,qv->mv", w * law.basal_friction_threshold(hq), lam)
    fac = facets(mesh)
    fp, fw, flam = facet_quadrature(mesh, fac, order)
    hf = _thickness_at_facets(mesh, thickness, fac, fp, flam)
    Ke = np.einsum("fq,qa->fa", fw * law.shallow_yield_limit(hf), flam)
    Pe = np.einsum("fq,qa->fa", fw * law.depth_integrated_pressure(hf), flam)
    area = cell_measures(mesh)
    return LayerIntegrals(K=K, P=P, G=G, F=F, Ke=Ke, Pe=Pe, h_mean=np.sum(w * hq, axis=1) / area,
                          h_nodes=thickness_at_nodes(mesh, thickness), area=area, facets=fac)
