"""Example 6 (examples/site_study.py, quick): the site study from the shipped survey files, and
what it claims: the DEM's angle, the deposit's volume, a certified bracket, a flow, and outputs
on the map that hold the same volumes."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
sys.path.insert(0, str(EXAMPLES))
sys.path.insert(0, str(EXAMPLES / "data"))

import make_site_survey  # noqa: E402
import site_study  # noqa: E402


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    return out, site_study.run(quick=True, out=out, progress=False)


def test_shipped_survey_is_small_and_what_its_script_makes(tmp_path):
    data = EXAMPLES / "data"
    for name in ("site_deposit.asc", "site_bed.tif", "site_points.csv"):
        assert (data / name).stat().st_size < 6000
    make_site_survey.write_deposit(tmp_path / "d.asc")
    make_site_survey.write_toml(tmp_path / "s.toml")
    make_site_survey.write_points(tmp_path / "p.csv")
    assert (tmp_path / "p.csv").read_text() == (data / "site_points.csv").read_text()
    assert (tmp_path / "d.asc").read_text() == (data / "site_deposit.asc").read_text()
    assert (tmp_path / "s.toml").read_text() == (EXAMPLES / "site_study.toml").read_text()


def test_slope_and_fall_line_come_from_the_dem(study):
    _, rep = study
    fit = rep["plane_fit"]
    # the DEM is the 28-degree plane towards azimuth 150 plus a +-5 cm roughness
    assert fit["angle_degrees"] == pytest.approx(make_site_survey.ANGLE, abs=0.01)
    assert fit["azimuth_degrees"] == pytest.approx(make_site_survey.AZIMUTH, abs=0.05)
    assert 0.01 < fit["rms_misfit"] < fit["max_misfit"] <= 0.055
    assert rep["site"]["crs"] == "EPSG:32632"


def test_deposit_volume_against_the_bumps(study):
    """The bumps height (1 - r^2)^2 on ellipses (a, b) hold pi a b height / 3 each; the raster
    (2.5 m cells, 1 cm values) interpolated bilinearly holds the same within 2 %."""
    _, rep = study
    exact = sum(math.pi * a * b * h / 3 for _, _, a, b, h in make_site_survey.BUMPS)
    assert rep["deposit"]["volume_m3"] == pytest.approx(exact, rel=0.02)
    cos_t = math.cos(math.radians(rep["plane_fit"]["angle_degrees"]))
    assert rep["deposit"]["area_map_m2"] == pytest.approx(rep["deposit"]["area_slope_m2"] * cos_t)


def test_the_scattered_survey_holds_the_same_deposit(study):
    """The shipped CSV samples the same deposit at 190 points (mostly on it): linear on their
    Delaunay triangulation it holds the bumps' volume within 10 % (the triangles between the
    deposit and the bare-ground points spread it a little)."""
    import onset

    _, rep = study
    pb = rep["problem"].with_(thickness=onset.Thickness("points", file="data/site_points.csv", outside="zero"))
    disc = onset.discretise(pb)
    exact = sum(math.pi * a * b * h / 3 for _, _, a, b, h in make_site_survey.BUMPS)
    assert site_study.deposit_measures(disc)["volume_m3"] == pytest.approx(exact, rel=0.1)


def test_bracket_proves_flow_and_the_flow_reaches_downslope(study):
    out, rep = study
    sf = rep["safety_factor"]
    assert 0 < sf["lower"] <= sf["upper"] < 1 and sf["verdict"] == "flows"
    fl = rep["flow"]
    assert fl["t_final"] == pytest.approx(site_study.QUICK["t_end"])
    assert abs(fl["mass_balance_error"]) <= 1e-10 * fl["mass_initial"]
    assert fl["runout"] > 62.0  # beyond the deposit's initial downslope edge (x1 = 62 m)
    text = (out / "summary.md").read_text()
    assert f"{sf['lower']:.4f} <= lambda_c <= {sf['upper']:.4f}" in text
    assert json.loads((out / "summary.json").read_text())["safety_factor"]["upper"] == sf["upper"]


def _read_tif(path):
    import rasterio

    with rasterio.open(path) as ds:
        v = ds.read(1, masked=True)
        return v, ds.crs.to_string(), ds.res, ds.bounds


def test_geotiffs_on_the_map_hold_the_volumes(study):
    """Map pixels of res^2 are cos(theta) times their slope-plane area: sum(h res^2) / cos(theta)
    is the volume of the field on the mesh (initial: P1 node values; final: P0 cell values)."""
    out, rep = study
    res_obj = rep["result"]
    mesh = res_obj.discretisation.mesh
    cos_t = math.cos(math.radians(rep["plane_fit"]["angle_degrees"]))
    from onset.mesh.geometry import cell_measures

    area = cell_measures(mesh)
    h_nodes = res_obj.discretisation.thickness(mesh.p.T)
    v_p1 = float(np.sum(area * h_nodes[mesh.t].mean(axis=0)))
    h, crs, (rx, ry), b = _read_tif(out / "thickness.tif")
    assert crs == "EPSG:32632" and rx == ry == site_study.RESOLUTION
    assert float(h.sum()) * rx * ry / cos_t == pytest.approx(v_p1, rel=0.02)
    assert 612_390 < b.left < b.right < 612_500 and 5_112_200 < b.bottom < b.top < 5_112_330
    flow = rep["flow_result"]
    fmesh = flow.setup.mesh
    v_final = float(np.sum(cell_measures(fmesh) * flow.state.h))
    hf, crs_f, (fx, fy), _ = _read_tif(out / "flow_thickness.tif")
    assert crs_f == "EPSG:32632"
    assert float(hf.sum()) * fx * fy / cos_t == pytest.approx(v_final, rel=0.02)
    speed, *_ = _read_tif(out / "mechanism_speed.tif")
    assert float(speed.max()) > 0 and speed.mask.sum() > 0  # nodata outside the outline


def test_vtu_points_are_map_coordinates(study):
    import meshio

    out, rep = study
    m = meshio.read(out / "mechanism.vtu")
    frame = rep["problem"].site
    mesh = rep["result"].discretisation.mesh
    assert np.allclose(m.points, frame.to_map_3d(mesh.p.T))
    assert np.allclose(m.points[:, 2], frame.origin_elevation - mesh.p[0] * math.sin(frame.theta))
    f = meshio.read(out / "flow_final.vtu")
    assert f.point_data["u"].shape[1] == 3 and np.all(np.abs(f.points[:, 0] - 612_440) < 60)


def test_default_report_brackets_the_site_to_its_target(tmp_path, capsys):
    """`onset report examples/site_study.toml` (the adaptive bracket, the default): exit 0 and a
    certified bracket within the 2 % target. Regression: the quadratic S = pbar(h) Q failed in the
    solver on the raster (exit 3), and its cells crossed by the raster's kinks capped the lower
    bound at 0.34 on 2 x 10^4 cells; the polynomial S on the proved raster ranges closes the gap."""
    from onset.cli import main

    assert main(["report", str(EXAMPLES / "site_study.toml"), "--out", str(tmp_path / "out")]) == 0
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    lower, upper = rep["bounds"]["lower"], rep["bounds"]["upper"]
    assert 0.6 < lower <= upper < 1.0
    assert (upper - lower) / upper <= 0.02 and rep["details"]["reached_target"]
    assert rep["details"]["static"]["weight"] == "none"
    # the wall and the moving region on the map: the file's wall segment, and the region's centre
    # mapped back into the slope frame is the centre of its extent
    toml = (EXAMPLES / "site_study.toml").read_text()
    segment = json.loads(toml.split("segment = ")[1].split("\n")[0])
    np.testing.assert_allclose(rep["walls"]["walls"][0]["map_ends"], segment, atol=1e-6)
    mech = rep["mechanism"]
    east, north = mech["map_location"]["east_m"], mech["map_location"]["north_m"]
    assert mech["map_location"]["crs"] == "EPSG:32632"
    frame = site_study.build_problem(quick=False).site
    x1, x2 = np.linalg.lstsq(
        np.column_stack(
            [frame.to_map([1.0, 0.0]) - frame.to_map([0.0, 0.0]), frame.to_map([0.0, 1.0]) - frame.to_map([0.0, 0.0])]
        ),
        np.array([east, north]) - frame.to_map([0.0, 0.0]),
        rcond=None,
    )[0]
    assert x1 == pytest.approx(np.mean(mech["x1"]), abs=0.1) and x2 == pytest.approx(np.mean(mech["x2"]), abs=0.1)
