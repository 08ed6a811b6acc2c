"""The layer on a mesh: thickness-weighted integrals that every solver shares.

``LayerIntegrals`` holds, for a mesh, a thickness and a ShallowLaw, the exact
(quadrature) integrals that enter the discrete dissipation and load power
(docs/model.md, sections 2 and 3), with phi_i the P1 basis function of local vertex i:

    K[T]      = int_T kbar(h) dx                     (N m)
    P[T]      = int_T pbar(h) dx                     (N m)
    G[T, i]   = int_T rho g sin(theta) h phi_i dx    (N)      (x1 component of the load)
    G2[T, i]  = 0                                    (N)      (x2 component)
    F[T, i]   = int_T tf(h) phi_i dx                 (N)
    Ke[e, a]  = int_e kbar(h) phi_a ds               (N)      (1D: kbar at the point)
    Pe[e, a]  = int_e pbar(h) phi_a ds               (N)

On a bed (``onset.fem.bed.FacetGeometry``: cell T a facet with area factor J_T, normal gravity
g_n,T and load coefficients a_T, g . V = a_T . v) every cell integral carries J_T and the facet's
g_n (in kbar, pbar, tf), and the load is G[T, i] = int_T rho h a_T1 J_T phi_i, G2 with a_T2; an
edge's integrals are over its length on the bed (the projected length times
sqrt(1 + (db/ds)^2)) with g_n the mean of its cells'. The plane bed gives the plane integrals.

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

from .bed import FacetGeometry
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
    area: np.ndarray  # cell measures (m2, or m in 1D), projected on the mesh plane
    facets: Facets
    G2: np.ndarray | None = None  # x2 component of the load (N); None: 0 (the plane)
    bed: FacetGeometry | None = None  # the bed's facets; None: the plane of the law

    @property
    def load_components(self) -> list:
        """[G] in 1D, [G, G2] in 2D: the load per cell vertex and velocity component (N)."""
        dim = self.facets.normal.shape[1]
        G2 = np.zeros_like(self.G) if self.G2 is None else self.G2
        return [self.G, G2][:dim]


# subdivisions of the composite rule on rim cells and their facets: 4^4 triangles, 2^8 intervals
RIM_LEVELS = {1: 8, 2: 4}


def layer_integrals(
    mesh: Mesh, thickness, law: ShallowLaw, order: int = QUADRATURE_ORDER, bed: FacetGeometry | None = None
) -> LayerIntegrals:
    """All thickness-weighted integrals of the layer on this mesh (see module docstring), on the
    plane of ``law`` or on ``bed``. On the cells that a rim of a thickness function crosses
    (``rim_cells``), and on their facets, the integrals use the composite rule of ``RIM_LEVELS``
    subdivisions (a kink of h inside a cell spoils one rule: the cell's friction and gravity then
    disagree with its facets' pressure)."""
    cw = _CellWeights.of(mesh, bed)
    pts, w, lam = cell_quadrature(mesh, order)
    hq = thickness_at_cells(mesh, thickness, pts, lam)  # (m, nq)
    K, P, G, G2, F, hw = _cell_integrals(law, w, hq, lam, cw)
    fac = mesh_facets(mesh)
    ew = _EdgeWeights.of(mesh, fac, bed)
    fp, fw, flam = facet_quadrature(mesh, fac, order)
    hf = thickness_at_facets(mesh, thickness, fac, fp, flam)
    Ke, Pe = _facet_integrals(law, fw, hf, flam, ew)
    rim = rim_cells(mesh, thickness)
    if rim.size:
        levels = RIM_LEVELS[mesh.p.shape[0]]
        rp, rw, rlam = cell_quadrature(mesh, order, rim, levels)
        K[rim], P[rim], G[rim], G2[rim], F[rim], hw[rim] = _cell_integrals(law, rw, thickness(rp), rlam, cw.at(rim))
        on_rim = np.zeros(mesh.t.shape[1], bool)
        on_rim[rim] = True
        rf = np.flatnonzero(on_rim[fac.cells[:, 0]] | ((fac.cells[:, 1] >= 0) & on_rim[np.maximum(fac.cells[:, 1], 0)]))
        fp, fw, flam = facet_quadrature(mesh, fac, order, rf, levels)
        Ke[rf], Pe[rf] = _facet_integrals(law, fw, thickness(fp), flam, ew.at(rf))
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
        G2=None if bed is None else G2,
        bed=bed,
    )


