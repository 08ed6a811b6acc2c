"""A mechanism at the mesh's scale on the weakest free edge is named as that edge's collapse
(onset.reports.content), also when refinement made it many tiny cells (trial: a deposit's
downslope end, 'toe failure, x1 = 14-14 m, 5.7e-10 m^3 released' after refinement).

A Bingham layer (kappa0 = 800 Pa, rho = 2000 kg/m3) on 10 deg, 0.19 m thick at its free upslope
end x1 = 0 and 1 m at a wall at x1 = 14 m: the edge collapse there is 4 kappa0 / (rho g cos(10) h)
= 0.871658 (by hand), below every other mechanism.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from conftest import make_problem

from onset import Thickness, Wall, safety_factor
from onset.reports.content import mechanism_words, report_content
from onset.reports.mechanism_summary import at_mesh_scale


@pytest.fixture(scope="module")
def content():
    p = make_problem(
        "interval",
        angle=10.0,
        yield_stress=800.0,
        basal=0.5,
        length=14.0,
        mesh_size=0.1,
        density=2000.0,
        thickness=Thickness("expression", expression="0.19 + 0.81 * x / 14"),
        walls=[Wall((14.0, 0.0), (14.0, 0.0))],
    )
    r = safety_factor(p, "p1")
    return r, report_content(r, p)


def test_the_mechanism_is_named_as_the_free_edges_collapse(content):
    r, c = content
    hand = 4 * 800.0 / (2000.0 * 9.81 * math.cos(math.radians(10.0)) * 0.19)
    assert c.limits.edge_collapse == pytest.approx(hand, rel=1e-9)
    assert r.safety_factor >= hand  # the mesh's collapse costs its cell's friction too
    words = mechanism_words(c)
    assert "collapse of the free edge at x1 = 0 m (h = 0.19 m)" in words and f"closed form {hand:.6g}" in words
    assert "only 1 cell(s) move" not in words  # the generic note gives way to the named edge


def test_many_tiny_cells_are_at_the_mesh_scale_too(content):
    _, c = content
    tiny = dataclasses.replace(c.region, n_cells=9, volume=1e-9 * c.region.layer_volume)
    assert at_mesh_scale(tiny) and "collapse of the free edge" in mechanism_words(dataclasses.replace(c, region=tiny))
    wide = dataclasses.replace(c.region, n_cells=9)  # 0.2 % of the layer on 9 cells: a mechanism of its own
    assert not at_mesh_scale(wide) and "free edge" not in mechanism_words(dataclasses.replace(c, region=wide))
