"""Make the shipped survey of the site example (examples/site_study.py), deterministically.

    python examples/data/make_site_survey.py         # rewrites the three files below

- ``site_deposit.asc``: the thickness of an irregular deposit (m, normal to the slope), an ESRI
  ASCII grid (north-up, 2.5 m cells, map coordinates of UTM zone 32N, no CRS in the file);
  cells never surveyed (the grid's north-west and south-east corners) are nodata.
- ``site_bed.tif``: a DEM of the bed (m), a GeoTIFF with its CRS (EPSG:32632), 5 m cells: the
  plane of a 28-degree slope falling towards azimuth 150 degrees (SSE), with a small
  deterministic roughness (+-5 cm), so that the fitted plane has a misfit to report.
- ``site_points.csv``: the same deposit sampled at scattered points (x, y, h), for
  ``kind = "points"``.
- ``../site_study.toml``: the problem, its domain outline and wall in map coordinates (the
  slope-frame outline ``OUTLINE`` and wall ``WALL`` below, taken to the map and rounded to 1 cm).
- ``site.gpkg`` and ``../site_study_gis.toml``: the same outline and wall as the layers "domain"
  (polygon) and "walls" (line) of a GeoPackage in EPSG:32632, and the problem file that reads them
  (``file = "data/site.gpkg"``, ``layer = ...``): the workflow of a GIS user.

The deposit, in the slope frame of the site (x1 downslope from the origin, x2 across, m): a sum
of three smooth bumps over 10 < x1 < 62, 6 < x2 < 34, up to about 2.5 m thick, 0 elsewhere.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ORIGIN = (612_400.0, 5_112_300.0)  # E, N (m): the slope point (0, 0), upslope corner of the domain
ELEVATION = 1450.0  # m, bed elevation at the origin
AZIMUTH = 150.0  # degrees clockwise from north: downslope direction
ANGLE = 28.0  # degrees
CRS = "EPSG:32632"
OUTLINE = ((0.0, 0.0), (70.0, -2.0), (112.0, 4.0), (116.0, 22.0), (108.0, 42.0), (60.0, 44.0), (0.0, 40.0))
WALL = ((86.0, 4.0), (86.0, 38.0))
BUMPS = ((26.0, 14.0, 9.0, 6.0, 1.6), (44.0, 22.0, 11.0, 6.5, 2.0), (54.0, 12.0, 6.0, 4.5, 0.9))


def deposit(x1, x2):
    """Thickness (m) at slope points: bumps height * (1 - r^2)^2 on ellipses of semi-axes (a, b)."""
    h = np.zeros(np.broadcast(x1, x2).shape)
    for c1, c2, a, b, height in BUMPS:
        r2 = ((x1 - c1) / a) ** 2 + ((x2 - c2) / b) ** 2
        h = h + height * np.clip(1 - r2, 0, None) ** 2
    return h


def frame():
    import sys

    sys.path.insert(0, str(HERE.parents[1]))
    from onset.model.site import SiteFrame

    return SiteFrame(AZIMUTH, ORIGIN, ELEVATION, CRS, ANGLE)


def write_deposit(path: Path, cell: float = 2.5) -> None:
    fr = frame()
    corners = fr.to_map(np.array([[8.0, 4.0], [64.0, 4.0], [64.0, 36.0], [8.0, 36.0]]))
    west, south = np.floor(corners.min(axis=0) / cell) * cell
    east, north = np.ceil(corners.max(axis=0) / cell) * cell
    nx, ny = int(round((east - west) / cell)), int(round((north - south) / cell))
    E, N = np.meshgrid(west + cell * (np.arange(nx) + 0.5), north - cell * (np.arange(ny) + 0.5))
    s = fr.to_slope(np.stack([E, N], axis=-1))
    h = deposit(s[..., 0], s[..., 1])
    i, j = np.indices(h.shape)
    nodata = (i + j < 4) | ((ny - 1 - i) + (nx - 1 - j) < 4)  # two unsurveyed corners
    rows = [
        " ".join("-9999" if nd else f"{v:.2f}".rstrip("0").rstrip(".") for v, nd in zip(r, m))
        for r, m in zip(h, nodata)
    ]
    header = (
        f"ncols {nx}\nnrows {ny}\nxllcorner {west:.1f}\nyllcorner {south:.1f}\ncellsize {cell}\nNODATA_value -9999\n"
    )
    path.write_text(header + "\n".join(rows) + "\n")


def write_bed(path: Path, cell: float = 5.0) -> None:
    import rasterio
    from affine import Affine

    fr = frame()
    corners = fr.to_map(np.array([[-5.0, -5.0], [125.0, -5.0], [125.0, 55.0], [-5.0, 55.0]]))
    west, south = np.floor(corners.min(axis=0) / cell) * cell
    east, north = np.ceil(corners.max(axis=0) / cell) * cell
    nx, ny = int(round((east - west) / cell)), int(round((north - south) / cell))
    E, N = np.meshgrid(west + cell * (np.arange(nx) + 0.5), north - cell * (np.arange(ny) + 0.5))
    d = (E - ORIGIN[0]) * fr.downslope[0] + (N - ORIGIN[1]) * fr.downslope[1]  # horizontal distance downslope
    rough = 0.05 * np.sin(0.7 * E + 0.3) * np.cos(0.45 * N - 0.2)
    z = ELEVATION - d * math.tan(math.radians(ANGLE)) + rough
    profile = dict(driver="GTiff", width=nx, height=ny, count=1, dtype="float32", crs=CRS, nodata=-9999.0)
    profile.update(transform=Affine(cell, 0.0, west, 0.0, -cell, north), compress="deflate", predictor=3)
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(z.astype("float32"), 1)


def write_points(path: Path, n_deposit: int = 150, n_ground: int = 40) -> None:
    """A survey as a surveyor takes it: points on the deposit (h > 0), fewer on the bare ground
    around it, and the corners of the surveyed rectangle (so that its hull covers the deposit)."""
    fr = frame()
    rng = np.random.default_rng(14)
    lo, hi = np.array([6.0, 2.0]), np.array([66.0, 38.0])
    cand = rng.uniform(lo, hi, (20 * n_deposit, 2))
    wet = deposit(cand[:, 0], cand[:, 1]) > 0
    s = np.concatenate([lo + (hi - lo) * np.array([[0, 0], [1, 0], [1, 1], [0, 1]]), cand[wet][:n_deposit]])
    s = np.concatenate([s, cand[~wet][:n_ground]])
    e_n = fr.to_map(s)
    h = deposit(s[:, 0], s[:, 1])
    lines = ["easting,northing,h"] + [f"{e:.2f},{nn:.2f},{v:.2f}" for (e, nn), v in zip(e_n, h)]
    path.write_text("\n".join(lines) + "\n")


TOML = """# The site study of examples/site_study.py (written by examples/data/make_site_survey.py):
# an irregular deposit surveyed on a grid, on a slope whose angle comes from a DEM of the bed,
# a Bingham mud, a wall below it. Coordinates are map coordinates (UTM 32N, m).
#   onset report examples/site_study.toml --method bracket --refine adaptive
#   onset simulate examples/site_study.toml
[site]
# azimuth: the fall line of the DEM (about 150 deg, SSE); give it to check it against the DEM
origin = [{o[0]:.2f}, {o[1]:.2f}]   # the slope point x = (0, 0): upslope corner of the domain
# crs comes from the DEM (EPSG:32632)

