"""The velocity step of a shallow flow as data: the P1 operators of the mesh (``P1Operators``,
assembled once, shared by the kinematic bound, the velocity solvers and the wall forces) and the
step's coefficients on them (``VelocityStep``, built once per step by ``velocity_step``).

The step (docs/dynamics_scheme.md, section 2): u^{n+1} minimises, over continuous P1 velocities
v vanishing on the walls and equal to v_D on the prescribed nodes,

    Phi(v) = sum_i M_i |v_i - u*_i|^2 / (2 dt)                 inertia (lumped mass M_i, kg)
           + sum_T |T| h_T psi(|e_T(v)|)                       viscosity (``viscous``, ``viscosity``)
           + sum_T 2 K_T |e_T(v)| + sum_i F_i |v_i|             plastic + lumped basal friction (W)
           - l . v                                              l = [G, 0] + div^T P  (N)

with e_T(v) = E d_T(v) the strain rate in norm coordinates (|e| = ||D||_s) and, for the wet
cells (h > dry threshold; hw = h there, 0 elsewhere),

    K_T = kbar(hw_T) |T|,  P_T = pbar(hw_T) |T|,  G_i = sum_T rho g sin(theta) hw_T |T| / nv,
    F_i = sum_T tf(hw_T) |T| / nv,  M_i = rho sum_T h_T |T| / nv (all the mass: the transport's)

(``onset.fem.cell_layer_integrals``: the P1 safety factor's integrals on the same mesh, so from
rest v = 0 is the minimiser iff the P1 factor of the wet layer is >= 1: exact blocking). The
nodes of the problem (``active``) are the nodes of wet cells and the prescribed ones, not on a
wall. Every solver (``dynamics.solvers``) reads only this.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from onset.mesh import Mesh, cell_measures, wall_nodes
from onset.mesh.geometry import Facets, mesh_facets
from onset.model import ShallowLaw, ViscosityLaw, Wall

from .bed import FacetGeometry
from .bed_operators import facet_strain_blocks, facet_vertex_velocity, kink_jumps
from .layer import cell_layer_integrals, edge_layer_integrals
from .p1 import divergence_matrix, gradient_matrices, load_vector, lumping_matrix, nodal_sum, strain_blocks

KINK_TOLERANCE = 1e-12  # a kink row whose map's entries sum below this (coplanar facets to round-off) is left out


FRAME_TOLERANCE = 1e-12  # facets whose grad b agree to this share a frame (one friction row at their node)


@dataclass(frozen=True)
class FrictionRows:
    """The friction rows of a bed: sum_(T,i) F[T,i] |Q_T v_i| (the facet vertex pairs) with the
    pairs of a node whose facets all share a frame merged into one row (the node's sum of F times
    |Q v_i|: the same dissipation, a plane's number of rows on a plane given as a bed)."""

    row_of_pair: np.ndarray  # (n_pairs,) the row of every cell-vertex pair
    node: np.ndarray  # (r,) the row's node
    grad: np.ndarray  # (r, dim) the row's facet gradient c (its frame Q)


@dataclass(frozen=True)
class KinkRows:
    """The kinks of a continuous projected velocity on a bed (``onset.fem.bed_operators.kink_jumps``):
    one row per end point a of an interior edge e whose two facets are not coplanar, with the
    jump w = (w_n, w_t) of the bed-tangent velocity there (a map of the velocity of that end node
    only). The step pays Ke[e, a] |(2 w_n, w_t)| (1D: Ke |2 w_n|) and the pressure's power
    Pe[e, a] w_n enters its load, as in the kinematic bound."""

    edge: np.ndarray  # (k,) facet index (``mesh_facets`` order)
    end: np.ndarray  # (k,) end point a of the edge
    node: np.ndarray  # (k,) its node
    normal_jump: sp.csr_matrix  # (k, dim n) w_n
    gram: np.ndarray  # (k, dim, dim) sum over the row's components of (row) (row)^T at its node
    facets: Facets  # the mesh's facets


def node_blocks(nodes: np.ndarray, w: np.ndarray, c: np.ndarray, n: int) -> np.ndarray:
    """(n, dim, dim) sum over the rows k at each node of w_k (I + c_k c_k^T) (c (k, dim))."""
    dim = c.shape[1]
    out = np.empty((n, dim, dim))
    total = np.bincount(nodes, weights=w, minlength=n)
    for i in range(dim):
        for j in range(i, dim):
            out[:, i, j] = np.bincount(nodes, weights=w * c[:, i] * c[:, j], minlength=n) + (total if i == j else 0.0)
            out[:, j, i] = out[:, i, j]
    return out


@dataclass(frozen=True)
class P1Operators:
    """The mesh's linear maps (fixed for a run); velocities are component-major (dim * n_nodes)."""

    dim: int
    n_nodes: int
    n_cells: int
    n_strain: int  # 1 (1D) or 3 (2D) norm coordinates
    area: np.ndarray  # (m,) cell measures |T| (m2, or m in 1D)
    strain: sp.csr_matrix  # (n_strain * m, dim * n): e = E d, row c * m + T
    divergence: sp.csr_matrix  # (m, dim * n): div v per cell (1/s)
    lumping: sp.csr_matrix  # (n, m): |T| / nv at the vertices of T
    wall: np.ndarray  # (n,) bool: nodes on a wall (v = 0)
    cell_size: float  # mean cell size l (m)
    cell_nodes: np.ndarray  # (nv, m) = mesh.t
    bed: FacetGeometry | None = None  # the bed's facets (None: the plane)
    # bed only: the rows of the friction and kink terms, component c of row r at c * n_rows + r,
    # the friction rows (w = Q_T v_i, ``FrictionRows``) then the kinks' (2 w_n, w_t) (``KinkRows``)
    bed_rows: sp.csr_matrix | None = None  # (dim * n_rows, dim n)
    friction_rows: FrictionRows | None = None
    kinks: KinkRows | None = None

    @property
    def n_pairs(self) -> int:
        """Cell-vertex pairs (T, i), numbered k = i m + T (the order of ``mesh.t.ravel()``)."""
        return self.cell_nodes.size

    @cached_property
    def pair_nodes(self) -> np.ndarray:
        """(nv m,) the node of every cell-vertex pair."""
        return self.cell_nodes.ravel()

    @cached_property
    def pair_cells(self) -> np.ndarray:
        """(nv m,) the cell of every cell-vertex pair."""
        return np.tile(np.arange(self.n_cells), self.cell_nodes.shape[0])

    @cached_property
    def bed_rows_t(self) -> sp.csr_matrix:
        """The transpose of ``bed_rows`` (bed only)."""
        return self.bed_rows.T.tocsr()

    @property
    def n_rows(self) -> int:
        """Rows of ``bed_rows``: the pairs, then the kinks."""
        return len(self.friction_rows.node) + (0 if self.kinks is None else len(self.kinks.node))

    @property
    def n_friction_rows(self) -> int:
        return len(self.friction_rows.node)

    def row_values(self, velocity: np.ndarray) -> np.ndarray:
        """(dim, n_rows) ``bed_rows`` of a nodal velocity (n, dim) (bed only)."""
        return (self.bed_rows @ np.asarray(velocity, dtype=float).T.ravel()).reshape(self.dim, self.n_rows)

    def frame_blocks(self, pair_weight: np.ndarray) -> np.ndarray:
        """(n, dim, dim) sum over the pairs k = (T, i) at node i of w_k Q_T^T Q_T = w_k (I + c c^T)
        (bed only): the nodal metric of a pair-weighted |Q v|^2 (the lumped facet mass matrix)."""
        c = self.bed.grad_b[self.pair_cells]
        w = np.asarray(pair_weight, dtype=float)
        return node_blocks(self.pair_nodes, w, c, self.n_nodes)

    def strain_block(self, c: int) -> sp.csr_matrix:
        """Row c of E d on every cell, (m, dim n)."""
        return self.strain[c * self.n_cells : (c + 1) * self.n_cells]

    @cached_property
    def element_blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dofs (m, nv dim), strain rows (m, ns, nv dim), Gram matrices (m, nv dim, nv dim)) of
        every cell, read off ``strain`` (no second derivation of it)."""
        nv, m = self.cell_nodes.shape
        dofs = np.concatenate([self.cell_nodes.T + k * self.n_nodes for k in range(self.dim)], axis=1)
        rows = np.arange(m)
        local = np.stack(
            [
                np.stack([np.asarray(self.strain[c * m + rows, dofs[:, k]]).ravel() for k in range(dofs.shape[1])], -1)
                for c in range(self.n_strain)
            ],
            axis=1,
        )
        return dofs, local, np.einsum("mci,mcj->mij", local, local)


def mesh_operators(mesh: Mesh, walls: tuple[Wall, ...] = (), bed: FacetGeometry | None = None) -> P1Operators:
    """The P1 operators of ``onset.fem.p1`` (strain blocks of the constitutive norm map,
    divergence, lumping) on the nodes of the mesh, and its wall nodes; on a bed the facet strain
    rate (``onset.fem.bed_operators.facet_strain_blocks``; tr D = div v, the divergence is the
    plane one) and the facet-frame velocity at every cell vertex (``facet_vertex_velocity``)."""
    dim = mesh.p.shape[0]
    grads = gradient_matrices(mesh)
    rows, friction, kinks = None, None, None
    if bed is None:
        strain = sp.vstack(strain_blocks(mesh, grads=grads)).tocsr()
    else:
        strain = sp.vstack(facet_strain_blocks(mesh, bed)).tocsr()
        rows, friction, kinks = _bed_rows(mesh, bed)
    area = cell_measures(mesh)
    return P1Operators(
        dim=dim,
        n_nodes=mesh.p.shape[1],
        n_cells=mesh.t.shape[1],
        n_strain=strain.shape[0] // mesh.t.shape[1],
        area=area,
        strain=strain,
        divergence=divergence_matrix(mesh, grads=grads),
        lumping=lumping_matrix(mesh),
        wall=wall_nodes(mesh, walls),
        cell_size=float(np.mean(area) if dim == 1 else np.sqrt(np.mean(area) * 2.0)),
        cell_nodes=mesh.t,
        bed=bed,
        bed_rows=rows,
        friction_rows=friction,
        kinks=kinks,
    )


def _bed_rows(mesh: Mesh, bed: FacetGeometry):
    """``P1Operators.bed_rows`` and ``KinkRows`` of a bed: the facet-frame velocity at every cell
    vertex (``facet_vertex_velocity``), then the kink rows (2 w_n, w_t) of the interior edges
    where the map is not zero."""
    nv, m = mesh.t.shape
    dim = mesh.p.shape[0]
    cells, vertices = np.tile(np.arange(m), nv), np.repeat(np.arange(nv), m)
    friction = _friction_rows(mesh, bed)
    rep = np.full(len(friction.node), -1)
    rep[friction.row_of_pair[::-1]] = np.arange(len(cells))[::-1]  # a representative pair per row
    frame = facet_vertex_velocity(mesh, bed, cells[rep], vertices[rep])
    fac = mesh_facets(mesh)
    inner = np.flatnonzero(fac.interior)
    jumps = [M.tocsr() for M in kink_jumps(mesh, bed, fac, inner)]
    comps = [2.0 * jumps[0]] + jumps[1:]
    size = sum(abs(M).sum(axis=1).A1 for M in comps)
    keep = np.flatnonzero(size > KINK_TOLERANCE)
    if len(keep) == 0:  # no kink (a plane given as a bed): the friction rows only
        return sp.vstack(frame).tocsr(), friction, None
    ne = fac.nodes.shape[1]
    edge, end = inner[keep // ne], keep % ne
    node = fac.nodes[edge, end]
    comps = [M[keep] for M in comps]
    n = mesh.p.shape[1]
    local = np.stack(
        [np.stack([np.asarray(M[np.arange(len(keep)), node + a * n]).ravel() for a in range(dim)], -1) for M in comps],
        axis=1,
    )  # (k, comps, dim): each row's entries at its node
    kinks = KinkRows(
        edge=edge,
        end=end,
        node=node,
        normal_jump=jumps[0][keep],
        gram=np.einsum("kca,kcb->kab", local, local),
        facets=fac,
    )
    rows = sp.vstack([sp.vstack([frame[c], comps[c]]) for c in range(dim)]).tocsr()
    return rows, friction, kinks


def _friction_rows(mesh: Mesh, bed: FacetGeometry) -> FrictionRows:
    """``FrictionRows``: one row per node whose facets' gradients agree to FRAME_TOLERANCE, one
    per pair at the other nodes."""
    nv, m = mesh.t.shape
    n = mesh.p.shape[1]
    node = mesh.t.ravel()
    c = bed.grad_b[np.tile(np.arange(m), nv)]
    ref = np.zeros((n, c.shape[1]))
    ref[node] = c
    odd = np.bincount(node, weights=np.any(np.abs(c - ref[node]) > FRAME_TOLERANCE, axis=1), minlength=n) > 0
    on = np.bincount(node, minlength=n) > 0
    merged = np.flatnonzero(on & ~odd)
    index = -np.ones(n, dtype=int)
    index[merged] = np.arange(len(merged))
    own = np.flatnonzero(odd[node])
    row = index[node]
    row[own] = len(merged) + np.arange(len(own))
    grad = np.zeros((len(merged) + len(own), c.shape[1]))
    grad[row] = c
    rnode = np.concatenate([merged, node[own]])
    return FrictionRows(row_of_pair=row, node=rnode, grad=grad)


def wet_thickness(h: np.ndarray, dry_threshold: float) -> np.ndarray:
    """hw: h on the cells of the velocity problem (h > dry threshold), 0 elsewhere (m)."""
    h = np.asarray(h, dtype=float)
    return np.where(h > dry_threshold, h, 0.0)


def active_nodes(ops: P1Operators, wet: np.ndarray, prescribed: np.ndarray | None = None) -> np.ndarray:
    """(n,) bool: the nodes of wet cells and the prescribed nodes, not on a wall."""
    on_wet = (ops.lumping @ np.asarray(wet, dtype=float)) > 0
    if prescribed is not None:
        on_wet = on_wet | np.asarray(prescribed, dtype=bool)
    return on_wet & ~ops.wall


@dataclass(frozen=True)
class BedStepTerms:
    """What a bed changes in a step (module docstring, "On a bed"), per cell-vertex pair
    k = (T, i) (``P1Operators.n_pairs``, k = i m + T) and per node."""

    pair_mass: np.ndarray  # (nv m,) m_k = rho J_T h_T |T| / nv (kg)
    mass_blocks: np.ndarray  # (n, dim, dim) sum_k m_k Q_T^T Q_T (kg): the inertia's nodal metric
    gravity_load_x2: np.ndarray  # (n,) G2_i (N): the x2 component of the load
    # per row of ``P1Operators.bed_rows`` (the friction rows, sums over their pairs, then the kinks):
    threshold: np.ndarray  # (n_rows,) F_k = tf(hw_T; g_n,T) J_T |T| / nv + mu_f N_k, then Ke[e, a] (N)
    volume: np.ndarray  # (n_rows,) hw_T |T| / nv, then h_e |e| l / (ne |B_k|^2) (m3): ALG2's penalty weights
    weight: np.ndarray  # (n_rows,) m_k, then rho times the volume (kg): weights of velocity norms

    def rows(self, active: np.ndarray, ops: P1Operators) -> np.ndarray:
        """The rows of the step: the pairs of wet cells (F_k may be 0: the pattern of the wet set)
        and the kinks with Ke > 0, at active nodes."""
        node = ops.friction_rows.node
        node = node if ops.kinks is None else np.concatenate([node, ops.kinks.node])
        return np.flatnonzero((self.volume > 0) & active[node])

    def friction_force(self, ops: P1Operators, row_force: np.ndarray, kinks: bool = False) -> np.ndarray:
        """(dim, n) B^T f of row forces f (dim, n_rows) restricted to the pairs (the basal shear) or to
        the kinks (their force on the nodes) (N)."""
        f = np.array(row_force, dtype=float)
        sel = np.arange(ops.n_rows) < ops.n_friction_rows
        f[:, sel if kinks else ~sel] = 0.0
        return (ops.bed_rows_t @ f.ravel()).reshape(ops.dim, ops.n_nodes)


@dataclass(frozen=True)
class VelocityStep:
    """One velocity step's data on the shared operators (module docstring). Full-size arrays:
    (m,) per cell, (n,) per node, (n, dim) nodal vectors; zero off the wet cells / active nodes."""

    ops: P1Operators
    h: np.ndarray  # (m,) thickness the step is solved on (m)
    h_wet: np.ndarray  # (m,) hw (m)
    dt: float  # s
    density: float  # rho (kg/m3)
    gravity: float  # g (m/s2)
    wet: np.ndarray  # (m,) bool
    active: np.ndarray  # (n,) bool: the nodes whose velocity is solved for or prescribed
    prescribed: np.ndarray  # (n,) bool: active nodes with v = v_D
    mass: np.ndarray  # (n,) M_i (kg)
    volume: np.ndarray  # (n,) lumping @ hw (m3): the wet volume at each node
    gravity_load: np.ndarray  # (n,) G_i (N)
    pressure: np.ndarray  # (m,) P_T (N m)
    load: np.ndarray  # (dim n,) l (N)
    plastic: np.ndarray  # (m,) 2 K_T (N m)
    friction: np.ndarray  # (n,) F_i (N)
    viscous: np.ndarray  # (m,) 4 etabar(hw_T) |T| (N m s) for a constant viscosity, else 0
    viscosity: ViscosityLaw
    u_star: np.ndarray = field(default=None)  # (n, dim) the inertia target (m/s), 0 off the active nodes
    prescribed_velocity: np.ndarray | None = None  # (n, dim) v_D (m/s)
    bed: BedStepTerms | None = None  # the bed's terms (None: the plane)

    def inertia_force(self) -> np.ndarray:
        """M u* / dt as (dim n,) component-major (N): diag(M) on the plane, the nodal metric
        blocks on a bed."""
        us = self.u_star
        if self.bed is None:
            return (self.mass[:, None] * us / self.dt).T.ravel()
        return (np.einsum("nij,nj->ni", self.bed.mass_blocks, us) / self.dt).T.ravel()

    @property
    def velocity_scale(self) -> float:
        """U = g dt (m/s): the speed gravity gives in one step, the unit of the solvers' errors."""
        return self.gravity * self.dt

    def with_target(self, u_star: np.ndarray) -> VelocityStep:
        """The step with inertia target u* (taken as v_D on the prescribed nodes, 0 off the active ones)."""
        us = np.where(self.active[:, None], np.asarray(u_star, dtype=float), 0.0)
        if self.prescribed_velocity is not None:
            us[self.prescribed] = self.prescribed_velocity[self.prescribed]
        return replace(self, u_star=us)


