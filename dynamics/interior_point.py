"""A second velocity solver (``solver = "interior-point"``): the step's conic program solved by
the interior-point method of Clarabel, behind the protocol of ``dynamics.velocity``.

With w = v - u* on the free dofs (v = v_D on the prescribed ones), the step of
``onset.fem.velocity_step`` is the second-order cone program

    min  (1/2) w^T A w + g^T w + sum_T 2 K_T t_T + sum_i F_i s_i
    s.t. (t_T, e_T(v)) in SOC (wet cells with K_T > 0),  (s_i, v_i) in SOC (active nodes with F_i > 0)

A = diag(M/dt) + S^T diag(4 etabar |T|) S, g = A u* - (M u*/dt + l) (the shift w keeps the
objective of the size of one step's work, not of the kinetic energy, for the round-off of the
gap). No regularisation: the minimiser is the exact one of the step, so exact blocking holds as
with ALG2 (from rest, v = 0 iff the P1 factor >= 1; the interior point returns |v| at the level of
its tolerance, below the arrest threshold). The physical result comes from the cone duals z:
by the optimality conditions A v - (M u*/dt + l) = S^T z_e + z_v, so the depth-integrated stress
times area is s_T = 4 etabar |T| e_T - z_e,T (n_T = s_T / |T|) and the basal shear b_i = -z_v,i.

Error estimate (rigorous for a feasible pair): Phi is strongly convex with modulus M/dt, so
sum_i M_i |v_i - v*_i|^2 <= 2 dt (Phi(v) - Phi*) <= 2 dt gap, with gap = primal - dual objective;
the status reports sqrt(2 dt gap / sum M) / (g dt), which must be <= tolerance (otherwise
``VelocityNotConverged``). The energy bound is pessimistic (an error in velocity is the square
root of one in energy): tolerances below about 1e-5 g dt are then out of reach of double
precision on large steps, where ALG2 (whose estimate is not a bound) is the solver to use.
Constant viscosity only (a power law would need power cones). No warm start (Clarabel has none).

On a bed (``onset.fem.bed_field``) the inertia's diag(M) is the nodal metric M_i (I + c_i c_i^T)
and a friction cone is (s_i, W_i v_i), |W_i v_i| = |V_i| the speed along the bed, with weight
F_i + B_i (``onset.fem.velocity_step``); its dual is the shear in the node's tangent frame, and
the basal force on the dofs is W_i^T of it. The error bound holds as it is: the metric is >= M_i.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp

from onset.fem.velocity_step import VelocityStep
from onset.model import ProblemError, VelocitySettings

from .velocity import VelocityNotConverged, VelocityResult, VelocityStatus


@dataclass(frozen=True)
class _Program:
    """The cone program of one step and the maps back to the physical fields."""

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    cones: list
    free: np.ndarray  # dofs (into the active numbering) that are unknowns
    v_fixed: np.ndarray  # (n_dofs,) v_D on the prescribed dofs, 0 elsewhere
    u_star: np.ndarray  # (n_dofs,) u* on the active dofs
    cells: np.ndarray  # wet cells with a plastic cone
    nodes: np.ndarray  # indices into the active nodes with a friction cone
    S_cells: sp.csr_matrix  # (ns * len(cells), n_dofs) their strain rows, cell-major


@dataclass(frozen=True)
class InteriorPointSolver:
    """The step's SOCP by Clarabel (module docstring): tolerance on the certified error over g dt."""

    tolerance: float = 1e-6
    max_iterations: int = 200
    name: str = "interior-point"

    @classmethod
    def from_settings(cls, settings: VelocitySettings) -> InteriorPointSolver:
        for k in dict(settings.options):
            raise ProblemError(f"dynamics.velocity.interior-point.{k}: unknown key (the solver has no options)")
        return cls(settings.tolerance, settings.max_iterations)

    def check_problem(self, problem) -> None:
        if problem.material.viscosity_law.kind != "constant":
            raise ProblemError(
                "dynamics.velocity.solver: 'interior-point' needs a constant viscosity "
                f"(the material's is {problem.material.viscosity_law.kind!r}); use 'alg2'"
            )

    def initial_warm(self, ops, velocity):
        return None

    def at_rest(self, warm):
        return None

    def warm_from_arrays(self, arrays):
        return None

    def solve(self, step: VelocityStep, warm=None) -> VelocityResult:
        t0 = time.perf_counter()
        ops = step.ops
        act = np.flatnonzero(step.active)
        n, m, dim, ns = ops.n_nodes, ops.n_cells, ops.dim, ops.n_strain
        U = step.velocity_scale
        if len(act) == 0:
            status = VelocityStatus(True, 0, 0.0, self.tolerance, U, 0.0, solve_seconds=time.perf_counter() - t0)
            return VelocityResult(np.zeros((n, dim)), np.zeros((ns, m)), np.zeros((dim, n)), status)
        prog = _program(step, act)
        total_mass = float(step.mass[act].sum())
        gap_target = (self.tolerance * U) ** 2 * total_mass / (2.0 * step.dt)
        for attempt in SETTINGS:  # the second: shorter steps and less regularisation, if the first stalls
            sol = clarabel.DefaultSolver(
                prog.P, prog.q, prog.A, prog.b, prog.cones, _settings(self, gap_target, attempt)
            )
            sol = sol.solve()
            gap = max(float(sol.obj_val) - float(sol.obj_val_dual), 0.0)
            error = float(np.sqrt(2.0 * step.dt * gap / max(total_mass, 1e-300)) / U)
            if error <= self.tolerance:
                break
        x = np.asarray(sol.x)
        v = prog.v_fixed.copy()
        v[prog.free] = prog.u_star[prog.free] + x[: len(prog.free)]
        V = v.reshape(dim, len(act))
        status = VelocityStatus(
            converged=bool(error <= self.tolerance and np.all(np.isfinite(x))),
            iterations=int(sol.iterations),
            error_estimate=error,
            tolerance=float(self.tolerance),
            velocity_scale=U,
            max_speed=float(np.sqrt(np.max(np.einsum("ij,ij->j", V, V)))),
            factorisations=int(sol.iterations),
            solve_seconds=time.perf_counter() - t0,
            details={"clarabel_status": str(sol.status), "duality_gap": gap},
        )
        if not status.converged:
            raise VelocityNotConverged(
                f"interior point did not reach the tolerance ({sol.status}, {sol.iterations} iterations, "
                f"certified velocity error {error:.3g} g dt, tolerance {self.tolerance:g})",
                status,
            )
        return _result(step, act, prog, v, np.asarray(sol.z), status)


