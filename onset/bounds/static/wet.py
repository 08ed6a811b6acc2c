"""The thickness as the pressure-weighted element sees it: where the layer is, a quadratic model of
h on each cell, and the model's errors (docs/static_bound.md, section 4).

On every cell T, with W_T = {x in T : h(x) > 0} its wet part:

    h(x) = q(x) + r(x),  grad h(x) = grad q(x) + e(x)      on W_T,
    r in [r_min, r_max],  |e| <= eps,  h <= h_up (affine, vertex values h_up_i),  h <= h_max,

q a quadratic polynomial (Bernstein coefficients ``q_net``; ``q_grad`` the vertex values of its
affine gradient). Mesh values are exact: P1 node values are linear (q = h, r = e = 0), P0 cell
values constant. A thickness function is fitted by least squares on the wet points of a
barycentric lattice of every cell (exact when h is a quadratic on W_T, as for a dome), and the
errors are sampled on that lattice, with grad h by finite differences of the function (one-sided
next to a dry point): sampled, not proved. A dome (h = max(q, 0), q a quadratic) gets its exact
model instead: q itself, r = e = 0, and proved h_max and h_up (``_positive_part_model``). Whether a
facet carries traction rows comes from the proved range of h on it where the thickness has one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from onset.fem.quadrature import barycentric_coordinates
from onset.fem.thickness import local_vertex_thickness, mesh_values
from onset.mesh import Mesh, cell_vertices, mesh_facets
from onset.mesh.geometry import cell_measures
from onset.model import MeshThickness
from onset.model.enclosure import quadratic_control_net

from . import bernstein
from .enclosure import points_in_cells

LATTICE_ORDER = {2: 16, 3: 8}  # samples per cell: 17 on an interval, 45 on a triangle
FD_STEP = 1e-6  # finite-difference step, relative to the cell size


@dataclass(frozen=True)
class WetModel:
    wet: np.ndarray  # (m,) h > 0 somewhere on the cell
    hv: np.ndarray  # (m, nv) h at the vertices, as seen from the cell
    q_net: np.ndarray  # (m, nq) Bernstein coefficients of the quadratic model q (m)
    q_grad: np.ndarray  # (m, nv, dim) grad q at the vertices
    r_lo: np.ndarray  # (m,) min of h - q on the wet part (<= 0)
    r_hi: np.ndarray  # (m,) max of h - q on the wet part (>= 0)
    grad_error: np.ndarray  # (m,) max |grad h - grad q| on the wet part
    h_max: np.ndarray  # (m,) max of h on the cell (m)
    h_up: np.ndarray  # (m, nv) vertex values of an affine upper bound of h on the wet part (m)


def lattice(nv: int, n: int) -> np.ndarray:
    """Barycentric points (ns, nv) i / n of a cell (vertices and edges included)."""
    if nv == 2:
        t = np.arange(n + 1) / n
        return np.stack([1 - t, t], axis=1)
    pts = [(i / n, j / n, (n - i - j) / n) for i in range(n + 1) for j in range(n + 1 - i)]
    return np.array(pts)


def lattice_neighbours(nv: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (a, b) of neighbouring points of ``lattice(nv, n)`` (one step i / n apart)."""
    if nv == 2:
        return np.arange(n), np.arange(1, n + 1)
    index = {(i, j): k for k, (i, j) in enumerate((i, j) for i in range(n + 1) for j in range(n + 1 - i))}
    pairs = [
        (k, index[(i + di, j + dj)])
        for (i, j), k in index.items()
        for di, dj in ((1, 0), (0, 1), (1, -1))
        if (i + di, j + dj) in index
    ]
    a, b = zip(*pairs)
    return np.array(a), np.array(b)


# a thickness function must be continuous for S = pbar(h) Q: two neighbouring lattice samples may
# differ by at most JUMP_SLACK x their distance x the larger of their sampled gradients
JUMP_SLACK = 2.0
STENCIL_ON_JUMP = 1e3


