"""The ALG2 velocity solver (``solver = "alg2"``): the step of ``onset.fem.velocity_step`` by
decomposition-coordination (augmented Lagrangian), behind the protocol of ``dynamics.velocity``.

With q_T = e_T(v), z_i = v_i, multipliers sigma_T, tau_i and penalty weights a_T = hw_T |T|
(r, Pa s) and b_i = (lumping @ hw)_i (r_f, kg/(m3 s)):

    v-step:  [M/dt + S^T diag(4 etabar |T| + r a) S + r_f diag(b)] v
                = M u*/dt + l - S^T (a sigma) + r S^T (a q) - b tau + r_f b z
             (S: the strain map e = S v on the active dofs; LDL^T by QDLDL, ``factorise``)
    q-step:  y = e(v) + sigma / r,   q = y max(0, 1 - 2 K_T / (a_T r |y|))   (or the power-law solve)
    z-step:  w = v + tau / r_f,      z = w max(0, 1 - F_i / (b_i r_f |w|))
    update:  sigma += r (e(v) - q),  tau += r_f (v - z)

The physical result: the membrane stress n_T = hw_T sigma_T + 4 etabar e_T(v) (the viscous part
for a constant viscosity; a power-law one is inside sigma) and the basal shear b_i tau_i.

Stopping test: an estimate of the velocity error the step lets into the flow, in m/s,

    err = 4 (l |e(v) - q| + |v - z| + |dt R_q / M| + |dt R_z / M|),
    R_q = r S^T a (q - q_old),  R_z = r_f b (z - z_old)   (N)

(|.| mass-weighted RMS over the wet cells / active nodes; l the mean cell size). The last two
terms are the velocity change the residual force R = R_q + R_z of the v-step optimality causes
through the inertia (v solves Phi's optimality system up to R, with sigma, tau admissible
multipliers after the shrinks); the first two are the primal infeasibilities in velocity units;
the factor 4 (ERROR_SAFETY) covers the ratio of the true error to the sum measured in flowing
states (docs/dynamics_scheme.md, section 6, with the one case it does not cover and why the
rigorous bound is not the test). The step is converged when err <= tolerance * U with U = g dt:
the error is then a fixed fraction of what one step does, so over a run of duration T it adds up
to at most tolerance * g * T whatever the time step. A step that does not converge in
max_iterations raises ``Alg2NotConverged``; it is never returned as a result.

Acceleration (option ``accelerate``, default on): the v-step uses Nesterov extrapolations of
(q, z, sigma, tau) with restart (``_Acceleration``; Goldstein et al. 2014); the residual force of
the estimate is measured against the extrapolated q, z the v-step used, and the returned iterate
is the plain one.

Penalties (unless the option ``penalty`` fixes r, Pa s, and r_f = r / l^2): r = f_q rho l^2 / dt,
r_f = f_f rho / dt, the factors carried from step to step in the warm state and adapted by
residual balancing within a step (strain and friction separately, at iterations 8, 16, 32, ...,
at most MAX_REFACTORISATIONS changes a step): the minimiser does not depend on r, only the number
of iterations does. The factorisation is kept in the warm state and reused while h, dt, the
prescribed nodes and the penalties do not change (a layer at rest); a new matrix of the same
pattern is refactorised numerically only (the symbolic analysis kept).

Prescribed velocities (inflow edges): on the prescribed nodes D, v = v_D is an inhomogeneous
Dirichlet condition. The v-step matrix H over the active dofs is split into free (F) and
prescribed (D) blocks and only H_FF is factorised (SPD); every iteration solves
H_FF v_F = rhs_F - H_FD v_D and sets v_D. The q-step and z-step act on the whole field: the strain
of a cell touching D contains v_D, and the z-step on D converges in two iterations to z_D = v_D
(b tau_D = the friction the prescribed nodes carry).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import qdldl
import scipy.sparse as sp

from onset.fem.velocity_step import P1Operators, VelocityStep
from onset.model import ProblemError, VelocitySettings

from .velocity import VelocityNotConverged, VelocityResult, VelocityStatus
from .viscosity import plastic_shrink, power_law_shrink

# initial penalties r = f_q rho l^2 / dt (Pa s), r_f = f_f rho / dt (kg/(m3 s)): the augmented terms
# are then f times the inertia term M/dt of the matrix; residual balancing adapts f_q, f_f
DEFAULT_PENALTY_FACTOR = 10.0
BALANCE_RATIO = 10.0  # a penalty changes when its primal and dual residuals differ by more
PENALTY_STEP = 4.0  # ... by this factor
PENALTY_FACTOR_RANGE = (1e-3, 1e5)
MAX_REFACTORISATIONS = 4  # penalty changes (refactorisations) within one step
FIRST_BALANCE_CHECK = 8  # balancing at iterations 8, 16, 32, ...
ERROR_SAFETY = 4.0  # err = ERROR_SAFETY * (sum of the four parts)
OPTIONS = ("penalty", "accelerate")  # [dynamics.velocity.alg2]


class Alg2NotConverged(VelocityNotConverged):
    """ALG2 reached max_iterations with the error estimate above tolerance."""


def penalties(factors, density: float, cell_size: float, dt: float) -> tuple[float, float]:
    """(r, r_f) = (f_q rho l^2 / dt, f_f rho / dt) of the penalty factors (f_q, f_f)."""
    return factors[0] * density * cell_size * cell_size / dt, factors[1] * density / dt


class _Factor:
    """A QDLDL factorisation and the matrix whose values it holds (updated in place: a system
    whose matrix is not ``matrix`` must refactorise before it solves)."""

    def __init__(self, lu, matrix):
        self.lu, self.matrix = lu, matrix


@dataclass(frozen=True)
class StepSystem:
    """ALG2's v-step of one velocity step (h, dt, penalties fixed), restricted to the active dofs."""

    h: np.ndarray  # (m,) thickness used (m)
    dt: float
    wet: np.ndarray  # (m,) bool
    active: np.ndarray  # (n,) bool
    prescribed: np.ndarray  # (n,) bool
    dofs: np.ndarray  # active dof indices into the component-major full vector
    S: sp.csr_matrix  # (ns * m_wet, n_dofs) strain map on the active set
    mass: np.ndarray  # (n_active,) M_i (kg)
    b: np.ndarray  # (n_active,) lumped wet volume (m3): the friction penalty weights
    a: np.ndarray  # (m_wet,) hw_T |T| (m3)
    plastic: np.ndarray  # (m_wet,) 2 K_T (N m)
    friction: np.ndarray  # (n_active,) F_i (N)
    load: np.ndarray  # (n_dofs,) l (N)
    viscous: np.ndarray  # (m_wet,) 4 etabar |T|
    element_gram: np.ndarray  # (m_wet, ld, ld) Gram matrices of the wet cells
    element_index: np.ndarray  # (m_wet, ld) their dofs in the active numbering, -1 on walls
    adaptive: bool  # False when the user fixed the penalty
    cell_size: float
    density: float
    r: float = 0.0
    r_f: float = 0.0
    matrix: sp.csc_matrix | None = None  # the v-step matrix (SPD), free block
    factor: _Factor | None = None  # its factorisation (None without unknowns)
    factor_seconds: float = 0.0
    free_dofs: np.ndarray | None = None  # indices into dofs of the unknowns (None: all)
    fixed_dofs: np.ndarray | None = None  # indices into dofs of the prescribed values
    coupling: sp.csr_matrix | None = None  # H_FD (n_free, n_fixed)

    @property
    def lu(self):
        """The factorisation, holding this system's matrix."""
        if self.factor is None:
            return None
        if self.factor.matrix is not self.matrix:
            self.factor.lu.update(self.matrix)
            self.factor.matrix = self.matrix
        return self.factor.lu


