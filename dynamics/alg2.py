"""The velocity step of the shallow flow (docs/model.md, section 5, step 1), solved by ALG2.

u^{n+1} minimises, over continuous P1 velocities v vanishing on the walls,

    Phi(v) = sum_i M_i |v_i - u*_i|^2 / (2 dt)                  inertia (lumped mass M_i, kg)
           + sum_T |T| h_T psi(|e_T(v)|)                        viscosity (constant: in the matrix)
           + sum_T 2 K_T |e_T(v)| + sum_i F_i |v_i|              j_h(v): plastic + lumped friction (W)
           - l . v                                               L_h(v) = sum_i G_i v_i1 + sum_T P_T div_T v

with e_T(v) = E d_T(v) the strain rate in norm coordinates (|e| = ||D||_s; the strain blocks,
divergence, lumping and load vector of ``onset.fem.p1``), h = h^{n+1} P0 per cell, and

    K_T = int_T kbar(h),  P_T = int_T pbar(h),  G_i = sum_T int_T rho g sin(theta) h phi_i,
    F_i = sum_T int_T tf(h) phi_i                 (``onset.fem.layer_integrals`` of the wet cells)
    M_i = rho sum_T h_T |T| / nv                  (the lumped mass the transport carries)

K, P, G, F are the P1 safety factor's on the same mesh, so from rest (u* = 0) v = 0 is the
minimiser iff j_h(v) >= L_h(v) for every v: iff the P1 factor of the wet layer is >= 1 (exact
blocking; M does not enter that statement).

ALG2 (decomposition-coordination, augmented Lagrangian): q_T = e_T(v), z_i = v_i with
multipliers sigma_T, tau_i and penalty weights a_T = h_T |T| (r, Pa s) and b_i = sum_T h_T |T| / nv over the wet cells
(r_f, kg/(m3 s)):

    v-step:  [M/dt + S^T diag(4 etabar |T| + r a) S + r_f diag(b)] v
                = M u*/dt + l - S^T (a sigma) + r S^T (a q) - b tau + r_f b z
             (S: the strain map e = S v; LDL^T by QDLDL, ``factorise``)
    q-step:  y = e(v) + sigma / r,   q = y max(0, 1 - 2 K_T / (a_T r |y|))   (or the power-law solve)
    z-step:  w = v + tau / r_f,      z = w max(0, 1 - F_i / (b_i r_f |w|))
    update:  sigma += r (e(v) - q),  tau += r_f (v - z)

Stopping test: an estimate of the velocity error the step lets into the flow, in m/s,

    err = 4 (l |e(v) - q| + |v - z| + |dt R_q / M| + |dt R_z / M|),
    R_q = r S^T a (q - q_old),  R_z = r_f b (z - z_old)   (N)

(|.| mass-weighted RMS over the wet cells / active nodes; l the mean cell size). The last two
terms are exactly the velocity change the residual force R = R_q + R_z of the v-step optimality
causes through the inertia (v solves Phi's optimality system up to R, with sigma, tau admissible
multipliers after the shrinks); the first two are the primal infeasibilities in velocity units;
the factor 4 (ERROR_SAFETY) covers the measured ratio of the true error to the sum in flowing
states (up to 3.1; docs/dynamics_scheme.md, section 6, where the one harder case is quoted: the
first step from rest just below onset, ALG2 converging sublinearly, true error 2.4 times the
tolerance). The rigorous bound |dt R / M| + sqrt(dt (sum 4 K |e - q| + 2 F |v - z|) / sum M) was
measured 100 times above the true error there: as a stopping test it would cost far more
iterations than it buys.
The step is converged when err <= tolerance * U with U = g dt, the speed gravity gives in one
step: the error is then a fixed fraction of what one step does, so over a run of duration T it
adds up to at most tolerance * g * T, whatever the time step (the number of steps does not
enter), and mass-weighted means do not grow with the number of cells. (The strain term converts
with the cell size l: a strain residual coherent over a rigid zone is underestimated on fine
meshes, 1.8 times the promise measured on 0.05 m; docs/dynamics_scheme.md, section 6.) A step that
does not converge in max_iterations raises ``Alg2NotConverged``; it is never returned as a result.
The multipliers are warm-started from the previous step.

Acceleration (``ACCELERATE``): the v-step uses Nesterov extrapolations of (q, z, sigma, tau) with
restart (``_Acceleration``; Goldstein et al. 2014); the residual force of the estimate is measured
against the extrapolated q, z the v-step used, and the returned iterate is the plain one.

Penalties (unless the user fixes r): r = f_q rho l^2 / dt, r_f = f_f rho / dt, the factors
carried from step to step and adapted by residual balancing within a step (strain and friction
separately, at iterations 8, 16, 32, ..., at most MAX_REFACTORISATIONS changes a step): the
minimiser does not depend on r, only the number of iterations does.

Prescribed velocities (inflow edges, ``dynamics.fv.inflow_velocity``): on the nodes D of an
active inflow, v = v_D is an inhomogeneous Dirichlet condition. The v-step matrix H over the
active dofs is split into free (F) and prescribed (D) blocks and only H_FF is factorised (SPD);
every iteration solves H_FF v_F = rhs_F - H_FD v_D and sets v_D. The q-step and z-step act on
the whole field (v_F, v_D): the strain of a cell touching D contains v_D, and the z-step on D
converges in two iterations to z_D = v_D (tau_D = the friction the prescribed nodes carry).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import qdldl
import scipy.sparse as sp

from onset.conic import SolverError
from onset.fem import cell_layer_integrals
from onset.fem.p1 import divergence_matrix, gradient_matrices, lumping_matrix, nodal_sum, strain_blocks
from onset.fem.p1 import load_vector as p1_load_vector
from onset.mesh import Mesh, cell_measures, wall_nodes
from onset.model import ShallowLaw, ViscosityLaw, Wall

from .viscosity import plastic_shrink, power_law_shrink

# initial penalties r = f_q rho l^2 / dt (Pa s), r_f = f_f rho / dt (kg/(m3 s)): the augmented terms
# are then f times the inertia term M/dt of the matrix; residual balancing adapts f_q, f_f
DEFAULT_PENALTY_FACTOR = 10.0
ACCELERATE = True
BALANCE_RATIO = 10.0  # a penalty changes when its primal and dual residuals differ by more
PENALTY_STEP = 4.0  # ... by this factor
PENALTY_FACTOR_RANGE = (1e-3, 1e5)
MAX_REFACTORISATIONS = 4  # penalty changes (refactorisations) within one step
FIRST_BALANCE_CHECK = 8  # balancing at iterations 8, 16, 32, ...
ERROR_SAFETY = 4.0  # err = ERROR_SAFETY * (sum of the four parts): the true error measured up to 3.1 times the sum


class Alg2NotConverged(SolverError):
    """ALG2 reached max_iterations with the error estimate above tolerance."""

    def __init__(self, message, status):
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class MeshOperators:
    """Mesh-only linear maps (fixed for a run); velocities are component-major (dim * n_nodes)."""

    dim: int
    n_nodes: int
    n_cells: int
    n_strain: int  # 1 (1D) or 3 (2D) norm coordinates
    area: np.ndarray  # (m,) cell measures (m2, or m in 1D)
    strain: sp.csr_matrix  # (n_strain * m, dim * n): e = E d, row c * m + T
    divergence: sp.csr_matrix  # (m, dim * n): div v per cell (1/s)
    lumping: sp.csr_matrix  # (n, m): |T| / nv for the vertices of T
    wall: np.ndarray  # (n,) bool
    cell_size: float  # mean cell size l (m) for the residual scales
    cell_nodes: np.ndarray  # (nv, m) = mesh.t
    element_dofs: np.ndarray | None = None  # (m, nv dim) the dofs of every cell (component-major)
    element_strain: np.ndarray | None = None  # (m, n_strain, nv dim) the rows of ``strain`` on them
    element_gram: np.ndarray | None = None  # (m, nv dim, nv dim) sum_c s_c s_c^T per cell


def element_blocks(strain: sp.csr_matrix, cell_nodes: np.ndarray, n_nodes: int, dim: int):
    """The cell-local pieces of the shared strain map: dofs (m, nv dim), strain rows
    (m, ns, nv dim) read off ``strain`` (no second derivation of it) and their Gram matrices."""
    nv, m = cell_nodes.shape
    dofs = np.concatenate([cell_nodes.T + k * n_nodes for k in range(dim)], axis=1)  # (m, nv dim)
    ns = strain.shape[0] // m
    rows = np.arange(m)
    local = np.stack(
        [
            np.stack([np.asarray(strain[c * m + rows, dofs[:, k]]).ravel() for k in range(dofs.shape[1])], -1)
            for c in range(ns)
        ],
        axis=1,
    )
    return dofs, local, np.einsum("mci,mcj->mij", local, local)


def mesh_operators(mesh: Mesh, walls: tuple[Wall, ...] = ()) -> MeshOperators:
    """The shared P1 operators of ``onset.fem.p1`` (strain blocks of the constitutive norm map,
    divergence, lumping) on the nodes of the mesh."""
    dim = mesh.p.shape[0]
    grads = gradient_matrices(mesh)
    strain = sp.vstack(strain_blocks(mesh, grads=grads)).tocsr()
    area = cell_measures(mesh)
    size = float(np.mean(area) if dim == 1 else np.sqrt(np.mean(area) * 2.0))
    edofs, estrain, egram = element_blocks(strain, mesh.t, mesh.p.shape[1], dim)
    return MeshOperators(
        dim=dim,
        n_nodes=mesh.p.shape[1],
        n_cells=mesh.t.shape[1],
        n_strain=strain.shape[0] // mesh.t.shape[1],
        area=area,
        strain=strain,
        divergence=divergence_matrix(mesh, grads=grads),
        lumping=lumping_matrix(mesh),
        wall=wall_nodes(mesh, walls),
        cell_size=size,
        cell_nodes=mesh.t,
        element_dofs=edofs,
        element_strain=estrain,
        element_gram=egram,
    )


@dataclass(frozen=True)
class Alg2Status:
    """What ALG2 did on one step (residuals and the error estimate divided by U)."""

    converged: bool
    iterations: int
    primal_residual: float  # (l |e(v) - q| + |v - z|) / U
    dual_residual: float  # (velocity change the last multiplier update causes) / U
    tolerance: float
    velocity_scale: float  # U = g dt (m/s): the speed gravity gives in one step
    max_speed: float  # max |v_i| over the active nodes (m/s)
    factorised: bool  # False when the previous factorisation was reused
    factor_seconds: float
    solve_seconds: float  # whole iteration loop
    penalty: float  # r at the end of the step (Pa s)
    friction_penalty: float  # r_f at the end of the step (kg/(m3 s))
    error_estimate: float = 0.0  # ERROR_SAFETY (primal + dual) / U: the velocity error of the step over g dt
    refactorisations: int = 0  # penalty changes within the step
    penalty_factors: tuple = (DEFAULT_PENALTY_FACTOR, DEFAULT_PENALTY_FACTOR)  # (r dt/(rho l^2), r_f dt/rho)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class StepSystem:
    """The factorised v-step of one time step (h and dt fixed), restricted to the active dofs."""

    h: np.ndarray  # (m,) thickness used (m)
    dt: float
    wet: np.ndarray  # (m,) bool: cells in the velocity problem (h > dry threshold)
    active: np.ndarray  # (n,) bool: nodes of wet cells, not on walls
    dofs: np.ndarray  # active dof indices into the component-major full vector
    S: sp.csr_matrix  # (ns * m_wet, n_dofs) strain map on the active set
    mass: np.ndarray  # (n_active,) lumped mass M_i of the whole thickness (kg)
    b: np.ndarray  # (n_active,) lumped volume of the wet cells (m3): the friction penalty weights
    a: np.ndarray  # (m_wet,) h_T |T| (m3)
    plastic: np.ndarray  # (m_wet,) 2 K_T (N m)
    friction: np.ndarray  # (n_active,) F_i (N)
    load: np.ndarray  # (n_dofs,) l (N)
    h_wet: np.ndarray  # (m_wet,)
    r: float
    r_f: float
    matrix: sp.csc_matrix  # the v-step matrix (SPD), free block
    lu: object  # factorisation of ``matrix`` (``factorise``), None without unknowns
    factor_seconds: float
    prescribed: np.ndarray | None = None  # (n,) bool: nodes with a prescribed velocity (active)
    free_dofs: np.ndarray | None = None  # indices into dofs of the unknowns (None: all)
    fixed_dofs: np.ndarray | None = None  # indices into dofs of the prescribed values
    coupling: sp.csr_matrix | None = None  # H_FD (n_free, n_fixed)
    viscous: np.ndarray | None = None  # (m_wet,) 4 etabar |T| (the viscous weight of the matrix)
    element_gram: np.ndarray | None = None  # (m_wet, ld, ld) Gram matrices of the wet cells
    element_index: np.ndarray | None = None  # (m_wet, ld) their dofs in the active numbering, -1 on walls
    adaptive: bool = True  # False when the user fixed the penalty
    cell_size: float = 1.0
    density: float = 1.0


def layer_weights(ops: MeshOperators, mesh: Mesh, h: np.ndarray, law: ShallowLaw):
    """K (m,), P (m,), G (n,), F (n,) of the P0 thickness h: ``onset.fem.cell_layer_integrals``
    (the closed form of ``layer_integrals`` for cell values), summed at the nodes."""
    K, P, G, F = cell_layer_integrals(mesh, h, law)
    return K, P, nodal_sum(mesh, G), nodal_sum(mesh, F)


def load_vector(ops: MeshOperators, G: np.ndarray, P: np.ndarray) -> np.ndarray:
    """l = [G, 0] + div^T P (N, component-major dim * n): L_h(v) = l . v (docs/model.md, section 2)."""
    return p1_load_vector(G, P, ops.divergence, ops.dim)


def build_step(
    ops: MeshOperators,
    mesh: Mesh,
    h: np.ndarray,
    dt: float,
    law: ShallowLaw,
    viscosity: ViscosityLaw,
    dry_threshold: float,
    penalty: float | None = None,
    prescribed: np.ndarray | None = None,
    penalty_factors: tuple | None = None,
    previous: StepSystem | None = None,
) -> StepSystem:
    """Assemble and factorise the v-step matrix for thickness h (cells) and step dt (``previous``:
    a system whose factorisation may be updated in place if the pattern is the same).

    The plastic, friction, gravity and pressure terms are those of the wet cells (h > dry
    threshold: the P1 safety factor of the wet layer); the inertia uses the lumped mass of the
    whole thickness, M = rho lumping @ h, the mass the transport carries. Active nodes: the nodes
    of wet cells that are not on a wall. prescribed (n,) bool: nodes whose velocity is given
    (inflow; walls take precedence): active, but not unknowns (module docstring).
    penalty: a fixed r (Pa s, r_f = r / l^2); otherwise penalty_factors (f_q, f_f) give
    r = f_q rho l^2 / dt, r_f = f_f rho / dt (default DEFAULT_PENALTY_FACTOR both)."""
    t0 = time.perf_counter()
    h = np.asarray(h, dtype=float)
    wet = h > dry_threshold
    hw = np.where(wet, h, 0.0)
    K, P, G, F = layer_weights(ops, mesh, hw, law)
    n, dim = ops.n_nodes, ops.dim
    b_full = ops.lumping @ hw  # the penalty weights: the wet layer's (dynamics.wall_force relies on it)
    m_full = law.density * (ops.lumping @ np.maximum(h, 0.0))  # the inertia: all the mass
    presc = np.zeros(n, dtype=bool) if prescribed is None else np.asarray(prescribed, bool) & ~ops.wall
    active = (((ops.lumping @ wet.astype(float)) > 0) | presc) & ~ops.wall
    act = np.flatnonzero(active)
    dofs = np.concatenate([act + k * n for k in range(dim)])
    wcells = np.flatnonzero(wet)
    rho, ell = law.density, ops.cell_size
    if penalty is not None:
        r, r_f = float(penalty), float(penalty) / (ell * ell)
    else:
        fq, ff = penalty_factors or (DEFAULT_PENALTY_FACTOR, DEFAULT_PENALTY_FACTOR)
        r, r_f = fq * rho * ell * ell / dt, ff * rho / dt
    visc = np.zeros(len(wcells))
    if viscosity.kind == "constant":
        visc = 4.0 * law.shallow_viscosity(hw[wcells]) * ops.area[wcells]  # 4 etabar |T|
    system = StepSystem(
        h=h.copy(),
        dt=float(dt),
        wet=wet,
        active=active,
        dofs=dofs,
        S=_active_strain(ops, wcells, dofs),
        mass=m_full[act],
        b=b_full[act],
        a=hw[wcells] * ops.area[wcells],
        plastic=2.0 * K[wcells],
        friction=F[act],
        load=load_vector(ops, G, P)[dofs],
        h_wet=hw[wcells],
        r=r,
        r_f=r_f,
        matrix=None,
        lu=None,
        factor_seconds=0.0,
        prescribed=presc & active,
        viscous=visc,
        element_gram=ops.element_gram[wcells],
        element_index=_active_index(ops, dofs)[ops.element_dofs[wcells]],
        adaptive=penalty is None,
        cell_size=ell,
        density=rho,
    )
    return with_penalty(system, r, r_f, t0, previous)


def with_penalty(
    system: StepSystem, r: float, r_f: float, t0: float | None = None, previous: StepSystem | None = None
) -> StepSystem:
    """The system with penalties r, r_f: H = S^T diag(4 etabar |T| + r a) S + diag(M/dt + r_f b)
    over the free dofs (the prescribed ones lifted: H_FD), factorised. When ``previous`` has a
    matrix of the same sparsity pattern, its factorisation is updated in place (QDLDL's numeric
    refactorisation: the ordering and the symbolic analysis are kept; ``previous`` is then stale)."""
    t0 = time.perf_counter() if t0 is None else t0
    dim = len(system.dofs) // max(len(system.b), 1) if len(system.b) else 1
    H = _assemble(system, r, r_f, dim)
    fixed = np.tile(system.prescribed[system.active], dim) if len(system.b) else np.zeros(0, bool)
    free_dofs = fixed_dofs = coupling = None
    if np.any(fixed):
        free_dofs, fixed_dofs = np.flatnonzero(~fixed), np.flatnonzero(fixed)
        Hr = H.tocsr()[free_dofs]
        coupling = Hr[:, fixed_dofs].tocsr()
        H = Hr[:, free_dofs].tocsc()
    if H.shape[0] == 0:
        lu = None
    elif previous is not None and previous.lu is not None and _same_pattern(previous.matrix, H):
        lu = previous.lu
        lu.update(H)
    else:
        lu = factorise(H)
    return replace(
        system,
        r=float(r),
        r_f=float(r_f),
        matrix=H,
        lu=lu,
        free_dofs=free_dofs,
        fixed_dofs=fixed_dofs,
        coupling=coupling,
        factor_seconds=time.perf_counter() - t0,
    )


def _same_pattern(A: sp.csc_matrix | None, B: sp.csc_matrix) -> bool:
    return (
        A is not None
        and A.shape == B.shape
        and A.nnz == B.nnz
        and np.array_equal(A.indptr, B.indptr)
        and np.array_equal(A.indices, B.indices)
    )


def _active_index(ops: MeshOperators, dofs: np.ndarray) -> np.ndarray:
    """Full dof index -> position among the active dofs (-1 for the others)."""
    index = -np.ones(ops.dim * ops.n_nodes, dtype=int)
    index[dofs] = np.arange(len(dofs))
    return index


def _active_strain(ops: MeshOperators, wcells: np.ndarray, dofs: np.ndarray) -> sp.csr_matrix:
    """Rows c * m_wet + k (wet cell k) of the strain map on the active dofs (walls dropped)."""
    mw, ns = len(wcells), ops.n_strain
    cols = _active_index(ops, dofs)[ops.element_dofs[wcells]]  # (mw, ld)
    rows = np.arange(mw)[:, None, None] + mw * np.arange(ns)[None, :, None]  # (mw, ns, 1)
    rows = np.broadcast_to(rows, (mw, ns, cols.shape[1]))
    cc = np.broadcast_to(cols[:, None, :], rows.shape)
    keep = cc >= 0
    vals = ops.element_strain[wcells][keep]
    return sp.csr_matrix((vals, (rows[keep], cc[keep])), shape=(ns * mw, len(dofs)))


def _assemble(system: StepSystem, r: float, r_f: float, dim: int) -> sp.csc_matrix:
    """H = sum_T (4 etabar |T| + r a_T) sum_c s_c s_c^T + diag(M/dt + r_f b) on the active dofs,
    from the cells' Gram matrices (= S^T diag(.) S without sparse products)."""
    n_dofs = len(system.dofs)
    w = system.viscous + r * system.a  # (mw,)
    idx = system.element_index
    ld = idx.shape[1] if idx is not None and idx.ndim == 2 else 0
    rows = np.broadcast_to(idx[:, :, None], (len(w), ld, ld))
    cols = np.broadcast_to(idx[:, None, :], (len(w), ld, ld))
    keep = (rows >= 0) & (cols >= 0)
    vals = (w[:, None, None] * system.element_gram)[keep]
    diag = np.tile(system.mass / system.dt + r_f * system.b, dim)
    k = np.arange(n_dofs)
    return sp.csc_matrix(
        (np.concatenate([vals, diag]), (np.concatenate([rows[keep], k]), np.concatenate([cols[keep], k]))),
        shape=(n_dofs, n_dofs),
    )


