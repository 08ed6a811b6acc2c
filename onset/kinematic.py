"""Kinematic (upper-bound) safety factors with P1 velocities (MODEL.md section 3).

    lambda_c = inf { j_h(v) : v = 0 on walls, L_h(v) = 1 }

discretised with continuous P1 velocities (``method="p1"``: the velocity space
of the dynamic solver) or discontinuous P1 velocities with jump terms on
interior and wall facets (``method="p1-discontinuous"``). Both are one SOCP
built from whole-array cones and solved by Clarabel:

    minimise  sum_T t_T + sum_i s_i (+ sum_{e,a} r_{e,a})
    subject to t_T >= 2 K_T ||D_T||_s,  s_i >= F_i |v_i|,
               r_{e,a} >= Ke_{e,a} sqrt(4 (w.n)^2 + (w.t)^2),  L(v) = 1

(each cone scaled by its own weight so that the solver sees the local
dissipation, and the whole problem by the total load so that the optimum
is lambda itself and v is of order one). The returned factor is
j(v) / L(v) recomputed in double precision from the returned velocity: a valid
upper bound whatever the solver's accuracy.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .constitutive import shallow_norm_map
from .discretization import LayerIntegrals
from .mesh import Mesh, barycentric_gradients, wall_facets, wall_nodes
from .problem import Wall


GAP_TOLERANCE = 1e-5  # largest accepted relative gap between the recomputed factor and the dual objective


class SolverError(RuntimeError):
    """The conic solver did not return an optimal solution."""


@dataclass(frozen=True)
class SolverStatus:
    """What the conic solver reported."""

    solver: str
    status: str
    converged: bool
    iterations: int | None
    primal_objective: float | None
    dual_objective: float | None
    compile_seconds: float
    solve_seconds: float
    total_seconds: float
    relative_gap: float | None = None  # |j(v)/L(v) - dual objective| / j(v)/L(v)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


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
        out = np.zeros((n, self.velocity.shape[2]))
        cnt = np.zeros(n)
        for i in range(mesh.t.shape[0]):  # local vertices, not cells
            np.add.at(out, mesh.t[i], self.velocity[:, i, :])
            np.add.at(cnt, mesh.t[i], 1.0)
        return out / cnt[:, None]


@dataclass(frozen=True)
class KinematicResult:
    factor: float            # j(v)/L(v), an upper bound (inf when there is no load)
    no_load: bool
    mechanism: OnsetMechanism | None
    status: SolverStatus | None
    n_dofs: int


@dataclass(frozen=True)
class _Operators:
    """Linear maps from the free dofs x to the cone arguments and the load."""

    strain: list            # sparse (m, ndof) rows of E d (scaled by nothing)
    strain_weight: np.ndarray   # 2 K_T
    friction: list          # sparse (nfr, ndof) per component
    friction_weight: np.ndarray
    jump: list              # sparse (nj, ndof): (2 w.n, w.t) in 2D, (2 w) in 1D
    jump_weight: np.ndarray
    load: np.ndarray        # (ndof,)
    load_gross: np.ndarray  # (ndof,) the same sums with absolute values (to detect L == 0)
    expand: sp.csr_matrix   # (n_full_dofs, ndof) free dofs -> full field (component-major)
    full_shape: tuple


def _strain_rows(grad_mat, dim: int) -> list:
    """Sparse maps from the component-major velocity dofs to the rows of E (d11, d22, d12)
    per cell (|.| of them is ||D||_s), or to d11 = v' in 1D; grad_mat(k) is d/dx_k per cell."""
    if dim == 1:
        return [grad_mat(0).tocsr()]
    Dx, Dy = grad_mat(0), grad_mat(1)
    Z = sp.csr_matrix(Dx.shape)
    d11, d22, d12 = sp.hstack([Dx, Z]), sp.hstack([Z, Dy]), 0.5 * sp.hstack([Dy, Dx])
    E = shallow_norm_map()
    return [(E[r, 0] * d11 + E[r, 1] * d22 + E[r, 2] * d12).tocsr() for r in range(3)]


