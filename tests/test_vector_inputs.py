"""Vector inputs (GeoPackage, shapefile, GeoJSON): the domain, walls, inflow edges and release
areas read from a file give the problem that the same geometry typed in the TOML gives, the
files' CRS is checked against the site's, and a local survey is placed on the map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onset import ProblemError, load_problem
from onset.model.site import SiteFrame

FRAME = SiteFrame(azimuth_degrees=150.0, origin=(612400.0, 5112300.0), angle_degrees=30.0, crs="EPSG:32632")
OUTLINE = [(0, 0), (24, 0), (24, 4), (16, 10), (24, 16), (24, 20), (0, 20)]  # slope frame (m)
HOLE = [(4, 8), (8, 8), (8, 12), (4, 12)]
WALL = [(6, 14), (12, 16), (14, 19)]  # a polyline wall of two pieces


def _map(points):
    return [tuple(map(float, p)) for p in FRAME.to_map(np.array(points, dtype=float))]


def write_layer(path, layer, geoms, fields=None, crs="EPSG:32632", driver=None):
    import pyogrio.raw
    import shapely

    fields = fields or {}
    names = list(fields)
    data = [np.asarray(fields[n]) for n in names]
    kind = geoms[0].geom_type
    pyogrio.raw.write(
        str(path), shapely.to_wkb(np.array(geoms, dtype=object)), data, names, layer=layer,
        geometry_type=kind, crs=crs, driver=driver,
    )  # fmt: skip


def _site_file(tmp_path):
    from shapely.geometry import LineString, Polygon

    gpkg = tmp_path / "site.gpkg"
    write_layer(gpkg, "domain", [Polygon(_map(OUTLINE), holes=[_map(HOLE)])])
    write_layer(gpkg, "walls", [LineString(_map(WALL))], {"height": np.array([1.5])})
    return gpkg


TOML = """
[site]
azimuth = 150.0
origin = [612400.0, 5112300.0]
{crs}
[slope]
angle = 30.0
[material]
law = "bingham"
density = 1800.0
yield_stress = 2000.0
[base]
friction = 0.4
[domain]
shape = "polygon"
mesh_size = 2.0
{domain}
[thickness]
kind = "uniform"
value = 1.0
{walls}
"""


def _typed(tmp_path):
    ring = ", ".join(f"[{e!r}, {n!r}]" for e, n in _map(OUTLINE))
    hole = ", ".join(f"[{e!r}, {n!r}]" for e, n in _map(HOLE))
    w = _map(WALL)
    walls = "".join(f"[[walls]]\nsegment = [[{a[0]!r}, {a[1]!r}], [{b[0]!r}, {b[1]!r}]]\n" for a, b in zip(w, w[1:]))
    p = tmp_path / "typed.toml"
    p.write_text(TOML.format(crs='crs = "EPSG:32632"', domain=f"vertices = [{ring}]\nholes = [[{hole}]]", walls=walls))
    return p


def _from_file(tmp_path, crs='crs = "EPSG:32632"'):
    _site_file(tmp_path)
    domain = 'file = "site.gpkg"\nlayer = "domain"'
    walls = '[[walls]]\nfile = "site.gpkg"\nlayer = "walls"\nheight_field = "height"\n'
    p = tmp_path / "file.toml"
    p.write_text(TOML.format(crs=crs, domain=domain, walls=walls))
    return p


def test_a_geopackage_domain_and_walls_give_the_typed_problem_and_factor(tmp_path):
    from onset import safety_factor

    typed, filed = load_problem(_typed(tmp_path)), load_problem(_from_file(tmp_path))
    assert np.allclose(filed.domain.vertices, typed.domain.vertices, atol=1e-6)
    assert np.allclose(filed.domain.holes, typed.domain.holes, atol=1e-6)
    assert np.allclose(filed.domain.vertices, OUTLINE, atol=1e-6)  # back in the slope frame
    assert len(filed.walls) == 2 and all(w.height == 1.5 for w in filed.walls)
    for a, b in zip(filed.walls, typed.walls):
        assert np.allclose([a.start, a.end], [b.start, b.end], atol=1e-9)
    f_typed = safety_factor(typed, "p1").safety_factor
    f_file = safety_factor(filed, "p1").safety_factor
    assert f_file == pytest.approx(f_typed, rel=1e-9)
    assert 0.05 < f_file < 20


def test_the_site_takes_the_crs_of_the_vector_file(tmp_path):
    pb = load_problem(_from_file(tmp_path, crs=""))
    assert pb.site.crs == "EPSG:32632"


@pytest.mark.parametrize("driver, suffix", [("GeoJSON", ".geojson"), ("ESRI Shapefile", ".shp")])
def test_geojson_and_shapefile_walls(tmp_path, driver, suffix):
    from shapely.geometry import LineString

    _site_file(tmp_path)
    path = tmp_path / f"walls{suffix}"
    write_layer(path, "walls", [LineString(_map(WALL))], {"height": np.array([2.0])}, driver=driver)
    text = _from_file(tmp_path).read_text().replace('file = "site.gpkg"\nlayer = "walls"', f'file = "{path.name}"')
    (tmp_path / "g.toml").write_text(text)
    pb = load_problem(tmp_path / "g.toml")
    assert len(pb.walls) == 2 and pb.walls[0].height == 2.0
    assert np.allclose(pb.walls[0].start, WALL[0], atol=1e-6)


def test_a_vector_file_in_another_crs_is_refused_naming_the_key(tmp_path, capsys):
    from shapely.geometry import LineString

    from onset.cli import main

    p = _from_file(tmp_path)
    write_layer(tmp_path / "other.gpkg", "walls", [LineString(_map(WALL))], {"height": np.array([1.0])}, "EPSG:32633")
    p.write_text(p.read_text().replace('file = "site.gpkg"\nlayer = "walls"', 'file = "other.gpkg"'))
    with pytest.raises(ProblemError, match=r"^walls\[0\]\.file: .*other\.gpkg is in EPSG:32633, the site in EPSG"):
        load_problem(p)
    # the command line: exit 2, one line naming the key, nothing written
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["report", str(p), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert not out.exists() and len(lines) == 1 and "walls[0].file" in lines[0]


def test_a_georeferenced_file_without_a_site_and_a_bad_layer_are_refused(tmp_path):
    p = _from_file(tmp_path)
    text = p.read_text()
    no_site = text.split("[slope]")[1]
    (tmp_path / "n.toml").write_text("[slope]" + no_site)
    with pytest.raises(ProblemError, match=r"^domain\.file: .*is georeferenced \(EPSG:32632\): add a \[site\]"):
        load_problem(tmp_path / "n.toml")
    (tmp_path / "l.toml").write_text(text.replace('layer = "domain"', 'layer = "nope"'))
    with pytest.raises(ProblemError, match=r"^domain\.file: .*has no layer 'nope' \(layers: domain, walls\)"):
        load_problem(tmp_path / "l.toml")
    (tmp_path / "k.toml").write_text(text.replace('layer = "domain"', 'layer = "walls"'))
    with pytest.raises(ProblemError, match=r"^domain\.file: .*feature 0 is a LineString, expected Polygon"):
        load_problem(tmp_path / "k.toml")


def test_inflow_edges_from_a_file(tmp_path):
    from shapely.geometry import LineString

    p = _from_file(tmp_path)
    write_layer(tmp_path / "inflow.gpkg", "inflow", [LineString(_map([(0, 2), (0, 6)]))])
    text = p.read_text() + '[[inflow]]\nfile = "inflow.gpkg"\ndischarge = 0.5\n'
    p.write_text(text)
    pb = load_problem(p)
    assert len(pb.inflow) == 1 and pb.inflow[0].discharge == (0.5,)
    assert np.allclose(pb.inflow[0].segment, [(0, 2), (0, 6)], atol=1e-6)


def _release_problem(tmp_path, extra):
    from shapely.geometry import Polygon

    write_layer(
        tmp_path / "release.gpkg", "release",
        [Polygon(_map([(2, 2), (10, 2), (10, 6), (2, 6)])), Polygon(_map([(12, 12), (16, 12), (16, 18), (12, 18)]))],
        {"thickness": np.array([1.0, 2.5])},
    )  # fmt: skip
    ring = ", ".join(f"[{e!r}, {n!r}]" for e, n in _map(OUTLINE))
    text = TOML.format(crs="", domain=f"vertices = [{ring}]", walls="")
    text = text.replace('kind = "uniform"\nvalue = 1.0', 'kind = "release"\nfile = "release.gpkg"\n' + extra)
    (tmp_path / "r.toml").write_text(text)
    return load_problem(tmp_path / "r.toml")


def test_release_areas_with_a_thickness_each(tmp_path):
    from onset.model.thickness import thickness_from_spec

    pb = _release_problem(tmp_path, "")
    assert pb.site.crs == "EPSG:32632"
    h = thickness_from_spec(pb.thickness, 2, resolve=pb.resolve)
    pts = np.array([[5.0, 4.0], [14.0, 15.0], [11.0, 8.0], [20.0, 2.0]])
    assert np.allclose(h(pts), [1.0, 2.5, 0.0, 0.0])
    # proved ranges on cells: inside one area, across an edge, outside
    verts = np.array([[[3, 3], [4, 3], [3, 4]], [[9, 3], [11, 3], [9, 5]], [[19, 1], [20, 1], [19, 2]]], dtype=float)
    lo, hi = h.cell_range(verts)
    assert np.allclose(lo, [1.0, 0.0, 0.0]) and np.allclose(hi, [1.0, 1.0, 0.0])
    # and on edges (the static bound's facets): inside, across into the second area, outside
    ends = np.array([[[3, 3], [4, 4]], [[11, 13], [14, 15]], [[19, 1], [20, 2]]], dtype=float)
    lo, hi = h.cell_range(ends)
    assert np.allclose(lo, [1.0, 0.0, 0.0]) and np.allclose(hi, [1.0, 2.5, 0.0])
    # the volume the mesh carries: 32 m2 x 1 m + 24 m2 x 2.5 m
    from onset.fem import discretise

    disc = discretise(pb)
    assert float(disc.layer.h_mean @ disc.layer.area) == pytest.approx(32.0 + 60.0, rel=0.1)


def test_release_areas_clip_a_thickness_raster(tmp_path):
    import rasterio
    from affine import Affine

    # a raster h = 0.1 E' (E' = E - west) over the site, in the site's CRS
    west, north, cell = 612380.0, 5112320.0, 0.5
    n = 120
    E = west + cell * (np.arange(n) + 0.5)
    z = np.tile(0.01 * (E - west), (n, 1))
    with rasterio.open(
        tmp_path / "h.tif", "w", driver="GTiff", width=n, height=n, count=1, dtype="float64", crs="EPSG:32632",
        transform=Affine(cell, 0.0, west, 0.0, -cell, north),
    ) as ds:  # fmt: skip
        ds.write(z, 1)
    pb = _release_problem(tmp_path, 'raster = "h.tif"')
    from onset.model.thickness import thickness_from_spec

    h = thickness_from_spec(pb.thickness, 2, resolve=pb.resolve)
    pts = np.array([[5.0, 4.0], [11.0, 8.0]])
    e = FRAME.to_map(pts)[0, 0]
    assert np.allclose(h(pts), [0.01 * (e - west), 0.0], atol=1e-9)


def test_a_local_survey_in_slope_coordinates_or_placed_by_a_transform(tmp_path):
    """The same deposit written in slope coordinates, in a local grid rotated and shifted by a
    world-file-like transform, and on the map: one thickness."""
    from onset.model.thickness import thickness_from_spec

    def asc(path, west, south, cell, values):
        ny, nx = values.shape
        head = f"ncols {nx}\nnrows {ny}\nxllcorner {west}\nyllcorner {south}\ncellsize {cell}\nNODATA_value -9999\n"
        path.write_text(head + "\n".join(" ".join(f"{v:.6f}" for v in row) for row in values))

    cell, n = 0.5, 60
    xs = cell * (np.arange(n) + 0.5) - 2.0
    X, Y = np.meshgrid(xs, xs[::-1])
    asc(tmp_path / "slope.asc", -2.0, -2.0, cell, 0.5 + 0.02 * X + 0.01 * Y)
    ring = ", ".join(f"[{e!r}, {n_!r}]" for e, n_ in _map([(0, 0), (20, 0), (20, 20), (0, 20)]))
    base = TOML.format(crs="", domain=f"vertices = [{ring}]", walls="")
    text = base.replace('kind = "uniform"\nvalue = 1.0', 'kind = "raster"\nfile = "slope.asc"\ncoordinates = "slope"')
    (tmp_path / "s.toml").write_text(text)
    pb = load_problem(tmp_path / "s.toml")
    h = thickness_from_spec(pb.thickness, 2, resolve=pb.resolve)
    pts = np.array([[3.0, 4.0], [17.0, 11.0]])
    assert np.allclose(h(pts), 0.5 + 0.02 * pts[:, 0] + 0.01 * pts[:, 1], atol=1e-9)  # bilinear: exact for it
    # a local grid (u, v) with (E, N) = A (u, v) + (c, f): a rotation by 20 deg and a shift
    a = math.radians(20.0)
    A = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    c, f = (float(v) for v in FRAME.to_map(np.array([10.0, 10.0])))
    m = 2 * n
    us = cell * (np.arange(m) + 0.5) - 30.0
    U, V = np.meshgrid(us, us[::-1])
    asc(tmp_path / "local.asc", -30.0, -30.0, cell, 0.3 + 0.01 * U - 0.02 * V + 1.0)
    tr = ", ".join(repr(float(v)) for v in (A[0, 0], A[0, 1], c, A[1, 0], A[1, 1], f))
    tr = f"[{tr}]"
    text = base.replace('kind = "uniform"\nvalue = 1.0', f'kind = "raster"\nfile = "local.asc"\ntransform = {tr}')
    (tmp_path / "t.toml").write_text(text)
    pb = load_problem(tmp_path / "t.toml")
    h = thickness_from_spec(pb.thickness, 2, resolve=pb.resolve)
    uv = (FRAME.to_map(pts) - [c, f]) @ np.linalg.inv(A).T
    assert np.allclose(h(pts), 1.3 + 0.01 * uv[:, 0] - 0.02 * uv[:, 1], atol=1e-9)
    with pytest.raises(ProblemError, match="^thickness.coordinates: a local survey is placed on the map by a"):
        (tmp_path / "x.toml").write_text(text.split("[slope]")[1].join(["[slope]", ""]))
        load_problem(tmp_path / "x.toml")


def test_a_wall_lower_than_the_layer_is_refused_by_the_report(tmp_path, capsys):
    """The file's wall is 1.5 m high; the layer is 1 m thick: accepted by the report. At 0.5 m it is
    refused (the factor would hold material above the crest); the flow takes the height (its
    walls' crests are the file's)."""
    from onset.cli.report import check_wall_heights
    from onset.model import ProblemError as PE

    pb = load_problem(_from_file(tmp_path))
    check_wall_heights(pb)  # 1.5 m > 1 m: fine
    import dataclasses

    low = dataclasses.replace(pb, walls=tuple(dataclasses.replace(w, height=0.5) for w in pb.walls))
    with pytest.raises(PE, match=r"^walls\[0\] site\.gpkg feature 0 segment 0\.height: the layer is 1 m thick"):
        check_wall_heights(low)
    from dynamics.simulate import setup_flow

    crests = setup_flow(pb).crests
    assert crests is not None and crests.height.tolist() == [1.5, 1.5]
    assert set(np.unique(crests.facet_crest)) == {0.0, 1.5}


def test_the_shipped_gis_site_example_is_the_site_example():
    """examples/site_study_gis.toml reads its outline and wall from data/site.gpkg: the same
    problem as examples/site_study.toml, to the 1 cm the files are written to."""
    from pathlib import Path

    ex = Path(__file__).resolve().parents[1] / "examples"
    typed, gis = load_problem(ex / "site_study.toml"), load_problem(ex / "site_study_gis.toml")
    assert np.allclose(gis.domain.vertices, typed.domain.vertices, atol=1e-9)
    assert len(gis.walls) == 1 and np.allclose(
        [gis.walls[0].start, gis.walls[0].end], [typed.walls[0].start, typed.walls[0].end], atol=1e-9
    )
    assert gis.site == typed.site and gis.site.crs == "EPSG:32632"


def test_a_directory_or_a_missing_file_is_refused_naming_the_key(tmp_path):
    p = _from_file(tmp_path)
    (tmp_path / "dir.gpkg").mkdir()
    for name, msg in (("dir.gpkg", "is not a regular file"), ("none.gpkg", "does not exist")):
        (tmp_path / "m.toml").write_text(
            p.read_text().replace('file = "site.gpkg"\nlayer = "domain"', f'file = "{name}"')
        )
        with pytest.raises(ProblemError, match=f"^domain\\.file: .*{name} {msg}"):
            load_problem(tmp_path / "m.toml")


def test_a_problem_in_slope_coordinates_placed_on_the_map_by_the_site(tmp_path):
    """site.coordinates = 'slope': outline, hole, walls and a local survey grid in slope coordinates,
    placed on the map by site.origin and site.azimuth; the same problem as the one typed on the map."""
    from onset.model.thickness import thickness_from_spec

    cell, n = 0.5, 60
    xs = cell * (np.arange(n) + 0.5) - 2.0
    X, Y = np.meshgrid(xs, xs[::-1])
    head = "ncols 60\nnrows 60\nxllcorner -2.0\nyllcorner -2.0\ncellsize 0.5\nNODATA_value -9999\n"
    rows = "\n".join(" ".join(f"{v:.6f}" for v in r) for r in 0.5 + 0.02 * X + 0.01 * Y)
    (tmp_path / "local.asc").write_text(head + rows)

    def ring(pts):
        return ", ".join(f"[{float(a)!r}, {float(b)!r}]" for a, b in pts)

    square = [(0, 0), (20, 0), (20, 20), (0, 20)]
    walls = "[[walls]]\nsegment = [{}]\n"
    local = TOML.format(
        crs='coordinates = "slope"',
        domain=f"vertices = [{ring(square)}]\nholes = [[{ring(HOLE)}]]",
        walls=walls.format(ring(WALL[:2])),
    ).replace('kind = "uniform"\nvalue = 1.0', 'kind = "raster"\nfile = "local.asc"')
    (tmp_path / "local.toml").write_text(local)
    on_map = TOML.format(
        crs="",
        domain=f"vertices = [{ring(_map(square))}]\nholes = [[{ring(_map(HOLE))}]]",
        walls=walls.format(ring(_map(WALL[:2]))),
    ).replace('kind = "uniform"\nvalue = 1.0', 'kind = "raster"\nfile = "local.asc"\ncoordinates = "slope"')
    (tmp_path / "map.toml").write_text(on_map)
    a, b = load_problem(tmp_path / "local.toml"), load_problem(tmp_path / "map.toml")
    assert np.allclose(a.domain.vertices, square) and np.allclose(a.domain.vertices, b.domain.vertices, atol=1e-6)
    assert np.allclose(a.domain.holes, b.domain.holes, atol=1e-6)
    assert np.allclose([a.walls[0].start, a.walls[0].end], [b.walls[0].start, b.walls[0].end], atol=1e-6)
    assert a.site == b.site and a.thickness.coordinates == "slope"
    pts = np.array([[3.0, 4.0], [17.0, 11.0]])
    ha = thickness_from_spec(a.thickness, 2, resolve=a.resolve)(pts)
    assert np.allclose(ha, 0.5 + 0.02 * pts[:, 0] + 0.01 * pts[:, 1], atol=1e-9)
    # a georeferenced vector file says map coordinates: refused with site.coordinates = 'slope'
    _site_file(tmp_path)
    (tmp_path / "bad.toml").write_text(
        local.replace(f"vertices = [{ring(square)}]\nholes = [[{ring(HOLE)}]]", 'file = "site.gpkg"')
    )
    with pytest.raises(ProblemError, match=r"^domain\.file: .*is georeferenced \(EPSG:32632\), but site\.coordinates"):
        load_problem(tmp_path / "bad.toml")
