"""The commands write their spatial outputs in map coordinates on a site: GeoTIFF rasters with the
site's CRS that hold the deposit's volume, and VTU snapshots whose points lie on the map."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from onset.cli import main
from onset.model import load_problem

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The shipped site study on a coarse mesh and a short run (copied with its survey files)."""
    d = tmp_path_factory.mktemp("site")
    shutil.copytree(EXAMPLES / "data", d / "data")
    text = (EXAMPLES / "site_study.toml").read_text()
    text = text.replace("mesh_size = 2.0 ", "mesh_size = 5.0 ").replace("t_end = 6.0 ", "t_end = 0.5 ")
    text = text.replace("output_interval = 2.0 ", "output_interval = 0.5 ")
    (d / "site.toml").write_text(text)
    return d


def _raster(path):
    import rasterio

    with rasterio.open(path) as ds:
        a = ds.read(1, masked=True)
        return a, abs(ds.transform.a * ds.transform.e), ds.crs


def test_report_writes_the_thickness_and_the_mechanism_on_the_map(site):
    out = site / "rep"
    assert main(["report", str(site / "site.toml"), "--method", "p1", "--out", str(out), "--pixel-size", "1.5"]) == 0
    h, cell_area, crs = _raster(out / "thickness.tif")
    assert cell_area == pytest.approx(1.5 * 1.5, rel=1e-12)  # --pixel-size chooses the cell
    speed, _, _ = _raster(out / "mechanism_speed.tif")
    problem = load_problem(site / "site.toml")
    assert crs is not None and crs.to_string() == problem.site.crs
    # map area = cos(theta) x slope-plane area: V = sum h dA_map / cos(theta), the deposit on the mesh
    theta = np.radians(problem.slope.angle_degrees)
    from onset.fem import discretise

    disc = discretise(problem)
    volume_mesh = float(np.sum(disc.layer.h_mean * disc.layer.area))
    volume_map = float(h.sum()) * cell_area / np.cos(theta)
    assert volume_map == pytest.approx(volume_mesh, rel=0.05)
    assert 0.0 <= float(speed.min()) and float(speed.max()) == pytest.approx(1.0, abs=0.05)


def test_simulate_writes_map_snapshots_and_envelopes(site):
    import meshio

    out = site / "flow"
    assert main(["simulate", str(site / "site.toml"), "--out", str(out), "--no-progress"]) == 0
    problem = load_problem(site / "site.toml")
    snap = meshio.read(sorted(out.glob("snapshot_*.vtu"))[-1])
    e0, n0 = problem.site.origin
    # the points are eastings and northings near the site origin, not slope coordinates near 0
    assert np.all(np.abs(snap.points[:, 0] - e0) < 200) and np.all(np.abs(snap.points[:, 1] - n0) < 200)
    assert np.abs(snap.points[:, 0]).min() > 1e5
    for name in ("final_thickness.tif", "max_thickness.tif", "max_speed.tif", "arrival_time.tif"):
        a, _, crs = _raster(out / name)
        assert crs.to_string() == problem.site.crs and a.count() > 0
    hmax, _, _ = _raster(out / "max_thickness.tif")
    hend, _, _ = _raster(out / "final_thickness.tif")
    assert float((hmax - hend).min()) >= -1e-9  # an envelope is never below the final field


def _tags(path):
    import rasterio

    with rasterio.open(path) as ds:
        return ds.units[0], ds.nodata, ds.tags(1)


def _gpkg(path, layer):
    import pyogrio
    import pyogrio.raw
    import shapely

    info = pyogrio.read_info(path, layer=layer)
    meta, _, wkb, values = pyogrio.raw.read(path, layer=layer)
    return info["crs"], shapely.from_wkb(wkb), dict(zip(meta["fields"], values))