def _component_rows(sel: sp.csr_matrix, ncomp: int) -> list:
    """For each velocity component k, the selection ``sel`` applied to that component's block."""
    return [sp.hstack([sel if j == k else sp.csr_matrix(sel.shape) for j in range(ncomp)]).tocsr()
            for k in range(ncomp)]


def p1_operators(mesh: Mesh, layer: LayerIntegrals, walls: tuple[Wall, ...]) -> _Operators:
    """Continuous P1: dofs are the nodal velocities of the non-wall nodes, component-major."""
    dim = mesh.p.shape[0]
    n, m = mesh.p.shape[1], mesh.t.shape[1]
    nv = mesh.t.shape[0]
    grads = barycentric_gradients(mesh)  # (m, nv, dim)
    free = ~wall_nodes(mesh, walls)
    nfree = int(free.sum())
    ncomp = dim
    expand = sp.block_diag([sp.csr_matrix((np.ones(nfree), (np.flatnonzero(free), np.arange(nfree))),
                                          shape=(n, nfree))] * ncomp, format="csr")
    rows = np.repeat(np.arange(m), nv)
    cols = mesh.t.T.ravel()

    def grad_mat(k):  # (m, n): d/dx_k of a nodal scalar field, per cell
        return sp.csr_matrix((grads[:, :, k].ravel(), (rows, cols)), shape=(m, n))

    strain = [S @ expand for S in _strain_rows(grad_mat, dim)]
    # friction lumped at the nodes
    Fn = np.bincount(mesh.t.T.ravel(), weights=layer.F.ravel(), minlength=n)
    Gn = np.bincount(mesh.t.T.ravel(), weights=layer.G.ravel(), minlength=n)
    fric_nodes = np.flatnonzero(free & (Fn > 0))
    sel = sp.csr_matrix((np.ones(len(fric_nodes)), (np.arange(len(fric_nodes)), fric_nodes)),
                        shape=(len(fric_nodes), n))
    friction = [(pick @ expand).tocsr() for pick in _component_rows(sel, ncomp)]
    # load: int f . v + int pbar div v
    div = grad_mat(0) if dim == 1 else sp.hstack([grad_mat(0), grad_mat(1)])
    load_full = np.concatenate([Gn] + [np.zeros(n)] * (ncomp - 1)) + div.T @ layer.P
    load = expand.T @ load_full
    gross = np.concatenate([np.abs(Gn)] + [np.zeros(n)] * (ncomp - 1)) + abs(div).T @ layer.P
    return _Operators(strain=strain, strain_weight=2 * layer.K, friction=friction,
                      friction_weight=Fn[fric_nodes], jump=[], jump_weight=np.zeros(0),
                      load=load, load_gross=expand.T @ gross, expand=expand, full_shape=(ncomp, n))


