"""The conditions of the static problem as sparse rows: cones, equalities, pinned values, a cap.

Every inequality of the problem is a cone row

    | (A_1 z + l_1 lambda, ..., A_k z + l_k lambda) | + s lambda <= r                 (``ConeRows``)

(one row per point where a condition is imposed; k = 3 yield components or 2 friction components
in 2D, 1 in 1D; s >= 0 only where a gradient remainder enters, else 0). Both sides are linear in
(z, lambda) and the right-hand side is data, so the left-hand side is positively homogeneous of
degree one in (z, lambda): scaling a field by t in [0, 1] scales it by t. That is what makes the
certification a single shrink (``certify``). Equalities are A z + c lambda = 0 (traction
continuity, and cones of zero radius). Pinned values are coefficients set to zero (where the yield
limit and the pressure both vanish), and ``lam_cap`` is what the cones at those points still
say of lambda.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

# a cone whose radius is below ZERO_RHS x its scale is replaced by the equality "argument = 0"
# (a stricter condition, so still rigorous; nearly degenerate cones stall the interior-point method)
ZERO_RHS = 1e-6


@dataclass(frozen=True)
class ConeRows:
    """Rows |(A_k z + l_k lambda)_k| + s lambda <= r, each imposed in cell ``cells[row]``."""

    kind: str  # "yield" | "friction"
    mats: tuple  # sparse (n, n_z), one per component
    lam: tuple  # (n,) lambda coefficients, one per component
    rhs: np.ndarray  # r (n,)
    cells: np.ndarray  # (n,)
    slope: np.ndarray | None = None  # s (n,), None for 0

    def __len__(self) -> int:
        return len(self.rhs)

    def select(self, keep: np.ndarray) -> ConeRows:
        s = None if self.slope is None else self.slope[keep]
        return ConeRows(
            self.kind,
            tuple(M[keep] for M in self.mats),
            tuple(c[keep] for c in self.lam),
            self.rhs[keep],
            self.cells[keep],
            s,
        )

    def scaled(self, w: np.ndarray) -> ConeRows:
        """The same rows multiplied by w > 0 (n,)."""
        D = sp.diags(w)
        s = None if self.slope is None else w * self.slope
        return ConeRows(
            self.kind,
            tuple((D @ M).tocsr() for M in self.mats),
            tuple(w * c for c in self.lam),
            w * self.rhs,
            self.cells,
            s,
        )

    def restricted(self, Z: sp.csr_matrix) -> ConeRows:
        """In terms of the kept unknowns (z = Z z_kept)."""
        return replace(self, mats=tuple((M @ Z).tocsr() for M in self.mats))

    def arguments(self, z: np.ndarray, lam: float) -> np.ndarray:
        """(n, k): the vectors inside the norm."""
        return np.stack([M @ z + c * lam for M, c in zip(self.mats, self.lam)], axis=1)

    def left(self, z: np.ndarray, lam: float) -> np.ndarray:
        """|arguments| + s lambda (n,)."""
        v = np.linalg.norm(self.arguments(z, lam), axis=1)
        return v if self.slope is None else v + self.slope * lam


@dataclass(frozen=True)
class Constraints:
    """Cone rows, equalities (A, c) with A z + c lambda = 0, pinned unknowns and a cap on lambda."""

    cones: tuple = ()
    equalities: tuple = ()
    pinned: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    lam_cap: float = math.inf

    def __add__(self, other: Constraints) -> Constraints:
        return Constraints(
            self.cones + other.cones,
            self.equalities + other.equalities,
            np.concatenate([self.pinned, other.pinned]).astype(int),
            min(self.lam_cap, other.lam_cap),
        )


def degenerate_to_equalities(
    rows: ConeRows, scale: float, row_floor: float, keep_zero=None, eq_scale: float | None = None
) -> Constraints:
    """Split cone rows by their radius: rows with r > ZERO_RHS x scale stay cones, divided by
    max(r, row_floor x scale) so that the solver sees numbers near one; the others become the
    equalities "argument = 0" (a stricter condition) where ``keep_zero`` (default: all) holds, and
    are dropped elsewhere (the caller knows they hold: a dry cell). A zero-radius row with s > 0
    also caps lambda at r / s. The equalities are divided by ``eq_scale`` (default ``scale``)."""
    pos = rows.rhs > ZERO_RHS * scale
    zero = ~pos if keep_zero is None else ~pos & keep_zero
    eqs, cap = (), math.inf
    if zero.any():
        d = scale if eq_scale is None else eq_scale
        eqs = tuple((M[zero] / d, c[zero] / d) for M, c in zip(rows.mats, rows.lam))
        if rows.slope is not None and np.any(rows.slope[zero] > 0):
            s = rows.slope[zero]
            cap = float(np.min(np.maximum(rows.rhs[zero][s > 0], 0.0) / s[s > 0]))
    cones = ()
    if pos.any():
        kept = rows.select(pos)
        cones = (kept.scaled(1.0 / np.maximum(kept.rhs, row_floor * scale)),)
    return Constraints(cones=cones, equalities=eqs, lam_cap=cap)