def factorise(H: sp.csc_matrix):
    """LDL^T of the SPD v-step matrix with QDLDL (AMD ordering; ``qdldl``, the OSQP group's
    factorisation, already a dependency of cvxpy): 1.5 times SuperLU's factorisation time but a
    faster solve, and the solve is what every ALG2 iteration pays (benchmarks/dynamics.py)."""
    return qdldl.Solver(sp.csc_matrix(H))


@dataclass(frozen=True)
class Alg2Result:
    velocity: np.ndarray  # (n, dim) u^{n+1} (zero off the active nodes)
    sigma: np.ndarray  # (ns, m) multiplier (zero off the wet cells)
    tau: np.ndarray  # (dim, n)
    q: np.ndarray  # (ns, m)
    z: np.ndarray  # (dim, n)
    status: Alg2Status
    system: StepSystem | None = None  # the v-step system at the end (penalties as adapted)


@dataclass
class _Iterate:
    """The ALG2 unknowns on the active set (mutable within one solve)."""

    v: np.ndarray  # (n_dofs,) component-major
    sig: np.ndarray  # (ns, m_wet)
    tau: np.ndarray  # (dim, n_active)
    q: np.ndarray  # (ns, m_wet)
    z: np.ndarray  # (dim, n_active)


@dataclass(frozen=True)
class _Residuals:
    """The four parts of the error estimate (m/s): primal strain l |e - q|, primal slip |v - z|,
    and the velocity changes dt R / M that the last changes of q and z cause through the
    multipliers (R = r S^T a dq, r_f b dz): all mass-weighted RMS over the active set."""

    strain: float
    slip: float
    strain_dual: float
    slip_dual: float

    @property
    def primal(self) -> float:
        return self.strain + self.slip

    @property
    def dual(self) -> float:
        return self.strain_dual + self.slip_dual