def jumps(pts: np.ndarray, h: np.ndarray, dh: np.ndarray, nv: int, n: int) -> np.ndarray:
    """(m,) cells where the samples of h are not those of a continuous function with the sampled
    gradients: |h_a - h_b| > JUMP_SLACK |x_a - x_b| max(|grad h_a|, |grad h_b|) for two neighbouring
    lattice points (a jump of h inside the cell, e.g. an expression with ``where``). There
    S = pbar(h) Q would jump with h, a traction that nothing balances: such cells get S = 0."""
    a, b = lattice_neighbours(nv, n)
    dist = np.linalg.norm(pts[:, a] - pts[:, b], axis=2)
    tol = 1e-9 * max(float(np.abs(h).max(initial=0.0)), 1e-300)
    g = np.linalg.norm(dh, axis=2)  # (m, ns)
    # a finite-difference stencil that itself straddles the jump has a gradient of the jump over the
    # step: one that would change h across the cell by more than STENCIL_ON_JUMP times its largest
    # value is not trusted (only more cells are flagged): a sample next to the jump hides it otherwise
    diameter = np.linalg.norm(pts.max(axis=1) - pts.min(axis=1), axis=1)  # (m,)
    scale = np.maximum(np.abs(h).max(axis=1), 1e-300)
    g = np.where(g * diameter[:, None] > STENCIL_ON_JUMP * scale[:, None], 0.0, g)
    slope = np.maximum(g[:, a], g[:, b])
    return np.any(np.abs(h[:, a] - h[:, b]) > JUMP_SLACK * dist * slope + tol, axis=1)


def model_gradient(q_net: np.ndarray, grads: np.ndarray) -> np.ndarray:
    """Vertex values (m, nv, dim) of grad q for quadratic Bernstein coefficients q_net."""
    be, al, kk = bernstein.derivative_table(grads.shape[1], 2)
    g = np.zeros(grads.shape)
    np.add.at(g, (slice(None), be), 2.0 * q_net[:, al, None] * grads[:, kk, :])
    return g


def wet_model(mesh: Mesh, thickness, grads: np.ndarray) -> WetModel:
    """The model of h on every cell (see the module docstring)."""
    if isinstance(thickness, MeshThickness):
        hv = local_vertex_thickness(mesh, thickness)
        q_net = bernstein.elevate(hv, hv.shape[1], 1, 1)
        z = np.zeros(len(hv))
        h_max = hv.max(axis=1)
        return WetModel(h_max > 0, hv, q_net, model_gradient(q_net, grads), z, z, z, h_max, hv)
    if thickness.positive_part_of is not None and thickness.remainder_range is not None:
        return _positive_part_model(mesh, thickness, grads)
    return _function_model(mesh, thickness, grads)


def _positive_part_model(mesh: Mesh, thickness, grads: np.ndarray) -> WetModel:
    """The exact model of h = max(q, 0), q a quadratic (a dome): q itself on every cell (r = e = 0
    on the wet part, where h = q), h_max and the wet cells from the proved range of h, and
    h_up = h_I + max(h - h_I) from the proved range of h - h_I (``onset.model.enclosure``)."""
    verts = cell_vertices(mesh)
    hv = local_vertex_thickness(mesh, thickness)
    q_net = quadratic_control_net(*thickness.positive_part_of(verts))
    _, h_max = thickness.cell_range(verts)
    _, e_hi = thickness.remainder_range(verts, hv)
    z = np.zeros(len(hv))
    h_up = hv + np.maximum(e_hi, 0.0)[:, None]
    return WetModel(h_max > 0, hv, q_net, model_gradient(q_net, grads), z, z, z, h_max, h_up)


