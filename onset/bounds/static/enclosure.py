"""Thickness enclosures of the polynomial elements: where on each cell the cones are imposed.

The yield and friction conditions are convex in (stress, thickness) jointly (docs/static_bound.md,
section 3), so they hold on a cell once they hold at the corners of a polytope that contains the
cell's graph {(x, h(x))}. Three enclosures, per cell (m cells):

* product: h in [h_min, h_max] whatever the position (``cell_thickness_range``);
* linear interpolant: h^2 = h_I^2 + rho, rho = h^2 - h_I^2 in [rho_min, rho_max], h_I the linear
  interpolant of the vertex values (``interpolation_remainders``; rho = 0 for mesh values);
* quadratic net: h = h_Q + r, h_Q the quadratic interpolant (vertices and edge midpoints), r in
  [r_min, r_max] (``quadratic_net``; the Bernstein coefficients of h_Q are its control net).

Mesh values are exact (P0: constant per cell, P1: linear). A function that knows its ranges
(``cell_range``, ``remainder_range``, ``quadratic_remainder_range``: uniform, dome, raster, points;
``onset.model.enclosure``) gets proved enclosures; any other function (an expression) is sampled at
the vertices, edge midpoints and the order-6 quadrature points of every cell.
"""

from __future__ import annotations

import numpy as np

from onset.fem.quadrature import cell_quadrature
from onset.fem.thickness import cell_thickness_range, thickness_at_cells, values_in_cells
from onset.mesh import Mesh, cell_vertices
from onset.model import MeshThickness

from . import bernstein

# barycentric coordinates of the edge midpoints (the edge control points of degree 2)
EDGE_MIDPOINTS = {2: np.array([[0.5, 0.5]]), 3: np.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.5, 0.0, 0.5]])}


def points_in_cells(mesh: Mesh, bary: np.ndarray) -> np.ndarray:
    """Positions (m, nq, dim) of barycentric points (nq, nv) in every cell."""
    return np.einsum("qv,dvm->mqd", np.asarray(bary, dtype=float), mesh.p[:, mesh.t])


def quadratic_net(mesh: Mesh, thickness, hv: np.ndarray):
    """Bernstein coefficients eta (m, nc) of the quadratic interpolant h_Q of h (vertices and edge
    midpoints) and the range (r_min, r_max) of h - h_Q per cell (zero for mesh values)."""
    m, nv = hv.shape
    mid = EDGE_MIDPOINTS[nv]
    pairs = [np.flatnonzero(row) for row in mid]
    mean = np.stack([0.5 * (hv[:, i] + hv[:, j]) for i, j in pairs], axis=1)
    if isinstance(thickness, MeshThickness):
        z = np.zeros(m)
        return np.concatenate([hv, mean], axis=1), z, z
    h_mid = values_in_cells(mesh, thickness, mid)
    eta = np.concatenate([hv, 2.0 * h_mid - mean], axis=1)
    if thickness.quadratic_remainder_range is not None:
        r_lo, r_hi = thickness.quadratic_remainder_range(cell_vertices(mesh), hv, h_mid)
        return eta, np.minimum(r_lo, 0.0), np.maximum(r_hi, 0.0)
    if thickness.remainder_range is not None:
        # r = (h - h_I) - (h_Q - h_I), h_Q - h_I = sum over edges of c_e 4 lam_i lam_j, 4 lam_i lam_j in [0, 1]
        e_lo, e_hi = thickness.remainder_range(cell_vertices(mesh), hv)
        c = h_mid - mean
        r_lo, r_hi = e_lo - np.maximum(c, 0.0).sum(axis=1), e_hi - np.minimum(c, 0.0).sum(axis=1)
        return eta, np.minimum(r_lo, 0.0), np.maximum(r_hi, 0.0)
    pts, _, lam = cell_quadrature(mesh)
    r = thickness_at_cells(mesh, thickness, pts, lam) - eta @ bernstein.basis(nv, 2, lam).T
    return eta, np.minimum(r.min(axis=1), 0.0), np.maximum(r.max(axis=1), 0.0)


def interpolation_remainders(mesh: Mesh, thickness, hv: np.ndarray, h_range=None):
    """Ranges per cell of r = h - h_I and rho = h^2 - h_I^2 (h_I the cell's linear interpolant of hv):
    zero for mesh values, proved for a function with a ``remainder_range`` (with ``h_range``, the
    cells' (h_min, h_max), when the caller has it), sampled (edge midpoints, quadrature points) for
    any other function."""
    m, nv = hv.shape
    if isinstance(thickness, MeshThickness):
        z = np.zeros(m)
        return z, z, z, z
    if thickness.remainder_range is not None:
        return _proved_remainders(mesh, thickness, hv, h_range or cell_thickness_range(mesh, thickness))
    pts, _, lam = cell_quadrature(mesh)
    mid = EDGE_MIDPOINTS[nv]
    h = np.concatenate([thickness_at_cells(mesh, thickness, pts, lam), thickness(points_in_cells(mesh, mid))], axis=1)
    hI = np.concatenate([hv @ lam.T, hv @ mid.T], axis=1)
    r, rho = h - hI, h**2 - hI**2
    return (
        np.minimum(r.min(axis=1), 0.0),
        np.maximum(r.max(axis=1), 0.0),
        np.minimum(rho.min(axis=1), 0.0),
        np.maximum(rho.max(axis=1), 0.0),
    )


def _proved_remainders(mesh: Mesh, thickness, hv: np.ndarray, h_range):
    """``interpolation_remainders`` from the thickness's proved ``remainder_range`` of e = h - h_I:
    rho = e (h + h_I) with h + h_I in [h_min + min hv, h_max + max hv] (>= 0), an interval product."""
    e_lo, e_hi = thickness.remainder_range(cell_vertices(mesh), hv)
    h_lo, h_hi = h_range
    s_lo, s_hi = h_lo + hv.min(axis=1), h_hi + hv.max(axis=1)
    rho_lo = np.minimum(e_lo * s_lo, e_lo * s_hi)
    rho_hi = np.maximum(e_hi * s_lo, e_hi * s_hi)
    return (
        np.minimum(e_lo, 0.0),
        np.maximum(e_hi, 0.0),
        np.minimum(rho_lo, 0.0),
        np.maximum(rho_hi, 0.0),
    )