# Clarabel settings beyond the defaults, tried in turn: a feasibility tolerance of 1e-12 stalls
# ("almost solved") on steps with rigid zones, 1e-10 does not (measured on a Bingham release)
SETTINGS = ({"tol_feas": 1e-10}, {"tol_feas": 1e-10, "max_step_fraction": 0.9, "static_regularization_constant": 1e-10})


def _settings(solver: InteriorPointSolver, gap_target: float, extra: dict):
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.max_iter = int(solver.max_iterations)
    s.tol_gap_abs = 0.5 * gap_target
    s.tol_gap_rel = 1e-13
    for k, v in extra.items():
        setattr(s, k, v)
    return s


def _program(step: VelocityStep, act: np.ndarray) -> _Program:
    ops = step.ops
    n, m, dim, ns = ops.n_nodes, ops.n_cells, ops.dim, ops.n_strain
    na = len(act)
    dofs = np.concatenate([act + k * n for k in range(dim)])
    fixed = np.tile(step.prescribed[act], dim)
    free = np.flatnonzero(~fixed)
    u_star = step.u_star[act].T.ravel()
    v_fixed = np.zeros(dim * na)
    if step.prescribed_velocity is not None:
        v_fixed[fixed] = step.prescribed_velocity[act].T.ravel()[fixed]
    wc = np.flatnonzero(step.wet)
    rows = (wc[:, None] + m * np.arange(ns)[None, :]).ravel()  # cell-major rows of the strain map
    S_wet = ops.strain[rows][:, dofs].tocsr()
    visc = np.repeat(step.viscous[wc], ns)
    inertia = _inertia_matrix(step, act)
    H = (inertia + S_wet.T @ sp.diags(visc) @ S_wet).tocsr()
    # w = v - u* on the free dofs, v = v_D on the fixed ones
    v0 = np.where(fixed, v_fixed, u_star)
    rhs = inertia @ u_star + step.load[dofs]
    g = (H @ v0 - rhs)[free]
    cells = wc[step.plastic[wc] > 0]
    cell_rows = (cells[:, None] + m * np.arange(ns)[None, :]).ravel()
    S_cells = ops.strain[cell_rows][:, dofs].tocsr()
    friction = step.friction[act]
    nodes = np.flatnonzero((friction > 0) & ~step.prescribed[act])
    nf, nc, nn = len(free), len(cells), len(nodes)
    P = sp.block_diag([H[free][:, free], sp.csc_matrix((nc + nn, nc + nn))], format="csc")
    q = np.concatenate([g, step.plastic[cells], friction[nodes]])
    A_rows, b_parts, cones = [], [], []
    # plastic cones: (t_T, e_T(v)) with e = S (v0 + w) on the free part
    blocks = _cell_cone_rows(S_cells[:, free], nc, ns, nf, nn)
    e0 = (S_cells @ v0).reshape(nc, ns)
    A_rows.append(blocks)
    b_parts.append(np.concatenate([np.zeros((nc, 1)), e0], axis=1).ravel())
    cones += [clarabel.SecondOrderConeT(ns + 1)] * nc
    # friction cones: (s_i, v_i) with v = v0 + w (on a bed (s_i, W_i v_i): |W_i v_i| = |V_i|)
    W = None if step.bed is None else ops.field.speed[act[nodes]]
    A_rows.append(_node_cone_rows(free, nodes, na, dim, nf, nc, nn, W))
    V0 = v0.reshape(dim, na)[:, nodes].T
    V0 = V0 if W is None else np.einsum("kab,kb->ka", W, V0)
    b_parts.append(np.concatenate([np.zeros((nn, 1)), V0], axis=1).ravel())
    cones += [clarabel.SecondOrderConeT(dim + 1)] * nn
    A = sp.vstack(A_rows).tocsc()
    return _Program(
        P=sp.triu(P).tocsc(),
        q=q,
        A=A,
        b=np.concatenate(b_parts),
        cones=cones,
        free=free,
        v_fixed=v_fixed,
        u_star=u_star,
        cells=cells,
        nodes=nodes,
        S_cells=S_cells,
    )


