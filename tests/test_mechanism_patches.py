"""A moving region of several disjoint patches is named as such (onset.reports.mechanism_summary).

A hand-made velocity on a 20 m x 10 m sheet: two Gaussian bumps (amplitudes 1 and 0.6, radius
1.5 m) centred at (4, 5) and (15, 3) m, whose 10 % superlevel sets are two discs about 16 m^2 and
13 m^2 apart by 8 m: two patches, the larger one centred at (4, 5) m. One bump: one patch.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import make_problem

from onset.fem import discretise
from onset.reports.mechanism_summary import describe_region, moving_region


def _bumps(mesh, bumps):
    x = mesh.p
    s = sum(a * np.exp(-((x[0] - cx) ** 2 + (x[1] - cy) ** 2) / 1.5**2) for a, cx, cy in bumps)
    return SimpleNamespace(velocity=np.stack([s, 0.2 * s], axis=1), discontinuous=False)


@pytest.fixture(scope="module")
def disc():
    return discretise(make_problem("rectangle", length=20.0, width=10.0, mesh_size=0.5))


def test_two_disjoint_patches_are_counted_and_the_largest_placed(disc):
    reg = moving_region(disc, _bumps(disc.mesh, [(1.0, 4.0, 5.0), (0.6, 15.0, 3.0)]))
    assert reg.patches == 2 and reg.kind == "separate failures"
    np.testing.assert_allclose(reg.largest_at, (4.0, 5.0), atol=0.15)
    r_big, r_small = 1.5 * np.sqrt(np.log(10.0)), 1.5 * np.sqrt(np.log(6.0))  # s = 0.1 radii
    assert reg.largest_volume == pytest.approx(np.pi * r_big**2, rel=0.05)  # h = 1 m
    assert reg.volume == pytest.approx(np.pi * (r_big**2 + r_small**2), rel=0.05)
    assert reg.centre == reg.largest_at
    text = describe_region(reg)
    assert text.startswith("separate failures, 2 disjoint patches, the largest") and "(4, 5) m" in text


def test_one_patch_keeps_its_name(disc):
    reg = moving_region(disc, _bumps(disc.mesh, [(1.0, 10.0, 5.0)]))
    assert reg.patches == 1 and reg.kind == "internal failure" and reg.largest_at is None
    np.testing.assert_allclose(reg.centre, (10.0, 5.0), atol=0.3)
