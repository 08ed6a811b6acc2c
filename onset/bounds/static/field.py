"""The returned static field and its integrals over the cells.

``StressField`` holds the certified field at the cell vertices (what reports draw) and the two
integrals per cell that the gap indicator of the bracket needs,

    integral[T]             = int_T S dx                          (N m in 2D, N in 1D)
    divergence_moment[T, i] = int_T (div S) phi_i dx
                            = int_dT phi_i S n ds - (int_T S) grad phi_i      (N)

(phi_i the P1 basis function of local vertex i). The second is computed by the integration by
parts on the right, with the same facet quadrature from both sides of a facet, so that
sum_T [int_T S : grad v + int_T div S . v] = sum over facets of the traction jumps = 0 holds to the
traction residual for every P1 velocity (tests/test_bracket.py: the gap split adds up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skfem.quadrature import get_quadrature
from skfem.refdom import RefLine

from onset.fem.quadrature import QUADRATURE_ORDER, cell_quadrature
from onset.fem.thickness import thickness_at_cells
from onset.mesh import Mesh
from onset.mesh.geometry import cell_measures

from .operators import TENSOR_VECTOR


@dataclass(frozen=True)
class StressField:
    """The static field of the lower bound (lambda applied to the loads).

    ``total`` S = N' - lambda pbar I and ``membrane`` N' at the cell vertices,
    (n_cells, nv, 3) as (N11, N22, N12) in 2D, (n_cells, 2, 1) as N11 in 1D (N/m);
    ``basal_shear`` tau_b (n_cells, dim) at the middle of the cell (Pa), the shear the base
    exerts on the layer; ``yield_utilisation`` and ``friction_utilisation`` (n_cells,) are
    max LHS / RHS of the cell's cones (1 = at yield), and ``slack`` = 1 - max of the two.
    ``resistance_share`` (n_cells,) is the dual multiplier times the right-hand side of the cell's
    cones (sums to about lambda): where the lower bound is limited. ``weight`` is "none" (S is a
    polynomial of ``degree`` per cell, Bernstein coefficients ``control``) or "pressure"
    (S = pbar(h) Q, Q of ``degree`` with Bernstein coefficients ``multiplier``, dimensionless).
    """

    total: np.ndarray
    membrane: np.ndarray
    basal_shear: np.ndarray
    resistance_share: np.ndarray
    yield_utilisation: np.ndarray
    friction_utilisation: np.ndarray
    slack: np.ndarray
    control: np.ndarray | None = None  # S at the Bernstein control points (n_cells, nc, ncomp)
    divergence: np.ndarray | None = None  # div S at the vertices (n_cells, nv, dim)
    degree: int = 1
    weight: str = "none"
    multiplier: np.ndarray | None = None  # Q at the Bernstein control points (n_cells, nc, ncomp)
    integral: np.ndarray | None = None  # int_T S (n_cells, ncomp)
    divergence_moment: np.ndarray | None = None  # int_T div S phi_i (n_cells, nv, dim)


@dataclass(frozen=True)
class StaticResult:
    factor: float  # certified lower bound (inf when there is no load)
    no_load: bool
    stress: StressField | None
    status: object  # onset.conic.SolveStatus
    n_dofs: int
    raw_factor: float  # lambda as returned by the solver (before certification)
    equality_residual: float  # max |traction residual| / stress scale
    h_range: tuple  # (h_min, h_max) per cell (m)


def local_facet_points(nv: int, order: int = QUADRATURE_ORDER):
    """For every local facet k (opposite vertex k): barycentric points (nq, nv) and weights (nq,)
    summing to 1 (1D: the end point opposite k, weight 1)."""
    if nv == 2:
        return [(np.eye(2)[[1 - k]], np.ones(1)) for k in range(2)]
    X, W = get_quadrature(RefLine, order)
    t = X[0]
    out = []
    for k in range(3):
        lam = np.zeros((len(t), 3))
        lam[:, (k + 1) % 3], lam[:, (k + 2) % 3] = 1 - t, t
        out.append((lam, W / W.sum()))
    return out


def field_integrals(mesh: Mesh, grads: np.ndarray, stress_at, area_factor=None) -> tuple[np.ndarray, np.ndarray]:
    """(int_T S, int_T div S phi_i) for a field given by ``stress_at(bary) -> (m, nq, ncomp)``
    (its values at barycentric points (nq, nv) of every cell, as seen from that cell). On a bed
    (``area_factor`` J per cell, ``grads`` the facets' barycentric gradients) both are over the facet,
    dA = J dx, with the facet's divergence and its edges' lengths and conormals."""
    m, nv, dim = grads.shape
    _, w, lam = cell_quadrature(mesh)
    measure = cell_measures(mesh)
    if area_factor is not None:
        w, measure = w * area_factor[:, None], measure * area_factor
    integral = np.einsum("mq,mqc->mc", w, stress_at(lam))
    gnorm = np.linalg.norm(grads, axis=2)  # (m, nv)
    size = 2.0 * measure[:, None] * gnorm if dim == 2 else np.ones((m, nv))
    moment = np.zeros((m, nv, dim))
    for k, (flam, fw) in enumerate(local_facet_points(nv)):
        normal = -grads[:, k, :] / gnorm[:, k, None]  # outward
        S = stress_at(flam)  # (m, nq, ncomp)
        for o, pairs in enumerate(TENSOR_VECTOR[dim]):
            Sn = sum(S[:, :, comp] * normal[:, d, None] for comp, d in pairs)  # (m, nq)
            moment[:, :, o] += size[:, k, None] * np.einsum("q,mq,qi->mi", fw, Sn, flam)
    for o, pairs in enumerate(TENSOR_VECTOR[dim]):
        for comp, d in pairs:
            moment[:, :, o] -= integral[:, comp, None] * grads[:, :, d]
    return integral, moment


def membrane_at_vertices(total: np.ndarray, pressure: np.ndarray, factor: float) -> np.ndarray:
    """N' = S + lambda pbar I at the vertices (pressure (m, nv))."""
    N = total.copy()
    N[..., 0] += factor * pressure
    if N.shape[-1] == 3:
        N[..., 1] += factor * pressure
    return N


def thickness_at(mesh: Mesh, thickness, bary: np.ndarray) -> np.ndarray:
    """h (m, nq) at barycentric points of every cell, as seen from that cell (P0: the cell value)."""
    pts = np.einsum("qv,dvm->mqd", bary, mesh.p[:, mesh.t])
    return thickness_at_cells(mesh, thickness, pts, bary)
