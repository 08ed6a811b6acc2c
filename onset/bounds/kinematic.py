"""Kinematic (upper-bound) safety factors with P1 velocities (docs/model.md, section 3).

    lambda_c = inf { j_h(v) : v = 0 on walls, L_h(v) = 1 }

discretised with continuous P1 velocities (``p1_operators``: the velocity space of the dynamic
solver) or discontinuous P1 velocities with jump terms on interior and wall facets
(``p1_discontinuous_operators``). Both are one SOCP built from whole-array cones:

    minimise  sum_T t_T + sum_i s_i (+ sum_{e,a} r_{e,a})
    subject to t_T >= 2 K_T ||D_T||_s,  s_i >= F_i |v_i|,
               r_{e,a} >= Ke_{e,a} sqrt(4 (w.n)^2 + (w.t)^2),  L(v) = 1

(each cone scaled by its own weight so that the solver sees the local dissipation, the whole
problem by the total load so that the optimum is lambda itself, and every dof by ``dof_scaling``
so that the solver's unknowns are of order one even where a dry rim's node moves 1e6 times
faster than the rest). The
returned factor is j(v) / L(v) recomputed in double precision from the returned velocity: a
rigorous upper bound whatever the solver's accuracy (``certified``). The dual objective (the
multiplier of L(v) = 1) certifies how close it is to the discrete optimum: the solve is
``converged`` when the relative gap is at most GAP_TOLERANCE. A bound with a larger gap is
still reported, with the gap and a note, never discarded.

``KinematicProgram`` builds the cvxpy problem once; with ``parametric=True`` its weights and load
are cvxpy parameters (DPP), so that layers with the same structure (the same mesh, walls and
sign pattern of the weights; a sweep over the material) are solved without recompiling.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from onset.conic import Candidate, Outcome, SolveStatus, solve_conic
from onset.fem import p1
from onset.fem.bed_field import edge_jump_bounds
from onset.fem.bed_operators import (
    bed_continuous_blocks,
    facet_jumps,
    facet_strain_blocks,
    facet_vertex_velocity,
    local_block_map,
)
from onset.fem.layer import LayerIntegrals
from onset.fem.velocity_step import P1Operators, mesh_operators
from onset.mesh import Mesh, wall_facets, wall_nodes
from onset.model import Wall
from onset.model.constitutive import shallow_norm_map

GAP_TOLERANCE = 1e-5  # relative gap between the recomputed factor and the dual objective: "converged"


@dataclass(frozen=True)
class OnsetMechanism:
    """The minimising velocity (normalised so that L(v) = 1, units m/s per unit power W).

    continuous: ``velocity`` is (n_nodes, dim); discontinuous: (n_cells, nv, dim).
    ``dissipation`` is the plastic dissipation 2 K_T ||D_T||_s per cell (W) of that velocity
    (the basal friction is not in it), ``jump_dissipation`` the dissipation per jump row
    (facet end point, W; empty for p1).
    """

    velocity: np.ndarray
    discontinuous: bool
    dissipation: np.ndarray
    jump_dissipation: np.ndarray
    strain_rate: np.ndarray  # (n_cells, 3) as (d11, d22, d12) or (n_cells, 1) in 1D

    def nodal_velocity(self, mesh: Mesh) -> np.ndarray:
        """Velocity at the nodes (cell values averaged for the discontinuous field)."""
        if not self.discontinuous:
            return self.velocity
        n = mesh.p.shape[1]
        out = np.stack([p1.nodal_sum(mesh, self.velocity[:, :, k]) for k in range(self.velocity.shape[2])], axis=1)
        cnt = p1.nodal_sum(mesh, np.ones(mesh.t.shape[::-1]))
        return out / np.maximum(cnt, 1.0)[:, None] if n else out


@dataclass(frozen=True)
class KinematicResult:
    factor: float  # j(v)/L(v), an upper bound (inf when there is no load)
    no_load: bool
    mechanism: OnsetMechanism | None
    status: SolveStatus | None
    n_dofs: int


@dataclass(frozen=True)
class KinematicOperators:
    """Linear maps from the free dofs x to the cone arguments and the load."""

    strain: list  # sparse (m, ndof) rows of E d
    strain_weight: np.ndarray  # 2 K_T
    friction: list  # sparse (nfr, ndof) per component
    friction_weight: np.ndarray
    jump: list  # sparse (nj, ndof): (2 w.n, w.t) in 2D, (2 w) in 1D
    jump_weight: np.ndarray
    load: np.ndarray  # (ndof,)
    load_gross: np.ndarray  # (ndof,) the same sums with absolute values (to detect L == 0)
    expand: sp.csr_matrix  # (n_full_dofs, ndof) free dofs -> full field (component-major)
    full_shape: tuple


def _component_rows(sel: sp.csr_matrix, ncomp: int) -> list:
    """For each velocity component k, the selection ``sel`` applied to that component's block."""
    return [
        sp.hstack([sel if j == k else sp.csr_matrix(sel.shape) for j in range(ncomp)]).tocsr() for k in range(ncomp)
    ]


