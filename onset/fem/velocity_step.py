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

On a bed (``P1Operators.field``, ``onset.fem.bed_field``; docs/bed.md, "Flow on a bed: the
scheme") v is the kinematic bound's field along the bed (V_i = M_i v_i in node i's tangent plane,
turned into each facet T as v_Ti = A_Ti v_i) and every term is the bound's on the facets:

    inertia    sum_i (v_i - u*_i)^T M_i (I + c_i c_i^T) (v_i - u*_i) / (2 dt)   (M_i |V - V*|^2 / (2 dt))
    plastic    sum_T 2 K_T ||D_T(C v)||_s,  K_T = kbar(hw_T; g_n,T) J_T |T|
    friction   sum_i (F_i + B_i + mu_f N_i) |V_i|,  F_i = sum_T tf(hw_T; g_n,T) J_T |T| / nv,
               B_i the jumps' bound (Ke s_max), N_i the transport's curvature force (N)
    load       C^T (G, G2) + div(C v)^T P + w_n^T Pe,  G[T, i] = rho hw_T J_T |T| a_T / nv
    masses     M_i = rho sum_T J_T h_T |T| / nv   (the mass per projected area is J h)

(``BedStepTerms``); the viscous weight carries J_T.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from onset.mesh import Mesh, cell_measures, wall_nodes
from onset.model import ShallowLaw, ViscosityLaw, Wall

