"""A bed from a DEM (``[bed] file``): vertical elevations on the site's map, read as the bed b.

With a DEM the reference plane is the horizontal (``slope.angle`` = 0): the mesh coordinates are
the site's horizontal frame (x1 along ``site.azimuth``, x2 across), so a mesh point (x1, x2) is
the map point (E, N) = (E0, N0) + x1 d + x2 c (``SiteFrame.to_map``) and

    b(x1, x2) = z(E, N)     (m: the DEM's elevation there, the bilinear interpolant of its cells)

The DEM is read with the survey reader (``onset.model.survey.read_grid``: any north-up GDAL
raster, GeoTIFF or ESRI ASCII; its pixel count checked from the header before the pixels are
read). Between cell centres the elevation is bilinear; in the outer half cell the last cell's
bilinear form is continued to the raster's edge (a plane stays a plane). Refused, in one line
naming ``bed.file``: a point of the mesh outside the raster or on nodata, a CRS other than the
site's, elevations in a unit other than metres (the band's unit type, or a compound CRS's
vertical axis), a raster without any data.
"""

from __future__ import annotations

import functools
import re

import numpy as np

from .errors import ProblemError
from .survey import GridData, bilinear, read_grid, same_crs

KEY = "bed.file"
METRE_NAMES = ("", "m", "metre", "metres", "meter", "meters")


def read_dem(name: str, resolve) -> GridData:
    """The DEM of ``bed.file`` (``name``, resolved by ``resolve``), its data and vertical unit checked."""
    path = resolve(name) if resolve else name
    grid = read_grid(path, KEY, ascii_float64=True)
    if not np.isfinite(grid.values).any():
        raise ProblemError(f"{KEY}: {name} has no data (every cell is nodata)")
    if grid.units.strip().lower() not in METRE_NAMES:
        raise ProblemError(f"{KEY}: {name} gives its elevations in {grid.units!r}, not metres (convert the DEM)")
    unit, factor = vertical_unit(grid.crs)
    if unit is not None and abs(factor - 1.0) > 1e-12:
        raise ProblemError(
            f"{KEY}: {name} gives its elevations in {unit!r} (its vertical CRS), not metres (convert the DEM)"
        )
    return grid


def dem_crs(name: str, resolve) -> str | None:
    """The horizontal CRS of the DEM (a compound CRS's horizontal part), or None."""
    return horizontal_crs(read_dem(name, resolve).crs)


def check_dem_crs(name: str, resolve, site_crs: str | None) -> None:
    """Refuse a DEM whose (horizontal) CRS is not the site's."""
    crs = dem_crs(name, resolve)
    if crs is not None and site_crs is not None and not same_crs(crs, site_crs):
        raise ProblemError(f"{KEY}: {name} is in {crs}, the site in {site_crs} (site.crs)")


def dem_heights(name: str, x, y, resolve, site) -> np.ndarray:
    """b (m) at mesh points (x, y) (m, the site's horizontal frame): the DEM's elevation at
    ``site.to_map((x, y))``; a point outside the raster or on nodata is a ProblemError naming it."""
    if site is None:
        raise ProblemError(f"{KEY}: needs a [site] (a DEM is in map coordinates)")
    grid = read_dem(name, resolve)
    check_dem_crs(name, resolve, site.crs)
    x = np.asarray(x, dtype=float)
    y = np.zeros_like(x) if y is None else np.asarray(y, dtype=float)
    q = site.to_map(np.stack(np.broadcast_arrays(x, y), axis=-1))
    z, missing = bilinear(grid, q[..., 0], q[..., 1], extrapolate=True)
    if np.any(missing):
        k = int(np.flatnonzero(missing.ravel())[0])
        e, n = q.reshape(-1, 2)[k]
        raise ProblemError(
            f"{KEY}: {name} has no elevation at (E, N) = ({e:.2f}, {n:.2f}) (mesh point x = "
            f"({x.ravel()[k]:.2f}, {y.ravel()[k]:.2f}) m; {int(missing.sum())} of {missing.size} points): "
            "nodata or outside the raster; the DEM must cover the domain"
        )
    return np.array(z, dtype=float)


def check_dem_covers(name: str, domain, resolve, site) -> None:
    """Refuse a DEM that does not cover a generated domain (slope frame): the elevations at points
    of the domain spaced by its mesh_size (``dem_heights``), and every nodata cell whose pixel
    reaches into the domain (a hole between those points is a hole under the layer too)."""
    import shapely

    from .geometry import domain_polygon
    from .survey import domain_samples

    q = domain_samples(domain)
    dem_heights(name, q[:, 0], q[:, 1], resolve, site)
    grid = read_dem(name, resolve)
    holes = np.argwhere(np.isnan(grid.values))
    if holes.size == 0:
        return
    centres = np.stack([grid.x[holes[:, 1]], grid.y[holes[:, 0]]], axis=1)
    reach = 0.5 * float(np.hypot(*grid.cell))  # a pixel's half diagonal (m; the frame is horizontal)
    poly = domain_polygon(domain)
    box = site.to_map(np.asarray(poly.exterior.coords))  # first the domain's box on the map
    near = np.all((centres >= box.min(axis=0) - reach) & (centres <= box.max(axis=0) + reach), axis=1)
    centres = centres[near]
    s = site.to_slope(centres)
    under = shapely.dwithin(poly, shapely.points(s[:, 0], s[:, 1]), reach)
    if np.any(under):
        e, n = centres[np.flatnonzero(under)[0]]
        raise ProblemError(
            f"{KEY}: {name} has nodata under the domain at (E, N) = ({e:.2f}, {n:.2f}) "
            f"({int(under.sum())} cell(s)); the DEM must cover the domain"
        )


def _wkt_part(wkt: str, tags: tuple[str, ...]) -> str | None:
    """The first bracketed WKT node among ``tags`` (e.g. 'VERTCRS[...]'), or None."""
    m = re.search(r"\b(" + "|".join(tags) + r")\[", wkt)
    if m is None:
        return None
    depth = 0
    for i in range(m.end() - 1, len(wkt)):
        depth += {"[": 1, "]": -1}.get(wkt[i], 0)
        if depth == 0:
            return wkt[m.start() : i + 1]
    return None


@functools.lru_cache(maxsize=64)
def _wkt2(crs: str) -> str:
    from rasterio.crs import CRS

    try:
        return CRS.from_user_input(crs).to_wkt(version="WKT2_2019")
    except Exception:  # a CRS GDAL cannot write as WKT2: nothing to say about its parts
        return ""


def vertical_unit(crs: str | None) -> tuple[str | None, float]:
    """(name, metres per unit) of a compound CRS's vertical axis; (None, 1) without one."""
    part = _wkt_part(_wkt2(crs), ("VERTCRS",)) if crs else None
    m = re.search(r'LENGTHUNIT\["([^"]*)",\s*([0-9.eE+-]+)', part or "")
    return (m.group(1), float(m.group(2))) if m else (None, 1.0)


def horizontal_crs(crs: str | None) -> str | None:
    """The horizontal part of a compound CRS (as WKT), else the CRS as given."""
    if crs is None:
        return None
    wkt = _wkt2(crs)
    if not wkt.startswith("COMPOUNDCRS"):
        return crs
    return _wkt_part(wkt, ("PROJCRS", "GEOGCRS")) or crs
