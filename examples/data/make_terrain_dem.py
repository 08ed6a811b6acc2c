"""Make the shipped terrain of the run-out example (examples/terrain_fan.toml), deterministically.

    python examples/data/make_terrain_dem.py         # rewrites the files below

- ``terrain_dem.tif``: a DEM (m, vertical elevations), GeoTIFF in EPSG:32632 (UTM zone 32N),
  2 m pixels, 320 m x 180 m: a 35-degree release slope that flattens through a channel into a
  nearly horizontal run-out fan, with a small roughness (waves of 15 to 40 m, about 0.15 m).
- ``terrain_release.tif``: the release thickness (m, normal to the bed), GeoTIFF in EPSG:32632,
  2 m pixels over the release area: a cap up to 1.5 m thick on an ellipse of the release slope
  (semi-axes 20 m down the slope, 16 m across), h = 1.5 min(1, (1 - r^2) / RIM) for r < 1 (r the
  ellipse's normalised radius; RIM = 1: a paraboloid), 0 outside.
- ``terrain.gpkg``: in EPSG:32632, the layers "domain" (the outline of the problem: release slope,
  channel and fan) and "barrier" (a line across the fan: the wall of the problem).

The terrain is built in a horizontal frame of the site (s along the azimuth AZIMUTH from ORIGIN,
n across it, m; the frame of ``[site]`` with a DEM: ``onset.model.SiteFrame`` with angle 0):

    z(s, n) = Z0 - P(s) - channel(s) exp(-(n / 16)^2) + fan(s) (1 - (n / 60)^2) + roughness(E, N),
    P'(s) = tan(alpha(s)),   alpha = 35 deg for s < 70 m, 3 deg for s > 170 m, a cosine blend between,

so the thalweg (n = 0) falls 35 degrees, bends over 100 m into the fan, and the fan is a low cone
(convex across, the flow spreads); the channel is a trough up to 3 m deep along the bend; the
thalweg falls all the way (no hollow where the channel opens onto the fan; 0.1 deg at s = 196 m).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CRS = "EPSG:32632"
WEST, NORTH, CELL = 611_000.0, 5_110_000.0, 2.0  # the DEM's north-west corner and pixel (m)
NX, NY = 160, 90  # 320 m x 180 m
ORIGIN = (611_012.0, 5_109_935.0)  # E, N (m): s = n = 0, the top of the domain on the thalweg
AZIMUTH = 100.0  # deg clockwise from north: the thalweg's direction (ESE)
Z0 = 1650.0  # m, the elevation at the origin
S1, S2 = 70.0, 170.0  # m: the bend from the release slope to the fan
TAN_RELEASE, TAN_FAN = math.tan(math.radians(35.0)), math.tan(math.radians(3.0))
OUTLINE = (  # the domain (s, n), m
    (0.0, -30.0), (70.0, -28.0), (150.0, -25.0), (190.0, -40.0), (240.0, -52.0), (290.0, -55.0),
    (290.0, 55.0), (240.0, 52.0), (190.0, 40.0), (150.0, 25.0), (70.0, 28.0), (0.0, 30.0),
)  # fmt: skip
RELEASE = ((35.0, 0.0), 20.0, 16.0, 1.5, 1.0)  # centre (s, n), semi-axes (m), thickness (m), rim (of r^2)
BARRIER = ((180.0, -24.0), (180.0, 24.0))  # a line across the fan (s, n), where the channel opens onto it


def drop(s):
    """P(s) = the integral of tan(alpha) from 0 to s (m): the thalweg's fall."""
    s = np.asarray(s, dtype=float)
    length = S2 - S1
    u = np.clip(s, S1, S2) - S1
    blend = 0.5 * u + 0.5 * length / math.pi * np.sin(math.pi * u / length)  # the integral of the cosine step
    rel = TAN_RELEASE * np.minimum(s, S1) + (TAN_RELEASE - TAN_FAN) * blend + TAN_FAN * (np.clip(s, S1, S2) - S1)
    return rel + TAN_FAN * np.maximum(s - S2, 0.0)


def bump(s, a, b, ramp_in=30.0, ramp_out=30.0):
    """A smooth hump of 1 on [a, b] (0 outside; sin^2 ramps ``ramp_in`` before a and ``ramp_out`` after b, m)."""
    up = np.clip((s - a + ramp_in) / ramp_in, 0.0, 1.0)
    down = np.clip((b + ramp_out - s) / ramp_out, 0.0, 1.0)
    return np.sin(0.5 * math.pi * up) ** 2 * np.sin(0.5 * math.pi * down) ** 2