def _cell_cone_rows(S_free: sp.csr_matrix, nc: int, ns: int, nf: int, nn: int) -> sp.csr_matrix:
    """Rows -[t_T; S_T w] of the plastic cones (cone T: rows T (ns + 1) .. T (ns + 1) + ns)."""
    width = nf + nc + nn
    S = S_free.tocoo()
    cell, comp = np.divmod(S.row, ns)
    r = np.concatenate([np.arange(nc) * (ns + 1), cell * (ns + 1) + 1 + comp])
    c = np.concatenate([nf + np.arange(nc), S.col])
    v = np.concatenate([-np.ones(nc), -S.data])
    return sp.csr_matrix((v, (r, c)), shape=(nc * (ns + 1), width))


def _node_cone_rows(free, nodes, na, dim, nf, nc, nn, W=None) -> sp.csr_matrix:
    """Rows -[s_i; w_i] of the friction cones (the nodes' dofs are all free); on a bed
    -[s_i; W_i w_i] (W (nn, dim, dim))."""
    width = nf + nc + nn
    pos = -np.ones(dim * na, dtype=int)
    pos[free] = np.arange(nf)
    k = np.arange(nn)
    r, c, v = [k * (dim + 1)], [nf + nc + k], [-np.ones(nn)]
    for d in range(dim):
        for b in range(dim) if W is not None else (d,):
            r.append(k * (dim + 1) + 1 + d)
            c.append(pos[b * na + nodes])
            v.append(-np.ones(nn) if W is None else -W[:, d, b])
    r, c, v = np.concatenate(r), np.concatenate(c), np.concatenate(v)
    return sp.csr_matrix((v, (r, c)), shape=(nn * (dim + 1), width))


def _inertia_matrix(step: VelocityStep, act: np.ndarray) -> sp.csr_matrix:
    """M / dt on the active dofs: diag(M) on the plane, the nodal metric blocks on a bed."""
    dim, na = step.ops.dim, len(act)
    if step.bed is None:
        return sp.diags(np.tile(step.mass[act], dim) / step.dt).tocsr()
    B = step.bed.mass_blocks[act] / step.dt
    j = np.arange(na)
    r = np.concatenate([j + a * na for a in range(dim) for _ in range(dim)])
    c = np.concatenate([j + b * na for _ in range(dim) for b in range(dim)])
    v = np.concatenate([B[:, a, b] for a in range(dim) for b in range(dim)])
    return sp.csr_matrix((v, (r, c)), shape=(dim * na, dim * na))


def _result(step: VelocityStep, act, prog: _Program, v: np.ndarray, z: np.ndarray, status) -> VelocityResult:
    """Velocity, membrane stress and basal shear from the primal v and the cone duals z."""
    ops = step.ops
    n, m, dim, ns = ops.n_nodes, ops.n_cells, ops.dim, ops.n_strain
    na, nc, nn = len(act), len(prog.cells), len(prog.nodes)
    vel = np.zeros((n, dim))
    vel[act] = v.reshape(dim, na).T
    z_cells = z[: nc * (ns + 1)].reshape(nc, ns + 1)[:, 1:]  # (nc, ns): z_e
    z_nodes = z[nc * (ns + 1) :].reshape(nn, dim + 1)[:, 1:]  # (nn, dim): z_v
    stress = np.zeros((ns, m))
    stress[:, prog.cells] = -z_cells.T
    if np.any(step.viscous):
        e = (ops.strain @ vel.T.ravel()).reshape(ns, m)
        stress = stress + step.viscous[None, :] * e
    basal = np.zeros((dim, n))
    if step.bed is None:
        basal[:, act[prog.nodes]] = -z_nodes.T
    else:  # the cone's dual is the shear in the node's tangent frame: W^T of it on the dofs
        basal[:, act[prog.nodes]] = -np.einsum("kba,kb->ak", step.ops.field.speed[act[prog.nodes]], z_nodes)
    return VelocityResult(velocity=vel, membrane=stress / ops.area[None, :], basal=basal, status=status)
