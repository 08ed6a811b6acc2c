"""The run-out's travel distance along the flow (dynamics.travel_path): the path around a wall's end
and around a hole against their closed forms, the straight distance without an obstacle, on a
structured and an unstructured mesh."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from dynamics.front import vertex_groups
from dynamics.travel_path import path_length
from onset.mesh import build_mesh
from onset.model import Domain, Wall

SQUARE = shapely.box(2.5, 1.5, 3.5, 2.5)  # the release: 1 m square about (3, 2)


def _path(domain, walls, target, allowed=None):
    mesh = build_mesh(domain, walls)
    groups = vertex_groups(mesh, walls).reshape(mesh.t.shape[1], 3)
    ok = np.ones(mesh.t.shape[1], dtype=bool) if allowed is None else allowed(mesh)
    return path_length(mesh, groups, ok, walls, SQUARE, target)


@pytest.mark.parametrize("size", [0.5, 0.3])
def test_the_path_goes_around_the_end_of_a_wall(size):
    """A wall from (6, 0) to (6, 4) between the release and (9, 2): the shortest path runs from the
    square's corner (3.5, 2.5) to the wall's end (6, 4) and on, sqrt(8.5) + sqrt(13) = 6.521 m; the
    straight distance is 5.5 m."""
    walls = (Wall((6.0, 0.0), (6.0, 4.0)),)
    exact = math.sqrt(2.5**2 + 1.5**2) + math.sqrt(3.0**2 + 2.0**2)
    for domain in (
        Domain("rectangle", size, length=12.0, width=6.0),
        Domain("polygon", size, vertices=((0.0, 0.0), (12.0, 0.0), (12.0, 6.0), (0.0, 6.0))),
    ):
        d = _path(domain, walls, (9.0, 2.0))
        assert d == pytest.approx(exact, rel=1e-9)
    assert _path(Domain("rectangle", size, length=12.0, width=6.0), (), (9.0, 2.0)) == pytest.approx(5.5, rel=1e-12)


def test_the_path_goes_around_a_hole_and_stays_in_the_region_reached():
    """A rectangular hole [5, 7] x [1, 3.5] in the way to (9, 2): around its lower corners (5, 1),
    (7, 1): |(3.5, 1.5) - (5, 1)| + 2 + |(7, 1) - (9, 2)| = 5.817 m. With the cells below
    x2 = 1.2 m left out of the region reached, around the upper corners (5, 3.5), (7, 3.5):
    |(3.5, 2.5) - (5, 3.5)| + 2 + |(7, 3.5) - (9, 2)| = 6.303 m; with those above 3 m left out
    too, no path (None)."""
    outer = ((0.0, 0.0), (12.0, 0.0), (12.0, 6.0), (0.0, 6.0))
    hole = ((5.0, 1.0), (7.0, 1.0), (7.0, 3.5), (5.0, 3.5))
    dom = Domain("polygon", 0.4, vertices=outer, holes=(hole,))
    lower = math.hypot(1.5, 0.5) + 2.0 + math.hypot(2.0, 1.0)
    upper = math.hypot(1.5, 1.0) + 2.0 + math.hypot(2.0, 1.5)
    assert _path(dom, (), (9.0, 2.0)) == pytest.approx(lower, rel=1e-9)

    def band(lo, hi):
        return lambda mesh: (mesh.p[1][mesh.t].min(axis=0) >= lo) & (mesh.p[1][mesh.t].max(axis=0) <= hi)

    assert _path(dom, (), (9.0, 2.0), band(1.2, 6.0)) == pytest.approx(upper, rel=1e-9)
    assert _path(dom, (), (9.0, 2.0), band(1.2, 3.0)) is None


def test_a_point_in_the_release_has_travelled_nothing():
    dom = Domain("rectangle", 0.5, length=12.0, width=6.0)
    assert _path(dom, (), (3.2, 2.1)) == 0.0
