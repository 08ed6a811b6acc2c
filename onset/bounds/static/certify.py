"""Certification of a solver's answer in double precision: the returned factor is a lower bound
whatever the solver's accuracy.

1. Equalities (traction continuity): the residual |A z + c lambda| must be at most
   EQUALITY_TOLERANCE (units of the stress scale). A larger one is removed by the least-squares
   correction z <- z - A^+ (A z + c lambda) (lambda unchanged), then re-checked. The correction is
   accepted only if it is small beside the field (|dz| <= CORRECTION_LIMIT |z|, max norms): a
   larger one means that the solver's point was not near an admissible field (an equality it
   violated cannot be met at this lambda), and the shrink of step 2 would then return a factor
   near zero that says nothing; the answer is refused instead, with the reason
   (``certify_with_reason``), so that the caller can try another field.
2. Cones: every left-hand side |.| + s lambda is positively homogeneous of degree one in
   (z, lambda) and every right-hand side is data, so with t = 1 / max(1, max_row left / right) the
   field t (z, lambda) satisfies every cone exactly, and still every equality (they are linear and
   homogeneous).
3. The cap of the pinned points (lambda <= lam_cap) is applied last: shrinking to lambda = lam_cap
   keeps everything admissible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

ALMOST_TOLERANCE = 1e-6  # largest relative shrink accepted from an "almost solved" answer
EQUALITY_TOLERANCE = 1e-7  # largest traction residual (units of the stress scale)
CORRECTION_LIMIT = 1e-3  # largest least-squares correction, relative to the field (max norms)


@dataclass(frozen=True)
class Certificate:
    factor: float  # the certified lower bound (>= 0)
    raw_factor: float  # lambda as returned by the solver
    z: np.ndarray  # the certified coefficients (kept unknowns), already shrunk
    shrink: float  # t applied to (z, lambda)
    moved: float  # max_row left / right - 1 (>= 0): how far the solver's field was from admissible
    equality_residual: float  # max |A z + c lambda| of the certified field
    raw_residual: float  # ... of the solver's field
    projected: bool  # the least-squares correction was needed
    utilisation: dict  # kind -> (n_cells,) max left / right of the cell's cones, certified field


def _residual(prog, z, lam) -> float:
    if not prog.Aeq.shape[0]:
        return 0.0
    return float(np.abs(prog.Aeq @ z + prog.ceq * lam).max(initial=0.0))


def _corrected(prog, z, lam):
    """z minus the least-squares solution of A dz = A z + c lambda (LSQR to a relative 1e-14; its
    iterations are those of a well-conditioned system: a few hundred on 2 x 10^4 rows)."""
    r = prog.Aeq @ z + prog.ceq * lam
    dz = spla.lsqr(prog.Aeq, r, atol=1e-14, btol=1e-14, iter_lim=2 * prog.Aeq.shape[1] + 100)[0]
    return z - dz, dz


def certify(prog, z: np.ndarray, lam: float, n_cells: int) -> Certificate | None:
    """The certified field of a solver's (z, lambda), or None when it cannot be made admissible
    (``certify_with_reason`` says why)."""
    return certify_with_reason(prog, z, lam, n_cells)[0]


def certify_with_reason(prog, z: np.ndarray, lam: float, n_cells: int) -> tuple[Certificate | None, str]:
    """(certificate, "") or (None, why the solver's (z, lambda) cannot be made admissible: not
    finite, a negative factor, a traction residual that the correction cannot remove or only by
    a correction larger than CORRECTION_LIMIT x the field)."""
    if not np.all(np.isfinite(z)) or not np.isfinite(lam):
        return None, "the solver's field is not finite"
    if lam < -1e-9:
        return None, f"the solver's factor {lam:.3g} is negative"
    raw_res = _residual(prog, z, lam)
    projected = raw_res > EQUALITY_TOLERANCE
    if projected:
        size = float(np.abs(z).max(initial=0.0))
        z, dz = _corrected(prog, z, lam)
        res, step = _residual(prog, z, lam), float(np.abs(dz).max(initial=0.0))
        if not np.isfinite(step) or step > CORRECTION_LIMIT * size or not res <= EQUALITY_TOLERANCE:
            why = (
                f"the solver's traction residual {raw_res:.1e} (factor {lam:.6g}) could not be removed: the "
                f"least-squares correction of size {step:.1e} (field {size:.1e}) leaves {res:.1e}"
            )
            return None, why
    ratios = [rows.left(z, lam) / rows.rhs for rows in prog.cones]
    worst = max((float(r.max(initial=0.0)) for r in ratios), default=0.0)
    shrink = 1.0 / worst if worst > 1.0 else 1.0
    moved = max(worst - 1.0, 0.0)
    if lam * shrink > prog.lam_cap:  # the cap is imposed here, not in the SOCP (a huge cap stalls Clarabel)
        shrink = prog.lam_cap / lam
    util = {}
    for rows, r in zip(prog.cones, ratios):
        u = util.setdefault(rows.kind, np.zeros(n_cells))
        np.maximum.at(u, rows.cells, r * shrink)
    return _certificate(prog, z, lam, shrink, moved, raw_res, projected, util), ""


def _certificate(prog, z, lam, shrink, moved, raw_res, projected, util) -> Certificate:
    return Certificate(
        factor=max(lam * shrink, 0.0),
        raw_factor=lam,
        z=z * shrink,
        shrink=shrink,
        moved=moved,
        equality_residual=_residual(prog, z * shrink, lam * shrink),
        raw_residual=raw_res,
        projected=projected,
        utilisation=util,
    )