def test_report_outputs_carry_units_and_the_moving_region_as_a_polygon(site):
    import json
    import math

    out = site / "rep"  # written by the test above
    if not (out / "report.json").exists():
        pytest.skip("needs test_report_writes_the_thickness_and_the_mechanism_on_the_map")
    assert _tags(out / "thickness.tif")[:2] == ("m", -9999.0)
    assert _tags(out / "mechanism_speed.tif")[0] == "1"
    rep = json.loads((out / "report.json").read_text())
    md = (out / "report.md").read_text()
    assert "`mechanism.gpkg` (GeoPackage" in md and "![mechanism.gpkg]" not in md
    problem = load_problem(site / "site.toml")
    crs, geoms, f = _gpkg(out / "mechanism.gpkg", "moving_region")
    assert crs == problem.site.crs
    # the polygon, on the map, has cos(theta) times the moving area computed from the cell fractions
    mech = rep["mechanism"]
    theta = math.radians(problem.slope.angle_degrees)
    assert geoms[0].area == pytest.approx(mech["area"] * math.cos(theta), rel=1e-9)
    assert f["area_slope_m2"][0] == pytest.approx(mech["area"], rel=1e-9)
    assert f["upper_bound"][0] == pytest.approx(rep["bounds"]["upper"], rel=1e-12)
    # the centre point: E, N numbers in report.json, the same point in the GeoPackage
    _, pts, _ = _gpkg(out / "mechanism.gpkg", "centre")
    loc = mech["map_location"]
    assert (pts[0].x, pts[0].y) == pytest.approx((loc["east_m"], loc["north_m"]), abs=1e-6)
    x = problem.site.to_slope(np.array([loc["east_m"], loc["north_m"]]))
    assert x == pytest.approx([0.5 * sum(mech["x1"]), 0.5 * sum(mech["x2"])], abs=1e-6)


def test_simulate_writes_the_flow_layers_in_the_site_crs(site):
    import json
    import math

    out = site / "flow"
    if not (out / "summary.json").exists():
        pytest.skip("needs test_simulate_writes_map_snapshots_and_envelopes")
    problem = load_problem(site / "site.toml")
    s = json.loads((out / "summary.json").read_text())
    for name, unit in (("final_thickness.tif", "m"), ("max_speed.tif", "m/s"), ("arrival_time.tif", "s")):
        units, nodata, tags = _tags(out / name)
        assert units == unit and nodata == -9999.0 and tags["units"] == unit
    import pyogrio

    layers = [str(n) for n in pyogrio.list_layers(out / "flow.gpkg")[:, 0]]
    assert {"release", "deposit", "reached", "front", "runout", "walls"} <= set(layers)
    theta = math.radians(problem.slope.angle_degrees)
    for name in ("release", "deposit", "reached"):
        crs, geoms, f = _gpkg(out / "flow.gpkg", name)
        assert crs == problem.site.crs
        assert geoms[0].area == pytest.approx(f["area_map_m2"][0], rel=1e-9)
        assert f["area_map_m2"][0] == pytest.approx(f["area_slope_m2"][0] * math.cos(theta), rel=1e-12)
    # the deposit's area against the exact share of every cell above h_f of the last state
    from dynamics.front import front_geometry, front_thickness, vertex_thickness
    from dynamics.output import last_state
    from dynamics.simulate import setup_flow
    from onset.mesh import cell_measures
    from onset.reports.mechanism_summary import superlevel_fraction

    setup = setup_flow(problem)
    hv = vertex_thickness(front_geometry(setup.mesh, problem.walls), last_state(out).h)
    exact = float(superlevel_fraction(hv, front_thickness(setup.settings)) @ cell_measures(setup.mesh))
    _, _, f = _gpkg(out / "flow.gpkg", "deposit")
    assert f["area_slope_m2"][0] == pytest.approx(exact, rel=1e-9)
    # the deposit lies inside the area reached, which holds the release
    _, dep, _ = _gpkg(out / "flow.gpkg", "deposit")
    _, rea, _ = _gpkg(out / "flow.gpkg", "reached")
    assert rea[0].buffer(1e-6).covers(dep[0])
    _, fronts, f = _gpkg(out / "flow.gpkg", "front")
    assert list(f["t_s"]) == sorted(f["t_s"]) and len(fronts) == len(f["t_s"]) >= 2
    # the run-out point: its map coordinates are those of its slope coordinates
    rn = s["runout"]
    e, n = problem.site.to_map(np.array([rn["x1_m"], rn["x2_m"]]))
    assert (rn["east_m"], rn["north_m"]) == pytest.approx((e, n), abs=1e-6)
    assert rn["travel_m"] >= rn["downslope_travel_m"] - 1e-9 and rn["travel_m"] >= 0
    _, pt, f = _gpkg(out / "flow.gpkg", "runout")
    assert (pt[0].x, pt[0].y) == pytest.approx((e, n), abs=1e-6)
    assert f["travel_m"][0] == pytest.approx(rn["travel_m"], rel=1e-12)
    # walls: the summary's word and the layer agree
    wall = s["walls"]["per_wall"][0]
    _, wl, f = _gpkg(out / "flow.gpkg", "walls")
    assert int(f["reached"][0]) == int(wall["reached"])
    if not wall["reached"]:
        assert wall["design"]["design"] == "not reached" and math.isnan(f["peak_normal_N"][0])