def solve_velocity(
    system: StepSystem,
    ops: MeshOperators,
    u_star: np.ndarray,
    law: ShallowLaw,
    viscosity: ViscosityLaw,
    tolerance: float,
    max_iterations: int,
    sigma0=None,
    tau0=None,
    q0=None,
    z0=None,
    factorised=True,
    prescribed_velocity: np.ndarray | None = None,
) -> Alg2Result:
    """ALG2 iterations for one step (see the module docstring). Raises Alg2NotConverged.

    prescribed_velocity (n, dim): v_D on ``system.prescribed`` (required when it has any node);
    u* is taken equal to it there."""
    t0 = time.perf_counter()
    act, wc = np.flatnonzero(system.active), np.flatnonzero(system.wet)
    us, v_fixed = _inertia_target(system, u_star, act, prescribed_velocity)
    x = _warm_start(system, ops, us, act, wc, sigma0, tau0, q0, z0)
    U = law.gravity * system.dt
    system, it, res, refac = _iterate(system, us, v_fixed, x, viscosity, tolerance * U / ERROR_SAFETY, max_iterations)
    error = ERROR_SAFETY * (res.primal + res.dual) / U
    na = len(act)
    V = x.v.reshape(ops.dim, na)
    status = Alg2Status(
        converged=bool(error <= tolerance),
        iterations=it,
        primal_residual=float(res.primal / U),
        dual_residual=float(res.dual / U),
        tolerance=float(tolerance),
        velocity_scale=U,
        max_speed=float(np.sqrt(np.max(np.einsum("ij,ij->j", V, V)))) if na else 0.0,
        factorised=bool(factorised or refac > 0),
        factor_seconds=system.factor_seconds if (factorised or refac > 0) else 0.0,
        solve_seconds=time.perf_counter() - t0,
        penalty=system.r,
        friction_penalty=system.r_f,
        error_estimate=float(error),
        refactorisations=refac,
        penalty_factors=penalty_factors(system),
    )
    if not status.converged:
        raise Alg2NotConverged(
            f"ALG2 did not converge in {it} iterations (velocity error estimate {error:.3g} g dt, "
            f"tolerance {tolerance:g})",
            status,
        )
    n, m, dim, ns = ops.n_nodes, ops.n_cells, ops.dim, ops.n_strain
    vel = np.zeros((n, dim))
    vel[act] = V.T
    return Alg2Result(
        velocity=vel,
        sigma=_scatter(x.sig, ns, wc, m),
        tau=_scatter(x.tau, dim, act, n),
        q=_scatter(x.q, ns, wc, m),
        z=_scatter(x.z, dim, act, n),
        status=status,
        system=system,
    )


