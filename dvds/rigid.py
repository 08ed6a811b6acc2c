"""The small SOCP of one split: the best rigid motions of the pieces (docs/model.md, section 7).

Each piece k moves rigidly, v(x) = a_k + w_k e3 x (x - x_k) / ell (x_k its centroid,
ell a length scale of the domain, so that a and w are both velocities), or only
translates (``translation_only``). For a fixed split the dissipation and the
load power are

    j(z) = sum_r |A_r z| + sum_s |B_s z|        (basal friction rows r, jump rows s)
    L(z) = c . z

where z stacks the rigid-motion parameters of all pieces, A_r z = F_r v_k(x_r)
(a vertex-weighted friction row, F_r = int tf(h) phi_r in W/(m/s) = N s/m),
B_s z = Ke_s (2 w.n, w.t)(x_s) (a jump row on a straight cut segment, w the
velocity jump, Ke_s = int kbar(h) phi_s), and c collects int f . v and the
pressure work int pbar (w.n) on the cuts (exact, both linear in v). Then

    lambda(split) = min { j(z) : L(z) = 1 },

an upper bound of lambda_c (docs/model.md, section 3) because the vertex rows bound
the exact integrals from above by convexity (see ``dvds.quadrature``).

``RigidSolver`` builds this problem ONCE as a parametrised cvxpy problem (DPP):
the row matrices and c are ``cp.Parameter`` of a fixed capacity (rows padded
with zeros), so a new split only rewrites the parameter values and re-solves
with Clarabel; when a split needs more rows than the capacity, the problem is
rebuilt once with a larger capacity (counted in ``rebuilds``). The returned
factor is j(z)/L(z) recomputed in double precision from the solver's z, with
the unpadded rows: a valid upper bound whatever the solver's accuracy.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import cvxpy as cp
import numpy as np

from onset.conic import Outcome, SolveStatus, solve_once


@dataclass(frozen=True)
class SplitSystem:
    """The linear data of one split (units: rows in W per (m/s), load c in W per (m/s)).

    friction: (n_comp, R_f, nz) rows A_r; jump: (n_comp_j, R_j, nz) rows B_s;
    load: (nz,) vector c; gross: sum of |terms| of the load (to detect L == 0);
    n_pieces, dofs (per piece).
    """

    friction: np.ndarray
    jump: np.ndarray
    load: np.ndarray
    gross: float
    n_pieces: int
    dofs: int
    node_maps: np.ndarray | None = None  # on a bed: (K, n, 2, nz) z -> projected nodal velocity of each piece
    motion_basis: np.ndarray | None = None  # on a bed: (K, dofs, dofs) the rigid motion (A, Omega) of z_k

    @property
    def nz(self) -> int:
        return self.n_pieces * self.dofs


@dataclass(frozen=True)
class RigidResult:
    """lambda(split) = j(z)/L(z) (inf when the split carries no load) and the motions z (L(z) = 1)."""

    factor: float
    z: np.ndarray | None
    no_load: bool
    status: SolveStatus | None
    friction_dissipation: float = math.nan
    jump_dissipation: float = math.nan


def dissipation(system: SplitSystem, z: np.ndarray) -> tuple[float, float]:
    """(friction, jump) parts of j(z) in double precision."""
    fr = np.linalg.norm(np.einsum("crz,z->cr", system.friction, z), axis=0).sum() if system.friction.shape[1] else 0.0
    jp = np.linalg.norm(np.einsum("crz,z->cr", system.jump, z), axis=0).sum() if system.jump.shape[1] else 0.0
    return float(fr), float(jp)


class RigidSolver:
    """min j(z) s.t. L(z) = 1, compiled once for fixed shapes, re-solved per split.

    n_pieces, dofs: the piece capacity (unused pieces get a unit friction row so
    that their motion is zero at the optimum); n_comp (friction rows: 2 in the
    plane, 1 on an interval), n_comp_jump (2 or 1); capacities of rows.
    """

    def __init__(
        self,
        n_pieces: int,
        dofs: int,
        n_comp: int,
        n_comp_jump: int,
        friction_rows: int = 64,
        jump_rows: int = 64,
        solver_options: dict | None = None,
    ):
        self.n_pieces, self.dofs = int(n_pieces), int(dofs)
        self.n_comp, self.n_comp_jump = int(n_comp), int(n_comp_jump)
        self.solver_options = dict(solver_options or {})
        self.rebuilds = 0
        self.solves = 0
        self.solve_seconds = 0.0
        self._build(max(1, int(friction_rows)), max(1, int(jump_rows)))

    def _build(self, rf: int, rj: int):
        nz = self.n_pieces * self.dofs
        self.rf, self.rj = rf, rj
        self.z = cp.Variable(nz)
        self.tf = cp.Variable(rf + nz)
        self.tj = cp.Variable(rj)
        self.Pf = [cp.Parameter((rf + nz, nz)) for _ in range(self.n_comp)]
        self.Pj = [cp.Parameter((rj, nz)) for _ in range(self.n_comp_jump)]
        self.c = cp.Parameter(nz)
        Xf = cp.vstack([P @ self.z for P in self.Pf])
        Xj = cp.vstack([P @ self.z for P in self.Pj])
        cons = [cp.SOC(self.tf, Xf, axis=0), cp.SOC(self.tj, Xj, axis=0), self.c @ self.z == 1.0]
        self.problem = cp.Problem(cp.Minimize(cp.sum(self.tf) + cp.sum(self.tj)), cons)
        assert self.problem.is_dcp(dpp=True)
        self._compiled = False

    def solve(self, system: SplitSystem) -> RigidResult:
        """lambda(split) for one split (an unconverged solve returns its status, no exception;
        a split larger than the solver's piece capacity is a ValueError)."""
        if system.n_pieces > self.n_pieces or system.dofs != self.dofs:
            raise ValueError(
                f"split with {system.n_pieces} pieces x {system.dofs} dofs does not fit "
                f"a solver built for {self.n_pieces} x {self.dofs}"
            )
        load = np.zeros(self.n_pieces * self.dofs)
        load[: system.nz] = system.load
        lnorm = float(np.abs(load).max())
        if lnorm <= 1e-12 * max(system.gross, 1e-300):
            return RigidResult(math.inf, None, True, None)
        rf, rj = system.friction.shape[1], system.jump.shape[1]
        if rf > self.rf or rj > self.rj:
            self.rebuilds += 1
            self._build(max(rf, int(1.5 * self.rf)), max(rj, int(1.5 * self.rj)))
        t0 = time.perf_counter()
        nz = self.n_pieces * self.dofs
        # column scaling z_j = y_j / s_j (a tiny piece moves fast: keep the solver's y of order one),
        # then all rows divided by the largest scaled load entry
        colmax = np.abs(system.load)
        for A in (system.friction, system.jump):
            if A.shape[1]:
                colmax = np.maximum(colmax, np.abs(A).max(axis=(0, 1)))
        idle = colmax == 0  # a motion that moves nothing (a piece's null direction on a bed)
        s = np.where(colmax > 0, colmax, 1.0)
        s = s / s.max()
        load[: system.nz] = system.load / s
        scale = float(np.abs(load).max())
        # unused dofs (pieces beyond system.n_pieces): a unit row keeps them at zero
        unused = np.zeros(nz)
        unused[system.nz :] = 1.0
        unused[: system.nz][idle] = 1.0
        for c in range(self.n_comp):
            M = np.zeros((self.rf + nz, nz))
            M[:rf, : system.nz] = system.friction[c] / (s * scale)
            if c == 0:
                M[self.rf :, :] = np.diag(unused)
            self.Pf[c].value = M
        for c in range(self.n_comp_jump):
            M = np.zeros((self.rj, nz))
            M[:rj, : system.nz] = system.jump[c] / (s * scale)
            self.Pj[c].value = M
        self.c.value = load / scale
        status = solve_once(self.problem, self.solver_options)
        ok = status.outcome in (Outcome.OPTIMAL, Outcome.INACCURATE) and self.z.value is not None
        # every split's factor is recomputed from an admissible rigid motion: certified when usable
        status = replace(status, certified=ok, converged=status.outcome is Outcome.OPTIMAL)
        elapsed = time.perf_counter() - t0
        self.solves += 1
        self.solve_seconds += elapsed
        if not ok:
            return RigidResult(math.nan, None, False, status)
        return normalised_result(system, np.asarray(self.z.value, dtype=float)[: system.nz] / s, status)


class DirectRigidSolver:
    """``RigidSolver``'s problem handed to Clarabel directly, built anew for every split (a bed's
    splits have a strain cone per cell and a friction cone per node and piece: compiling them once
    into cvxpy parameters costs seconds, assembling them costs milliseconds).

    In the scaled unknowns y (z_j = y_j / s_j, the rows divided by the largest load entry):
    min sum_r t_r subject to (t_r, X_r y) in a second-order cone for every row group and
    c . y = 1; a motion that moves nothing (a zero column) gets a unit cone that keeps it at zero.
    """

    def __init__(self, n_pieces: int, dofs: int, solver_options: dict | None = None):
        self.n_pieces, self.dofs = int(n_pieces), int(dofs)
        self.solver_options = dict(solver_options or {})
        self.rebuilds = 0
        self.solves = 0
        self.solve_seconds = 0.0

    def solve(self, system: SplitSystem) -> RigidResult:
        """lambda(split), as ``RigidSolver.solve``."""
        if system.n_pieces > self.n_pieces or system.dofs != self.dofs:
            raise ValueError(
                f"split with {system.n_pieces} pieces x {system.dofs} dofs does not fit "
                f"a solver built for {self.n_pieces} x {self.dofs}"
            )
        if float(np.abs(system.load).max()) <= 1e-12 * max(system.gross, 1e-300):
            return RigidResult(math.inf, None, True, None)
        t0 = time.perf_counter()
        groups = [g for g in (system.friction, system.jump) if g.shape[1]]
        colmax = np.abs(system.load)
        for G in groups:
            colmax = np.maximum(colmax, np.abs(G).max(axis=(0, 1)))
        s = np.where(colmax > 0, colmax, 1.0)
        s = s / s.max()
        scale = float(np.abs(system.load / s).max())
        idle = np.flatnonzero(colmax == 0)
        if len(idle):
            unit = np.zeros((1, len(idle), system.nz))
            unit[0, np.arange(len(idle)), idle] = scale * s[idle]
            groups.append(unit)
        A, b, cones = _clarabel_data(system.load / (s * scale), [G / (s * scale) for G in groups])
        status, y = _clarabel_solve(A, b, cones, system.nz, self.solver_options, t0)
        self.solves += 1
        self.solve_seconds += time.perf_counter() - t0
        if y is None:
            return RigidResult(math.nan, None, False, status)
        return normalised_result(system, y / s, status)


def normalised_result(system: SplitSystem, z: np.ndarray, status) -> RigidResult:
    """The solver's motion z scaled to unit load power, L(z) = 1, and its factor j(z) recomputed in
    double precision (an upper bound whatever the solver's accuracy); NaN when L(z) <= 0."""
    L = float(system.load @ z)
    if not L > 0:
        return RigidResult(math.nan, None, False, status)
    z = z / L
    fr, jp = dissipation(system, z)
    return RigidResult(fr + jp, z, False, status, fr, jp)


def _clarabel_data(c: np.ndarray, groups: list):
    """(A, b, cones) of min sum t s.t. c . y = 1, (t_r, G[:, r] y) in SOC, unknowns (y, t)."""
    import clarabel
    import scipy.sparse as sp

    nz = len(c)
    rows, cols, vals = [np.zeros(nz, dtype=int)], [np.arange(nz)], [c]
    b = [np.ones(1)]
    cones = [clarabel.ZeroConeT(1)]
    row, tcol = 1, nz
    for G in groups:
        ncomp, R, _ = G.shape
        d = ncomp + 1
        base = row + d * np.arange(R)
        rows.append(base)
        cols.append(tcol + np.arange(R))
        vals.append(-np.ones(R))
        for k in range(ncomp):
            r, j = np.nonzero(G[k])
            rows.append(base[r] + 1 + k)
            cols.append(j)
            vals.append(-G[k][r, j])
        b.append(np.zeros(d * R))
        cones += [clarabel.SecondOrderConeT(d)] * R
        row += d * R
        tcol += R
    A = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(row, tcol))
    return A, np.concatenate(b), cones


