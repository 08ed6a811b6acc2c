"""The ``[bed]`` table and DEM beds (onset.model.bed_toml, onset.model.bed_dem).

A DEM of a tilted plane in map coordinates, its fall line oblique to both the raster's axes and
the site's azimuth, must give the plane's own heights at the mesh nodes (bilinear is exact on a
plane) and facets with the plane's gradient, computed here independently from the plane's
coefficients; a GeoTIFF and an ESRI ASCII grid of the same values give the same heights; every
bad input is one line naming its key (exit code 2 from the CLI, nothing written).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_bad_inputs import run_cli

from onset.model import ProblemError, load_problem, parse_problem
from onset.model.bed import Bed, bed_heights

WEST, NORTH, RES = 500_000.0, 5_100_000.0, 2.0
NX, NY = 90, 60  # 180 m x 120 m
GRAD = (-0.31, 0.17)  # dz/dE, dz/dN: falls towards the east-south-east (azimuth ~ 118.7 deg)
Z0 = 1200.0
AZIMUTH = 100.0  # the site's x1: 18.7 deg off the fall line
ORIGIN = (500_030.0, 5_099_920.0)


def plane(E, N):
    return Z0 + GRAD[0] * (E - WEST) + GRAD[1] * (N - NORTH)


def centres():
    E = WEST + RES * (np.arange(NX) + 0.5)
    N = NORTH - RES * (np.arange(NY) + 0.5)  # rows from north to south
    return np.meshgrid(E, N)


def write_tif(path, z, crs="EPSG:32632", units=None, nodata=None):
    import rasterio
    from affine import Affine

    profile = dict(driver="GTiff", width=z.shape[1], height=z.shape[0], count=1, dtype="float64", crs=crs)
    with rasterio.open(path, "w", transform=Affine(RES, 0, WEST, 0, -RES, NORTH), nodata=nodata, **profile) as ds:
        ds.write(z, 1)
        if units:
            ds.units = (units,)
    return path


def write_asc(path, z):
    header = f"ncols {z.shape[1]}\nnrows {z.shape[0]}\nxllcorner {WEST}\nyllcorner {NORTH - RES * z.shape[0]}\n"
    rows = "\n".join(" ".join(repr(float(v)) for v in r) for r in z)
    path.write_text(header + f"cellsize {RES}\nNODATA_value -9999\n" + rows + "\n")
    return path


@pytest.fixture
def dem(tmp_path):
    E, N = centres()
    return write_tif(tmp_path / "bed.tif", plane(E, N))


def problem_data(file="bed.tif", **bed):
    return {
        "site": {"azimuth": AZIMUTH, "origin": list(ORIGIN)},
        "bed": {"file": file, **bed},
        "material": {"law": "bingham", "density": 2000.0, "yield_stress": 1000.0},
        "base": {"friction": 0.3},
        "domain": {"shape": "rectangle", "length": 100.0, "width": 40.0, "mesh_size": 8.0},
        "thickness": {"kind": "uniform", "value": 1.0},
    }


def test_bed_keys_and_the_reference_plane(dem):
    p = parse_problem(problem_data(max_slope=45), source=str(dem.parent))
    assert p.bed == Bed(file="bed.tif", max_slope=45.0)
    assert p.slope.angle_degrees == 0.0 and p.site.angle_degrees == 0.0
    assert p.site.crs == "EPSG:32632"  # taken from the DEM
    data = problem_data()
    data["slope"] = {"gravity": 9.8}  # [slope] without an angle: the horizontal, its gravity kept
    assert parse_problem(data, source=str(dem.parent)).slope.gravity == 9.8
    sheet = {k: v for k, v in problem_data().items() if k not in ("site", "bed")}
    sheet["bed"] = {"expression": "0.1 * x + 0.01 * y**2"}
    sheet["slope"] = {"angle": 12.0}  # an expression: any reference angle without a site
    p = parse_problem(sheet)
    assert p.slope.angle_degrees == 12.0 and p.bed.expression == "0.1 * x + 0.01 * y**2"
    assert bed_heights(p.bed, np.array([10.0]), np.array([2.0]))[0] == pytest.approx(1.04)
    assert parse_problem({**sheet, "bed": {"expression": "0"}, "slope": {"angle": 0.0}}).bed.max_slope == 70.0


def test_problems_without_a_bed_are_unchanged():
    for name in ("uniform_sheet", "dome_wall", "site_study"):
        p = load_problem(f"examples/{name}.toml")
        assert p.bed is None
        assert "bed" in p.to_dict() and p.to_dict()["bed"] is None


def _mesh_and_facets(p):
    from onset.fem.bed import problem_facets
    from onset.fem.discretise import discretise

    layer = discretise(p)
    return layer.mesh, problem_facets(p, layer.mesh), layer


def test_tilted_plane_dem_gives_the_plane_exactly(dem):
    p = parse_problem(problem_data(), source=str(dem.parent))
    mesh, facets, _ = _mesh_and_facets(p)
    E, N = p.site.to_map(mesh.p.T).T
    scale = Z0  # heights ~ 1.2e3 m: round-off of the bilinear weights
    np.testing.assert_allclose(facets.heights, plane(E, N), rtol=0, atol=1e-11 * scale)
    a = math.radians(AZIMUTH)
    d, c = np.array([math.sin(a), math.cos(a)]), np.array([-math.cos(a), math.sin(a)])
    expected = np.array([np.dot(GRAD, d), np.dot(GRAD, c)])  # grad b in the site's horizontal frame
    np.testing.assert_allclose(facets.grad_b, np.broadcast_to(expected, facets.grad_b.shape), atol=1e-9)
    np.testing.assert_allclose(facets.slope_degrees(), math.degrees(math.atan(math.hypot(*GRAD))), atol=1e-8)
    fall = math.degrees(math.atan2(-GRAD[0], -GRAD[1]))  # the fall line's azimuth on the map
    assert abs(fall - AZIMUTH) > 15.0  # oblique to the site's x1


def test_the_outer_half_cell_keeps_the_plane(dem):
    # a rectangle reaching 0.5 m inside the raster's west edge (its first centres are 1 m in)
    data = problem_data()
    data["site"] = {"azimuth": 90.0, "origin": [WEST + 0.5, NORTH - 60.0]}
    data["domain"] = {"shape": "rectangle", "length": 170.0, "width": 50.0, "mesh_size": 10.0}
    p = parse_problem(data, source=str(dem.parent))
    x = np.array([0.0, 0.0, 169.0])
    y = np.array([0.0, 50.0, 20.0])
    E, N = p.site.to_map(np.stack([x, y], axis=1)).T
    np.testing.assert_allclose(bed_heights(p.bed, x, y, p.resolve, p.site), plane(E, N), atol=1e-9)


def test_geotiff_and_ascii_grids_of_the_same_values_agree(tmp_path, dem):
    E, N = centres()
    rough = plane(E, N) + 0.3 * np.sin(E / 7.0) * np.cos(N / 5.0)  # not a plane: bilinear at work
    write_tif(tmp_path / "rough.tif", rough)
    write_asc(tmp_path / "rough.asc", rough)
    heights = []
    for name in ("rough.tif", "rough.asc"):
        data = problem_data(name)
        data["site"]["crs"] = "EPSG:32632"  # the ASCII grid has none
        p = parse_problem(data, source=str(tmp_path))
        heights.append(_mesh_and_facets(p)[1].heights)
    np.testing.assert_allclose(heights[0], heights[1], rtol=0, atol=1e-9)
    assert np.ptp(heights[0] - bed_heights(p.bed, *_mesh_and_facets(p)[0].p, p.resolve, p.site)) == 0.0


def _error(data, source) -> str:
    with pytest.raises(ProblemError) as info:
        parse_problem(data, source=str(source))
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def _with(change):
    data = problem_data()
    change(data)
    return data


BAD = [
    ("unknown key", lambda d: d["bed"].update(colour=1), "bed.colour"),
    ("both", lambda d: d["bed"].update(expression="0"), "bed.expression"),
    ("neither", lambda d: d.update(bed={"max_slope": 30}), "bed.expression"),
    ("not a table", lambda d: d.update(bed=3), "[bed]"),
    ("file not a string", lambda d: d["bed"].update(file=3), "bed.file"),
    ("bad expression", lambda d: d.update(bed={"expression": "x +* 2"}), "bed.expression"),
    ("max_slope out of range", lambda d: d["bed"].update(max_slope=95), "bed.max_slope"),
    ("max_slope not a number", lambda d: d["bed"].update(max_slope="steep"), "bed.max_slope"),
    ("no site", lambda d: d.pop("site"), "bed.file"),
    ("an angle with a DEM", lambda d: d.update(slope={"angle": 20.0}), "slope.angle"),
    ("slope.dem with a bed", lambda d: d.update(slope={"dem": "bed.tif"}), "slope.dem"),
    ("site.elevation with a DEM", lambda d: d["site"].update(elevation=100.0), "site.elevation"),
    ("expression on a tilted site", lambda d: d.update(bed={"expression": "0"}, slope={"angle": 10.0}), "slope.angle"),
    ("CRS mismatch", lambda d: d["site"].update(crs="EPSG:32633"), "bed.file"),
    ("missing file", lambda d: d["bed"].update(file="nope.tif"), "bed.file"),
    ("domain off the DEM", lambda d: d["domain"].update(length=400.0), "bed.file"),
]


@pytest.mark.parametrize("name, change, key", BAD, ids=[b[0] for b in BAD])
def test_bad_bed_one_line_naming_the_key(dem, name, change, key):
    msg = _error(_with(change), dem.parent)
    assert msg.startswith(key), msg


def test_nodata_under_the_domain_is_refused(tmp_path):
    E, N = centres()
    z = plane(E, N)
    z[30, 40] = -9999.0  # one hole at (E, N) = (500081, 5099939): inside the domain
    write_tif(tmp_path / "bed.tif", z, nodata=-9999.0)
    msg = _error(problem_data(), tmp_path)
    assert msg.startswith("bed.file") and "nodata under the domain at (E, N)" in msg, msg
    e, n = (float(v) for v in msg.split("(E, N) = (")[1].split(")")[0].split(", "))
    assert abs(e - E[30, 40]) < 2 * RES and abs(n - N[30, 40]) < 2 * RES  # the point named is by the hole


def test_elevations_in_feet_are_refused(tmp_path):
    E, N = centres()
    write_tif(tmp_path / "bed.tif", plane(E, N), units="ft")
    assert "not metres" in _error(problem_data(), tmp_path)
    write_tif(tmp_path / "bed.tif", plane(E, N), crs="EPSG:32632+6360")  # NAVD88 height (ftUS)
    msg = _error(problem_data(), tmp_path)
    assert msg.startswith("bed.file") and "US survey foot" in msg, msg
    write_tif(tmp_path / "bed.tif", plane(E, N), crs="EPSG:32632+5773", units="metre")  # EGM96 height, m
    assert parse_problem(problem_data(), source=str(tmp_path)).bed.file == "bed.tif"


def test_an_absurd_raster_is_refused_before_reading(dem, monkeypatch):
    import onset.model.survey as survey

    survey._read_grid_cached.cache_clear()
    monkeypatch.setattr(survey, "MAX_RASTER_PIXELS", 1000)
    msg = _error(problem_data(), dem.parent)
    assert msg.startswith("bed.file") and "pixels" in msg, msg
    survey._read_grid_cached.cache_clear()


def test_a_cliff_is_refused_with_its_place(tmp_path):
    E, N = centres()
    write_tif(tmp_path / "bed.tif", plane(E, N) + 30.0 * (E > WEST + 90.0))  # a 30 m step
    p = parse_problem(problem_data(), source=str(tmp_path))  # the DEM covers the domain: it loads
    with pytest.raises(ProblemError) as info:
        _mesh_and_facets(p)
    msg = str(info.value)
    assert msg.startswith("bed.max_slope") and "deg steep at" in msg, msg
    x = [float(v) for v in msg.split("steep at (")[1].split(")")[0].split(", ")]
    e, n = (float(v) for v in msg.split("(E, N) = (")[1].split(")")[0].split(", "))
    np.testing.assert_allclose(p.site.to_map(np.array(x)), [e, n], atol=0.01)  # one place, two frames
    assert abs(e - (WEST + 90.0)) < 10.0  # the facet named sits on the step (mesh size 8 m)


def _depth_problem(tmp_path, depth, **thickness):
    """The DEM plane with a raster of vertical depths d(E, N) (m) on the DEM's grid."""
    E, N = centres()
    write_tif(tmp_path / "bed.tif", plane(E, N))
    write_tif(tmp_path / "d.tif", depth(E, N))
    data = problem_data(max_slope=45)
    data["thickness"] = {"kind": "raster", "file": "d.tif", "measured": "vertical", **thickness}
    return parse_problem(data, source=str(tmp_path))