def penalty_factors(system: StepSystem) -> tuple:
    """(r dt / (rho l^2), r_f dt / rho): the penalties relative to the inertia term M/dt."""
    rho, ell, dt = system.density, system.cell_size, system.dt
    return (system.r * dt / (rho * ell * ell), system.r_f * dt / rho)


def _inertia_target(system: StepSystem, u_star, act, prescribed_velocity):
    """u* on the active nodes (dim, n_active), with the prescribed values on the Dirichlet dofs."""
    us = np.asarray(u_star, dtype=float)[act].T.copy()
    dim = us.shape[0]
    if system.fixed_dofs is None:
        return us, None
    if prescribed_velocity is None:
        raise ValueError("solve_velocity: the system has prescribed nodes but no prescribed_velocity")
    v_fixed = np.asarray(prescribed_velocity, dtype=float)[act].T.ravel()[system.fixed_dofs]
    flat = us.reshape(-1)
    flat[system.fixed_dofs] = v_fixed
    return flat.reshape(dim, len(act)), v_fixed


def _warm_start(system, ops, us, act, wc, sigma0, tau0, q0, z0) -> _Iterate:
    ns, dim = ops.n_strain, ops.dim
    mw, na = len(wc), len(act)
    v = np.zeros(dim * na)
    if system.fixed_dofs is not None:
        v[system.fixed_dofs] = us.reshape(-1)[system.fixed_dofs]
    return _Iterate(
        v=v,
        sig=np.zeros((ns, mw)) if sigma0 is None else np.asarray(sigma0)[:, wc].copy(),
        tau=np.zeros((dim, na)) if tau0 is None else np.asarray(tau0)[:, act].copy(),
        q=np.zeros((ns, mw)) if q0 is None else np.asarray(q0)[:, wc].copy(),
        z=us.copy() if z0 is None else np.asarray(z0)[:, act].copy(),
    )