def velocity_step(
    ops: P1Operators,
    mesh: Mesh,
    law: ShallowLaw,
    viscosity: ViscosityLaw,
    h: np.ndarray,
    dt: float,
    dry_threshold: float,
    prescribed: np.ndarray | None = None,
    prescribed_velocity: np.ndarray | None = None,
    curvature_force: np.ndarray | None = None,
) -> VelocityStep:
    """The step on thickness h (m, per cell) over dt (s), from rest (u* = 0; ``with_target``).
    prescribed (n,) bool: nodes with a given velocity v_D = prescribed_velocity (n, dim) (inflow;
    walls take precedence). curvature_force (nv m,) N, on a bed only: the normal force of the
    transport's normal impulses per cell-vertex pair (``dynamics.transport``), whose Coulomb
    friction mu_f N_k adds to the pair's threshold."""
    h = np.asarray(h, dtype=float)
    wet = h > dry_threshold
    hw = wet_thickness(h, dry_threshold)
    K, P, G, G2, F = cell_layer_integrals(mesh, hw, law, ops.bed)
    presc = np.zeros(ops.n_nodes, dtype=bool) if prescribed is None else np.asarray(prescribed, bool) & ~ops.wall
    active = active_nodes(ops, wet, presc)
    visc = np.zeros(ops.n_cells)
    J = 1.0 if ops.bed is None else ops.bed.area_factor
    if viscosity.kind == "constant":
        visc = np.where(wet, 4.0 * law.shallow_viscosity(hw) * ops.area * J, 0.0)
    bed, mass = None, law.density * (ops.lumping @ np.maximum(h, 0.0))
    G = nodal_sum(mesh, G)
    load = load_vector(G, P, ops.divergence, ops.dim)
    if ops.bed is None:
        F = nodal_sum(mesh, F)
    else:
        bed, pe = _bed_terms(ops, mesh, law, h, hw, F, G2, curvature_force)
        mass = np.bincount(ops.pair_nodes, weights=bed.pair_mass, minlength=ops.n_nodes)
        F = np.bincount(ops.friction_rows.node, weights=bed.threshold[: ops.n_friction_rows], minlength=ops.n_nodes)
        if ops.dim == 2:
            load[ops.n_nodes :] += bed.gravity_load_x2
        if ops.kinks is not None:
            load += ops.kinks.normal_jump.T @ pe
    return VelocityStep(
        ops=ops,
        h=h.copy(),
        h_wet=hw,
        dt=float(dt),
        density=law.density,
        gravity=law.gravity,
        wet=wet,
        active=active,
        prescribed=presc & active,
        mass=mass,
        volume=ops.lumping @ hw,
        gravity_load=G,
        pressure=P,
        load=load,
        plastic=2.0 * K,
        friction=F,
        viscous=visc,
        viscosity=viscosity,
        u_star=np.zeros((ops.n_nodes, ops.dim)),
        prescribed_velocity=None if prescribed_velocity is None else np.asarray(prescribed_velocity, dtype=float),
        bed=bed,
    )