def test_vertical_depths_on_a_bed_are_turned_normal_to_it(tmp_path):
    """h = d cos(alpha): on the DEM plane cos(alpha) = 1 / sqrt(1 + |grad z|^2), by hand; and the
    plane model of the same plane (slope.angle alpha, x1 along the fall line) gives the same h at
    the same map points (its conversion h = d cos(theta))."""
    from onset.model.thickness import problem_thickness

    def depth(E, N):
        return 1.0 + 0.004 * (E - WEST) - 0.002 * (N - NORTH)  # linear: bilinear is exact

    p = _depth_problem(tmp_path, depth)
    x = np.stack(np.meshgrid(np.linspace(0, 100, 11), np.linspace(-20, 20, 5)), axis=-1).reshape(-1, 2)
    E, N = p.site.to_map(x).T
    cos_alpha = 1.0 / math.sqrt(1.0 + GRAD[0] ** 2 + GRAD[1] ** 2)
    h_bed = problem_thickness(p)(x)
    np.testing.assert_allclose(h_bed, cos_alpha * depth(E, N), rtol=1e-9)
    fall = math.degrees(math.atan2(-GRAD[0], -GRAD[1]))  # azimuth of the steepest descent
    flat = {k: v for k, v in problem_data().items() if k != "bed"}
    flat["site"] = {"azimuth": fall, "origin": list(ORIGIN)}
    flat["slope"] = {"angle": math.degrees(math.acos(cos_alpha))}
    flat["thickness"] = {"kind": "raster", "file": "d.tif", "measured": "vertical", "outside": "zero"}
    flat["domain"] = {**flat["domain"], "length": 50.0, "width": 20.0}  # inside the raster in its frame
    q = parse_problem(flat, source=str(tmp_path))
    xq = q.site.to_slope(np.column_stack([E, N]))  # the same map points in the plane's frame
    np.testing.assert_allclose(problem_thickness(q)(xq), h_bed, rtol=1e-9)