@dataclass(frozen=True)
class _CellWeights:
    """Per cell: area factor J (None: 1), normal gravity g_n (None: the law's), load a (m, 2)."""

    J: np.ndarray | None
    g_n: np.ndarray | None
    a: np.ndarray | None

    @classmethod
    def of(cls, mesh: Mesh, bed: FacetGeometry | None) -> _CellWeights:
        if bed is None:
            return cls(None, None, None)
        a = (
            bed.load_gravity
            if bed.load_gravity.shape[1] == 2
            else np.c_[bed.load_gravity, np.zeros(len(bed.load_gravity))]
        )
        return cls(bed.area_factor, bed.normal_gravity, a)

    def at(self, cells: np.ndarray) -> _CellWeights:
        return self if self.J is None else _CellWeights(self.J[cells], self.g_n[cells], self.a[cells])


def _cell_integrals(law: ShallowLaw, w, hq, lam, cw: _CellWeights):
    """(K, P, G, G2, F, int_T h) of the cells from quadrature values hq (m, nq), weights w (m, nq)."""
    hw_proj = np.sum(w * hq, axis=1)
    gn = None if cw.g_n is None else cw.g_n[:, None]
    if cw.J is not None:
        w = w * cw.J[:, None]
    K = np.sum(w * law.shallow_yield_limit(hq, gn), axis=1)
    P = np.sum(w * law.depth_integrated_pressure(hq, gn), axis=1)
    F = np.einsum("mq,qv->mv", w * law.basal_friction_threshold(hq, gn), lam)
    if cw.a is None:
        G = np.einsum("mq,qv->mv", w * law.driving_force(hq), lam)
        return K, P, G, np.zeros_like(G), F, hw_proj
    mass = np.einsum("mq,qv->mv", w * law.density * hq, lam)  # int rho h J phi_i (kg)
    return K, P, mass * cw.a[:, :1], mass * cw.a[:, 1:2], F, hw_proj


EDGE_WEIGHTS_KEPT = 4  # edge weights of the last meshes and beds (the dynamics asks every step)
_EDGE_WEIGHTS: dict = {}


@dataclass(frozen=True)
class _EdgeWeights:
    """Per edge: length factor |dX/ds| on the bed (None: 1) and g_n (mean of its cells; None: the law's)."""

    stretch: np.ndarray | None
    g_n: np.ndarray | None

    @classmethod
    def of(cls, mesh: Mesh, fac: Facets, bed: FacetGeometry | None) -> _EdgeWeights:
        if bed is None:
            return cls(None, None)
        key = (id(mesh), id(fac), id(bed))
        hit = _EDGE_WEIGHTS.get(key)
        if hit is not None and hit[0] is mesh and hit[1] is fac and hit[2] is bed:  # the same objects
            return hit[3]
        weights = cls._of_bed(mesh, fac, bed)
        _EDGE_WEIGHTS[key] = (mesh, fac, bed, weights)  # kept alive with them: an id is not reused meanwhile
        while len(_EDGE_WEIGHTS) > EDGE_WEIGHTS_KEPT:
            del _EDGE_WEIGHTS[next(iter(_EDGE_WEIGHTS))]
        return weights

    @classmethod
    def _of_bed(cls, mesh: Mesh, fac: Facets, bed: FacetGeometry) -> _EdgeWeights:
        c0, c1 = fac.cells[:, 0], fac.cells[:, 1]
        g_n = np.where(
            c1 >= 0, 0.5 * (bed.normal_gravity[c0] + bed.normal_gravity[np.maximum(c1, 0)]), bed.normal_gravity[c0]
        )
        if mesh.p.shape[0] == 1:
            return cls(np.ones(len(c0)), g_n)
        dx = mesh.p[:, fac.nodes[:, 1]] - mesh.p[:, fac.nodes[:, 0]]
        db = bed.heights[fac.nodes[:, 1]] - bed.heights[fac.nodes[:, 0]]
        L2 = np.sum(dx * dx, axis=0)
        return cls(np.sqrt((L2 + db * db) / L2), g_n)

    def at(self, edges: np.ndarray) -> _EdgeWeights:
        return self if self.stretch is None else _EdgeWeights(self.stretch[edges], self.g_n[edges])


