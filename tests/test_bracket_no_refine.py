"""A bracket on the file's mesh (``--refine none``) that the automatic static field leaves
undecided tries the other field on the same mesh and keeps the larger certified lower bound; one
still undecided says what may decide it (onset.methods.bracket, onset.reports.report).

A 1 m Bingham dome (radius 5 m, kappa0 = 800 Pa, mu_f = 0.3) in a bowl b = 0.02 r^2, on 404
cells: the polynomial stress field certifies 0.233 only, S = pbar(h) Q 2.12 (at rest, proved).
"""

from __future__ import annotations

import pytest

from onset import safety_factor
from onset.model import parse_problem
from onset.reports.report import summary_lines

BOWL = {
    "slope": {"angle": 0.0},
    "bed": {"expression": "0.02 * ((x - 10)**2 + (y - 10)**2)"},
    "material": {"law": "bingham", "density": 1800.0, "yield_stress": 800.0, "viscosity": 20.0},
    "base": {"friction": 0.3},
    "domain": {"shape": "disc", "center": [10.0, 10.0], "radius": 9.0, "mesh_size": 1.5},
    "thickness": {"kind": "dome", "center": [10.0, 10.0], "radius": 5.0, "height": 1.0},
}


@pytest.fixture(scope="module")
def runs():
    p = parse_problem(BOWL)
    return {w: safety_factor(p, "bracket", refine=None, static_weight=w) for w in ("none", "pressure", "auto")}


def test_the_larger_lower_bound_of_the_two_fields_is_kept(runs):
    none, pressure, auto = runs["none"].lower, runs["pressure"].lower, runs["auto"].lower
    assert none < 1.0 <= pressure  # the automatic (polynomial) field alone does not decide
    assert auto == pytest.approx(max(none, pressure), rel=1e-9)
    assert runs["auto"].at_rest and runs["auto"].details["static"]["weight"] == "pressure"
    assert runs["auto"].lower <= runs["auto"].upper
    assert runs["auto"].details["history"][-1]["lower"] == pytest.approx(auto, rel=1e-12)


def test_an_undecided_bracket_on_the_files_mesh_names_what_may_decide_it(runs):
    lines = summary_lines(runs["none"])
    hint = [x for x in lines if x.startswith("next step")]
    assert not runs["none"].at_rest and not runs["none"].flows
    assert len(hint) == 1 and "--refine adaptive" in hint[0] and "--static-degree 2" in hint[0]
    assert not [x for x in summary_lines(runs["auto"]) if x.startswith("next step")]  # decided: no hint
