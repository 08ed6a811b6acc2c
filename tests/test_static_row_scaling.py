"""The static program's friction rows divided by the driving force's scale as well as by the largest
tf (``polynomial.friction_constraints``): the same conditions, so the same certified bound, and no
lambda coefficient above one (with the basal strength cap, rows divided by tf = kappa0 alone had
lambda coefficients up to 9 and div S coefficients up to 190 on the rough site, where Clarabel's
first attempt failed)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_problem

from onset import Thickness, safety_factor
from onset.bounds.static import polynomial, solve
from onset.methods.basal_cap import with_strength_cap

RAMP = Thickness("expression", expression="0.5 + 0.1*x")  # 0.5 m to 1.5 m, beyond h* = 0.434 m


def _tf_only(monkeypatch):
    """The friction rows divided by the largest tf alone (as before)."""
    real = polynomial.degenerate_to_equalities

    def tf_only(rows, scale, row_floor, *a, **k):
        return real(rows, scale, 1.0 if rows.kind == "friction" else row_floor, *a, **k)

    monkeypatch.setattr(polynomial, "degenerate_to_equalities", tf_only)


def _programs(monkeypatch):
    seen = []
    real = solve.solve_program

    def keep(prog, *a, **k):
        seen.append(prog)
        return real(prog, *a, **k)

    monkeypatch.setattr(solve, "solve_program", keep)
    return seen


@pytest.mark.parametrize("capped", [False, True])
def test_friction_rows_scaled_by_the_drive_give_the_same_certified_bound(monkeypatch, capped):
    """Two scalings of the same program: the same certified bound to the solver's accuracy; the rows
    divided by tf alone have lambda coefficients above DRIVE_RESCALE when capped (f(1.5 m) / kappa0 =
    2.5), then rescaled to at most one; without the cap (0.73) they are left as they were."""
    p = make_problem(shape="rectangle", mesh_size=1.0, thickness=RAMP)
    p = with_strength_cap(p) if capped else p
    progs = _programs(monkeypatch)
    new = safety_factor(p, "static", static_degree=2)
    _tf_only(monkeypatch)
    old = safety_factor(p, "static", static_degree=2)
    assert new.status.certified and old.status.certified
    assert new.lower == pytest.approx(old.lower, rel=1e-5)

    def lam_max(prog):
        fr = [c for c in prog.cones if c.kind == "friction"]
        return max(float(np.max(np.abs(np.stack(c.lam)))) for c in fr)

    assert lam_max(progs[0]) <= (1.0 if capped else polynomial.DRIVE_RESCALE) + 1e-12
    assert (lam_max(progs[1]) > polynomial.DRIVE_RESCALE) == capped  # rescaled where it was out of scale
    if not capped:  # left as it was: the same program
        assert lam_max(progs[0]) == lam_max(progs[1])