[slope]
dem = "data/site_bed.tif"       # the angle: plane fitted to the bed over the domain
dem_tolerance = 0.2             # m: the largest vertical misfit accepted

[material]
law = "bingham"
density = 1700.0                # kg/m3
yield_stress = 1500.0           # kappa0 (Pa)
viscosity = 50.0                # eta (Pa s)

[base]
friction = 0.45                 # mu_f (the sliding limit mu_f / tan(28 deg) = 0.85)

[domain]
shape = "polygon"
mesh_size = 2.0                 # m, in the slope plane
vertices = [{vertices}]

[thickness]
kind = "raster"
file = "data/site_deposit.asc"  # m, normal to the slope; bilinear between cell centres
outside = "zero"                # beyond the grid and on its nodata cells: no deposit
# or kind = "points" with file = "data/site_points.csv": scattered (easting, northing, h), linear

[[walls]]
segment = [{wall}]

[dynamics]
t_end = 6.0                     # s: a short flow
output_interval = 2.0           # s
dry_threshold = 1e-3            # m

[dynamics.velocity]           # the velocity step: solver = "alg2" (the default), its accuracy
tolerance = 1e-4
"""


def _map_points(points) -> list[tuple[float, float]]:
    """Slope points on the map, rounded to 1 cm (as written in the problem file)."""
    return [(round(float(e), 2), round(float(n), 2)) for e, n in frame().to_map(np.array(points))]


def write_toml(path: Path) -> None:
    def pairs(points):
        return ", ".join(f"[{e:.2f}, {n:.2f}]" for e, n in _map_points(points))

    path.write_text(TOML.format(o=ORIGIN, vertices=pairs(OUTLINE), wall=pairs(WALL)))


def write_gpkg(path: Path, toml_path: Path) -> None:
    """site.gpkg (layers "domain", "walls") and the problem file that reads them."""
    import pyogrio.raw
    import shapely

    if path.exists():
        path.unlink()
    for layer, geom in (
        ("domain", shapely.Polygon(_map_points(OUTLINE))),
        ("walls", shapely.LineString(_map_points(WALL))),
    ):
        wkb = shapely.to_wkb(np.array([geom], dtype=object))
        pyogrio.raw.write(
            str(path), wkb, [np.array(["site"])], ["name"], layer=layer, driver="GPKG",
            geometry_type=geom.geom_type, crs=CRS, append=path.exists(),
        )  # fmt: skip
    text = TOML.format(o=ORIGIN, vertices="", wall="")
    text = text.replace(
        "vertices = []\n",
        'file = "data/site.gpkg"         # the outline: layer "domain" of a GeoPackage\nlayer = "domain"\n',
    )
    text = text.replace(
        "[[walls]]\nsegment = []\n",
        '[[walls]]\nfile = "data/site.gpkg"         # the wall: layer "walls"\nlayer = "walls"\n',
    )
    text = text.replace(
        "# The site study of examples/site_study.py (written",
        "# The site study of examples/site_study.py, its outline and wall read from data/site.gpkg\n# (written",
    )
    text = text.replace("examples/site_study.toml", "examples/site_study_gis.toml")
    toml_path.write_text(text)


if __name__ == "__main__":
    write_toml(HERE.parent / "site_study.toml")
    write_gpkg(HERE / "site.gpkg", HERE.parent / "site_study_gis.toml")
    write_deposit(HERE / "site_deposit.asc")
    write_bed(HERE / "site_bed.tif")
    write_points(HERE / "site_points.csv")
    for f in ("site_deposit.asc", "site_bed.tif", "site_points.csv", "site.gpkg"):
        print(f"{f}: {(HERE / f).stat().st_size} bytes")