def _iterate(system, us, v_fixed, x: _Iterate, viscosity, tol_abs: float, max_iterations: int):
    """The ALG2 loop with residual balancing of the penalties; returns (system, iterations,
    last residuals, refactorisations). x is updated in place."""
    dim, na = us.shape
    mw = len(system.a)
    ns = system.S.shape[0] // max(mw, 1) if mw else 1
    rhs0 = (system.mass / system.dt * us).ravel() + system.load
    wa = system.a / max(float(system.a.sum()), 1e-300)
    wb = system.mass / max(float(system.mass.sum()), 1e-300)  # mass weights of the velocity norms
    ST = system.S.T.tocsr()
    lift = system.coupling @ v_fixed if v_fixed is not None else None
    res, refac, it = _Residuals(np.inf, np.inf, np.inf, np.inf), 0, 0
    acc = _Acceleration((x.q, x.z, x.sig, x.tau)) if ACCELERATE else None
    for it in range(1, max_iterations + 1):  # noqa: B007 (it is the count after the loop)
        rhs = (
            rhs0 + ST @ (system.a * (system.r * x.q - x.sig)).ravel() + (system.b * (system.r_f * x.z - x.tau)).ravel()
        )
        if system.lu is not None:
            if system.free_dofs is None:
                x.v = system.lu.solve(rhs)
            else:
                x.v[system.free_dofs] = system.lu.solve(rhs[system.free_dofs] - lift)
        e = (system.S @ x.v).reshape(ns, mw)
        V = x.v.reshape(dim, na)
        q_new, z_new = _shrinks(system, e, V, x, viscosity)
        res = _residuals(system, ST, e, V, q_new, z_new, x, wa, wb)
        new = (q_new, z_new, x.sig + system.r * (e - q_new), x.tau + system.r_f * (V - z_new))
        if res.primal + res.dual <= tol_abs or system.lu is None or it == max_iterations:
            x.q, x.z, x.sig, x.tau = new
            break
        x.q, x.z, x.sig, x.tau = acc.next(new, (x.q, x.z, x.sig, x.tau), system) if acc else new
        if system.adaptive and refac < MAX_REFACTORISATIONS and _is_check(it):
            changed = _balanced_penalties(system, res, 0.1 * tol_abs)
            if changed is not None:
                system = with_penalty(system, *changed, previous=system)
                lift = system.coupling @ v_fixed if v_fixed is not None else None
                refac += 1
                if acc:
                    x.q, x.z, x.sig, x.tau = new
                    acc = _Acceleration(new)
    return system, it, res, refac


