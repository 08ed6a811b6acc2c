"""P1 maps on a bed: the facet strain rate and the facet-frame velocity at cell vertices.

On a facet T (``onset.fem.bed.FacetGeometry``: frame Q_T, Q_T^-1) a projected P1 velocity v has
the tangent velocity w = Q_T v in an orthonormal basis of the facet and the surface strain rate

    D_T = sym(Q_T grad v Q_T^-1),   D_ij = sum_ab Q_ia (dv_a/dx_b) Qinv_bj   (1/s)

(a flat facet: no curvature term; tr D = div v). On the plane (Q = I) both are the plane maps of
``onset.fem.p1`` exactly. These are the only places the bed enters a velocity's dissipation: the
norms of D and w are the plane model's. Across an edge (docs/bed.md):

    facet_jumps             the jump of V between the edge's two facets in the unfolded edge frame
    kink_jumps              the same for a continuous projected field (V jumps where facets kink)
    bed_continuous_blocks   a continuous P1 field along the bed: node i's velocity turned into each
                            facet of the node (A_Ti), so that the jumps are O(angle^2), not O(angle)
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from onset.mesh.geometry import Mesh, cell_measures
from onset.model.constitutive import shallow_norm_map

from .bed import FacetGeometry
from .p1 import gradient_matrices, local_vertex_index, n_dofs_per_component

_PAIRS = ((0, 0), (1, 1), (0, 1))  # (i, j) of d11, d22, d12


def facet_strain_components(bed: FacetGeometry, grads: list) -> list:
    """(D11, D22, D12) of the facet strain rate as sparse (n_cells, dim n_dofs) maps of the
    component-major dofs, from the gradient matrices of one component (``p1.gradient_matrices``);
    1D: [d11] = v' (a segment's strain is v' whatever its slope)."""
    if len(grads) == 1:
        return [grads[0].tocsr()]
    Q, Qi = bed.frame, bed.frame_inverse
    g = [G.tocoo() for G in grads]  # d/dx_b of one component: entries (cell, dof, value)
    m, n = grads[0].shape
    rows = np.concatenate([g[b].row for _ in range(2) for b in range(2)])
    cols = np.concatenate([g[b].col + a * n for a in range(2) for b in range(2)])
    out = []
    for i, j in _PAIRS:  # D_ij = sum_ab 0.5 (Q_ia Qinv_bj + Q_ja Qinv_bi) dv_a/dx_b
        vals = [
            0.5 * (Q[g[b].row, i, a] * Qi[g[b].row, b, j] + Q[g[b].row, j, a] * Qi[g[b].row, b, i]) * g[b].data
            for a in range(2)
            for b in range(2)
        ]
        out.append(sp.csr_matrix((np.concatenate(vals), (rows, cols)), shape=(m, 2 * n)))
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


def edge_slopes(mesh: Mesh, bed: FacetGeometry, fac, edges: np.ndarray) -> np.ndarray:
    """beta = db/ds along each edge's unit tangent t = (-n2, n1) (n = fac.normal; -): the bed's
    slope along the edge, the same on both of its facets (b is continuous). 0 in 1D."""
    if mesh.p.shape[0] == 1:
        return np.zeros(len(edges))
    n0, n1 = fac.nodes[edges, 0], fac.nodes[edges, 1]
    dx = mesh.p[:, n1] - mesh.p[:, n0]  # (2, ne)
    t = np.stack([-fac.normal[edges, 1], fac.normal[edges, 0]])
    return (bed.heights[n1] - bed.heights[n0]) * np.sign(np.sum(t * dx, axis=0)) / np.hypot(dx[0], dx[1])


def facet_jumps(
    mesh: Mesh, bed: FacetGeometry, fac, edges: np.ndarray, minus: np.ndarray, plus: np.ndarray, discontinuous=True
) -> list:
    """The jump w = V(plus) - V(minus) of the bed-tangent velocity across ``edges`` at their end
    points, in the unfolded edge frame (docs/bed.md), as sparse maps of the component-major dofs
    (discontinuous: local dofs T * nv + i; continuous: nodal dofs): [w_n, w_t] in 2D, [w_n] in 1D,
    row e * ne + a at end point a of edges[e]. minus, plus: the cells on either side (-1: a side
    that does not move, a wall). With n the edge's unit normal in the mesh (from minus to plus),
    t = (-n2, n1), beta = db/ds along t and s = sqrt(1 + beta^2), a side T contributes

        V_T . nu_T = J_T (n . v_T) / s,    V_T . tau = (t + beta c_T) . v_T / s

    (tau the edge's unit tangent on the bed, nu_T the facet's unit conormal across it: the facet's
    own frame rotated onto the other's about the edge). The plane: w = v(plus) - v(minus) in (n, t)."""
    edges = np.asarray(edges)
    dim, nv = mesh.p.shape[0], mesh.t.shape[0]
    ne = fac.nodes.shape[1]
    ndof = n_dofs_per_component(mesh, discontinuous)
    nrm = fac.normal[edges]  # (nf, dim)
    beta = edge_slopes(mesh, bed, fac, edges)
    s = np.sqrt(1.0 + beta * beta)
    tng = np.stack([-nrm[:, 1], nrm[:, 0]], axis=1) if dim == 2 else None
    rows, cols, vn, vt = [], [], [], []
    for a in range(ne):  # edge end points (1 or 2), not a loop over cells
        r = np.arange(len(edges)) * ne + a
        for cells, sign in ((minus, -1.0), (plus, 1.0)):
            ii = np.flatnonzero(np.asarray(cells) >= 0)
            T = np.asarray(cells)[ii]
            node = fac.nodes[edges[ii], a]
            dof = T * nv + local_vertex_index(mesh, T, node) if discontinuous else node
            J = bed.area_factor[T]
            for k in range(dim):
                rows.append(r[ii])
                cols.append(dof + k * ndof)
                vn.append(sign * J * nrm[ii, k] / s[ii])
                if dim == 2:
                    vt.append(sign * (tng[ii, k] + beta[ii] * bed.grad_b[T, k]) / s[ii])
    shape = (len(edges) * ne, dim * ndof)
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    out = [sp.csr_matrix((np.concatenate(vn), (rows, cols)), shape=shape)]
    if dim == 2:
        out.append(sp.csr_matrix((np.concatenate(vt), (rows, cols)), shape=shape))
    return out


