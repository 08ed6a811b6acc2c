"""The static program's friction rows divided to unit coefficients (``rows.degenerate_to_equalities``
with ``unit_rows``): the same conditions, so the same certified bound, with every row's coefficients
of norm at most one (with the basal strength cap they reached 190 and Clarabel failed)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import make_problem

from onset import Thickness, safety_factor
from onset.bounds.static import polynomial
from onset.bounds.static.rows import ConeRows, degenerate_to_equalities
from onset.methods.basal_cap import with_strength_cap


def _rows(rng, n=60, nz=40, k=2):
    mats = tuple(sp.random(n, nz, density=0.2, random_state=rng, format="csr") * 1e4 for _ in range(k))
    lam = tuple(rng.normal(size=n) * 50.0 for _ in range(k))
    rhs = rng.uniform(0.0, 2000.0, n)
    rhs[:5] = 0.0  # degenerate rows: equalities either way
    return ConeRows("friction", mats, lam, rhs, np.arange(n))


def test_unit_rows_keep_every_condition_and_bound_the_coefficients():
    rng = np.random.default_rng(3)
    rows = _rows(rng)
    plain = degenerate_to_equalities(rows, 2000.0, 1.0)
    unit = degenerate_to_equalities(rows, 2000.0, 1.0, unit_rows=True)
    (cp_,), (cu,) = plain.cones, unit.cones
    assert len(cu) == len(cp_) == 55 and len(unit.equalities) == len(plain.equalities)
    assert np.max(cu.coefficient_norms()) <= 1.0 + 1e-12 < np.max(cp_.coefficient_norms())
    for _ in range(20):  # |A z + l lambda| <= r holds in one scaling exactly where it holds in the other
        z, lam = rng.normal(size=40) * 3.0, rng.normal()
        ratio_p = cp_.left(z, lam) / cp_.rhs
        ratio_u = cu.left(z, lam) / cu.rhs
        np.testing.assert_allclose(ratio_u, ratio_p, rtol=1e-12)
        ratio_o = rows.select(rows.rhs > 0).left(z, lam) / rows.rhs[rows.rhs > 0]
        np.testing.assert_allclose(ratio_u, ratio_o, rtol=1e-12)


@pytest.mark.parametrize("capped", [False, True])
def test_unit_friction_rows_give_the_same_certified_bound(monkeypatch, capped):
    """A ramp h = 0.5 + 0.1 x1 (the cap is active beyond h* = 0.434 m): the certified static bound
    with unit friction rows equals the one with the rows divided by tf alone (the same program, two
    scalings) to the solver's accuracy."""
    p = make_problem(shape="rectangle", mesh_size=1.0, thickness=Thickness("expression", expression="0.5 + 0.1*x"))
    p = with_strength_cap(p) if capped else p
    unit = safety_factor(p, "static", static_degree=2)
    real = polynomial.degenerate_to_equalities
    monkeypatch.setattr(polynomial, "degenerate_to_equalities", lambda *a, **k: real(*a, **{**k, "unit_rows": False}))
    old = safety_factor(p, "static", static_degree=2)
    assert unit.status.certified and old.status.certified
    assert unit.lower == pytest.approx(old.lower, rel=1e-5)
