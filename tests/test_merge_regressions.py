"""Regressions found in a user's trial of the merged branch.

- No tracked file may hold an unresolved merge-conflict marker (one in onset/cli/report.py made
  every ``onset`` command fail with a SyntaxError at start-up).
- The wall-height check of ``onset report`` / ``onset dvds`` compares the crest with the thickness
  normal to the bed: depths measured vertically (``thickness.measured = "vertical"``) are turned
  normal to the bed first, h = d cos(alpha) (docs/bed.md), as the factor itself takes them.
"""

from __future__ import annotations

import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_bed_input import GRAD, _depth_problem

from onset.fem.wall_heights import WallBelowLayer, check_wall_heights

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"^(<{7} |>{7} |={7}$)", re.M)


def test_no_merge_conflict_markers_in_tracked_files():
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    bad = []
    for name in files.split():
        path = ROOT / name
        if path.suffix not in (".py", ".md", ".toml", ".txt", ".cfg", ".yml", ".yaml") or not path.is_file():
            continue
        if MARKER.search(path.read_text(errors="replace")):
            bad.append(name)
    assert not bad, f"merge-conflict markers in {bad}"


@pytest.mark.parametrize("height, refused", [(1.17, False), (1.10, True)])
def test_wall_height_check_takes_vertical_depths_normal_to_the_bed(tmp_path, height, refused):
    """A vertical depth of 1.2 m on the DEM plane is h = 1.2 cos(alpha) = 1.1316 m normal to it:
    a 1.17 m crest stands above that layer (accepted), a 1.10 m crest does not (refused)."""
    from dataclasses import replace

    from onset.model import Wall

    cos_alpha = 1.0 / math.sqrt(1.0 + GRAD[0] ** 2 + GRAD[1] ** 2)
    assert 1.10 < 1.2 * cos_alpha < 1.17 < 1.2
    p = _depth_problem(tmp_path, lambda E, N: np.full_like(E, 1.2))
    p = replace(p, walls=(Wall((50.0, 5.0), (50.0, 35.0), height=height),))  # slope frame, inside
    if refused:
        with pytest.raises(WallBelowLayer, match="1.13 m thick") as info:
            check_wall_heights(p)
        assert "a full wall: its factor is at least the true one, not on the safe side" in str(info.value)
    else:
        check_wall_heights(p)


def test_overtopping_line_of_a_1d_run_is_per_metre_of_width():
    """On an interval the volume over the crest is per metre of width (m3/m, as the force line's
    'kN per m of width'); a 2D run's line gives plain m3."""
    from onset.cli.simulate import describe_overtopping

    o = {
        "height_m": 0.3,
        "overtopped": True,
        "first_time_s": 0.9,
        "volume_m3": 3.5,
        "mass_kg": 5300.0,
        "peak_rate_m3_s": 1.45,
        "peak_rate_time_s": 1.7,
        "along_normal_m3": 3.5,
        "against_normal_m3": 0.0,
    }
    line1, line2 = describe_overtopping(o, 1), describe_overtopping(o, 2)
    assert "3.5 m3 per m of width (5.3 t per m)" in line1 and "1.45 m3/s per m" in line1, line1
    assert "per m" not in line2 and "3.5 m3 (5.3 t)" in line2, line2


def test_a_domes_centre_on_a_site_is_a_map_point():
    """On a [site] every point of the file is a map point: a dome centred on the disc's centre
    (both given as E, N) is 1.5 m thick there and its volume is the closed form
    pi R^2 H / 2 on the disc of its radius (it was read in the slope frame: zero everywhere, and
    the report said 'at rest: no driving load')."""
    from onset.model import parse_problem
    from onset.model.thickness import problem_thickness

    centre = [600050.0, 5099970.0]
    data = {
        "site": {"azimuth": 120.0, "origin": [600010.0, 5099950.0], "crs": "EPSG:32632"},
        "slope": {"angle": 22.0},
        "material": {"law": "bingham", "density": 2000.0, "yield_stress": 1500.0},
        "base": {"friction": 0.3},
        "domain": {"shape": "disc", "center": centre, "radius": 15.0, "mesh_size": 3.0},
        "thickness": {"kind": "dome", "center": centre, "radius": 15.0, "height": 1.5},
    }
    p = parse_problem(data)
    assert p.thickness.center == pytest.approx(p.domain.center, abs=1e-9)
    h = problem_thickness(p)
    assert h(np.array([p.domain.center]))[0] == pytest.approx(1.5)
    r = np.linspace(0.0, 15.0, 3001)
    xs = np.array(p.domain.center) + np.column_stack([r, np.zeros_like(r)])
    vol = np.trapezoid(h(xs) * 2.0 * np.pi * r, r)
    assert vol == pytest.approx(np.pi * 15.0**2 * 1.5 / 2.0, rel=1e-6)
    data["thickness"] = {"kind": "dome", "radius": 15.0, "height": 1.5}  # no centre: site.origin
    assert parse_problem(data).thickness.center == (0.0, 0.0)