def test_a_uniform_vertical_depth_gives_the_factor_of_its_normal_thickness(tmp_path):
    """d = 1.2 m vertically on the DEM plane: the factor of h = 1.2 cos(alpha) m normal to it."""
    from dataclasses import replace

    import onset

    p = _depth_problem(tmp_path, lambda E, N: np.full_like(E, 1.2))
    cos_alpha = 1.0 / math.sqrt(1.0 + GRAD[0] ** 2 + GRAD[1] ** 2)
    normal = replace(p, thickness=onset.Thickness("uniform", value=1.2 * cos_alpha))
    f_vertical = onset.safety_factor(p, "p1").safety_factor
    f_normal = onset.safety_factor(normal, "p1").safety_factor
    assert f_vertical == pytest.approx(f_normal, rel=1e-7)
    assert onset.safety_factor(
        replace(normal, thickness=onset.Thickness("uniform", value=1.2)), "p1"
    ).safety_factor != pytest.approx(f_vertical, rel=1e-3)  # the conversion matters at this size


def test_cli_bad_bed_exit_2_nothing_written(tmp_path, dem, capsys):
    text = f"""
[site]
azimuth = {AZIMUTH}
origin = [{ORIGIN[0]}, {ORIGIN[1]}]
crs = "EPSG:32633"
[bed]
file = "bed.tif"
[material]
law = "bingham"
density = 2000.0
yield_stress = 1000.0
[base]
friction = 0.3
[domain]
shape = "rectangle"
length = 100.0
width = 40.0
mesh_size = 8.0
[thickness]
kind = "uniform"
value = 1.0
"""
    path = tmp_path / "p.toml"
    path.write_text(text)
    code = run_cli(["report", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "bed.file" in err, err
    assert not (tmp_path / "out").exists()


def test_map_outputs_place_the_nodes_on_the_bed(tmp_path, dem):
    """The GeoTIFF of the nodal heights (P1, exact on a plane) has the DEM's values at its pixel
    centres (the mesh placed right on the map); VTU points have the bed's elevation."""
    import meshio
    import rasterio

    from onset.fem.georef import write_geotiff, write_vtu
    from onset.reports.map_frame import bed_grid

    p = parse_problem(problem_data(), source=str(dem.parent))
    mesh, facets, _ = _mesh_and_facets(p)
    out = write_geotiff(tmp_path / "b.tif", mesh, facets.heights, p.site, resolution=RES)
    with rasterio.open(out) as ds:
        z = ds.read(1, masked=True)
        rows, cols = np.nonzero(~np.ma.getmaskarray(z))
        E, N = rasterio.transform.xy(ds.transform, rows, cols)
    assert len(rows) > 500
    np.testing.assert_allclose(z[rows, cols], plane(np.array(E), np.array(N)), atol=1e-3)  # float32 of ~1.2e3 m
    vtu = write_vtu(tmp_path / "m.vtu", mesh, p.site, heights=facets.heights)
    pts = meshio.read(vtu).points
    np.testing.assert_allclose(pts[:, 2], plane(pts[:, 0], pts[:, 1]), atol=1e-8)
    grid = bed_grid(p)  # the figures' hillshade and contours: the DEM of the bed
    assert grid is not None and grid.values.shape == (NY, NX)


def test_the_shipped_terrain_example():
    """examples/terrain_fan.toml on its DEM: the DEM is what the script computes (float32), the
    release slope is ~35 deg, the fan under 6 deg, the barrier on the fan, the release's volume
    that of its formula (the slab's volume on the bed: the area factor J = 1/cos of the slope)."""
    import sys
    from pathlib import Path

    root = Path(__file__).parents[1]
    sys.path.insert(0, str(root / "examples" / "data"))
    import make_terrain_dem as script

    p = load_problem(root / "examples" / "terrain_fan.toml")
    assert p.slope.angle_degrees == 0.0 and p.site.crs == script.CRS and p.bed.file == "data/terrain_dem.tif"
    grid = read_dem_grid(p)
    X, Y = grid.centres()
    sn = p.site.to_slope(np.stack([X, Y], axis=-1))
    want = script.elevation(sn[..., 0], sn[..., 1], X, Y).astype("float32")
    np.testing.assert_array_equal(grid.values, want.astype(float))
    mesh, facets, disc = _mesh_and_facets(p)
    centre = mesh.p[:, mesh.t].mean(axis=1)
    slope = facets.slope_degrees()
    release = (centre[0] > 20) & (centre[0] < 50) & (np.abs(centre[1]) < 10)
    fan = centre[0] > 195
    assert abs(np.median(slope[release]) - 35.0) < 2.5 and slope[fan].max() < 6.0
    assert slope.max() < p.bed.max_slope and mesh.t.shape[1] < 3000
    wall = np.array([p.walls[0].start, p.walls[0].end])
    assert np.allclose(wall[:, 0], 180.0, atol=0.01)
    (cs, cn), a, b, height, rim = script.RELEASE
    flat = height * math.pi * a * b * (1 - rim / 2)  # int h dA over the map: 1.5 pi a b (0.6 + 0.4 / 2)
    cos35 = math.cos(math.radians(35.0))
    volume = float(disc.layer.h_mean @ (disc.layer.area * facets.area_factor))
    assert volume == pytest.approx(flat / cos35, rel=0.04)  # J ~ 1/cos 35 deg (measured +2 %: 6 m cells)


def read_dem_grid(p):
    from onset.model.bed_dem import read_dem

    return read_dem(p.bed.file, p.resolve)


def test_the_rule_holds_for_problems_built_in_python(dem):
    """dataclasses.replace goes through the same checks as a problem file."""
    from dataclasses import replace

    from onset.model.problem import Slope

    p = parse_problem(problem_data(), source=str(dem.parent))
    with pytest.raises(ProblemError, match="^slope.angle: must be 0 with bed.file"):
        replace(p, slope=Slope(25.0))
    with pytest.raises(ProblemError, match="^bed.file: needs a \\[site\\]"):
        replace(p, site=None)
    flat = replace(p, bed=None, slope=Slope(25.0))  # without the bed: the plane problem, as before
    assert flat.site.angle_degrees == 25.0
    with pytest.raises(ProblemError, match="^slope.angle: must be 0 with bed.expression"):
        replace(flat, bed=Bed(expression="0"))


def test_an_expression_bed_on_a_site_is_placed_at_elevation_plus_b(tmp_path):
    import meshio

    from onset.fem.georef import write_vtu

    data = problem_data()
    data["bed"] = {"expression": "0.2 * x + 0.05 * y"}
    data["site"]["elevation"] = 800.0
    p = parse_problem(data, source=str(tmp_path))
    mesh, facets, _ = _mesh_and_facets(p)
    x, y = mesh.p
    np.testing.assert_allclose(facets.heights, 0.2 * x + 0.05 * y, atol=1e-12)
    pts = meshio.read(write_vtu(tmp_path / "m.vtu", mesh, p.site, heights=facets.heights)).points
    np.testing.assert_allclose(pts[:, 2], 800.0 + 0.2 * x + 0.05 * y, atol=1e-9)
    np.testing.assert_allclose(pts[:, :2], p.site.to_map(mesh.p.T), atol=1e-9)


def test_heights_above_an_inclined_site_frame_go_along_its_normal():
    """to_map_3d with heights: the point b above the slope point along the plane's upward normal
    n = (sin(theta) d, cos(theta)), so (P - P0) . n = b and P - P0 is parallel to n."""
    from onset.model.site import SiteFrame, map_points

    frame = SiteFrame(150.0, (1000.0, 2000.0), 300.0, None, 28.0)
    xs = np.array([[0.0, 0.0], [12.0, -3.0], [40.0, 7.5]])
    b = np.array([0.0, 2.0, -1.5])
    P0, P = map_points(xs, frame), map_points(xs, frame, b)
    t = math.radians(28.0)
    n = np.concatenate([math.sin(t) * frame.downslope, [math.cos(t)]])
    np.testing.assert_allclose((P - P0) @ n, b, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(P - P0, axis=1), np.abs(b), atol=1e-12)


def test_a_zero_bed_is_the_plane_problem():
    """[bed] expression = "0" over a 20-degree plane gives the plane's layer integrals (the bed's
    path with J = 1, g_n = g cos theta) to round-off; without [bed] the problem has no bed."""
    from onset.fem.discretise import discretise

    sheet = {k: v for k, v in problem_data().items() if k not in ("site", "bed")}
    sheet["slope"] = {"angle": 20.0}
    sheet["thickness"] = {"kind": "expression", "expression": "1 + 0.01 * x - 0.02 * y"}
    plane = discretise(parse_problem(sheet))
    bed = discretise(parse_problem({**sheet, "bed": {"expression": "0"}}))
    assert plane.problem.bed is None and plane.layer.bed is None and bed.layer.bed is not None
    for name in ("K", "P", "G", "F", "Ke", "Pe", "h_mean", "area"):
        a, b = getattr(plane.layer, name), getattr(bed.layer, name)
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * float(np.abs(a).max()), err_msg=name)


def test_without_an_azimuth_x1_follows_the_dem_fall_line(tmp_path, dem):
    data = problem_data()
    del data["site"]["azimuth"]
    data["domain"]["length"] = 60.0  # down the fall line (118.7 deg) the DEM is 80 m long from the origin
    p = parse_problem(data, source=str(dem.parent))
    fall = math.degrees(math.atan2(-GRAD[0], -GRAD[1])) % 360.0
    assert p.site.azimuth_degrees == pytest.approx(fall, abs=1e-6)
    facets = _mesh_and_facets(p)[1]
    np.testing.assert_allclose(facets.grad_b[:, 0], -math.hypot(*GRAD), atol=1e-9)  # straight down x1
    np.testing.assert_allclose(facets.grad_b[:, 1], 0.0, atol=1e-9)
    E, N = centres()
    write_tif(tmp_path / "flat.tif", np.full_like(E, 500.0))
    msg = _error({**data, "bed": {"file": "flat.tif"}}, tmp_path)
    assert msg.startswith("site.azimuth") and "flat" in msg, msg