def roughness(E, N):
    """A deterministic roughness (m): eight waves of 15 to 40 m, 5 cm each (slopes of about 1 deg)."""
    rng = np.random.default_rng(22)
    z = np.zeros(np.shape(E))
    for _ in range(8):
        k = 2 * math.pi / rng.uniform(15.0, 40.0)
        t = rng.uniform(0.0, 2 * math.pi)
        z += 0.05 * np.sin(k * (E * math.cos(t) + N * math.sin(t)) + rng.uniform(0.0, 2 * math.pi))
    return z


def elevation(s, n, E, N):
    """z (m) at the points (s, n) of the site frame (their map coordinates E, N for the roughness)."""
    channel = 3.0 * bump(s, 70.0, 130.0, 40.0, 110.0)  # its exit gentler than the thalweg's fall
    fan = 1.2 * np.clip((s - S2) / 80.0, 0.0, 1.0) ** 2
    return Z0 - drop(s) - channel * np.exp(-((n / 16.0) ** 2)) + fan * (1 - (n / 60.0) ** 2) + roughness(E, N)


def frame():
    import sys

    sys.path.insert(0, str(HERE.parents[1]))
    from onset.model.site import SiteFrame

    return SiteFrame(AZIMUTH, ORIGIN, 0.0, CRS, 0.0)


def to_map(points) -> list[tuple[float, float]]:
    """Site points (s, n) on the map, rounded to 1 cm."""
    return [(round(float(e), 2), round(float(n), 2)) for e, n in frame().to_map(np.array(points, dtype=float))]


def write_dem(path: Path) -> None:
    import rasterio
    from affine import Affine

    E, N = np.meshgrid(WEST + CELL * (np.arange(NX) + 0.5), NORTH - CELL * (np.arange(NY) + 0.5))
    sn = frame().to_slope(np.stack([E, N], axis=-1))
    z = elevation(sn[..., 0], sn[..., 1], E, N)
    profile = dict(driver="GTiff", width=NX, height=NY, count=1, dtype="float32", crs=CRS, nodata=-9999.0)
    profile.update(transform=Affine(CELL, 0.0, WEST, 0.0, -CELL, NORTH), compress="deflate", predictor=3)
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(z.astype("float32"), 1)
        ds.units = ("m",)
        ds.set_band_description(1, "elevation")


def release(s, n):
    """The release thickness (m) at site points (s, n) (module docstring)."""
    (cs, cn), a, b, height, rim = RELEASE
    r2 = ((s - cs) / a) ** 2 + ((n - cn) / b) ** 2
    return height * np.clip((1.0 - r2) / rim, 0.0, 1.0)


def write_release(path: Path) -> None:
    import rasterio
    from affine import Affine

    (cs, cn), a, b, _, _ = RELEASE
    corners = frame().to_map(np.array([[cs - a, cn - b], [cs + a, cn - b], [cs + a, cn + b], [cs - a, cn + b]]))
    west, south = np.floor(corners.min(axis=0) / CELL) * CELL - 2 * CELL  # a dry margin of two pixels
    east, north = np.ceil(corners.max(axis=0) / CELL) * CELL + 2 * CELL
    nx, ny = int(round((east - west) / CELL)), int(round((north - south) / CELL))
    E, N = np.meshgrid(west + CELL * (np.arange(nx) + 0.5), north - CELL * (np.arange(ny) + 0.5))
    sn = frame().to_slope(np.stack([E, N], axis=-1))
    h = release(sn[..., 0], sn[..., 1])
    profile = dict(driver="GTiff", width=nx, height=ny, count=1, dtype="float32", crs=CRS, nodata=-9999.0)
    profile.update(transform=Affine(CELL, 0.0, west, 0.0, -CELL, north), compress="deflate", predictor=3)
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(h.astype("float32"), 1)
        ds.units = ("m",)
        ds.set_band_description(1, "release thickness, normal to the bed")


def write_gpkg(path: Path) -> None:
    import pyogrio.raw
    import shapely

    if path.exists():
        path.unlink()
    layers = (
        ("domain", shapely.Polygon(to_map(OUTLINE)), {"name": np.array(["terrain fan"])}),
        ("barrier", shapely.LineString(to_map(BARRIER)), {"name": np.array(["barrier"])}),
    )
    for layer, geom, fields in layers:
        wkb = shapely.to_wkb(np.array([geom], dtype=object))
        pyogrio.raw.write(
            str(path), wkb, list(fields.values()), list(fields), layer=layer, driver="GPKG",
            geometry_type=geom.geom_type, crs=CRS, append=path.exists(),
        )  # fmt: skip


if __name__ == "__main__":
    write_dem(HERE / "terrain_dem.tif")
    write_release(HERE / "terrain_release.tif")
    write_gpkg(HERE / "terrain.gpkg")
    for f in ("terrain_dem.tif", "terrain_release.tif", "terrain.gpkg"):
        print(f"{f}: {(HERE / f).stat().st_size} bytes")
