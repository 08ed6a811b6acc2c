"""A thickness that jumps inside cells (a ``where`` in an expression, a release polygon's edge): the
pressure-weighted static field S = pbar(h) Q would jump with h inside a cell, an unbalanced
traction. Before the jump test it certified 0.704 on a Bingham cliff whose P1 upper bound is 0.074
(a lower bound above an upper bound). Every static field must stay below the P1 bound of its mesh."""

import numpy as np
import pytest

from onset.bounds.kinematic import p1_operators, solve_kinematic
from onset.bounds.static import solve_static
from onset.bounds.static.enclosure import points_in_cells
from onset.bounds.static.wet import LATTICE_ORDER, finite_difference_gradient, jumps, lattice
from onset.fem import discretise
from onset.mesh.geometry import cell_measures
from onset.model.toml import parse_problem

ELLIPSE = "((x - 25)/14)**2 + ((y - 15)/10)**2"


def _problem(expression: str, yield_stress: float, law: str = "bingham", friction_coefficient: float = 0.0):
    material = {"law": law, "density": 1800.0, "yield_stress": yield_stress}
    if law == "drucker-prager":
        material["friction_coefficient"] = friction_coefficient
    return parse_problem(
        {
            "slope": {"angle": 30.0},
            "material": material,
            "base": {"friction": 0.404},
            "domain": {"shape": "rectangle", "length": 60.0, "width": 30.0, "mesh_size": 3.0},
            "thickness": {"kind": "expression", "expression": expression},
        }
    )


CASES = [
    ("bingham cliff", f"where({ELLIPSE} < 1, 1.5, 0)", 300.0, "bingham", 0.0),
    ("cohesionless step", "where((x - 22.5)**2 / 156 + (y - 15)**2 / 81 < 1, 1.2, 0)", 0.0, "drucker-prager", 0.6),
    ("two levels", f"where({ELLIPSE} < 1, 1.5, 0.4)", 200.0, "drucker-prager", 0.3),
]


@pytest.mark.parametrize("name, expression, kappa0, law, mu", CASES, ids=[c[0] for c in CASES])
def test_static_fields_stay_below_p1_on_a_thickness_that_jumps(name, expression, kappa0, law, mu):
    d = discretise(_problem(expression, kappa0, law, mu))
    upper = solve_kinematic(p1_operators(d.mesh, d.layer, d.walls)).factor
    for degree in (1, 2):
        for weight in ("none", "pressure"):
            lower = solve_static(d.mesh, d.thickness, d.law, d.walls, degree=degree, weight=weight).factor
            assert lower <= upper * (1 + 1e-7), (degree, weight, lower, upper)


def test_the_jump_test_flags_the_rim_of_a_where_and_not_a_continuous_cap():
    def flagged(expression):
        d = discretise(_problem(expression, 300.0))
        nv = d.mesh.t.shape[0]
        bary = lattice(nv, LATTICE_ORDER[nv])
        pts = points_in_cells(d.mesh, bary)
        h = d.thickness(pts)
        size = cell_measures(d.mesh) ** 0.5
        return jumps(pts, h, finite_difference_gradient(d.thickness, pts, h, size), nv, LATTICE_ORDER[nv]), h

    flags, h = flagged(f"where({ELLIPSE} < 1, 1.5, 0)")
    mixed = (h.max(axis=1) > 0) & (h.min(axis=1) == 0)
    assert np.array_equal(flags, mixed)  # every cell the rim crosses, and only those
    cap, _ = flagged(f"1.5 * maximum(1 - {ELLIPSE}, 0)")
    assert not cap.any()