def _bed_terms(ops: P1Operators, mesh: Mesh, law: ShallowLaw, h, hw, F, G2, curvature_force):
    """(``BedStepTerms``, Pe at the kink rows): the pair masses m_k = rho J_T h_T |T| / nv (all the
    mass, as on the plane), the pair friction F_k (+ mu_f N_k, the transport's curvature force),
    the kinks' Ke (``edge_layer_integrals`` of hw), the penalty weights and the nodal metric."""
    nv = ops.cell_nodes.shape[0]
    share = np.tile(ops.area / nv, nv)
    J = ops.bed.area_factor[ops.pair_cells]
    pair_mass = law.density * J * np.maximum(h, 0.0)[ops.pair_cells] * share
    friction = F.T.ravel()
    if curvature_force is not None:
        wet = hw[ops.pair_cells] > 0
        friction = friction + np.where(wet, law.basal_friction * np.maximum(curvature_force, 0.0), 0.0)
    fr = ops.friction_rows
    nr = len(fr.node)
    friction = np.bincount(fr.row_of_pair, weights=friction, minlength=nr)
    volume = np.bincount(fr.row_of_pair, weights=hw[ops.pair_cells] * share, minlength=nr)
    weight, pe = np.bincount(fr.row_of_pair, weights=pair_mass, minlength=nr), np.zeros(0)
    k = ops.kinks
    if k is not None:
        Ke, Pe = edge_layer_integrals(mesh, k.facets, hw, law, ops.bed)
        ke, pe = Ke[k.edge, k.end], Pe[k.edge, k.end]
        c0, c1 = k.facets.cells[k.edge, 0], k.facets.cells[k.edge, 1]
        kv = 0.5 * (hw[c0] + hw[c1]) * k.facets.measure[k.edge] * ops.cell_size / k.facets.nodes.shape[1]
        kv = kv / np.trace(k.gram, axis1=1, axis2=2)  # b |B v|^2 ~ (volume) |v|^2, as the pairs'
        friction, volume = np.concatenate([friction, ke]), np.concatenate([volume, np.where(ke > 0, kv, 0.0)])
        weight = np.concatenate([weight, law.density * volume[nr:]])
    terms = BedStepTerms(
        pair_mass=pair_mass,
        mass_blocks=ops.frame_blocks(pair_mass),
        gravity_load_x2=np.bincount(ops.pair_nodes, weights=G2.T.ravel(), minlength=ops.n_nodes),
        threshold=friction,
        volume=volume,
        weight=weight,
    )
    return terms, pe
