"""The layer on a bed facet by facet, for the closed-form limits (onset.reports.limits).

Per facet T (a cell of the mesh, or a stretch of a 1D profile): g_n,T = g cos(theta_T) and
|g_t,T| = g sin(theta_T) (m/s2), the area factor J_T, the layer's integrals over the facet

    friction  int_T tf(h) J dx        (N: the basal resistance to a unit speed along the bed)
    coulomb   the same uncapped        (N)
    mass      int_T rho h J dx         (kg)
    drive     int_T rho h a1 dx        (N: the pull along x1 of a unit speed along the bed in x1,
                                        a1 = g (sin theta - c1 cos theta), theta the reference plane's)

and its thickest point h_max,T (m). ``cylindrical``: the bed varies along x1 only (1D, or
grad b . e2 = 0 on every facet), so a rigid speed along the bed in x1 is a mechanism;
``one_plane``: every facet has the same slope: the gradients agree to PLANE_TOLERANCE, or the
nodal heights lie within twice the DEM's storage quantisation delta of their least-squares plane
(a float32 DEM of a plane at 500 m is stored to delta = 3.1e-5 m, so its facets' gradients differ
by up to ~1e-5 on 2 m pixels; ``onset.model.survey.storage_resolution``). A bed that is one plane
only to that precision has no exact rigid translation, so its sliding limit is then the p1
functional j(v) / L(v) of the field along the bed whose every node moves with the mean facet's
fall line d (``translation``): a member of p1's space, hence an upper bound of the factor on the
bed as meshed, equal to the plane's limit up to the facets' differences (O(delta / pixel)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onset.bounds.kinematic import dissipation_parts, p1_operators
from onset.bounds.sheet_bed import bed_pieces, problem_bed_profile
from onset.fem.thickness import cell_thickness_range, sheet_thickness

PLANE_TOLERANCE = 1e-9  # facets whose bed gradients agree to this are one plane
SAMPLES = 20001  # samples of a 1D layer without a mesh (as the plane's limits)


@dataclass(frozen=True)
class FacetTable:
    """The module docstring's per-facet quantities (arrays of one value per facet)."""

    g_n: np.ndarray
    g_t: np.ndarray
    friction: np.ndarray
    coulomb: np.ndarray
    mass: np.ndarray
    drive: np.ndarray
    h_max: np.ndarray
    centre: np.ndarray  # (n, dim) m
    cylindrical: bool
    one_plane: bool
    translation: float | None = None  # j / L of the mean fall line's translation (a near-plane bed)

    def angles(self) -> np.ndarray:
        """theta_T (deg), from g_n = g cos(theta_T)."""
        return np.degrees(np.arctan2(self.g_t, self.g_n))


def facet_table(problem, law, disc=None) -> FacetTable:
    """The facets of a bed problem's layer: from its discretisation (cells on the bed), or for an
    interval domain without one, from its bed profile and h(x1)."""
    if disc is not None:
        return _mesh_table(law, disc, height_tolerance(problem))
    if problem.domain.dim == 1:
        return _profile_table(problem, law)
    raise ValueError("closed_form_limits: a plan-view domain needs its discretisation")


def height_tolerance(problem) -> float:
    """How far (m) nodal heights may lie from their least-squares plane and the bed still count
    as one plane: 2 delta for a DEM (delta its storage quantisation; a fit to values within delta
    of a plane stays within 2 delta of them where the nodes spread evenly), 0 for an expression."""
    bed = problem.bed
    if bed is None or bed.file is None:
        return 0.0
    from onset.model.bed_dem import read_dem

    return 2.0 * read_dem(bed.file, problem.resolve).resolution


def _plane_residual(mesh, heights: np.ndarray) -> float:
    """max |b_i - p(x_i)| (m) over the nodes, p the least-squares plane of the nodal heights."""
    A = np.column_stack([np.ones(mesh.p.shape[1]), mesh.p.T])
    coef = np.linalg.lstsq(A, heights, rcond=None)[0]
    return float(np.max(np.abs(A @ coef - heights), initial=0.0))


