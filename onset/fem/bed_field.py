"""The continuous P1 velocity along a bed as fixed maps of a mesh, for the flow's velocity step.

The field is the kinematic bound's (``onset.bounds.kinematic``, p1 on a bed; docs/bed.md): node
i's unknown is its projected velocity v_i, lifted to the node's tangent plane, V_i = M_i v_i
(c_i the area-weighted mean of its facets' gradients, ``node_gradients``), and turned into each
facet T of the node by the least rotation; read there as the facet's projected vertex velocity
v_Ti = A_Ti v_i (``bed_continuous_blocks``). Then

    |V_i| = |W_i v_i|,   W_i = Q_T A_Ti (the same on every facet of the node),   W^T W = I + c_i c_i^T
    strain rate on T     D_T(C v)  (``facet_strain_blocks`` of the local field C v)
    jumps                w = U_r v_i at end point a of interior edge e (node i; ``facet_jumps`` of
                         C v), O(angle^2): Ke |S U_r v_i| <= Ke s_max(S U_r) |V_i|, S = diag(2, 1)

so the step's dissipation is sum_T 2 K_T ||D_T|| + sum_i (F_i + B_i) |V_i| with
B_i = sum_(r at i) Ke[e, a] s_max(S U_r), and its load sum (G, G2) . A v + P div + Pe w_n: the
kinematic bound's, term by term (exact blocking). On a plane given as a bed A = I, W = Q, B = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from onset.mesh import Mesh
from onset.mesh.geometry import Facets, mesh_facets

from .bed import FacetGeometry
from .bed_operators import bed_continuous_blocks, facet_jumps, facet_strain_blocks, local_block_map, node_gradients
from .p1 import divergence_matrix

ROUNDOFF = 1e-13  # a jump coefficient this small (the maps are of order one) is round-off of a zero


@dataclass(frozen=True)
class BedField:
    """The fixed maps of the continuous field along a bed (module docstring)."""

    facets: FacetGeometry
    node_grad: np.ndarray  # (n, dim) c_i
    local: sp.csr_matrix  # C (dim m nv, dim n): v -> the facets' vertex velocities v_Ti, local dof T nv + i
    local_transpose: sp.csr_matrix  # C^T (dim n, dim m nv): the facets' vertex loads -> nodal loads (every step)
    local_blocks: np.ndarray  # (m nv, dim, dim) A_Ti
    vertex_blocks: np.ndarray  # (nv, m, dim, dim) the same by local vertex: A_Ti = vertex_blocks[i, T]
    speed: np.ndarray  # (n, dim, dim) W_i: |V_i| = |W_i v_i|
    strain: list  # facet strain rows of C v (the norm map's rows), (m, dim n) each
    divergence: sp.csr_matrix  # (m, dim n) div of C v per cell (1/s)
    jump_node: np.ndarray  # (r,) node of jump row r (end point a of interior edge e)
    jump_edge: np.ndarray  # (r,) e (``mesh_facets`` order)
    jump_end: np.ndarray  # (r,) a
    jump_bound: np.ndarray  # (r,) s_max(S U_r) (-)
    normal_jump: sp.csr_matrix  # (r, dim n) w_n of C v
    mesh_facets: Facets

    @cached_property
    def local_t(self) -> sp.csr_matrix:
        """C^T (dim n, dim m nv): local dof loads -> nodal loads."""
        return self.local.T.tocsr()


def bed_field(mesh: Mesh, bed: FacetGeometry) -> BedField:
    """The maps of ``BedField`` on a mesh and its bed."""
    nv, m = mesh.t.shape
    dim, n = mesh.p.shape
    A = bed_continuous_blocks(mesh, bed)
    C = local_block_map(mesh, A)
    W = bed.frame[np.arange(A.shape[0]) // nv] @ A
    first = np.zeros(n, dtype=int)
    first[mesh.t.T.ravel()[::-1]] = np.arange(m * nv)[::-1]  # a pair of each node
    fac = mesh_facets(mesh)
    jumps = edge_jump_bounds(mesh, bed, C, fac)
    return BedField(
        facets=bed,
        node_grad=node_gradients(mesh, bed),
        local=C,
        local_transpose=C.T.tocsr(),
        local_blocks=A,
        vertex_blocks=np.ascontiguousarray(A.reshape(m, nv, dim, dim).transpose(1, 0, 2, 3)),
        speed=W[first],
        strain=[(M @ C).tocsr() for M in facet_strain_blocks(mesh, bed, discontinuous=True)],
        divergence=(divergence_matrix(mesh, discontinuous=True) @ C).tocsr(),
        jump_node=jumps.node,
        jump_edge=jumps.edge,
        jump_end=jumps.end,
        jump_bound=jumps.bound,
        normal_jump=jumps.normal_jump,
        mesh_facets=fac,
    )


@dataclass(frozen=True)
class EdgeJumpBounds:
    """The jumps w = U_r v_i of a field C v at the end points of the interior edges (row r: end point
    ``end`` of edge ``edge``, node ``node``) and s_max(S U_r), S = diag(2, 1): their dissipation
    Ke[e, a] |S U_r v_i| <= Ke[e, a] s_max(S U_r) |v_i|."""

    node: np.ndarray  # (r,)
    edge: np.ndarray  # (r,) in ``mesh_facets`` order
    end: np.ndarray  # (r,)
    bound: np.ndarray  # (r,) s_max(S U_r) (-)
    normal_jump: sp.csr_matrix  # (r, dim n) w_n of C v


def edge_jump_bounds(mesh: Mesh, bed: FacetGeometry, C: sp.spmatrix, fac: Facets | None = None) -> EdgeJumpBounds:
    """``EdgeJumpBounds`` of the field C v (C: nodal -> local dofs, e.g. ``local_block_map``) across
    the interior edges, from ``facet_jumps`` (the unfolded edge frame). Entries that are round-off
    (``ROUNDOFF``; the maps are of order one) count as zero: a plane given as a bed has no jump."""
    fac = mesh_facets(mesh) if fac is None else fac
    dim, n = mesh.p.shape
    inner = np.flatnonzero(fac.interior)
    maps = [_drop_roundoff(M @ C) for M in facet_jumps(mesh, bed, fac, inner, fac.cells[inner, 0], fac.cells[inner, 1])]
    ne = fac.nodes.shape[1]
    node = fac.nodes[inner].ravel()  # row r = e * ne + a
    rows = np.arange(len(node))
    U = np.stack(
        [np.stack([np.asarray(M[rows, node + b * n]).ravel() for b in range(dim)], axis=-1) for M in maps], axis=1
    )  # (rows, components of w, dim)
    U[:, 0, :] *= 2.0
    return EdgeJumpBounds(
        node=node,
        edge=np.repeat(inner, ne),
        end=np.tile(np.arange(ne), len(inner)),
        bound=largest_singular_values(U),
        normal_jump=maps[0],
    )


def largest_singular_values(U: np.ndarray) -> np.ndarray:
    """s_max of each (k, r, c) block with c = 1 or 2 (closed form: the larger eigenvalue of U^T U)."""
    G = np.transpose(U, (0, 2, 1)) @ U
    if G.shape[1] == 1:
        return np.sqrt(G[:, 0, 0])
    a, b, d = G[:, 0, 0], G[:, 0, 1], G[:, 1, 1]
    return np.sqrt(0.5 * (a + d) + np.hypot(0.5 * (a - d), b))


def _drop_roundoff(M: sp.spmatrix) -> sp.csr_matrix:
    """M with its round-off entries (|.| <= ROUNDOFF) set to zero."""
    M = sp.csr_matrix(M)
    M.data[np.abs(M.data) <= ROUNDOFF] = 0.0
    M.eliminate_zeros()
    return M
