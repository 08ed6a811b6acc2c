"""Walls on a mesh: the nodes and facets that lie on a wall segment (or, in 1D, a wall point)."""

from __future__ import annotations

import math

import numpy as np

from onset.model import Wall

from .geometry import Mesh


def wall_node_lists(mesh: Mesh, walls: tuple[Wall, ...]) -> list[np.ndarray]:
    """The indices of the nodes on each wall (a segment within 1e-9 of the mesh's extent; in 1D
    the node at the wall's position), sorted. The candidates of each wall are the nodes of a k-d
    tree within half its length (plus the tolerance) of its midpoint, tested all at once: the cost
    is linear in the number of walls (testing every node against every wall was quadratic)."""
    if not walls:
        return []
    from scipy.spatial import cKDTree

    P = mesh.p.T
    dim = P.shape[1]
    tol = 1e-9 * max(1.0, float(np.ptp(P)))
    A = np.array([w.start[:dim] for w in walls], dtype=float)
    B = np.array([w.end[:dim] for w in walls], dtype=float) if dim == 2 else A
    radius = 0.5 * np.linalg.norm(B - A, axis=1) + 2 * tol
    near = cKDTree(P).query_ball_point(0.5 * (A + B), radius)
    sizes = np.array([len(x) for x in near])
    K = np.repeat(np.arange(len(walls)), sizes)
    I = np.concatenate([np.asarray(x, dtype=int) for x in near]) if sizes.sum() else np.zeros(0, dtype=int)
    if dim == 2:  # the distance of each candidate to its wall's segment (on_segment, vectorised)
        ab = B[K] - A[K]
        t = np.clip(np.einsum("ij,ij->i", P[I] - A[K], ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        d = P[I] - (A[K] + t[:, None] * ab)
        keep = np.hypot(d[:, 0], d[:, 1]) <= tol
    else:
        keep = np.abs(P[I, 0] - A[K, 0]) <= tol
    K, I = K[keep], I[keep]
    order = np.lexsort((I, K))
    K, I = K[order], I[order]
    return np.split(I, np.searchsorted(K, np.arange(1, len(walls))))


def wall_nodes(mesh: Mesh, walls: tuple[Wall, ...]) -> np.ndarray:
    """Boolean mask of the nodes lying on a wall."""
    mask = np.zeros(mesh.p.shape[1], dtype=bool)
    for nodes in wall_node_lists(mesh, walls):
        mask[nodes] = True
    return mask


def facets_on_node_sets(facet_nodes: np.ndarray, n_nodes: int, node_lists: list[np.ndarray]) -> list[np.ndarray]:
    """For each node set, the sorted indices of the facets (``facet_nodes`` (F, k)) whose nodes
    are all in it: the facets at the sets' nodes (through the node-to-facet incidence) tested at
    once, linear in the sets' sizes, not in sets x facets."""
    F, k = facet_nodes.shape
    W = len(node_lists)
    if W == 0:
        return []
    K = np.repeat(np.arange(W), [len(x) for x in node_lists])
    I = np.concatenate(node_lists).astype(np.int64)
    keys = np.unique(K * n_nodes + I)
    flat = facet_nodes.T.ravel()
    order = np.argsort(flat, kind="stable")
    flat_sorted, facet_of = flat[order], np.tile(np.arange(F), k)[order]
    start, end = np.searchsorted(flat_sorted, I, "left"), np.searchsorted(flat_sorted, I, "right")
    deg = end - start
    offset = np.arange(deg.sum()) - np.repeat(np.cumsum(deg) - deg, deg)
    pair = np.unique(np.repeat(K, deg) * F + facet_of[np.repeat(start, deg) + offset])
    ck, cf = pair // F, pair % F
    ok = np.ones(len(pair), dtype=bool)
    for j in range(k):
        q = ck * n_nodes + facet_nodes[cf, j]
        at = np.minimum(np.searchsorted(keys, q), len(keys) - 1)
        ok &= keys[at] == q
    ck, cf = ck[ok], cf[ok]
    return np.split(cf, np.searchsorted(ck, np.arange(1, W)))


def wall_facet_lists(mesh: Mesh, walls: tuple[Wall, ...]) -> list[np.ndarray]:
    """The indices of the facets on each wall (both end nodes on that wall)."""
    return facets_on_node_sets(mesh.facets.T, mesh.p.shape[1], wall_node_lists(mesh, walls))


def wall_facets(mesh: Mesh, walls: tuple[Wall, ...]) -> np.ndarray:
    """Boolean mask of the facets lying on a wall (both end nodes on the same wall)."""
    mask = np.zeros(mesh.facets.shape[1], dtype=bool)
    for facets in wall_facet_lists(mesh, walls):
        mask[facets] = True
    return mask


def wall_resolved(mesh: Mesh, w: Wall) -> bool:
    """A wall is resolved when mesh facets cover its whole length."""
    return walls_resolved(mesh, (w,))[0]


def walls_resolved(mesh: Mesh, walls: tuple[Wall, ...]) -> list[bool]:
    """``wall_resolved`` of every wall, from one k-d tree and one incidence matrix."""
    if mesh.p.shape[0] == 1:
        return [len(nodes) > 0 for nodes in wall_node_lists(mesh, walls)]
    out = []
    for w, fm in zip(walls, wall_facet_lists(mesh, walls)):
        length = math.dist(w.start, w.end)
        f = mesh.facets[:, fm]
        covered = np.sum(np.linalg.norm(mesh.p[:, f[1]] - mesh.p[:, f[0]], axis=0))
        out.append(bool(abs(covered - length) <= 1e-8 * max(1.0, length)))
    return out


def on_segment(P, a, b, tol):
    ab = b - a
    L2 = float(ab @ ab)
    t = np.clip(((P - a) @ ab) / L2, 0.0, 1.0)
    d = P - (a + t[:, None] * ab)
    return np.hypot(d[:, 0], d[:, 1]) <= tol


def param_on_segment(q, a, b, tol=1e-9):
    ab = b - a
    L2 = float(ab @ ab)
    t = float((q - a) @ ab) / L2
    if -tol <= t <= 1 + tol and np.linalg.norm(q - (a + t * ab)) <= tol * math.sqrt(L2):
        return min(max(t, 0.0), 1.0)
    return None
