"""A float32 DEM of a tilted plane is one plane to the DEM's precision (onset.reports.limits_bed).

The DEM stores a plane of elevation ~1200 m falling |grad z| = 0.3536 (19.5 deg) obliquely to the
raster and the site; float32 keeps 6.1e-5 m of it, so the mesh's facets differ by ~1e-5 in slope.
The sliding limit must still be the plane's upper bound mu_f / tan(theta) = 0.3 / 0.35355 (not an
indicator), within the facets' differences, and above p1's factor (the translation is in p1's space).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_bed_input import GRAD, centres, plane, problem_data, write_tif

from onset import safety_factor
from onset.model import parse_problem
from onset.model.survey import storage_resolution
from onset.reports.limits import closed_form_limits


def _float32_plane(tmp_path):
    E, N = centres()
    path = write_tif(tmp_path / "bed.tif", plane(E, N))
    import rasterio

    with rasterio.open(path) as src:
        profile = {**src.profile, "dtype": "float32"}
        z = src.read(1).astype(np.float32)
    with rasterio.open(tmp_path / "bed32.tif", "w", **profile) as dst:
        dst.write(z, 1)
    return parse_problem(problem_data(file="bed32.tif", max_slope=45), source=str(tmp_path))


def test_storage_resolution_of_the_number_types():
    z = np.array([[-3.0, 1200.0], [np.nan, 5.0]])
    assert storage_resolution(np.dtype("float32"), z) == 0.5 * 2.0**-13  # float32 spacing at 1024..2048
    assert storage_resolution(np.dtype("float64"), z) == 0.5 * 2.0**-42
    assert storage_resolution(np.dtype("int16"), z) == 0.5


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_float32_plane_dem_gives_the_planes_sliding_bound(tmp_path):
    p = _float32_plane(tmp_path)
    r = safety_factor(p, "p1")
    disc = r.discretisation
    c = disc.layer.bed.grad_b
    assert np.ptp(c, axis=0).max() > 1e-7  # the facets are not one plane to round-off
    lim = closed_form_limits(p, disc)
    assert lim.sliding_kind == "along-bed" and lim.sliding_is_upper
    plane_limit = 0.3 / math.hypot(*GRAD)  # mu_f / tan(theta) of the plane the DEM stores
    assert lim.sliding == pytest.approx(plane_limit, rel=1e-4)
    assert lim.sliding >= plane_limit * (1 - 1e-4)
    assert r.safety_factor <= lim.sliding * (1 + 1e-6)  # the translation is one of p1's fields


def test_a_bed_that_is_not_a_plane_stays_an_indicator(tmp_path):
    E, N = centres()
    write_tif(tmp_path / "bed.tif", (plane(E, N) + 1e-3 * np.sin(E / 7.0)).astype(np.float32).astype(float))
    p = parse_problem(problem_data(max_slope=45), source=str(tmp_path))  # float64 file: delta 1e-13 m
    lim = closed_form_limits(p, safety_factor(p, "p1").discretisation)
    assert lim.sliding_kind == "indicator"
