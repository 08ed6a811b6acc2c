"""Traction rows: S n continuous across interior facets, zero on free boundary facets, nothing on walls.

On a facet the traction S n of a Bernstein field of degree n is a polynomial of degree n along it,
fixed by the n + 1 control points on the facet (``bernstein.facet_lookup``), so matching those
matches it on the whole facet. For the pressure-weighted field S = pbar(h) Q each side carries a
weight w (the facet's pbar, the same on both sides for a continuous thickness, the two cells'
values for P0 data): the rows are w0 (Q n)_0 - w1 (Q n)_1 = 0 at the facet's control points.

On a bed (``edge_frames``) each side's stress is in its own facet frame, and the traction is
matched in the unfolded edge frame: with t_c the common unit edge direction and nu_c the unit
conormal pointing from cell 0 to cell 1, both written in cell c's facet components,

    t_0 . S_0 nu_0 = t_1 . S_1 nu_1,    nu_0 . S_0 nu_0 = nu_1 . S_1 nu_1

(t_c = Q_c t_x / |Q_c t_x|, nu_c = Q_c^-1 n_x / |Q_c^-1 n_x| for the projected edge direction t_x and
normal n_x: the lifted edge is the same segment seen from both facets). On the plane (t, nu the
same on both sides) these are the rows (S_0 - S_1) n = 0 in a rotated basis.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from onset.fem.p1 import local_vertex_index
from onset.mesh import Mesh, mesh_facets, wall_facets

from . import bernstein
from .operators import TENSOR_VECTOR, Layout


def edge_frames(mesh: Mesh, fac, bed) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """(E0, nu0, E1, nu1) per facet: the output maps E_c (n_f, 2, 2) of the rows E_0 S_0 nu_0 =
    E_1 S_1 nu_1, E_0 = I and E_1 = R the unfolding of facet 1's components into facet 0's (an
    orthogonal map of the rows of the module docstring), and the conormal nu_c (n_f, 2) of each side
    in its facet components; None on the plane and in 1D (a point's conormal is the segment's
    direction on both sides: S_0 = S_1)."""
    if bed is None or mesh.p.shape[0] == 1:
        return None
    tx = (mesh.p[:, fac.nodes[:, 1]] - mesh.p[:, fac.nodes[:, 0]]).T
    tx = tx / np.linalg.norm(tx, axis=1, keepdims=True)
    frames = []
    for side in (0, 1):
        c = np.maximum(fac.cells[:, side], 0)
        t = np.einsum("fij,fj->fi", bed.frame[c], tx)
        nu = np.einsum("fij,fj->fi", bed.frame_inverse[c], fac.normal)
        frames.append((t / np.linalg.norm(t, axis=1, keepdims=True), nu / np.linalg.norm(nu, axis=1, keepdims=True)))
    (t0, nu0), (t1, nu1) = frames
    # rows S_0 nu_0 - R S_1 nu_1 = 0 with R = t_0 t_1^T + nu_0 nu_1^T (orthogonal: side 1's traction
    # unfolded into facet 0's components): the rows of the module docstring times the orthogonal
    # [t_0 nu_0], and side 0's rows are the plane's (two stress components each)
    R = np.einsum("fo,fk->fok", t0, t1) + np.einsum("fo,fk->fok", nu0, nu1)
    eye = np.zeros_like(R)
    eye[:, 0, 0] = eye[:, 1, 1] = 1.0
    return eye, nu0, R, nu1


def _side_coefficients(E: np.ndarray, nu: np.ndarray, dim: int):
    """{(row o, comp): coefficient (n_f,)} of (E S nu)_o in the tensor components of S (the entries
    of E that are exactly zero left out: E = I gives the plane's two components per row)."""
    out: dict = {}
    for k, pairs in enumerate(TENSOR_VECTOR[dim]):
        for comp, d in pairs:
            for o in range(E.shape[1]):
                if np.any(E[:, o, k] != 0):
                    out[(o, comp)] = out.get((o, comp), 0.0) + E[:, o, k] * nu[:, d]
    return out


def traction_rows(
    layout: Layout,
    mesh: Mesh,
    walls,
    degree: int,
    keep: np.ndarray | None = None,
    side_weights=None,
    frames=None,
) -> sp.csr_matrix:
    """Rows (S n)_cell0 - (S n)_cell1 (interior facets) and (S n)_cell0 (free boundary facets) at every
    control point of every facet off the walls (and in ``keep``, default all), in z's units.

    side_weights: (w0, w1) per facet (default 1): the rows become w0 (S n)_0 - w1 (S n)_1.
    frames: ``edge_frames`` on a bed (None: the plane, Cartesian components)."""
    fac = mesh_facets(mesh)
    use = ~wall_facets(mesh, walls) if walls else np.ones(len(fac.nodes), dtype=bool)
    if keep is not None:
        use &= keep
    f = np.flatnonzero(use)
    nf, dim, nv = len(f), mesh.p.shape[0], mesh.t.shape[0]
    w0, w1 = (np.ones(len(fac.nodes)), np.ones(len(fac.nodes))) if side_weights is None else side_weights
    c0, c1 = fac.cells[f, 0], fac.cells[f, 1]
    inner = np.flatnonzero(c1 >= 0)
    if frames is None:  # the plane: (S n)_o = sum S_comp n_d, exactly the plane's rows
        coef0 = coef1 = {(o, c): fac.normal[f, d] for o, pairs in enumerate(TENSOR_VECTOR[dim]) for c, d in pairs}
    else:
        coef0 = _side_coefficients(frames[0][f], frames[1][f], dim)
        coef1 = _side_coefficients(frames[2][f], frames[3][f], dim)
    L = bernstein.facet_lookup(nv, degree)
    loc0, loc1 = _local_ends(mesh, fac.nodes[f], c0), _local_ends(mesh, fac.nodes[f[inner]], c1[inner])
    rows, cols, vals = [], [], []
    n_pts = L.shape[2]
    for k in range(n_pts):
        a0, a1 = L[loc0[0], loc0[1], k], L[loc1[0], loc1[1], k]
        for (o, comp), v0 in coef0.items():
            rows.append((k * dim + o) * nf + np.arange(nf))
            cols.append(layout.col(comp, c0, a0))
            vals.append(v0 * w0[f])
        for (o, comp), v1 in coef1.items():
            rows.append((k * dim + o) * nf + inner)
            cols.append(layout.col(comp, c1[inner], a1))
            vals.append(-v1[inner] * w1[f[inner]])
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_pts * dim * nf, layout.n_z)
    )


def _local_ends(mesh: Mesh, nodes: np.ndarray, cells: np.ndarray):
    """Local indices in ``cells`` of a facet's end points (1D: the point, twice)."""
    a = local_vertex_index(mesh, cells, nodes[:, 0])
    b = local_vertex_index(mesh, cells, nodes[:, 1]) if nodes.shape[1] > 1 else np.zeros_like(a)
    return a, b