def _translation(disc) -> float:
    """j(v) / L(v) of p1's field along the bed with v_i = d at every node (module docstring), d
    the projected direction of the steepest pull on the mean facet: d = (M^T M)^-1 a, the mean c
    and a weighted by the facets' areas."""
    mesh, layer, bed = disc.mesh, disc.layer, disc.layer.bed
    w = layer.area * bed.area_factor
    c = np.average(bed.grad_b, axis=0, weights=w)
    a = np.average(bed.load_gravity, axis=0, weights=w)
    d = np.linalg.solve(np.eye(len(c)) + np.outer(c, c), a)
    ops = p1_operators(mesh, layer, ())
    x = ops.expand.T @ np.repeat(d, mesh.p.shape[1])  # component-major, every node free
    load = float(ops.load @ x)
    return dissipation_parts(ops, x)[0] / load if load > 0 else float("inf")


def _mesh_table(law, disc, tol_h: float = 0.0) -> FacetTable:
    layer, bed = disc.layer, disc.layer.bed
    g_n = bed.normal_gravity
    g_t = np.sqrt(np.maximum(law.gravity**2 - g_n**2, 0.0))
    J = bed.area_factor
    vol = layer.h_mean * layer.area  # int_T h dx (m3, projected)
    c = bed.grad_b
    scale = 1.0 + float(np.max(np.abs(c), initial=0.0))
    cylindrical = c.shape[1] == 1 or float(np.max(np.abs(c[:, 1]), initial=0.0)) <= PLANE_TOLERANCE * scale
    one_plane = bool(np.all(np.abs(c - c.mean(axis=0)) <= PLANE_TOLERANCE * scale))
    if not one_plane and tol_h > 0:
        one_plane = _plane_residual(disc.mesh, bed.heights) <= tol_h
    near = one_plane and not cylindrical and not bed.is_plane
    a1 = bed.load_gravity[:, 0]
    return FacetTable(
        g_n=g_n,
        g_t=g_t,
        friction=layer.F.sum(axis=1),
        coulomb=law.basal_friction * law.density * g_n * J * vol,
        mass=law.density * J * vol,
        drive=law.density * a1 * vol,
        h_max=cell_thickness_range(disc.mesh, disc.thickness)[1],
        centre=disc.mesh.p[:, disc.mesh.t].mean(axis=1).T,
        cylindrical=bool(cylindrical),
        one_plane=one_plane,
        translation=_translation(disc) if near else None,
    )


def _profile_table(problem, law) -> FacetTable:
    profile = problem_bed_profile(problem)
    h = sheet_thickness(problem)
    pieces = bed_pieces(law, profile)
    dom = problem.domain
    n_total = SAMPLES - 1
    rows = []
    gq, wq = np.polynomial.legendre.leggauss(4)
    for p in pieces:
        n = max(2, int(round(n_total * (p.end - p.start) / dom.length)))
        x = np.linspace(p.start, p.end, n + 1)
        half = 0.5 * np.diff(x)[:, None]
        hq = h(0.5 * (x[1:] + x[:-1])[:, None] + half * gq[None, :])
        g_n = p.law.normal_gravity
        vol = float(np.sum(half * hq * wq))  # int h dx (4-point Gauss per sample cell)
        fr = float(np.sum(half * law.basal_friction_threshold(hq, g_n) * wq)) * p.stretch
        hx = np.concatenate([h(x), hq.ravel()])
        rows.append(
            (
                g_n,
                law.gravity * np.sin(abs(p.law.angle_radians)),
                fr,
                law.basal_friction * law.density * g_n * p.stretch * vol,
                law.density * p.stretch * vol,
                p.law.downslope_weight * p.stretch * vol,
                float(hx.max()),
                0.5 * (p.start + p.end),
            )
        )
    cols = [np.array(c, dtype=float) for c in zip(*rows)]
    return FacetTable(*cols[:7], centre=cols[7][:, None], cylindrical=True, one_plane=len(pieces) == 1)