_CLARABEL_OUTCOMES = {
    "Solved": Outcome.OPTIMAL,
    "AlmostSolved": Outcome.INACCURATE,
    "InsufficientProgress": Outcome.INACCURATE,
    "MaxIterations": Outcome.STOPPED,
    "MaxTime": Outcome.STOPPED,
}


def _clarabel_solve(A, b, cones, nz: int, options: dict, t0: float):
    """(SolveStatus, y or None) of one Clarabel solve of ``_clarabel_data``'s problem."""
    import clarabel
    import scipy.sparse as sp

    from onset.conic import CLARABEL_DEFAULTS, SolveStatus

    n = A.shape[1]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    opts = {**CLARABEL_DEFAULTS, **{k: v for k, v in options.items() if k != "solver"}}
    for key, value in opts.items():
        setattr(settings, key, value)
    q = np.concatenate([np.zeros(nz), np.ones(n - nz)])
    try:
        sol = clarabel.DefaultSolver(sp.csc_matrix((n, n)), q, A, b, cones, settings).solve()
        raw = str(sol.status).split(".")[-1]
        outcome = _CLARABEL_OUTCOMES.get(raw, Outcome.FAILED)
    except Exception as exc:  # noqa: BLE001 - a solver failure is an outcome, not a crash
        sol, raw, outcome = None, f"error: {exc}", Outcome.FAILED
    ok = outcome in (Outcome.OPTIMAL, Outcome.INACCURATE) and sol is not None
    status = SolveStatus(
        solver="CLARABEL",
        outcome=outcome,
        solver_status=raw,
        iterations=None if sol is None else int(sol.iterations),
        primal_objective=None if sol is None else float(sol.obj_val),
        dual_objective=None,
        compile_seconds=0.0,
        solve_seconds=0.0 if sol is None else float(sol.solve_time),
        total_seconds=time.perf_counter() - t0,
        settings=opts,
        certified=ok,
        converged=outcome is Outcome.OPTIMAL,
    )
    y = np.asarray(sol.x, dtype=float)[:nz] if ok else None
    return status, y
