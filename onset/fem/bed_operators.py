"""P1 maps on a bed: the facet strain rate and the facet-frame velocity at cell vertices.

On a facet T (``onset.fem.bed.FacetGeometry``: frame Q_T, Q_T^-1) a projected P1 velocity v has
the tangent velocity w = Q_T v in an orthonormal basis of the facet and the surface strain rate

    D_T = sym(Q_T grad v Q_T^-1),   D_ij = sum_ab Q_ia (dv_a/dx_b) Qinv_bj   (1/s)

(a flat facet: no curvature term; tr D = div v). On the plane (Q = I) both are the plane maps of
``onset.fem.p1`` exactly. These are the only places the bed enters a velocity's dissipation: the
norms of D and w are the plane model's.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from onset.mesh.geometry import Mesh
from onset.model.constitutive import shallow_norm_map

from .bed import FacetGeometry
from .p1 import gradient_matrices, n_dofs_per_component

_PAIRS = ((0, 0), (1, 1), (0, 1))  # (i, j) of d11, d22, d12


def facet_strain_components(bed: FacetGeometry, grads: list) -> list:
    """(D11, D22, D12) of the facet strain rate as sparse (n_cells, dim n_dofs) maps of the
    component-major dofs, from the gradient matrices of one component (``p1.gradient_matrices``);
    1D: [d11] = v' (a segment's strain is v' whatever its slope)."""
    if len(grads) == 1:
        return [grads[0].tocsr()]
    Q, Qi = bed.frame, bed.frame_inverse
    m, n = grads[0].shape
    Z = sp.csr_matrix((m, n))
    G = {(a, b): sp.hstack([grads[b] if k == a else Z for k in range(2)]).tocsr() for a in range(2) for b in range(2)}
    out = []
    for i, j in _PAIRS:
        acc = sp.csr_matrix((m, 2 * n))
        for (a, b), Gab in G.items():
            c = 0.5 * (Q[:, i, a] * Qi[:, b, j] + Q[:, j, a] * Qi[:, b, i])
            if np.any(c):
                acc = acc + sp.diags(c) @ Gab
        out.append(acc.tocsr())
    return out


def facet_strain_blocks(
    mesh: Mesh, bed: FacetGeometry, discontinuous: bool = False, norm_map: np.ndarray | None = None
) -> list:
    """Rows of E (D11, D22, D12) per facet (|.| of them is ||D||_s for the shallow norm map), as
    ``p1.strain_blocks`` gives them on the plane."""
    comps = facet_strain_components(bed, gradient_matrices(mesh, discontinuous))
    if len(comps) == 1:
        return comps
    E = shallow_norm_map() if norm_map is None else np.asarray(norm_map, dtype=float)
    return [(E[r, 0] * comps[0] + E[r, 1] * comps[1] + E[r, 2] * comps[2]).tocsr() for r in range(E.shape[0])]


def facet_vertex_velocity(
    mesh: Mesh, bed: FacetGeometry, cells: np.ndarray, vertices: np.ndarray, discontinuous: bool = False
) -> list:
    """w = Q_T v at vertex i of cell T, for the pairs (cells[k], vertices[k]): ``dim`` sparse
    (n_pairs, dim n_dofs) maps (component k of w), |w| = |V| the bed-tangent speed there."""
    cells, vertices = np.asarray(cells), np.asarray(vertices)
    dim = mesh.p.shape[0]
    n = n_dofs_per_component(mesh, discontinuous)
    dof = cells * mesh.t.shape[0] + vertices if discontinuous else mesh.t[vertices, cells]
    rows = np.arange(len(cells))
    if dim == 1:
        return [sp.csr_matrix((bed.area_factor[cells], (rows, dof)), shape=(len(cells), n))]
    Q = bed.frame[cells]
    out = []
    for k in range(dim):
        r = np.concatenate([rows] * dim)
        c = np.concatenate([dof + a * n for a in range(dim)])
        v = np.concatenate([Q[:, k, a] for a in range(dim)])
        out.append(sp.csr_matrix((v, (r, c)), shape=(len(cells), dim * n)))
    return out