class _Acceleration:
    """Nesterov extrapolation of ALG2's (q, z, sigma, tau) with restart (Goldstein, O'Donoghue,
    Setzer and Baraniuk 2014, fast ADMM for weakly convex problems, algorithm 8): the next v-step
    uses  hat_k+1 = x_k + (alpha_k - 1) / alpha_k+1 (x_k - x_k-1)  while the combined residual
    c_k = |sigma_k - hat sigma_k|^2 / r + r |q_k - hat q_k|^2 (weighted, plus the friction pair)
    falls by the factor ETA, and restarts from x_k-1 (alpha = 1) when it does not."""

    ETA = 0.999

    def __init__(self, start):
        self.prev, self.alpha, self.c = start, 1.0, np.inf

    def next(self, new, hat, system):
        q, z, sig, tau = new
        c = float(np.sum(system.a * ((sig - hat[2]) ** 2 / system.r + system.r * (q - hat[0]) ** 2))) + float(
            np.sum(system.b * ((tau - hat[3]) ** 2 / system.r_f + system.r_f * (z - hat[1]) ** 2))
        )
        if c < self.ETA * self.c:
            alpha = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * self.alpha**2))
            beta = (self.alpha - 1.0) / alpha
            out = tuple(n + beta * (n - p) for n, p in zip(new, self.prev))
            self.alpha, self.c = alpha, c
        else:
            out, self.alpha, self.c = self.prev, 1.0, self.c / self.ETA
        self.prev = new
        return out


