"""The layer on a mesh: thickness-weighted integrals that every solver shares.

``LayerIntegrals`` holds, for a mesh, a thickness and a ShallowLaw, the exact
(quadrature) integrals that enter the discrete dissipation and load power
(docs/model.md, sections 2 and 3), with phi_i the P1 basis function of local vertex i:

    K[T]      = int_T kbar(h) dx                     (N m)
    P[T]      = int_T pbar(h) dx                     (N m)
    G[T, i]   = int_T rho g sin(theta) h phi_i dx    (N)
    F[T, i]   = int_T tf(h) phi_i dx                 (N)
    Ke[e, a]  = int_e kbar(h) phi_a ds               (N)      (1D: kbar at the point)
    Pe[e, a]  = int_e pbar(h) phi_a ds               (N)

Because kbar, pbar, tf >= 0 and the dissipation is convex in the velocity,
vertex quadrature with these weights bounds the exact dissipation of a P1
field from above (docs/model.md, section 3), so the kinematic factors stay upper
bounds for any h(x) whose integrals the rule gets right (cells a rim crosses get a composite rule,
``rim_cells``; docs/onset.md). With h given per cell (P0, as in the dynamics), h is
constant in each cell and on a facet it is the mean of the two cells.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onset.mesh.geometry import Facets, Mesh, cell_measures, mesh_facets
from onset.model import ThicknessFunction
from onset.model.constitutive import ShallowLaw

from .quadrature import QUADRATURE_ORDER, cell_quadrature, facet_quadrature
from .thickness import cell_thickness_range, thickness_at_cells, thickness_at_facets, thickness_at_nodes


@dataclass(frozen=True)
class LayerIntegrals:
    K: np.ndarray
    P: np.ndarray
    G: np.ndarray
    F: np.ndarray
    Ke: np.ndarray
    Pe: np.ndarray
    h_mean: (
        np.ndarray
    )  # mean thickness per cell (m); a certified range per cell: onset.fem.thickness.cell_thickness_range
    h_nodes: np.ndarray  # thickness at the nodes (m)
    area: np.ndarray  # cell measures (m2, or m in 1D)
    facets: Facets


# subdivisions of the composite rule on rim cells and their facets: 4^4 triangles, 2^8 intervals
RIM_LEVELS = {1: 8, 2: 4}


def layer_integrals(mesh: Mesh, thickness, law: ShallowLaw, order: int = QUADRATURE_ORDER) -> LayerIntegrals:
    """All thickness-weighted integrals of the layer on this mesh (see module docstring). On the
    cells that a rim of a thickness function crosses (``rim_cells``), and on their facets, the
    integrals use the composite rule of ``RIM_LEVELS`` subdivisions (a kink of h inside a cell
    spoils one rule: the cell's friction and gravity then disagree with its facets' pressure)."""
    pts, w, lam = cell_quadrature(mesh, order)
    hq = thickness_at_cells(mesh, thickness, pts, lam)  # (m, nq)
    K, P, G, F, hw = _cell_integrals(law, w, hq, lam)
    fac = mesh_facets(mesh)
    fp, fw, flam = facet_quadrature(mesh, fac, order)
    hf = thickness_at_facets(mesh, thickness, fac, fp, flam)
    Ke, Pe = _facet_integrals(law, fw, hf, flam)
    rim = rim_cells(mesh, thickness)
    if rim.size:
        levels = RIM_LEVELS[mesh.p.shape[0]]
        rp, rw, rlam = cell_quadrature(mesh, order, rim, levels)
        K[rim], P[rim], G[rim], F[rim], hw[rim] = _cell_integrals(law, rw, thickness(rp), rlam)
        on_rim = np.zeros(mesh.t.shape[1], bool)
        on_rim[rim] = True
        rf = np.flatnonzero(on_rim[fac.cells[:, 0]] | ((fac.cells[:, 1] >= 0) & on_rim[np.maximum(fac.cells[:, 1], 0)]))
        fp, fw, flam = facet_quadrature(mesh, fac, order, rf, levels)
        Ke[rf], Pe[rf] = _facet_integrals(law, fw, thickness(fp), flam)
    area = cell_measures(mesh)
    return LayerIntegrals(
        K=K,
        P=P,
        G=G,
        F=F,
        Ke=Ke,
        Pe=Pe,
        h_mean=hw / area,
        h_nodes=thickness_at_nodes(mesh, thickness),
        area=area,
        facets=fac,
    )


def _cell_integrals(law: ShallowLaw, w, hq, lam):
    """(K, P, G, F, int_T h) of the cells from quadrature values hq (m, nq), weights w (m, nq)."""
    K = np.sum(w * law.shallow_yield_limit(hq), axis=1)
    P = np.sum(w * law.depth_integrated_pressure(hq), axis=1)
    G = np.einsum("mq,qv->mv", w * law.driving_force(hq), lam)
    F = np.einsum("mq,qv->mv", w * law.basal_friction_threshold(hq), lam)
    return K, P, G, F, np.sum(w * hq, axis=1)


def _facet_integrals(law: ShallowLaw, fw, hf, flam):
    Ke = np.einsum("fq,qa->fa", fw * law.shallow_yield_limit(hf), flam)
    Pe = np.einsum("fq,qa->fa", fw * law.depth_integrated_pressure(hf), flam)
    return Ke, Pe


def rim_cells(mesh: Mesh, thickness) -> np.ndarray:
    """Indices of the cells where a thickness function is 0 somewhere and positive somewhere (its
    gradient jumps there), from ``cell_thickness_range`` (proved where the function knows its
    range, sampled otherwise). None for mesh values (polynomial on every cell)."""
    if not isinstance(thickness, ThicknessFunction):
        return np.zeros(0, dtype=int)
    lo, hi = cell_thickness_range(mesh, thickness)
    return np.flatnonzero((lo <= 0.0) & (hi > 0.0))


def cell_layer_integrals(mesh: Mesh, h_cells: np.ndarray, law: ShallowLaw):
    """(K, P, G, F) of ``layer_integrals`` for a thickness constant on every cell (P0 values h_T,
    m), in closed form: K_T = kbar(h_T) |T|, P_T = pbar(h_T) |T|, G[T, i] = rho g sin(theta)
    h_T |T| / nv, F[T, i] = tf(h_T) |T| / nv (what the quadrature gives to round-off, without its
    cost: the time loop of the dynamics calls this on every step)."""
    h = np.asarray(h_cells, dtype=float)
    area = cell_measures(mesh)
    nv = mesh.t.shape[0]
    K = law.shallow_yield_limit(h) * area
    P = law.depth_integrated_pressure(h) * area
    G = np.repeat((law.driving_force(h) * area / nv)[:, None], nv, axis=1)
    F = np.repeat((law.basal_friction_threshold(h) * area / nv)[:, None], nv, axis=1)
    return K, P, G, F