def _facet_integrals(law: ShallowLaw, fw, hf, flam, ew: _EdgeWeights):
    gn = None if ew.g_n is None else ew.g_n[:, None]
    if ew.stretch is not None:
        fw = fw * ew.stretch[:, None]
    Ke = np.einsum("fq,qa->fa", fw * law.shallow_yield_limit(hf, gn), flam)
    Pe = np.einsum("fq,qa->fa", fw * law.depth_integrated_pressure(hf, gn), flam)
    return Ke, Pe


def rim_cells(mesh: Mesh, thickness) -> np.ndarray:
    """Indices of the cells where a thickness function is 0 somewhere and positive somewhere (its
    gradient jumps there), from ``cell_thickness_range`` (proved where the function knows its
    range, sampled otherwise). None for mesh values (polynomial on every cell)."""
    if not isinstance(thickness, ThicknessFunction):
        return np.zeros(0, dtype=int)
    lo, hi = cell_thickness_range(mesh, thickness)
    return np.flatnonzero((lo <= 0.0) & (hi > 0.0))


def cell_layer_integrals(mesh: Mesh, h_cells: np.ndarray, law: ShallowLaw, bed: FacetGeometry | None = None):
    """(K, P, G, G2, F) of ``layer_integrals`` for a thickness constant on every cell (P0 values
    h_T, m), in closed form: K_T = kbar(h_T) |T|, P_T = pbar(h_T) |T|, G[T, i] = rho g sin(theta)
    h_T |T| / nv, G2 = 0, F[T, i] = tf(h_T) |T| / nv (what the quadrature gives to round-off,
    without its cost: the time loop of the dynamics calls this on every step). On a bed every
    term carries the facet's J_T and g_n,T, and G[T, i] = rho h_T J_T |T| a_T1 / nv, G2 with a_T2
    (the closed form of ``_cell_integrals``)."""
    h = np.asarray(h_cells, dtype=float)
    area = cell_measures(mesh)
    nv = mesh.t.shape[0]
    if bed is None:
        K = law.shallow_yield_limit(h) * area
        P = law.depth_integrated_pressure(h) * area
        G = np.repeat((law.driving_force(h) * area / nv)[:, None], nv, axis=1)
        F = np.repeat((law.basal_friction_threshold(h) * area / nv)[:, None], nv, axis=1)
        return K, P, G, np.zeros_like(G), F
    cw = _CellWeights.of(mesh, bed)
    w = (area / nv)[:, None] * np.ones((1, nv))  # vertex rule: exact for P0 data
    K, P, G, G2, F, _ = _cell_integrals(law, w, np.repeat(h[:, None], nv, axis=1), np.eye(nv), cw)
    return K, P, G, G2, F


def edge_layer_integrals(mesh: Mesh, fac: Facets, h_cells: np.ndarray, law: ShallowLaw, bed: FacetGeometry):
    """(Ke, Pe) of ``layer_integrals`` on a bed for a thickness constant on every cell (P0 values
    h_T, m), in closed form: on an edge h is the mean of its cells' (``thickness_at_facets`` of
    cell values), constant along it, so Ke[e, a] = kbar(h_e; g_n,e) |e|_bed / ne and Pe[e, a] =
    pbar(h_e; g_n,e) |e|_bed / ne at its ne end points (|e|_bed the length on the bed, g_n,e the
    mean of its cells'; the vertex rule of ``_facet_integrals``, exact for constant data)."""
    h = np.asarray(h_cells, dtype=float)
    c0, c1 = fac.cells[:, 0], fac.cells[:, 1]
    he = np.where(c1 >= 0, 0.5 * (h[c0] + h[np.maximum(c1, 0)]), h[c0])
    ne = fac.nodes.shape[1]
    fw = np.repeat((fac.measure / ne)[:, None], ne, axis=1)
    return _facet_integrals(law, fw, np.repeat(he[:, None], ne, axis=1), np.eye(ne), _EdgeWeights.of(mesh, fac, bed))
