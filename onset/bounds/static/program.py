"""The static SOCP: eliminate the pinned values, build the cvxpy problem, solve it with retries.

    maximise lambda  subject to  A z + c lambda = 0,
                                 |(A_k z + l_k lambda)_k| + s lambda <= r   (every cone row)

over the unpinned coefficients z and lambda. Every attempt is the same SOCP (other Clarabel
settings only), and every answer is certified in double precision before it counts
(``certify``): the best certified factor over the attempts is kept.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from onset.conic import Candidate, Outcome, SolverError, SolveStatus, solve_conic

from .certify import ALMOST_TOLERANCE, Certificate, certify_with_reason
from .rows import ConeRows, Constraints

# Clarabel occasionally stops with "insufficient progress" on these (feasible) problems; the same
# problem without equilibration, or with shorter steps, then solves. Tried on top of any settings.
RETRY_SETTINGS = ({"equilibrate_enable": False}, {"max_step_fraction": 0.8})
# On a bed (traction rows in the facets' unfolded edge frames) Clarabel stopped with a numerical
# error on the quadratic S = pbar(h) Q under its defaults and the retries above (a dome on a curved
# bed, 560 and 2160 cells: 4 attempts, 9.5 s and 44 s); a larger static regularisation solved every
# bed measured to "optimal" at the first attempt (2.9 s, 16 s; the same factor to 1e-7). It is the
# first attempt on a bed only (the caller's settings override it), so the plane's attempts are those
# they were.
BED_SETTINGS = {"static_regularization_constant": 1e-7}
BED_RETRY_SETTINGS = RETRY_SETTINGS + ({"static_regularization_constant": 1e-7},)


@dataclass(frozen=True)
class Program:
    """The SOCP in the kept unknowns z_kept (z = Z z_kept)."""

    Z: sp.csr_matrix
    cones: tuple  # ConeRows in the kept unknowns
    Aeq: sp.csr_matrix
    ceq: np.ndarray
    lam_cap: float

    @property
    def n_unknowns(self) -> int:
        return self.Z.shape[1] + 1


def reduce(constraints: Constraints, n_z: int) -> Program:
    """Drop the pinned coefficients (they are zero) and the equality rows that become empty."""
    pinned = np.zeros(n_z, dtype=bool)
    pinned[constraints.pinned] = True
    keep = np.flatnonzero(~pinned)
    Z = sp.csr_matrix((np.ones(len(keep)), (keep, np.arange(len(keep)))), shape=(n_z, len(keep)))
    if constraints.equalities:
        Aeq = (sp.vstack([A for A, _ in constraints.equalities]).tocsr() @ Z).tocsr()
        ceq = np.concatenate([c for _, c in constraints.equalities])
    else:
        Aeq, ceq = sp.csr_matrix((0, len(keep))), np.zeros(0)
    live = (np.diff(Aeq.indptr) > 0) | (ceq != 0)
    cones = tuple(c.restricted(Z) for c in constraints.cones if len(c))
    return Program(Z=Z, cones=cones, Aeq=Aeq[live], ceq=ceq[live], lam_cap=constraints.lam_cap)


def _cone_constraints(rows: ConeRows, z, lam) -> list:
    s = 0.0 if rows.slope is None else rows.slope
    if len(rows.mats) == 1:
        e = rows.mats[0] @ z + rows.lam[0] * lam
        return [e + cp.multiply(s, lam) <= rows.rhs, -e + cp.multiply(s, lam) <= rows.rhs]
    X = cp.vstack([M @ z + c * lam for M, c in zip(rows.mats, rows.lam)])
    return [cp.SOC(rows.rhs - cp.multiply(s, lam), X, axis=0)]


def build_problem(prog: Program):
    """(cvxpy problem, z, lambda, the cvxpy constraints of each cone group)."""
    z, lam = cp.Variable(prog.Z.shape[1]), cp.Variable()
    cons = [prog.Aeq @ z + prog.ceq * lam == 0] if prog.Aeq.shape[0] else []
    groups = [_cone_constraints(rows, z, lam) for rows in prog.cones]
    return cp.Problem(cp.Maximize(lam), cons + [c for g in groups for c in g]), z, lam, groups


def resistance_share(prog: Program, groups, n_cells: int) -> np.ndarray:
    """Dual multiplier x right-hand side of every cone, summed per cell (the dual of the static
    SOCP is a virtual velocity; these shares add up to about lambda): where the bound is limited."""
    share = np.zeros(n_cells)
    for rows, cons in zip(prog.cones, groups):
        for c in cons:
            dv = c.dual_value
            if dv is not None:
                u = np.asarray(dv[0] if isinstance(dv, list) else dv, dtype=float).ravel()
                np.add.at(share, rows.cells, np.abs(u) * rows.rhs)
    return share


@dataclass(frozen=True)
class Solution:
    certificate: Certificate | None  # None: no load (the static problem is unbounded)
    status: SolveStatus
    share: np.ndarray


def solve_program(prog: Program, n_cells: int, settings: dict | None = None, retries=RETRY_SETTINGS) -> Solution:
    """Solve (with ``retries`` after the first attempt) and certify; the best certified answer
    is kept. Raises SolverError when no attempt gave a certifiable field (saying why the
    certification refused each answer)."""
    problem, z, lam, groups = build_problem(prog)
    refused: list[str] = []

    def evaluate(st: SolveStatus) -> Candidate | None:
        if st.outcome is Outcome.UNBOUNDED:
            return Candidate(value=None, done=True, score=math.inf)
        usable = (Outcome.OPTIMAL, Outcome.INACCURATE, Outcome.STOPPED)  # any point can be certified
        if st.outcome not in usable or z.value is None or lam.value is None:
            return None
        cert, why = certify_with_reason(prog, np.asarray(z.value, dtype=float), float(lam.value), n_cells)
        if cert is None:
            refused.append(f"{st.solver_status} ({st.iterations} it.): {why}")
            return None
        return Candidate(
            value=(cert, resistance_share(prog, groups, n_cells)), done=_converged(st, cert), score=cert.factor
        )

    try:
        value, status = solve_conic(problem, evaluate, settings=settings, retries=retries)
    except SolverError as exc:
        if not refused:
            raise
        raise SolverError(f"{exc}; certification refused: " + "; ".join(refused)) from exc
    if value is None:
        note = "no load: the static factor is unbounded"
        return Solution(None, dataclasses.replace(status, certified=True, converged=True, note=note), np.zeros(n_cells))
    cert, share = value
    return Solution(cert, certified_status(status, cert), share)


def _converged(status: SolveStatus, cert: Certificate) -> bool:
    """At the discrete optimum within the tolerance: the solver said optimal, or it said "almost"
    and its field was admissible to ALMOST_TOLERANCE (an interior-point method stalled just short
    of its tolerances returns a point near the optimum). A point from an iteration limit is
    admissible after the shrink but may be far from the optimum: never converged."""
    if status.outcome is Outcome.OPTIMAL:
        return True
    return status.outcome is Outcome.INACCURATE and cert.moved <= ALMOST_TOLERANCE


def certified_status(status: SolveStatus, cert: Certificate) -> SolveStatus:
    """The solver's status with what the certification proved, in words."""
    converged = _converged(status, cert)
    scaled = f"the stress field was scaled by 1 - {cert.moved:.1e} to be admissible"
    if status.outcome is Outcome.OPTIMAL and cert.moved <= ALMOST_TOLERANCE:
        note = "certified lower bound (equilibrium checked in double precision)"
    elif converged:
        note = f"certified lower bound (solver inaccurate; {scaled})"
    elif status.outcome is Outcome.STOPPED:
        note = (
            f"certified lower bound, but the solver stopped at its iteration limit ({status.iterations} "
            "iterations), so the discrete optimum may be well above it" + (f"; {scaled}" if cert.moved > 0 else "")
        )
    else:
        note = f"certified lower bound, but the solver stopped short: {scaled}, so the discrete optimum may be higher"
    if cert.projected:
        note += f"; its traction residual {cert.raw_residual:.1e} was removed by a least-squares correction"
    return dataclasses.replace(status, certified=True, converged=converged, note=note)