from .bed import FacetGeometry
from .bed_field import BedField, bed_field
from .lake import LakeGeometry, lake_geometry, lake_load
from .layer import cell_layer_integrals, edge_layer_integrals
from .p1 import divergence_matrix, gradient_matrices, load_vector, lumping_matrix, nodal_sum, strain_blocks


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
    field: BedField | None = None  # the continuous field along the bed's fixed maps (bed only)
    lake: LakeGeometry | None = None  # the fixed maps of the reference lakes (``onset.fem.lake``)

    @cached_property
    def bed_rows(self) -> sp.csr_matrix:
        """(dim n, dim n) the block-diagonal map v -> W_i v_i (|W_i v_i| = |V_i|; bed only)."""
        n, dim = self.n_nodes, self.dim
        W = self.field.speed
        rows = np.concatenate([np.arange(n) + a * n for a in range(dim) for _ in range(dim)])
        cols = np.concatenate([np.arange(n) + b * n for _ in range(dim) for b in range(dim)])
        vals = np.concatenate([W[:, a, b] for a in range(dim) for b in range(dim)])
        return sp.csr_matrix((vals, (rows, cols)), shape=(dim * n, dim * n))

    @cached_property
    def bed_rows_t(self) -> sp.csr_matrix:
        """The transpose of ``bed_rows`` (bed only)."""
        return self.bed_rows.T.tocsr()

    def row_values(self, velocity: np.ndarray) -> np.ndarray:
        """(dim, n) W_i v_i of a nodal velocity (n, dim): V_i's components (bed only)."""
        return np.einsum("nab,nb->an", self.field.speed, np.asarray(velocity, dtype=float))

    def bed_speed(self, velocity: np.ndarray) -> np.ndarray:
        """(n,) the speed along the bed |V_i| = |W_i v_i| of a nodal velocity (n, dim) (m/s; bed only)."""
        return np.linalg.norm(self.row_values(velocity), axis=0)

    def metric(self, weight: np.ndarray) -> np.ndarray:
        """(n, dim, dim) w_i W_i^T W_i = w_i (I + c_i c_i^T) (bed only): the nodal metric of
        sum_i w_i |V_i|^2 (the lumped mass matrix of the field along the bed for w = masses)."""
        return node_blocks(np.arange(self.n_nodes), np.asarray(weight, dtype=float), self.field.node_grad, self.n_nodes)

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
    divergence, lumping) on the nodes of the mesh, and its wall nodes; on a bed those of the
    continuous field along the bed (``onset.fem.bed_field``: the facet strain rate and the
    divergence of the facets' vertex velocities)."""
    dim = mesh.p.shape[0]
    grads = gradient_matrices(mesh)
    field = None
    if bed is None:
        strain = sp.vstack(strain_blocks(mesh, grads=grads)).tocsr()
        div = divergence_matrix(mesh, grads=grads)
    else:
        field = bed_field(mesh, bed)
        strain, div = sp.vstack(field.strain).tocsr(), field.divergence
    area = cell_measures(mesh)
    return P1Operators(
        dim=dim,
        n_nodes=mesh.p.shape[1],
        n_cells=mesh.t.shape[1],
        n_strain=strain.shape[0] // mesh.t.shape[1],
        area=area,
        strain=strain,
        divergence=div,
        lumping=lumping_matrix(mesh),
        wall=wall_nodes(mesh, walls),
        cell_size=float(np.mean(area) if dim == 1 else np.sqrt(np.mean(area) * 2.0)),
        cell_nodes=mesh.t,
        bed=bed,
        field=field,
        lake=lake_geometry(mesh, bed, field),
    )


def wet_thickness(h: np.ndarray, dry_threshold: float) -> np.ndarray:
    """hw: h on the cells of the velocity problem (h > dry threshold), 0 elsewhere (m)."""
    h = np.asarray(h, dtype=float)
    return np.where(h > dry_threshold, h, 0.0)


def active_nodes(
    ops: P1Operators, wet: np.ndarray, prescribed: np.ndarray | None = None, released: np.ndarray | None = None
) -> np.ndarray:
    """(n,) bool: the nodes of wet cells and the prescribed nodes, not on a wall (``released``
    (n,) bool: wall nodes free in this step, a wall with a height overtopped there)."""
    on_wet = (ops.lumping @ np.asarray(wet, dtype=float)) > 0
    if prescribed is not None:
        on_wet = on_wet | np.asarray(prescribed, dtype=bool)
    return on_wet & ~held_nodes(ops, released)


def held_nodes(ops: P1Operators, released: np.ndarray | None = None) -> np.ndarray:
    """(n,) bool: the wall nodes held at v = 0 in a step: all of them but the ``released`` ones."""
    return ops.wall if released is None else ops.wall & ~np.asarray(released, dtype=bool)


@dataclass(frozen=True)
class BedStepTerms:
    """What a bed changes in a step (module docstring, "On a bed"), per node."""

    mass_blocks: np.ndarray  # (n, dim, dim) M_i (I + c_i c_i^T) (kg): the inertia's nodal metric
    gravity_load_x2: np.ndarray  # (n,) the load's x2 component (N)
    threshold: np.ndarray  # (n,) F_i + B_i + mu_f N_i (N): the nodal friction cone's weight
    volume: np.ndarray  # (n,) lumping @ hw (m3): ALG2's friction penalty weights
    weight: np.ndarray  # (n,) M_i (kg): weights of velocity norms

    def rows(self, active: np.ndarray, ops: P1Operators) -> np.ndarray:
        """The nodes with a friction row: active and on a wet cell."""
        return np.flatnonzero((self.volume > 0) & active)

    def friction_force(self, ops: P1Operators, row_force: np.ndarray) -> np.ndarray:
        """(dim, n) W_i^T f_i of row forces f (dim, n) in the nodes' tangent frames (N)."""
        return np.einsum("nba,bn->an", ops.field.speed, np.asarray(row_force, dtype=float))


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
    time: float | None = None  # the time the step's velocity is at (s; a solver may extrapolate its warm start)
    lake: np.ndarray | None = None  # (dim n,) omega R, taken off the load (``onset.fem.lake``) (N)

    def lake_force(self) -> np.ndarray:
        """(dim,) -sum_i omega_i R_i: the net force of the reference lakes' balance (N), an external
        force of the layer like its weight (0 on a horizontal plane)."""
        if self.lake is None:
            return np.zeros(self.ops.dim)
        return -self.lake.reshape(self.ops.dim, -1).sum(axis=1)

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
    released: np.ndarray | None = None,
) -> VelocityStep:
    """The step on thickness h (m, per cell) over dt (s), from rest (u* = 0; ``with_target``).
    prescribed (n,) bool: nodes with a given velocity v_D = prescribed_velocity (n, dim) (inflow;
    walls take precedence). curvature_force (n,) N, on a bed only: the normal force of the
    transport's normal impulses at the nodes (``dynamics.transport``), whose Coulomb friction
    mu_f N_i adds to the node's friction weight. released (n,) bool: wall nodes free in this step
    (a wall with a height overtopped there, ``dynamics.overtopping``)."""
    h = np.asarray(h, dtype=float)
    wet = h > dry_threshold
    hw = wet_thickness(h, dry_threshold)
    K, P, G, G2, F = cell_layer_integrals(mesh, hw, law, ops.bed)
    held = held_nodes(ops, released)
    presc = np.zeros(ops.n_nodes, dtype=bool) if prescribed is None else np.asarray(prescribed, bool) & ~held
    active = active_nodes(ops, wet, presc, released)
    visc = np.zeros(ops.n_cells)
    J = 1.0 if ops.bed is None else ops.bed.area_factor
    if viscosity.kind == "constant":
        visc = np.where(wet, 4.0 * law.shallow_viscosity(hw) * ops.area * J, 0.0)
    bed = None
    if ops.bed is None:
        mass = law.density * (ops.lumping @ np.maximum(h, 0.0))
        G, F = nodal_sum(mesh, G), nodal_sum(mesh, F)
        load = load_vector(G, P, ops.divergence, ops.dim)
    else:
        mass = law.density * (ops.lumping @ (np.maximum(h, 0.0) * ops.bed.area_factor))
        bed, load = _bed_terms(ops, mesh, law, hw, mass, P, G, G2, F, curvature_force)
        G, F = load_x1(ops, G, G2), bed.threshold
    lake = lake_load(ops, law, hw, dry_threshold)
    load = load - lake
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
        lake=lake,
    )