def _shrinks(system, e, V, x: _Iterate, viscosity):
    """q-step (plastic shrink, or the power-law pointwise solve) and z-step (friction shrink)."""
    r, r_f = system.r, system.r_f
    thr_q = system.plastic / np.maximum(system.a * r, 1e-300)  # 2 K / (a r)   (1/s)
    thr_z = system.friction / np.maximum(system.b * r_f, 1e-300)  # F / (b r_f)   (m/s)
    y = e + x.sig / r
    if viscosity.kind == "power-law":
        q_new, _ = power_law_shrink(y, thr_q, r, viscosity.consistency, viscosity.exponent)
    else:
        q_new, _ = plastic_shrink(y, thr_q)
    z_new, _ = plastic_shrink(V + x.tau / r_f, thr_z)
    return q_new, z_new


def _residuals(system, ST, e, V, q_new, z_new, x: _Iterate, wa, wb) -> _Residuals:
    """The parts of the velocity error estimate (m/s), see ``_Residuals``."""
    dim, na = V.shape
    dt = system.dt
    force = ST @ (system.a * (q_new - x.q)).ravel() * system.r  # (n_dofs,) N
    if system.fixed_dofs is not None:
        force[system.fixed_dofs] = 0.0  # the prescribed velocities are exact
    dv = (dt * force).reshape(dim, na) / np.maximum(system.mass, 1e-300)
    return _Residuals(
        strain=system.cell_size * _rms(e - q_new, wa),
        slip=_rms(V - z_new, wb),
        strain_dual=_rms(dv, wb),
        slip_dual=_rms(dt * system.r_f * system.b * (z_new - x.z) / np.maximum(system.mass, 1e-300), wb),
    )


