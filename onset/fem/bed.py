"""The bed on a mesh: every cell a flat facet with its own slope, gravity split and area factor.

The mesh lives in the reference plane (coordinates x1, x2; gravity there g (sin theta, 0,
-cos theta), theta the reference plane's angle). The bed is x3 = b(x), piecewise linear on the
mesh (its nodal values), so on a cell T its gradient c = grad b is constant, and (docs/bed.md):

    tangent map      M = [I; c^T]                 a projected velocity v lifts to V = M v = (v, c . v)
    area factor      J = sqrt(1 + |c|^2)          |facet| = J |T|
    facet frame      Q = (M^T M)^(1/2) = I + (J - 1) c c^T / |c|^2
                                                  w = Q v: V's components in an orthonormal basis of
                                                  the facet (|V| = |Q v|; Q = I on the plane)
    strain rate      D = sym(Q grad v Q^-1)       the facet's (surface) strain rate of V; tr D = div v
    normal gravity   g_n = g (cos theta + c1 sin theta) / J      (m/s2, > 0 into the bed)
    load             g . V = a . v,  a = g (sin theta - c1 cos theta, -c2 cos theta)   (m/s2)

b = 0 gives J = 1, Q = I, g_n = g cos theta and a = (g sin theta, 0): the plane model exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from onset.mesh.geometry import Mesh
from onset.model.bed import bed_heights
from onset.model.errors import ProblemError

from .p1 import barycentric_gradients


@dataclass(frozen=True)
class FacetGeometry:
    """Per cell (m cells, dim = 1 or 2): the facet quantities of the module docstring."""

    grad_b: np.ndarray  # (m, dim) bed gradient c (-)
    area_factor: np.ndarray  # (m,) J (-)
    frame: np.ndarray  # (m, dim, dim) Q (-)
    frame_inverse: np.ndarray  # (m, dim, dim) Q^-1 (-)
    normal_gravity: np.ndarray  # (m,) g_n (m/s2)
    load_gravity: np.ndarray  # (m, dim) a with g . V = a . v (m/s2)
    heights: np.ndarray  # (n_nodes,) b at the nodes (m)

    @property
    def is_plane(self) -> bool:
        """True when every facet has the same gradient (one plane: the plane model's shortcuts apply)."""
        c = self.grad_b
        return bool(np.all(c == c[:1])) if len(c) else True

    def slope_degrees(self) -> np.ndarray:
        """Each facet's inclination to the reference plane, arctan |grad b| (deg)."""
        return np.degrees(np.arctan(np.linalg.norm(self.grad_b, axis=1)))


def facet_geometry(mesh: Mesh, heights: np.ndarray, angle_radians: float, gravity: float) -> FacetGeometry:
    """The facets of the bed with nodal heights ``heights`` (m) over a reference plane of angle
    ``angle_radians`` under gravity ``gravity`` (m/s2) (module docstring)."""
    b = np.asarray(heights, dtype=float)
    grads = barycentric_gradients(mesh)  # (m, nv, dim)
    c = np.einsum("mvd,vm->md", grads, b[mesh.t])
    c2 = np.sum(c * c, axis=1)
    J = np.sqrt(1.0 + c2)
    dim = c.shape[1]
    eye = np.broadcast_to(np.eye(dim), (len(c), dim, dim))
    with np.errstate(invalid="ignore", divide="ignore"):
        cc = np.where(c2[:, None, None] > 0, np.einsum("mi,mj->mij", c, c) / c2[:, None, None], 0.0)
    Q = eye + (J - 1.0)[:, None, None] * cc
    Qi = eye + (1.0 / J - 1.0)[:, None, None] * cc
    st, ct = math.sin(angle_radians), math.cos(angle_radians)
    g_n = gravity * (ct + c[:, 0] * st) / J
    a = -gravity * ct * c
    a[:, 0] += gravity * st
    return FacetGeometry(
        grad_b=c, area_factor=J, frame=Q, frame_inverse=Qi, normal_gravity=g_n, load_gravity=a, heights=b
    )


def plane_facets(mesh: Mesh, angle_radians: float, gravity: float) -> FacetGeometry:
    """The plane bed (b = 0) on a mesh: the plane model's facets."""
    return facet_geometry(mesh, np.zeros(mesh.p.shape[1]), angle_radians, gravity)


def problem_facets(problem, mesh: Mesh) -> FacetGeometry | None:
    """The facets of a problem's ``[bed]`` on a mesh (None without a bed: the plane). A facet
    steeper than ``bed.max_slope`` is refused (a cliff is outside the shallow model)."""
    bed = problem.bed
    if bed is None:
        return None
    x = mesh.p[0]
    y = mesh.p[1] if mesh.p.shape[0] > 1 else None
    b = bed_heights(bed, x, y, resolve=problem.resolve, site=problem.site)
    facets = facet_geometry(mesh, b, problem.slope.angle_radians, problem.slope.gravity)
    slope = facets.slope_degrees()
    if len(slope) and slope.max() > bed.max_slope:
        k = int(np.argmax(slope))
        centre = mesh.p[:, mesh.t[:, k]].mean(axis=1)
        where = ", ".join(f"{c:.6g}" for c in centre)
        if problem.site is not None and len(centre) == 2:  # on a site: the place on the map too
            e, n = problem.site.to_map(centre)
            where += f") m, (E, N) = ({e:.2f}, {n:.2f}"
        raise ProblemError(
            f"bed.max_slope: the bed is {slope[k]:.1f} deg steep at ({where}) m, steeper than "
            f"max_slope = {bed.max_slope:g} deg (a cliff; raise max_slope or smooth the bed)"
        )
    return facets