def p1_discontinuous_operators(mesh: Mesh, layer: LayerIntegrals, walls: tuple[Wall, ...]) -> _Operators:
    """Discontinuous P1: dofs are the velocities at the vertices of every cell, component-major.

    Jumps w = v(cells[:,1]) - v(cells[:,0]) across interior facets, and w = -v
    across wall facets (the wall does not move); free boundary facets cost nothing.
    """
    dim = mesh.p.shape[0]
    m, nv = mesh.t.shape[1], mesh.t.shape[0]
    ncomp = dim
    nloc = m * nv  # local dof index T * nv + i
    grads = barycentric_gradients(mesh)
    rows = np.repeat(np.arange(m), nv)
    cols = np.arange(nloc)

    def grad_mat(k):
        return sp.csr_matrix((grads[:, :, k].ravel(), (rows, cols)), shape=(m, nloc))

    strain = _strain_rows(grad_mat, dim)
    # friction at every cell vertex
    fw = layer.F.ravel()
    fric = np.flatnonzero(fw > 0)
    sel = sp.csr_matrix((np.ones(len(fric)), (np.arange(len(fric)), fric)), shape=(len(fric), nloc))
    friction = _component_rows(sel, ncomp)
    # jumps w = v(plus) - v(minus), normal from minus to plus; a wall side has v = 0:
    #   interior facet off walls: (minus, plus) = (cells0, cells1)
    #   interior facet on a wall: two rows, (cells0, wall) and (wall, cells1)
    #   boundary facet on a wall: (cells0, wall); free boundary facets carry nothing
    fac = layer.facets
    on_wall = wall_facets(mesh, walls) if walls else np.zeros(len(fac.nodes), dtype=bool)
    f_in = np.flatnonzero(fac.interior & ~on_wall)
    f_w0 = np.flatnonzero(on_wall)                    # c0 side against the wall
    f_w1 = np.flatnonzero(fac.interior & on_wall)     # wall against the c1 side
    fidx = np.concatenate([f_in, f_w0, f_w1])
    minus = np.concatenate([fac.cells[f_in, 0], fac.cells[f_w0, 0], -np.ones(len(f_w1), dtype=int)])
    plus = np.concatenate([fac.cells[f_in, 1], -np.ones(len(f_w0), dtype=int), fac.cells[f_w1, 1]])
    nodes = fac.nodes[fidx]          # (na, ne) ne = 2 (2D) or 1 (1D)
    ne = nodes.shape[1]
    jr, jc, jv = [], [], []
    nrow = len(fidx) * ne
    for a in range(ne):  # facet end points (1 or 2), not a loop over cells
        node = nodes[:, a]
        r = np.arange(len(fidx)) * ne + a
        for cells, sign in ((minus, -1.0), (plus, 1.0)):
            ii = np.flatnonzero(cells >= 0)
            loc = np.argmax(mesh.t[:, cells[ii]].T == node[ii, None], axis=1)
            jr.append(r[ii])
            jc.append(cells[ii] * nv + loc)
            jv.append(np.full(len(ii), sign))
    Jw = sp.csr_matrix((np.concatenate(jv), (np.concatenate(jr), np.concatenate(jc))), shape=(nrow, nloc))
    nrm = np.repeat(fac.normal[fidx], ne, axis=0)  # (nrow, dim)
    jw = layer.Ke[fidx][:, :ne].ravel()
    if dim == 1:
        jump = [2.0 * sp.diags(nrm[:, 0]) @ Jw]
        pe_n = [layer.Pe[fidx][:, :ne].ravel() * nrm[:, 0]]
    else:
        Nx, Ny = sp.diags(nrm[:, 0]), sp.diags(nrm[:, 1])
        wn = sp.hstack([Nx @ Jw, Ny @ Jw])
        wt = sp.hstack([-Ny @ Jw, Nx @ Jw])
        jump = [(2.0 * wn).tocsr(), wt.tocsr()]
        pe = layer.Pe[fidx][:, :ne].ravel()
        pe_n = [pe * nrm[:, 0], pe * nrm[:, 1]]
    keep = jw > 0
    jump = [J[keep] for J in jump]
    # load: int f . v + int_T pbar div v + sum_e int_e pbar (w . n)
    div = grad_mat(0) if dim == 1 else sp.hstack([grad_mat(0), grad_mat(1)])
    load = np.concatenate([layer.G.ravel()] + [np.zeros(nloc)] * (ncomp - 1)) + div.T @ layer.P
    load = load + np.concatenate([Jw.T @ pn for pn in pe_n])
    gross = np.concatenate([np.abs(layer.G).ravel()] + [np.zeros(nloc)] * (ncomp - 1)) \
        + abs(div).T @ layer.P + np.concatenate([abs(Jw).T @ np.abs(pn) for pn in pe_n])
    # walls: the discontinuous field may slip along a wall (paying the jump); no dof is removed
    expand = sp.identity(ncomp * nloc, format="csr")
    return _Operators(strain=strain, strain_weight=2 * layer.K, friction=friction,
                      friction_weight=fw[fric], jump=jump, jump_weight=jw[keep],
                      load=load, load_gross=gross, expand=expand, full_shape=(ncomp, m, nv))


# method name -> operator builder (mesh, layer, walls)
OPERATORS = {"p1": p1_operators, "p1-discontinuous": p1_discontinuous_operators}


