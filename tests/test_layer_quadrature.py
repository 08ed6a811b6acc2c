"""The layer integrals at a dry rim: the composite rule on rim cells against the closed-form
integrals of a dome, the rule's exactness, and the bracket that an inexact rim broke."""

import math

import numpy as np
import pytest
from conftest import make_problem

from onset import Thickness, safety_factor
from onset.fem import discretise
from onset.fem import layer as layer_module
from onset.fem.quadrature import reference_rule

DOME2 = Thickness("dome", center=(5.0, 2.5), radius=2.0, height=1.0)
DOME1 = Thickness("dome", center=(5.0, 0.0), radius=3.0, height=1.0)


@pytest.mark.parametrize("levels", [0, 1, 3])
def test_composite_rule_is_exact_for_polynomials_of_its_order(levels):
    """int over the reference triangle of x^a y^b = a! b! / (a + b + 2)!, a + b <= 6; on [0, 1]."""
    lam, w = reference_rule(2, 6, levels)
    x, y = lam[:, 1], lam[:, 2]
    for a in range(7):
        for b in range(7 - a):
            exact = math.factorial(a) * math.factorial(b) / math.factorial(a + b + 2)
            assert 0.5 * np.sum(w * x**a * y**b) == pytest.approx(exact, rel=1e-12)
    lam, w = reference_rule(1, 6, levels)
    for a in range(7):
        assert np.sum(w * lam[:, 1] ** a) == pytest.approx(1.0 / (a + 1), rel=1e-12)


def dome_integrals(problem):
    """(int h, int pbar(h)) of the layer on its default mesh, and their closed forms."""
    disc = discretise(problem)
    L, th = disc.layer, problem.thickness
    R, H = th.radius, th.height
    n = 2.0 * float(disc.law.depth_integrated_pressure(np.array([1.0]))[0])  # pbar(h) = n h^2 / 2
    if problem.domain.dim == 2:
        exact = (math.pi * R**2 * H / 2, n / 2 * H**2 * math.pi * R**2 / 3)
    else:
        exact = (4 * R * H / 3, n / 2 * H**2 * 16 * R / 15)
    return (float(np.sum(L.h_mean * L.area)), float(np.sum(L.P))), exact


@pytest.mark.parametrize(
    "problem",
    [
        make_problem(shape="rectangle", mesh_size=1.0, thickness=DOME2),
        make_problem(mesh_size=0.8, thickness=DOME1),
    ],
    ids=["triangles", "intervals"],
)
def test_rim_cells_integrate_the_dome_exactly(problem, monkeypatch):
    """A dome's volume and pressure integral to 1e-5 on a coarse mesh whose cells the rim crosses
    (one rule per cell: 4e-4 on the triangles), the rest being polynomials the rule integrates."""
    (volume, pressure), (v_exact, p_exact) = dome_integrals(problem)
    assert volume == pytest.approx(v_exact, rel=1e-5)
    assert pressure == pytest.approx(p_exact, rel=1e-5)
    monkeypatch.setattr(layer_module, "RIM_LEVELS", {1: 0, 2: 0})
    (volume_one_rule, _), _ = dome_integrals(problem)
    assert abs(volume_one_rule / v_exact - 1) > 10 * abs(volume / v_exact - 1)


def test_discontinuous_upper_bound_stays_above_the_certified_lower_bound_at_a_rim():
    """The adaptive bracket of a cohesionless dome with p1-discontinuous to 5e-4: with one rule per
    rim cell the upper bound fell to 0.6000 (the cells' friction and gravity lost against their
    facets' pressure) below the certified 0.8065, and the bracket stopped as inconsistent."""
    p = make_problem(shape="rectangle", mesh_size=1.0, mu=0.3, yield_stress=0.0, basal=0.5, thickness=DOME2)
    r = safety_factor(p, "bracket", refine="adaptive", target_gap=5e-4, upper_method="p1-discontinuous")
    assert r.details["reached_target"] and r.lower <= r.upper <= r.lower * (1 + 5e-4) / (1 - 5e-4)
    # the continuous P1 factor of the final mesh is an upper bound of the same lambda_c
    p1 = safety_factor(p, "p1", discretisation=r.discretisation).safety_factor
    assert r.lower <= p1 * (1 + 1e-9)