def step_system(step: VelocityStep, r: float, r_f: float, adaptive: bool, previous=None) -> StepSystem:
    """ALG2's system of a velocity step with penalties (r, r_f), factorised (``with_penalty``)."""
    t0 = time.perf_counter()
    ops = step.ops
    n, dim = ops.n_nodes, ops.dim
    act = np.flatnonzero(step.active)
    dofs = np.concatenate([act + k * n for k in range(dim)])
    wcells = np.flatnonzero(step.wet)
    edofs, _, egram = ops.element_blocks
    system = StepSystem(
        h=step.h,
        dt=step.dt,
        wet=step.wet,
        active=step.active,
        prescribed=step.prescribed,
        dofs=dofs,
        S=_active_strain(ops, wcells, dofs),
        mass=step.mass[act],
        b=step.volume[act],
        a=step.h_wet[wcells] * ops.area[wcells],
        plastic=step.plastic[wcells],
        friction=step.friction[act],
        load=step.load[dofs],
        viscous=step.viscous[wcells],
        element_gram=egram[wcells],
        element_index=_active_index(ops, dofs)[edofs[wcells]],
        adaptive=adaptive,
        cell_size=ops.cell_size,
        density=step.density,
    )
    return with_penalty(system, r, r_f, t0, previous)


def with_penalty(
    system: StepSystem, r: float, r_f: float, t0: float | None = None, previous: StepSystem | None = None
) -> StepSystem:
    """The system with penalties r, r_f: H = S^T diag(4 etabar |T| + r a) S + diag(M/dt + r_f b)
    over the free dofs (the prescribed ones lifted: H_FD), factorised. When ``previous`` has a
    matrix of the same sparsity pattern, its factorisation is updated in place (QDLDL's numeric
    refactorisation: the ordering and the symbolic analysis are kept)."""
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
        factor = None
    elif previous is not None and previous.factor is not None and _same_pattern(previous.matrix, H):
        factor = previous.factor
        factor.lu.update(H)
        factor.matrix = H
    else:
        factor = _Factor(factorise(H), H)
    return replace(
        system,
        r=float(r),
        r_f=float(r_f),
        matrix=H,
        factor=factor,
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


def _active_index(ops: P1Operators, dofs: np.ndarray) -> np.ndarray:
    """Full dof index -> position among the active dofs (-1 for the others)."""
    index = -np.ones(ops.dim * ops.n_nodes, dtype=int)
    index[dofs] = np.arange(len(dofs))
    return index


def _active_strain(ops: P1Operators, wcells: np.ndarray, dofs: np.ndarray) -> sp.csr_matrix:
    """Rows c * m_wet + k (wet cell k) of the strain map on the active dofs (walls dropped)."""
    mw, ns = len(wcells), ops.n_strain
    edofs, estrain, _ = ops.element_blocks
    cols = _active_index(ops, dofs)[edofs[wcells]]  # (mw, ld)
    rows = np.arange(mw)[:, None, None] + mw * np.arange(ns)[None, :, None]  # (mw, ns, 1)
    rows = np.broadcast_to(rows, (mw, ns, cols.shape[1]))
    cc = np.broadcast_to(cols[:, None, :], rows.shape)
    keep = cc >= 0
    vals = estrain[wcells][keep]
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


@dataclass(frozen=True)
class Alg2Warm:
    """What ALG2 carries from step to step (full-size arrays, zero off the wet cells / active
    nodes): the multipliers and auxiliary fields, the penalty factors, and the last system with its
    factorisation (not saved: a restart factorises again)."""

    sigma: np.ndarray  # (ns, m)
    tau: np.ndarray  # (dim, n)
    q: np.ndarray  # (ns, m)
    z: np.ndarray  # (dim, n)
    penalty_factors: np.ndarray  # (2,) (r dt / (rho l^2), r_f dt / rho)
    system: StepSystem | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in ("sigma", "tau", "q", "z", "penalty_factors")}