def kink_jumps(mesh: Mesh, bed: FacetGeometry, fac, edges: np.ndarray) -> list:
    """``facet_jumps`` of a continuous projected P1 field across interior ``edges`` (cells[:, 0]
    to cells[:, 1]): maps of the nodal dofs. V = M_T v is not continuous where two facets meet at
    a kink: with the same v at an end point the jump is

        w_n = (J_L - J_K) (n . v) / s,    w_t = beta (c_L - c_K) . v / s

    (K = cells[:, 0], L = cells[:, 1]); zero where the two facets are coplanar."""
    edges = np.asarray(edges)
    return facet_jumps(mesh, bed, fac, edges, fac.cells[edges, 0], fac.cells[edges, 1], discontinuous=False)


def node_gradients(mesh: Mesh, bed: FacetGeometry) -> np.ndarray:
    """c_i: the mean of the bed gradients of the facets around each node, weighted by their
    projected areas (n_nodes, dim): the node's tangent plane x3 = b_i + c_i . (x - x_i)."""
    nv, m = mesh.t.shape
    area = np.abs(cell_measures(mesh))
    w = np.bincount(mesh.t.ravel(), weights=np.tile(area, nv), minlength=mesh.p.shape[1])
    c = [
        np.bincount(mesh.t.ravel(), weights=np.tile(area * bed.grad_b[:, k], nv), minlength=len(w))
        for k in range(bed.grad_b.shape[1])
    ]
    return np.stack(c, axis=1) / np.maximum(w, 1e-300)[:, None]


def _lift(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(M = [I; c^T] (k, dim + 1, dim), unit normal (-c, 1) / J (k, dim + 1)) for gradients c (k, dim)."""
    k, dim = c.shape
    M = np.concatenate([np.broadcast_to(np.eye(dim), (k, dim, dim)), c[:, None, :]], axis=1)
    nrm = np.concatenate([-c, np.ones((k, 1))], axis=1)
    return M, nrm / np.linalg.norm(nrm, axis=1)[:, None]


def _rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotations (k, d, d), d = 2 or 3, that take unit vectors a to unit vectors b about
    their common perpendicular (the least rotation; a . b > 0 on a bed below max_slope)."""
    cos = np.sum(a * b, axis=1)
    if a.shape[1] == 2:
        sin = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        return np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], axis=1)
    k = np.cross(a, b)
    K = np.zeros((len(a), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K = K - np.transpose(K, (0, 2, 1))
    return np.eye(3) + K + (K @ K) / (1.0 + cos)[:, None, None]


def bed_continuous_blocks(mesh: Mesh, bed: FacetGeometry) -> np.ndarray:
    """A continuous P1 field along the bed: node i's projected velocity v_i lifts to the node's
    tangent plane (V_i = M_i v_i, c_i from ``node_gradients``), is turned into each facet T of
    the node by the least rotation R_Ti of the node's normal onto the facet's, and read there as
    the facet's projected vertex velocity

        v_Ti = A_Ti v_i,   A_Ti = (M_T^T M_T)^-1 M_T^T R_Ti M_i      (|Q_T v_Ti| = |V_i|)

    Returns A (m nv, dim, dim) in local dof order T * nv + i. On a plane (c_i = c_T) A = I; on a
    curved bed the facets' fields meet across an edge up to O(angle^2) (1D: exactly, J_T v_Ti =
    J_i v_i is the speed along the bed)."""
    nv, m = mesh.t.shape
    cells = np.repeat(np.arange(m), nv)
    Mi, ni = _lift(node_gradients(mesh, bed)[mesh.t.T.ravel()])
    MT, nT = _lift(bed.grad_b[cells])
    A = np.transpose(MT, (0, 2, 1)) @ (_rotations(ni, nT) @ Mi)  # M_T^T R M_i
    c = bed.grad_b[cells]
    cc = c[:, :, None] * c[:, None, :] / (1.0 + np.sum(c * c, axis=1))[:, None, None]
    return A - cc @ A  # (M_T^T M_T)^-1 = (I + c c^T)^-1 = I - c c^T / J^2


def local_block_map(mesh: Mesh, blocks: np.ndarray) -> sp.csr_matrix:
    """The sparse (dim n_local, dim n_nodes) map v_Ti = blocks[T * nv + i] v_i of nodal to local
    dofs (component-major), e.g. of ``bed_continuous_blocks``."""
    nv, m = mesh.t.shape
    dim, n = mesh.p.shape
    nodes = mesh.t.T.ravel()
    pairs = [(a, b) for a in range(dim) for b in range(dim)]
    rows = np.concatenate([np.arange(m * nv) + a * m * nv for a, _ in pairs])
    cols = np.concatenate([nodes + b * n for _, b in pairs])
    vals = np.concatenate([blocks[:, a, b] for a, b in pairs])
    return sp.csr_matrix((vals, (rows, cols)), shape=(dim * m * nv, dim * n))
