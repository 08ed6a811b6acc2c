"""Sweeps on a bed reuse one compiled program (onset.sweeps.programs, the bed's three-member
basis): every member of the family (material, gravity, base, a scaled thickness) gets the factor of
a program built for it, to the solver's tolerance, from one compilation; the weights of p1 on a
bed (the nodal friction cones carry the jumps' bound B(Ke)) need the third member."""

from __future__ import annotations

import dataclasses

import pytest
from conftest import make_problem

import onset
from onset import Thickness
from onset.bounds.kinematic import OPERATORS, solve_kinematic
from onset.fem import discretise
from onset.model.bed import Bed
from onset.sweeps.programs import ProgramCache, operator_basis, solve_with_cache

DOME = Thickness("dome", center=(5.0, 2.5), radius=3.0, height=1.0)
BED = Bed(expression="-0.6 * x + 0.02 * x**2 + 0.05 * (y - 2.5)**2")  # 31 deg flattening to 22, a trough


@pytest.fixture(scope="module")
def base():
    p = make_problem("rectangle", angle=0.0, mesh_size=0.8, thickness=DOME, mu=0.2, yield_stress=800.0)
    return dataclasses.replace(p, bed=BED)


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
def test_one_program_serves_a_family_of_layers_on_a_bed(base, method):
    mesh = discretise(base).mesh
    cache = ProgramCache(parametric=True)
    changes = [
        {},
        {"material.yield_stress": 1500.0, "material.friction_coefficient": 0.35},
        {"material.density": 1800.0, "slope.gravity": 9.0},
        {"base.friction": 0.2, "thickness.height": 1.7},
    ]
    for i, change in enumerate(changes):
        p = onset.vary(base, change)
        disc = discretise(p, mesh)
        res, compiled = solve_with_cache(cache, "mesh", disc, method, p.walls)
        ref = solve_kinematic(OPERATORS[method](mesh, disc.layer, p.walls))
        assert compiled == (i == 0)
        assert res.status.converged and res.factor == pytest.approx(ref.factor, rel=2e-6)
    assert cache.builds == 1


def test_two_members_do_not_span_the_friction_of_p1_on_a_bed(base):
    """The jumps' bound makes p1's friction weights three vectors on a bed: two members (cohesion,
    pressure) leave the point's weights out of their span; the three do not."""
    import numpy as np

    from onset.bounds.kinematic import _span_coefficients
    from onset.sweeps.programs import _bed_members

    disc = discretise(base)
    ops = OPERATORS["p1"](disc.mesh, disc.layer, ())
    fr = [OPERATORS["p1"](disc.mesh, m, ()).friction_weight for m in _bed_members(disc, disc.layer.bed)]
    assert _span_coefficients(np.column_stack(fr[:2]), ops.friction_weight) is None
    assert _span_coefficients(np.column_stack(fr), ops.friction_weight) is not None
    assert operator_basis(disc, "p1", (), ops) is not None