def _selection(idx: np.ndarray, n: int) -> sp.csr_matrix:
    return sp.csr_matrix((np.ones(len(idx)), (np.arange(len(idx)), idx)), shape=(len(idx), n))


def p1_operators(
    mesh: Mesh, layer: LayerIntegrals, walls: tuple[Wall, ...], ops: P1Operators | None = None
) -> KinematicOperators:
    """Continuous P1: dofs are the nodal velocities of the non-wall nodes, component-major. The
    strain, divergence and wall nodes are the mesh's shared operators (``ops``, the ones the
    velocity step of the dynamics uses; built here when not given). On a bed (``layer.bed``):
    ``_p1_bed_operators``."""
    if layer.bed is not None:
        return _p1_bed_operators(mesh, layer, walls, ops)
    ops = ops or mesh_operators(mesh, walls)
    dim, n = ops.dim, ops.n_nodes
    free = ~ops.wall
    nfree = int(free.sum())
    expand = sp.block_diag(
        [sp.csr_matrix((np.ones(nfree), (np.flatnonzero(free), np.arange(nfree))), shape=(n, nfree))] * dim,
        format="csr",
    )
    strain = [ops.strain_block(c) @ expand for c in range(ops.n_strain)]
    Fn, Gn = p1.nodal_sum(mesh, layer.F), p1.nodal_sum(mesh, layer.G)  # friction lumped at the nodes
    fric_nodes = np.flatnonzero(free & (Fn > 0))
    friction = [(pick @ expand).tocsr() for pick in _component_rows(_selection(fric_nodes, n), dim)]
    div = ops.divergence
    load = expand.T @ p1.load_vector(Gn, layer.P, div, dim)
    gross = expand.T @ p1.load_vector(np.abs(Gn), layer.P, abs(div), dim)
    return KinematicOperators(
        strain=strain,
        strain_weight=2 * layer.K,
        friction=friction,
        friction_weight=Fn[fric_nodes],
        jump=[],
        jump_weight=np.zeros(0),
        load=load,
        load_gross=gross,
        expand=expand,
        full_shape=(dim, n),
    )


def _free_expand(free: np.ndarray, dim: int) -> sp.csr_matrix:
    """(dim n, dim nfree): the free nodes' dofs -> the full component-major field (0 on walls)."""
    n, nfree = len(free), int(free.sum())
    pick = sp.csr_matrix((np.ones(nfree), (np.flatnonzero(free), np.arange(nfree))), shape=(n, nfree))
    return sp.block_diag([pick] * dim, format="csr")