def _bed_terms(ops: P1Operators, mesh: Mesh, law: ShallowLaw, hw, mass, P, G, G2, F, curvature_force):
    """(``BedStepTerms``, the load (dim n,)) of the field along the bed (``onset.fem.bed_field``):
    the load C^T (G, G2) + div^T P + w_n^T Pe, the friction cone's weight F_i + B_i (+ mu_f N_i,
    the transport's curvature force), Ke and Pe of the jumps from ``edge_layer_integrals`` of hw."""
    fd = ops.field
    load = _local_load(ops, G, G2) + ops.divergence.T @ P
    Ke, Pe = edge_layer_integrals(mesh, fd.mesh_facets, hw, law, ops.bed)
    load += fd.normal_jump.T @ Pe[fd.jump_edge, fd.jump_end]
    bound = np.bincount(fd.jump_node, weights=Ke[fd.jump_edge, fd.jump_end] * fd.jump_bound, minlength=ops.n_nodes)
    threshold = nodal_sum(mesh, F) + bound
    volume = ops.lumping @ hw
    if curvature_force is not None:
        threshold = threshold + np.where(volume > 0, law.basal_friction * np.maximum(curvature_force, 0.0), 0.0)
    x2 = _local_load(ops, np.zeros_like(G), G2)[ops.n_nodes :] if ops.dim == 2 else np.zeros(ops.n_nodes)
    terms = BedStepTerms(
        mass_blocks=ops.metric(mass),
        gravity_load_x2=x2,
        threshold=threshold,
        volume=volume,
        weight=mass,
    )
    return terms, load


def _local_load(ops: P1Operators, G: np.ndarray, G2: np.ndarray) -> np.ndarray:
    """C^T of the facets' vertex loads (G, G2) (m, nv) each: the nodal load (dim n,) (N)."""
    comps = [G, G2][: ops.dim]
    return ops.field.local_transpose @ np.concatenate([c.ravel() for c in comps])


def load_x1(ops: P1Operators, G: np.ndarray, G2: np.ndarray) -> np.ndarray:
    """The x1 component (n,) of the gravity load on a bed (N)."""
    return _local_load(ops, G, G2)[: ops.n_nodes]