@dataclass(frozen=True)
class Alg2Solver:
    """ALG2 with the tolerance (on the error estimate over g dt), the iteration limit and its
    options: ``penalty`` (a fixed r, Pa s; default: adaptive) and ``accelerate`` (Nesterov)."""

    tolerance: float = 1e-6
    max_iterations: int = 5000
    penalty: float | None = None
    accelerate: bool = True
    name: str = "alg2"

    @classmethod
    def from_settings(cls, settings: VelocitySettings) -> Alg2Solver:
        opts = dict(settings.options)
        for k in opts:
            if k not in OPTIONS:
                raise ProblemError(f"dynamics.velocity.alg2.{k}: unknown key (allowed: {', '.join(OPTIONS)})")
        penalty = opts.get("penalty")
        if penalty is not None and (isinstance(penalty, bool) or not isinstance(penalty, (int, float)) or penalty <= 0):
            raise ProblemError(f"dynamics.velocity.alg2.penalty: must be a number > 0 (Pa s), got {penalty!r}")
        accelerate = opts.get("accelerate", True)
        if not isinstance(accelerate, bool):
            raise ProblemError(f"dynamics.velocity.alg2.accelerate: must be true or false, got {accelerate!r}")
        return cls(settings.tolerance, settings.max_iterations, None if penalty is None else float(penalty), accelerate)

    def initial_warm(self, ops: P1Operators, velocity: np.ndarray) -> Alg2Warm:
        return Alg2Warm(
            sigma=np.zeros((ops.n_strain, ops.n_cells)),
            tau=np.zeros((ops.dim, ops.n_nodes)),
            q=np.zeros((ops.n_strain, ops.n_cells)),
            z=np.asarray(velocity, dtype=float).T.copy(),
            penalty_factors=np.full(2, DEFAULT_PENALTY_FACTOR),
        )

    def at_rest(self, warm: Alg2Warm | None) -> Alg2Warm | None:
        """The multipliers of ``warm``, z = 0, the default penalties and no system."""
        if warm is None:
            return None
        return replace(warm, z=np.zeros_like(warm.z), penalty_factors=np.full(2, DEFAULT_PENALTY_FACTOR), system=None)

    def warm_from_arrays(self, arrays: dict) -> Alg2Warm:
        return Alg2Warm(
            **{k: np.asarray(arrays[k], dtype=float) for k in ("sigma", "tau", "q", "z", "penalty_factors")}
        )

    def system(self, step: VelocityStep, warm: Alg2Warm | None) -> tuple[StepSystem, bool]:
        """(system, reused): the warm state's system when h, dt, the prescribed nodes and the
        penalties are those of the step (a layer at rest), else a new one (refactorising the old
        factorisation in place when the pattern is the same)."""
        factors = tuple(float(f) for f in (warm.penalty_factors if warm is not None else (DEFAULT_PENALTY_FACTOR,) * 2))
        rho, ell = step.density, step.ops.cell_size
        if self.penalty is not None:
            r, r_f = self.penalty, self.penalty / (ell * ell)
        else:
            r, r_f = penalties(factors, rho, ell, step.dt)
        old = warm.system if warm is not None else None
        if (
            old is not None
            and old.dt == step.dt
            and np.array_equal(old.h, step.h)
            and np.array_equal(old.prescribed, step.prescribed)
            and (self.penalty is not None or (old.r, old.r_f) == (r, r_f))
        ):
            return old, True
        return step_system(step, r, r_f, self.penalty is None, previous=old), False

    def solve(self, step: VelocityStep, warm: Alg2Warm | None = None) -> VelocityResult:
        """ALG2 iterations for one step (module docstring). Raises Alg2NotConverged."""
        t0 = time.perf_counter()
        system, reused = self.system(step, warm)
        act, wc = np.flatnonzero(step.active), np.flatnonzero(step.wet)
        us = step.u_star[act].T.copy()
        v_fixed = None
        if system.fixed_dofs is not None:
            v_fixed = us.reshape(-1)[system.fixed_dofs].copy()
        x = _warm_start(system, step.ops, us, act, wc, warm)
        U = step.velocity_scale
        tol_abs = self.tolerance * U / ERROR_SAFETY
        system, it, res, refac = _iterate(
            system, us, v_fixed, x, step.viscosity, tol_abs, self.max_iterations, self.accelerate
        )
        status = self._status(step, system, x, it, res, refac, reused, time.perf_counter() - t0)
        if not status.converged:
            raise Alg2NotConverged(
                f"ALG2 did not converge in {it} iterations (velocity error estimate {status.error_estimate:.3g} g dt, "
                f"tolerance {self.tolerance:g})",
                status,
            )
        return _result(step, system, x, status)

    def _status(self, step, system, x, it, res, refac, reused, seconds) -> VelocityStatus:
        U = step.velocity_scale
        error = ERROR_SAFETY * (res.primal + res.dual) / U
        na = int(step.active.sum())
        V = x.v.reshape(step.ops.dim, na)
        n_factor = (0 if reused else 1) + refac
        return VelocityStatus(
            converged=bool(error <= self.tolerance),
            iterations=it,
            error_estimate=float(error),
            tolerance=float(self.tolerance),
            velocity_scale=U,
            max_speed=float(np.sqrt(np.max(np.einsum("ij,ij->j", V, V)))) if na else 0.0,
            factorisations=n_factor,
            factor_seconds=system.factor_seconds if n_factor else 0.0,
            solve_seconds=seconds,
            details={
                "primal_residual": float(res.primal / U),
                "dual_residual": float(res.dual / U),
                "penalty": system.r,
                "friction_penalty": system.r_f,
                "refactorisations": refac,
                "penalty_factors": penalty_factors(system),
            },
        )