def solve_kinematic(ops: _Operators, solver_options: dict | None = None) -> KinematicResult:
    """Solve min j(v) s.t. L(v) = 1 and return the recomputed upper bound j(v)/L(v)."""
    t0 = time.perf_counter()
    ndof = ops.expand.shape[1]
    load = np.asarray(ops.load, dtype=float)
    lnorm = float(np.abs(load).sum())
    scale = max(lnorm, 1e-300)
    gross = float(np.abs(ops.load_gross).sum())
    if lnorm <= 1e-11 * gross or lnorm == 0.0:
        return KinematicResult(factor=float("inf"), no_load=True, mechanism=None, status=None, n_dofs=ndof)

    x = cp.Variable(ndof)
    cons, obj = [], []
    groups = [(ops.strain, ops.strain_weight), (ops.friction, ops.friction_weight),
              (ops.jump, ops.jump_weight)]
    for mats, weight in groups:
        if not mats:
            continue
        keep = np.flatnonzero(weight > 0)
        if len(keep) == 0:
            continue
        wk = weight[keep] / scale
        W = sp.diags(wk)
        t = cp.Variable(len(keep))
        X = cp.vstack([(W @ M[keep]) @ x for M in mats])
        cons.append(cp.SOC(t, X, axis=0))
        obj.append(cp.sum(t))
    lo = load / scale
    eq = lo @ x == 1.0
    cons.append(eq)
    prob = cp.Problem(cp.Minimize(sum(obj) if obj else 0.0), cons)
    opts = dict(solver_options or {})
    solver = opts.pop("solver", cp.CLARABEL)
    if solver == cp.CLARABEL:
        opts.setdefault("direct_solve_method", "qdldl")
    try:
        prob.solve(solver=solver, **opts)
    except cp.error.SolverError as exc:
        raise SolverError(f"{solver}: {exc}") from None
    total = time.perf_counter() - t0
    stats = prob.solver_stats
    solve_s = float(stats.solve_time or 0.0) + float(stats.setup_time or 0.0)
    status = SolverStatus(
        solver=str(solver), status=str(prob.status),
        converged=prob.status == cp.OPTIMAL,
        iterations=stats.num_iters,
        primal_objective=None if prob.value is None else float(prob.value),
        dual_objective=None if eq.dual_value is None else float(np.abs(eq.dual_value)),
        compile_seconds=float(prob.compilation_time or 0.0),
        solve_seconds=solve_s, total_seconds=total)
    if x.value is None or prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise SolverError(f"{solver} did not solve the kinematic problem: status {prob.status!r}")
    xv = np.asarray(x.value, dtype=float)
    dis_total, parts = _dissipation(ops, xv)
    L = float(load @ xv)
    if not L > 0:
        raise SolverError(f"{solver} returned a velocity with non-positive load power {L:g}")
    factor = dis_total / L
    # the cones are homogeneous, so the dual objective is the multiplier of L(v) = 1: a certificate
    # that the recomputed upper bound is (close to) the discrete optimum
    if status.dual_objective is not None and factor > 0:
        gap = abs(factor - status.dual_objective) / factor
        status = replace(status, relative_gap=gap,
                         converged=status.converged and gap <= GAP_TOLERANCE)
    full = (ops.expand @ xv / L).reshape(ops.full_shape)
    vel = np.moveaxis(full, 0, -1)  # (..., dim)
    mech = OnsetMechanism(velocity=vel, discontinuous=len(ops.full_shape) == 3,
                          dissipation=parts["cell"] / L, jump_dissipation=parts["jump"] / L,
                          strain_rate=parts["strain"] / L)
    return KinematicResult(factor=factor, no_load=False, mechanism=mech, status=status, n_dofs=ndof)


def _dissipation(ops: _Operators, x: np.ndarray):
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
    if sv.shape[1] == 3:
        E = shallow_norm_map()
        strain = np.linalg.solve(E, sv.T).T
    else:
        strain = sv
    total = float(plastic.sum() + friction.sum() + jump.sum())
    return total, {"cell": plastic, "friction": friction, "jump": jump, "strain": strain}