def _is_check(it: int) -> bool:
    """Balance the penalties at iterations 8, 16, 32, ..."""
    return it >= FIRST_BALANCE_CHECK and (it & (it - 1)) == 0


def _balanced_penalties(system: StepSystem, res: _Residuals, floor: float):
    """Residual balancing (Boyd et al. 2011, section 3.4.1; He, Yang and Wang 2000), separately
    for the strain penalty r and the friction penalty r_f: a primal residual more than
    BALANCE_RATIO times its dual one raises the penalty by PENALTY_STEP, the converse lowers it;
    residuals below ``floor`` (m/s) are left alone. Returns (r, r_f) or None when unchanged."""
    lo, hi = PENALTY_FACTOR_RANGE
    fq0, ff0 = penalty_factors(system)
    factors = []
    for f0, p, d in ((fq0, res.strain, res.strain_dual), (ff0, res.slip, res.slip_dual)):
        f = f0
        if max(p, d) > floor:
            if p > BALANCE_RATIO * d:
                f = min(hi, f0 * PENALTY_STEP)
            elif d > BALANCE_RATIO * p:
                f = max(lo, f0 / PENALTY_STEP)
        factors.append(f)
    if factors[0] == fq0 and factors[1] == ff0:
        return None
    return system.r * factors[0] / fq0, system.r_f * factors[1] / ff0


def _scatter(x, k, idx, size):
    out = np.zeros((k, size))
    out[:, idx] = x
    return out


def _rms(x: np.ndarray, w: np.ndarray) -> float:
    """sqrt(sum_k w_k |x_k|^2) for columns x_k (weights summing to one)."""
    if x.size == 0:
        return 0.0
    return float(np.sqrt(w @ np.einsum("ij,ij->j", x, x)))