def _p1_bed_operators(mesh: Mesh, layer: LayerIntegrals, walls: tuple[Wall, ...], ops: P1Operators | None):
    """Continuous P1 along the bed (docs/bed.md): dofs are the projected velocities v_i of the
    non-wall nodes, turned into each facet T of node i as v_Ti = A_Ti v_i
    (``bed_continuous_blocks``; A = I on a plane), C that map (nodal -> local dofs):

        j(v) = sum_T 2 K_T ||D_T(C v)||_s + sum_i (F_i + B_i) |V_i|
        L(v) = sum_(T,i) (G, G2)[T,i] . A_Ti v_i + sum_T P_T div(C v)_T + sum_(e,a) Pe w_n

    D_T the facet strain rate; |V_i| = |W_Ti v_i| (W = Q_T A_Ti) the bed-tangent speed at node i,
    the same on every facet of the node (a rotation keeps lengths), so the friction
    sum_T F[T,i] |V_i| is one nodal cone F_i |V_i| exactly; w the jump of C v across interior edges
    in the unfolded frame (``facet_jumps``; O(angle^2)): its dissipation Ke sqrt(4 w_n^2 + w_t^2)
    is bounded by B_i |V_i| (``bed_jump_weights``), so that the program has the plane's cones."""
    bed = layer.bed
    wall = ops.wall if ops is not None else wall_nodes(mesh, walls)
    dim, n = mesh.p.shape
    expand = _free_expand(~wall, dim)
    A = bed_continuous_blocks(mesh, bed)
    C = local_block_map(mesh, A)
    strain = [(M @ C @ expand).tocsr() for M in facet_strain_blocks(mesh, bed, discontinuous=True)]
    nv = mesh.t.shape[0]
    W = bed.frame[np.arange(A.shape[0]) // nv] @ A  # w = Q_T A_Ti v_i
    bound, w_n = bed_jump_weights(mesh, layer, C)
    friction, fweight = _nodal_friction(mesh, W, p1.nodal_sum(mesh, layer.F) + bound, expand)
    inner = np.flatnonzero(layer.facets.interior)
    pe = layer.Pe[inner][:, : layer.facets.nodes.shape[1]].ravel()
    comps = layer.load_components
    div = p1.divergence_matrix(mesh, discontinuous=True)
    load = expand.T @ (C.T @ (np.concatenate([G.ravel() for G in comps]) + div.T @ layer.P) + w_n.T @ pe)
    gross = abs(C).T @ (np.concatenate([np.abs(G).ravel() for G in comps]) + abs(div).T @ layer.P)
    gross = expand.T @ (gross + abs(w_n).T @ np.abs(pe))
    return KinematicOperators(
        strain=strain,
        strain_weight=2 * layer.K,
        friction=friction,
        friction_weight=fweight,
        jump=[],
        jump_weight=np.zeros(0),
        load=load,
        load_gross=gross,
        expand=expand,
        full_shape=(dim, n),
    )


def bed_jump_weights(mesh: Mesh, layer: LayerIntegrals, C: sp.spmatrix) -> tuple[np.ndarray, sp.csr_matrix]:
    """(B (n_nodes,) in N, the map of w_n): for the field C v (C: nodal -> local dofs), the jump
    w = U_r v_i at end point a of an interior edge (node i; ``onset.fem.bed_field.edge_jump_bounds``)
    dissipates Ke[e,a] sqrt(4 w_n^2 + w_t^2) = Ke[e,a] |S U_r v_i| <= Ke[e,a] s_max(S U_r) |V_i|
    (S = diag(2, 1), |v_i| <= |V_i|): B_i = sum over the end points at node i of Ke s_max(S U_r).
    A plane given as a bed has B = 0."""
    jumps = edge_jump_bounds(mesh, layer.bed, C, layer.facets)
    ke = layer.Ke[jumps.edge, jumps.end]
    return np.bincount(jumps.node, weights=ke * jumps.bound, minlength=mesh.p.shape[1]), jumps.normal_jump


def _nodal_friction(mesh: Mesh, blocks: np.ndarray, weight: np.ndarray, expand: sp.csr_matrix):
    """Nodal cones weight_i |W v_i| with W = blocks[k] of one pair k = T * nv + i of each node
    (every pair of the node gives the same |W v_i|: the bed-tangent speed there): (maps of the dofs
    behind ``expand``, weights), the cones with a positive weight that see a dof."""
    n, dim = mesh.p.shape[1], mesh.p.shape[0]
    node = mesh.t.T.ravel()  # node of local pair k = T * nv + i
    first = np.zeros(n, dtype=int)
    first[node[::-1]] = np.arange(len(node))[::-1]  # a representative pair per node
    B = blocks[first]
    rows = np.arange(n)
    cols = np.concatenate([rows + a * n for a in range(dim)])
    maps = [
        sp.csr_matrix((B[:, k, :].T.ravel(), (np.tile(rows, dim), cols)), shape=(n, dim * n)) @ expand
        for k in range(dim)
    ]
    return _keep_cones(maps, np.asarray(weight, dtype=float))


def _keep_cones(maps: list, weight: np.ndarray):
    """The cone rows with a positive weight that see a dof: (maps, weights)."""
    maps = [M.tocsr() for M in maps]
    keep = np.flatnonzero((weight > 0) & (_row_size(maps) > 0))
    return [M[keep] for M in maps], weight[keep]


def _row_size(maps: list) -> np.ndarray:
    """sum of |entries| of each row over the component maps (0: a row that sees no dof)."""
    return sum(abs(M).sum(axis=1).A1 for M in maps)


def _jump_rows(maps: list, layer: LayerIntegrals, edges: np.ndarray, expand: sp.csr_matrix, weights=None):
    """Jump cones (2 w_n, w_t) (1D: 2 w_n) from the maps [w_n, w_t] of ``facet_jumps`` on
    ``edges`` (composed with ``expand``), weighted by Ke at the end points, and the pressure's
    power sum Pe w_n: (cone maps, weights, (load, gross load)). Rows whose map is zero are left out.
    ``weights``: (Ke, Pe) of the rows (edges, end points) instead of the layer's."""
    ne = layer.facets.nodes.shape[1]
    maps = [(M @ expand).tocsr() for M in maps]
    ke, pe = weights if weights is not None else (layer.Ke[edges], layer.Pe[edges])
    ke, pe = ke[:, :ne].ravel(), pe[:, :ne].ravel()
    keep = np.flatnonzero((ke > 0) & (_row_size(maps) > 0))
    load = maps[0].T @ pe
    gross = abs(maps[0]).T @ np.abs(pe)
    cones = [(2.0 * maps[0][keep]).tocsr()] + [M[keep] for M in maps[1:]]
    return cones, ke[keep], (load, gross)


def _jump_sides(fac, on_wall: np.ndarray):
    """Facets with a jump and the cells on their two sides (-1: the wall, which does not move):
    interior facets off walls (cells0, cells1); every wall facet (cells0, wall); interior wall
    facets also (wall, cells1). Free boundary facets carry nothing."""
    f_in = np.flatnonzero(fac.interior & ~on_wall)
    f_w0 = np.flatnonzero(on_wall)
    f_w1 = np.flatnonzero(fac.interior & on_wall)
    none = -np.ones(len(f_w1), dtype=int)
    minus = np.concatenate([fac.cells[f_in, 0], fac.cells[f_w0, 0], none])
    plus = np.concatenate([fac.cells[f_in, 1], -np.ones(len(f_w0), dtype=int), fac.cells[f_w1, 1]])
    return np.concatenate([f_in, f_w0, f_w1]), minus, plus


def p1_discontinuous_operators(mesh: Mesh, layer: LayerIntegrals, walls: tuple[Wall, ...]) -> KinematicOperators:
    """Discontinuous P1: dofs are the velocities at the vertices of every cell, component-major.

    Jumps w = v(cells[:,1]) - v(cells[:,0]) across interior facets, and w = -v across wall facets
    (the wall does not move; the field may slip along it, paying the jump); free boundary facets
    cost nothing. No dof is removed at walls. On a bed: ``_p1_discontinuous_bed_operators``."""
    if layer.bed is not None:
        return _p1_discontinuous_bed_operators(mesh, layer, walls)
    dim = mesh.p.shape[0]
    nloc = mesh.t.size
    grads = p1.gradient_matrices(mesh, discontinuous=True)
    strain = p1.strain_blocks(mesh, grads=grads)
    fw = layer.F.ravel()  # friction at every cell vertex
    friction = _component_rows(_selection(np.flatnonzero(fw > 0), nloc), dim)
    fac = layer.facets
    on_wall = wall_facets(mesh, walls) if walls else np.zeros(len(fac.nodes), dtype=bool)
    fidx, minus, plus = _jump_sides(fac, on_wall)
    nodes = fac.nodes[fidx]
    ne = nodes.shape[1]
    Jw = p1.facet_jump_matrix(mesh, nodes, minus, plus)
    nrm = np.repeat(fac.normal[fidx], ne, axis=0)  # (nrow, dim)
    jw = layer.Ke[fidx][:, :ne].ravel()
    pe = layer.Pe[fidx][:, :ne].ravel()
    if dim == 1:
        jump = [2.0 * sp.diags(nrm[:, 0]) @ Jw]
    else:
        wn, wt = p1.normal_tangential_jumps(Jw, nrm)
        jump = [(2.0 * wn).tocsr(), wt]
    keep = jw > 0
    jump = [J[keep] for J in jump]
    # load: int f . v + int_T pbar div v + sum_e int_e pbar (w . n)
    div = p1.divergence_matrix(mesh, grads=grads)
    pe_n = [pe * nrm[:, k] for k in range(dim)]
    load = p1.load_vector(layer.G, layer.P, div, dim) + np.concatenate([Jw.T @ pn for pn in pe_n])
    gross = p1.load_vector(np.abs(layer.G), layer.P, abs(div), dim) + np.concatenate(
        [abs(Jw).T @ np.abs(pn) for pn in pe_n]
    )
    return KinematicOperators(
        strain=strain,
        strain_weight=2 * layer.K,
        friction=friction,
        friction_weight=fw[fw > 0],
        jump=jump,
        jump_weight=jw[keep],
        load=load,
        load_gross=gross,
        expand=sp.identity(dim * nloc, format="csr"),
        full_shape=(dim, mesh.t.shape[1], mesh.t.shape[0]),
    )


def _p1_discontinuous_bed_operators(mesh: Mesh, layer: LayerIntegrals, walls: tuple[Wall, ...]) -> KinematicOperators:
    """Discontinuous projected P1 on the facets of ``layer.bed`` (docs/bed.md): the facet strain
    rate per cell, the friction F[T,i] |Q_T v_T,i| at every cell vertex, and the jumps of the
    bed-tangent velocity across interior and wall edges in the unfolded edge frame (``facet_jumps``
    from each side's own facet), with the load of ``_p1_bed_operators``."""
    bed = layer.bed
    dim, (nv, m) = mesh.p.shape[0], mesh.t.shape
    nloc = mesh.t.size
    strain = facet_strain_blocks(mesh, bed, discontinuous=True)
    fw = layer.F.ravel()  # friction at every cell vertex, local dof T * nv + i
    pos = np.flatnonzero(fw > 0)
    friction = facet_vertex_velocity(mesh, bed, pos // nv, pos % nv, discontinuous=True)
    fac = layer.facets
    on_wall = wall_facets(mesh, walls) if walls else np.zeros(len(fac.nodes), dtype=bool)
    fidx, minus, plus = _jump_sides(fac, on_wall)
    expand = sp.identity(dim * nloc, format="csr")
    maps = facet_jumps(mesh, bed, fac, fidx, minus, plus, discontinuous=True)
    jump, jweight, (jload, jgross) = _jump_rows(maps, layer, fidx, expand, wall_face_weights(layer, fidx, minus, plus))
    div = p1.divergence_matrix(mesh, discontinuous=True)
    comps = layer.load_components
    load = np.concatenate([G.ravel() for G in comps]) + div.T @ layer.P + jload
    gross = np.concatenate([np.abs(G).ravel() for G in comps]) + abs(div).T @ layer.P + jgross
    return KinematicOperators(
        strain=strain,
        strain_weight=2 * layer.K,
        friction=friction,
        friction_weight=fw[pos],
        jump=jump,
        jump_weight=jweight,
        load=load,
        load_gross=gross,
        expand=expand,
        full_shape=(dim, m, nv),
    )


def wall_face_weights(layer: LayerIntegrals, edges: np.ndarray, minus: np.ndarray, plus: np.ndarray):
    """(Ke, Pe) of jump rows on a bed: between two moving facets the edge's (g_n the mean of the two
    facets': their traction is continuous, so the mean of the two sides' bounds holds); on a wall's
    face (one side -1) the face's own facet's g_n, since a wall ties no sides. pbar is linear in g_n,
    Pe' = Pe g_T / g_e exactly, and kbar = kappa0 h + mu rho g_n h^2 / 2 at most max(1, g_T / g_e)
    times the edge's, Ke' = Ke max(1, g_T / g_e) (an over-estimate of O(angle) on wall faces only)."""
    ke, pe = layer.Ke[edges].copy(), layer.Pe[edges].copy()
    gn = layer.bed.normal_gravity
    c0, c1 = layer.facets.cells[edges, 0], layer.facets.cells[edges, 1]
    g_edge = np.where(c1 >= 0, 0.5 * (gn[c0] + gn[np.maximum(c1, 0)]), gn[c0])
    side = np.where(np.asarray(plus) < 0, minus, np.where(np.asarray(minus) < 0, plus, -1))
    face = side >= 0
    ratio = (gn[side[face]] / g_edge[face])[:, None]
    ke[face] *= np.maximum(ratio, 1.0)
    pe[face] *= ratio
    return ke, pe


# method name -> operator builder (mesh, layer, walls)
OPERATORS = {"p1": p1_operators, "p1-discontinuous": p1_discontinuous_operators}


def has_load(ops: KinematicOperators) -> bool:
    """False when L vanishes on every admissible field (relative to the gross load)."""
    lnorm = float(np.abs(ops.load).sum())
    return not (lnorm == 0.0 or lnorm <= 1e-11 * float(np.abs(ops.load_gross).sum()))


class KinematicProgram:
    """min j(x) s.t. l . x = 1, compiled once for the cone structure of ``ops``.

    Every cone is scaled by its weight over the total load, so the optimum is lambda itself. With
    ``parametric`` those scaled weights and the load are cvxpy parameters: ``solve(ops2)`` with
    operators of the same structure (same maps, same rows with positive weight; ``fits``) reuses
    the compiled problem (DPP). Without it they are constants (faster to compile once)."""

    def __init__(self, ops: KinematicOperators, parametric: bool = False):
        self.parametric = parametric
        self.ndof = ops.expand.shape[1]
        self.y = cp.Variable(self.ndof)  # scaled dofs: x = D y (``dof_scaling``)
        self.D = sp.diags(dof_scaling(ops))
        self.groups = []  # (rows kept, weight parameter or None) per group of cones
        scale = _load_scale(ops)
        cons, obj = [], []
        for mats, weight in _weighted(ops):
            keep = np.flatnonzero(weight > 0) if mats else np.zeros(0, dtype=int)
            w = cp.Parameter(len(keep), nonneg=True) if parametric and len(keep) else None
            self.groups.append((keep, w))
            if len(keep) == 0:
                continue
            if parametric:
                X = cp.vstack([cp.multiply(w, (M[keep] @ self.D) @ self.y) for M in mats])
            else:
                W = sp.diags(weight[keep] / scale)
                X = cp.vstack([(W @ M[keep] @ self.D) @ self.y for M in mats])
            t = cp.Variable(len(keep))
            cons.append(cp.SOC(t, X, axis=0))
            obj.append(cp.sum(t))
        self.load = cp.Parameter(self.ndof) if parametric else None
        self.eq = (self.load if parametric else self.D @ ops.load / scale) @ self.y == 1.0
        self.problem = cp.Problem(cp.Minimize(sum(obj) if obj else 0.0), cons + [self.eq])
        self.ops = ops
        if parametric:
            self.set_data(ops)

    def fits(self, ops: KinematicOperators) -> bool:
        """Whether ``ops`` has this program's structure (parametric programs only)."""
        if not self.parametric or ops.expand.shape[1] != self.ndof:
            return False
        return all(
            np.array_equal(np.flatnonzero(weight > 0) if mats else np.zeros(0, dtype=int), keep)
            for (mats, weight), (keep, _) in zip(_weighted(ops), self.groups)
        )

    def set_data(self, ops: KinematicOperators) -> None:
        """New weights and load (same structure) for a parametric program."""
        if not self.fits(ops):
            raise ValueError("KinematicProgram.set_data: the operators do not have this program's structure")
        scale = _load_scale(ops)
        for (_, weight), (keep, w) in zip(_weighted(ops), self.groups):
            if w is not None:
                w.value = weight[keep] / scale
        self.load.value = self.D @ ops.load / scale
        self.ops = ops

    @property
    def x(self) -> np.ndarray | None:
        """The free dofs of the solver's answer, x = D y (None before a solve)."""
        return None if self.y.value is None else self.D @ np.asarray(self.y.value, dtype=float)

    def solve(self, settings: dict | None = None) -> KinematicResult:
        """The recomputed upper bound j(v)/L(v) of the best answer (module docstring)."""
        ops = self.ops
        if not has_load(ops):
            return KinematicResult(factor=float("inf"), no_load=True, mechanism=None, status=None, n_dofs=self.ndof)
        value, status = solve_conic(self.problem, self._evaluate, settings=settings)
        factor, xv, gap = value
        status = replace(
            status,
            relative_gap=gap,
            certified=True,
            converged=gap <= GAP_TOLERANCE,
            dual_objective=_dual(self.eq),
            note=_note(gap),
        )
        return _result(ops, xv, factor, status)

    def _evaluate(self, status: SolveStatus) -> Candidate | None:
        xv = self.x
        if xv is None:
            return None
        L = float(self.ops.load @ xv)
        if not L > 0:
            return None
        factor = dissipation_parts(self.ops, xv)[0] / L
        dual = _dual(self.eq)
        gap = abs(factor - dual) / factor if dual is not None and factor > 0 else float("inf")
        done = status.outcome is Outcome.OPTIMAL and gap <= GAP_TOLERANCE
        return Candidate(value=(factor, xv, gap), done=done, score=-factor)


def dof_scaling(ops: KinematicOperators) -> np.ndarray:
    """Diagonal D of the change of variables x = D y that the solver sees: d_j = g / g_j, g_j the
    gross size of dof j (its load |l_j| plus the weighted absolute column sums of every cone map),
    g their mean (clipped to 1e-6 <= d_j <= 1e6; 1 for a dof that appears nowhere). Exact (the
    program is the same); it matters at a dry rim, where the integrals of a node vanish like a
    power of the cell size and the optimum moves it far faster than the rest (a zero-length block):
    unscaled, its velocity is 1e6 times the others' at 1600 cells, and the answer depends on the
    solver's settings by 2e-3 with every reported gap below 1e-5."""
    return _scaling(ops, [w for _, w in _weighted(ops)], ops.load_gross)


def _scaling(ops: KinematicOperators, weights, gross_load) -> np.ndarray:
    """``dof_scaling`` for the maps of ``ops`` with the given weights per group and gross load."""
    g = np.abs(np.asarray(gross_load, dtype=float))
    for (mats, _), weight in zip(_weighted(ops), weights):
        W = sp.diags(np.asarray(weight, dtype=float))
        for M in mats:
            g = g + np.abs(W @ M).sum(axis=0).A1
    pos = g > 0
    if not pos.any():
        return np.ones(len(g))
    d = np.ones(len(g))
    d[pos] = np.clip(float(np.mean(g[pos])) / g[pos], 1e-6, 1e6)
    return d


def _weighted(ops: KinematicOperators):
    return [(ops.strain, ops.strain_weight), (ops.friction, ops.friction_weight), (ops.jump, ops.jump_weight)]


def _load_scale(ops: KinematicOperators) -> float:
    return max(float(np.abs(ops.load).sum()), 1e-300)


def _dual(eq) -> float | None:
    """The multiplier of L(v) = 1: the dual objective (the cones are homogeneous), lambda itself."""
    return None if eq.dual_value is None else float(np.abs(eq.dual_value))


def _note(gap: float) -> str:
    """The status in words. The gap is that between the recomputed j(v)/L(v) and the solver's dual
    objective: the solver's own measure of how close the bound is to the discrete optimum (its dual
    point is not re-checked for feasibility, so this is not a proof of optimality)."""
    if gap <= GAP_TOLERANCE:
        return f"rigorous upper bound; the solver's primal and dual objectives agree to {gap:.1e}"
    return (
        f"rigorous upper bound, but the solver stopped with its primal and dual objectives {gap:.1e} apart: "
        "the discrete optimum may lie up to that much lower"
    )


def solve_kinematic(ops: KinematicOperators, settings: dict | None = None) -> KinematicResult:
    """Solve min j(v) s.t. L(v) = 1 once and return the recomputed upper bound j(v)/L(v)."""
    if not has_load(ops):
        return KinematicResult(
            factor=float("inf"), no_load=True, mechanism=None, status=None, n_dofs=ops.expand.shape[1]
        )
    return KinematicProgram(ops).solve(settings)


def _result(ops: KinematicOperators, xv: np.ndarray, factor: float, status: SolveStatus) -> KinematicResult:
    L = float(ops.load @ xv)
    _, parts = dissipation_parts(ops, xv)
    vel = np.moveaxis((ops.expand @ xv / L).reshape(ops.full_shape), 0, -1)  # (..., dim)
    mech = OnsetMechanism(
        velocity=vel,
        discontinuous=len(ops.full_shape) == 3,
        dissipation=parts["cell"] / L,
        jump_dissipation=parts["jump"] / L,
        strain_rate=parts["strain"] / L,
    )
    return KinematicResult(factor=factor, no_load=False, mechanism=mech, status=status, n_dofs=ops.expand.shape[1])


def dissipation_parts(ops: KinematicOperators, x: np.ndarray):
    """j(x) in double precision, and its parts per cell / per facet row."""
    sv = np.stack([M @ x for M in ops.strain], axis=1)
    plastic = ops.strain_weight * np.linalg.norm(sv, axis=1)
    fr = np.stack([M @ x for M in ops.friction], axis=1) if ops.friction else np.zeros((0, 1))
    friction = ops.friction_weight * np.linalg.norm(fr, axis=1)
    if ops.jump:
        jv = np.stack([M @ x for M in ops.jump], axis=1)
        jump = ops.jump_weight * np.linalg.norm(jv, axis=1)
    else:
        jump = np.zeros(0)
    # strain components (d11, d22, d12) from the norm map rows
    strain = np.linalg.solve(shallow_norm_map(), sv.T).T if sv.shape[1] == 3 else sv
    total = float(plastic.sum() + friction.sum() + jump.sum())
    return total, {"cell": plastic, "friction": friction, "jump": jump, "strain": strain}


# ---------------------------------------------------------------------------
# a program for a family of layers whose weights and load span a few fixed vectors
# ---------------------------------------------------------------------------
BASIS_TOLERANCE = 1e-10  # relative residual below which a weight vector lies in the span of a basis


def basis_scaling(basis) -> np.ndarray:
    """``dof_scaling`` of the basis' canonical member (every coefficient 1, in absolute value): the
    same D whichever member built the program, so that a sweep gives the same numbers on one
    process and on many."""
    weights = [np.abs(B).sum(axis=1) if B.size else np.zeros(B.shape[0]) for B in basis.weights]
    return _scaling(basis.ops, weights, np.abs(basis.loads).sum(axis=1))


@dataclass(frozen=True)
class OperatorBasis:
    """Operators whose weights and load are combinations of a few fixed vectors.

    ``ops`` gives the maps (strain, friction, jump, expand) that every member shares;
    ``weights[g]`` is an (n_g, r_g) matrix whose columns span the weights of group g (strain,
    friction, jump, in the order of ``ops``; (0, 0) for a group without rows) and ``loads`` an
    (ndof, r) matrix whose columns span the load vector. A member with weights
    w_g = B_g c_g and load l = B_l d is then solved by ``BasisKinematicProgram`` with the
    coefficients c_g, d as its only parameters (a handful of scalars, not one per cell)."""

    ops: KinematicOperators
    weights: tuple[np.ndarray, np.ndarray, np.ndarray]
    loads: np.ndarray


def _span_coefficients(B: np.ndarray, w: np.ndarray) -> np.ndarray | None:
    """c with B c = w to BASIS_TOLERANCE (relative to max |w|), or None when w is not in the span."""
    if B.shape[0] != w.shape[0]:
        return None
    if w.size == 0:
        return np.zeros(B.shape[1])
    c = np.linalg.lstsq(B, w, rcond=None)[0]
    ok = np.max(np.abs(B @ c - w)) <= BASIS_TOLERANCE * max(float(np.max(np.abs(w))), 1e-300)
    return c if ok else None


def _same_maps(a: KinematicOperators, b: KinematicOperators) -> bool:
    mats_a = [*a.strain, *a.friction, *a.jump, a.expand]
    mats_b = [*b.strain, *b.friction, *b.jump, b.expand]
    return len(mats_a) == len(mats_b) and all(A.shape == B.shape and (A != B).nnz == 0 for A, B in zip(mats_a, mats_b))


class BasisKinematicProgram(KinematicProgram):
    """``KinematicProgram`` for the members of an ``OperatorBasis``, compiled once (DPP).

    The scaled weights of group g are ``B_g c_g`` and the scaled load ``B_l d``, with the
    coefficient vectors c_g, d (a few scalars) as cvxpy parameters: the compilation costs what
    a plain build does, whatever the mesh size, where ``KinematicProgram(parametric=True)``
    (one parameter per cell) took 97 s to compile at 10^4 cells (benchmarks/sweep.py).
    ``fits(ops)``: same maps, same rows with a positive weight, weights and load in the span of
    the basis; ``set_data(ops)`` sets the coefficients; ``solve()`` is that of
    ``KinematicProgram`` (the factor j(v)/L(v) recomputed with ``ops`` themselves, so it stays a
    rigorous upper bound whatever the fit)."""

    def __init__(self, basis: OperatorBasis, ops: KinematicOperators | None = None):
        ops = basis.ops if ops is None else ops
        self.parametric = True
        self.basis = basis
        self.ndof = basis.ops.expand.shape[1]
        self.y = cp.Variable(self.ndof)  # scaled dofs: x = D y, D from the basis alone (``basis_scaling``)
        self.D = sp.diags(basis_scaling(basis))
        self.groups = []  # (rows kept, coefficient parameter or None) per group of cones
        cons, obj = [], []
        for (mats, _), (_, weight), B in zip(_weighted(basis.ops), _weighted(ops), basis.weights):
            keep = np.flatnonzero(weight > 0) if mats else np.zeros(0, dtype=int)
            c = cp.Parameter(B.shape[1]) if len(keep) else None
            self.groups.append((keep, c))
            if c is None:
                continue
            w = B[keep] @ c
            X = cp.vstack([cp.multiply(w, (M[keep] @ self.D) @ self.y) for M in mats])
            t = cp.Variable(len(keep))
            cons.append(cp.SOC(t, X, axis=0))
            obj.append(cp.sum(t))
        self.load = cp.Parameter(basis.loads.shape[1])
        self.eq = (self.D @ basis.loads @ self.load) @ self.y == 1.0
        self.problem = cp.Problem(cp.Minimize(sum(obj) if obj else 0.0), cons + [self.eq])
        self.ops = ops
        self.set_data(ops)

    def _coefficients(self, ops: KinematicOperators):
        """(coefficients per group, load coefficients) of ``ops`` in the basis, or None."""
        if ops.expand.shape[1] != self.ndof:
            return None
        coefs = []
        for (mats, weight), B, (keep, _) in zip(_weighted(ops), self.basis.weights, self.groups):
            rows = np.flatnonzero(weight > 0) if mats else np.zeros(0, dtype=int)
            if not np.array_equal(rows, keep):
                return None
            c = _span_coefficients(B[keep], weight[keep]) if len(keep) else np.zeros(0)
            if c is None:
                return None
            coefs.append(c)
        d = _span_coefficients(self.basis.loads, ops.load)
        return None if d is None else (coefs, d)

    def fits(self, ops: KinematicOperators) -> bool:
        """Whether ``ops`` is a member of this program's basis with its row structure."""
        return _same_maps(ops, self.basis.ops) and self._coefficients(ops) is not None

    def set_data(self, ops: KinematicOperators) -> None:
        """The coefficients of ``ops`` (scaled by the total load) as the parameter values."""
        fitted = self._coefficients(ops) if _same_maps(ops, self.basis.ops) else None
        if fitted is None:
            raise ValueError("BasisKinematicProgram.set_data: the operators are not a member of this basis")
        coefs, d = fitted
        scale = _load_scale(ops)
        for c, (_, param) in zip(coefs, self.groups):
            if param is not None:
                param.value = c / scale
        self.load.value = d / scale
        self.ops = ops
