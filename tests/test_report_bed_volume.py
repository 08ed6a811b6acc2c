"""The report's moving area and volume on a bed are along the bed (h normal to it): a plane given as
a bed over a horizontal reference plane, against the plane problem on the same facets (its mesh
stretched along the fall line by 1 / cos(theta)) and against the layer's volume in closed form."""

import dataclasses
import math

import numpy as np
import pytest
import skfem

import onset
from onset.fem.discretise import discretise
from onset.model.bed import Bed
from onset.model.toml import parse_problem
from onset.reports.content import report_content

THETA = 30.0
DOME = "0.8 * maximum(0, 1 - (({x} - 4) / 3)**2 - ((y - 2) / 1.5)**2)"


def _problem(dim: int, bed: bool):
    """A layer on a 30-deg plane: as the plane model, or as a bed b = -tan(30) x above the horizontal
    (lengths along x then horizontal: x_bed = x_plane cos(30))."""
    c = math.cos(math.radians(THETA))
    length = 8.0 if bed else 8.0 / c
    domain = {"shape": "interval", "length": length, "mesh_size": 0.5}
    thickness = {"kind": "uniform", "value": 1.0}
    if dim == 2:
        domain.update(shape="rectangle", width=4.0)
        thickness = {"kind": "expression", "expression": DOME.format(x="x" if bed else f"(x * {c!r})")}
    problem = parse_problem(
        {
            "slope": {"angle": 0.0 if bed else THETA},
            "material": {"law": "bingham", "density": 1800.0, "yield_stress": 1500.0},
            "base": {"friction": 0.5},
            "domain": domain,
            "thickness": thickness,
        }
    )
    if bed:
        problem = dataclasses.replace(problem, bed=Bed(expression=f"-tan({THETA} * pi / 180) * x"))
    return problem


def test_moving_region_on_a_bed_is_measured_along_the_bed():
    bed, plane = _problem(2, True), _problem(2, False)
    mesh = discretise(bed).mesh
    p = mesh.p.copy()
    p[0] /= math.cos(math.radians(THETA))
    stretched = skfem.MeshTri(p, mesh.t)
    r_bed = report_content(onset.safety_factor(bed, method="p1", mesh=mesh), bed).region
    r_plane = report_content(onset.safety_factor(plane, method="p1", mesh=stretched), plane).region
    assert r_bed.layer_volume == pytest.approx(r_plane.layer_volume, rel=1e-12)
    assert r_bed.area == pytest.approx(r_plane.area, rel=1e-5)
    assert r_bed.volume == pytest.approx(r_plane.volume, rel=1e-5)


def test_sheet_block_on_a_bed_is_measured_along_the_bed():
    bed = _problem(1, True)
    result = onset.safety_factor(bed, method="sheet")
    region = report_content(result, bed).region
    c = math.cos(math.radians(THETA))
    assert region.layer_volume == pytest.approx(8.0 / c, rel=1e-9)  # h = 1 m along 8 / cos(30) m of bed
    a, b = result.details["interval"]
    assert region.area == pytest.approx((b - a) / c, rel=1e-9)
    assert region.volume == pytest.approx(region.area, rel=1e-9)
    assert np.isfinite(result.safety_factor)