def _result(step: VelocityStep, system: StepSystem, x: _Iterate, status: VelocityStatus) -> VelocityResult:
    """The physical result (membrane stress, basal shear) and the warm state of the last iterate."""
    ops = step.ops
    act, wc = np.flatnonzero(step.active), np.flatnonzero(step.wet)
    n, m, dim, ns = ops.n_nodes, ops.n_cells, ops.dim, ops.n_strain
    vel = np.zeros((n, dim))
    vel[act] = x.v.reshape(dim, len(act)).T
    warm = Alg2Warm(
        sigma=_scatter(x.sig, ns, wc, m),
        tau=_scatter(x.tau, dim, act, n),
        q=_scatter(x.q, ns, wc, m),
        z=_scatter(x.z, dim, act, n),
        penalty_factors=np.array(penalty_factors(system), dtype=float),
        system=system,
    )
    membrane = step.h_wet[None, :] * warm.sigma
    if np.any(step.viscous):
        e = (ops.strain @ vel.T.ravel()).reshape(ns, m)
        membrane = membrane + (step.viscous / ops.area)[None, :] * e
    return VelocityResult(
        velocity=vel, membrane=membrane, basal=warm.tau * step.volume[None, :], status=status, warm=warm
    )


def penalty_factors(system: StepSystem) -> tuple:
    """(r dt / (rho l^2), r_f dt / rho): the penalties relative to the inertia term M/dt."""
    rho, ell, dt = system.density, system.cell_size, system.dt
    return (system.r * dt / (rho * ell * ell), system.r_f * dt / rho)


def _warm_start(system: StepSystem, ops: P1Operators, us, act, wc, warm: Alg2Warm | None) -> _Iterate:
    ns, dim = ops.n_strain, ops.dim
    mw, na = len(wc), len(act)
    v = np.zeros(dim * na)
    if system.fixed_dofs is not None:
        v[system.fixed_dofs] = us.reshape(-1)[system.fixed_dofs]
    if warm is None:
        return _Iterate(v=v, sig=np.zeros((ns, mw)), tau=np.zeros((dim, na)), q=np.zeros((ns, mw)), z=us.copy())
    return _Iterate(
        v=v, sig=warm.sigma[:, wc].copy(), tau=warm.tau[:, act].copy(), q=warm.q[:, wc].copy(), z=warm.z[:, act].copy()
    )


def _iterate(system, us, v_fixed, x: _Iterate, viscosity, tol_abs: float, max_iterations: int, accelerate: bool):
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
    acc = _Acceleration((x.q, x.z, x.sig, x.tau)) if accelerate else None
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