def _function_model(mesh: Mesh, thickness, grads: np.ndarray) -> WetModel:
    m, nv, _ = grads.shape
    bary = lattice(nv, LATTICE_ORDER[nv])
    pts = points_in_cells(mesh, bary)  # (m, ns, dim)
    h = thickness(pts)
    wet_pt = h > 0
    hv = local_vertex_thickness(mesh, thickness)
    q_net = _fit(bary, h, wet_pt)
    thin = _poorly_sampled(bary, wet_pt)
    if thin.any():  # a wet corner or sliver: fit on the wet samples of the cells around it too
        q_net[thin] = _patch_fit(mesh, bary, pts, h, wet_pt, np.flatnonzero(thin))
    q_grad = model_gradient(q_net, grads)
    r = np.where(wet_pt, h - q_net @ bernstein.basis(nv, 2, bary).T, 0.0)
    size = cell_measures(mesh) ** (1.0 / mesh.p.shape[0])
    dh = finite_difference_gradient(thickness, pts, h, size)
    e = np.linalg.norm(dh - np.einsum("sv,mvd->msd", bary, q_grad), axis=2)
    up = np.where(wet_pt, h - hv @ bary.T, -np.inf).max(axis=1)
    grad_error = np.where(wet_pt, e, 0.0).max(axis=1)
    jump = jumps(pts, h, dh, nv, LATTICE_ORDER[nv])
    if thickness.discontinuous:  # values per cell of a data mesh: h may jump wherever it varies
        jump |= h.max(axis=1) > h.min(axis=1)
    grad_error[jump] = np.inf  # unresolved: S = 0 there
    return WetModel(
        wet=wet_pt.any(axis=1),
        hv=hv,
        q_net=q_net,
        q_grad=q_grad,
        r_lo=np.minimum(r.min(axis=1), 0.0),
        r_hi=np.maximum(r.max(axis=1), 0.0),
        grad_error=grad_error,
        h_max=h.max(axis=1),
        h_up=hv + np.where(np.isfinite(up), up, 0.0)[:, None],
    )


def _fit(bary: np.ndarray, h: np.ndarray, wet: np.ndarray) -> np.ndarray:
    """Least-squares quadratic (Bernstein coefficients) through the wet samples of every cell."""
    B = bernstein.basis(bary.shape[1], 2, bary)  # (ns, nq)
    w = wet.astype(float)
    A = np.einsum("ms,sa,sb->mab", w, B, B)
    b = np.einsum("ms,sa,ms->ma", w, B, h)
    ridge = 1e-12 * np.maximum(np.trace(A, axis1=1, axis2=2), 1e-300)
    A = A + ridge[:, None, None] * np.eye(B.shape[1])
    return np.linalg.solve(A, b[..., None])[..., 0]


def _poorly_sampled(bary: np.ndarray, wet: np.ndarray) -> np.ndarray:
    """Wet cells whose wet samples do not determine a quadratic well (fewer than twice its
    coefficients, or an ill-conditioned normal matrix)."""
    B = bernstein.basis(bary.shape[1], 2, bary)
    count = wet.sum(axis=1)
    A = np.einsum("ms,sa,sb->mab", wet.astype(float), B, B)
    with np.errstate(all="ignore"):
        cond = np.linalg.cond(A[count > 0])
    bad = np.zeros(len(wet), dtype=bool)
    bad[count > 0] = ~(cond < 1e8)
    return (count > 0) & ((count < 2 * B.shape[1]) | bad)


def _patch_fit(mesh: Mesh, bary, pts, h, wet, cells: np.ndarray) -> np.ndarray:
    """Least-squares quadratic on each of ``cells`` (in its own barycentric coordinates) through the
    wet samples of every cell that shares a vertex with it."""
    m, nv = mesh.t.shape[1], mesh.t.shape[0]
    inc = sp.csr_matrix(
        (np.ones(mesh.t.size), (np.repeat(np.arange(m), nv), mesh.t.T.ravel())), shape=(m, mesh.p.shape[1])
    )
    pairs = (inc[cells] @ inc.T).tocoo()  # (local index of the cell, neighbour)
    T, N = cells[pairs.row], pairs.col
    ns = bary.shape[0]
    verts = cell_vertices(mesh)
    lam = barycentric_coordinates(np.repeat(verts[T], ns, axis=0), pts[N].reshape(-1, pts.shape[2]))
    B = bernstein.basis(nv, 2, lam).reshape(len(T), ns, -1)  # (pairs, ns, nq)
    w = wet[N].astype(float)
    A = np.zeros((len(cells), B.shape[2], B.shape[2]))
    b = np.zeros((len(cells), B.shape[2]))
    np.add.at(A, pairs.row, np.einsum("ps,psa,psb->pab", w, B, B))
    np.add.at(b, pairs.row, np.einsum("ps,psa,ps->pa", w, B, h[N]))
    ridge = 1e-12 * np.maximum(np.trace(A, axis1=1, axis2=2), 1e-300)
    return np.linalg.solve(A + ridge[:, None, None] * np.eye(B.shape[2]), b[..., None])[..., 0]


def finite_difference_gradient(thickness, pts: np.ndarray, h: np.ndarray, size: np.ndarray) -> np.ndarray:
    """grad h at the points (m, ns, dim): central differences of the thickness formula, one-sided
    where one side of the stencil is dry."""
    step = FD_STEP * size[:, None]
    out = np.zeros(pts.shape)
    for d in range(pts.shape[2]):
        shift = np.zeros(pts.shape[2])
        shift[d] = 1.0
        hp = _raw(thickness, pts + step[..., None] * shift)
        hm = _raw(thickness, pts - step[..., None] * shift)
        central = (hp - hm) / (2 * step)
        forward, backward = (hp - h) / step, (h - hm) / step
        out[..., d] = np.where((hp > 0) & (hm > 0), central, np.where(hp > 0, forward, backward))
    return out


def _raw(thickness, pts: np.ndarray) -> np.ndarray:
    """The thickness formula itself at points that may lie just outside the domain."""
    x = pts[..., 0]
    y = pts[..., 1] if pts.shape[-1] > 1 else np.zeros_like(x)
    return np.broadcast_to(np.asarray(thickness.func(x, y), dtype=float), x.shape)


def facet_side_weights(mesh: Mesh, thickness, law, normal_gravity=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(keep, w0, w1) per facet for the traction rows of S = pbar(h) Q: a continuous thickness has
    the same pbar on both sides (w = 1 where the facet is wet somewhere, the facet dropped where it
    is dry); P0 data the two cells' pbar, divided by the larger. On a bed (``normal_gravity`` g_n per
    cell) each side's pbar carries its facet's g_n: w_c = g_n,c / max(g_n,0, g_n,1) for a continuous
    thickness."""
    fac = mesh_facets(mesh)
    c0, c1 = fac.cells[:, 0], fac.cells[:, 1]
    g0 = g1 = None
    if normal_gravity is not None:
        g0, g1 = normal_gravity[c0], normal_gravity[np.maximum(c1, 0)]
    if isinstance(thickness, MeshThickness) and mesh_values(mesh, thickness)[0] == "cell":
        vals = np.asarray(mesh_values(mesh, thickness)[1], dtype=float)
        p0 = law.depth_integrated_pressure(vals[c0], g0)
        p1 = np.where(c1 >= 0, law.depth_integrated_pressure(vals[np.maximum(c1, 0)], g1), 0.0)
        top = np.maximum(p0, p1)
        keep = top > 0
        safe = np.where(keep, top, 1.0)
        return keep, p0 / safe, p1 / safe
    if isinstance(thickness, MeshThickness):
        keep = mesh_values(mesh, thickness)[1][fac.nodes].max(axis=1) > 0
    elif thickness.cell_range is not None and mesh.p.shape[0] == 2:  # proved: h > 0 somewhere on the facet
        ends = np.stack([mesh.p[:, fac.nodes[:, k]].T for k in range(2)], axis=1)
        keep = thickness.cell_range(ends)[1] > 0
    else:
        n = LATTICE_ORDER[mesh.t.shape[0]]
        t = np.linspace(0.0, 1.0, n + 1)[None, :, None]
        ends = [mesh.p[:, fac.nodes[:, k]].T[:, None, :] for k in range(fac.nodes.shape[1])]
        pts = ends[0] if len(ends) == 1 else ends[0] * (1 - t) + ends[1] * t
        keep = thickness(pts).max(axis=1) > 0
    one = np.ones(len(keep))
    if normal_gravity is None:
        return keep, one, one
    top = np.where(c1 >= 0, np.maximum(g0, g1), g0)
    return keep, g0 / top, np.where(c1 >= 0, g1 / top, 0.0)
