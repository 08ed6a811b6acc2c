"""The ``[site]`` table of a problem file and ``slope.dem``: the map frame, the plane fitted to a
DEM of the bed, and the conversion of the file's map coordinates into the slope frame.

With a ``[site]`` table every point of the problem file (``domain.vertices``, ``domain.holes``,
``domain.origin``, ``domain.center``, ``walls[i].segment``, ``inflow[i].segment``) and every
survey file is in map coordinates (easting, northing, m); lengths (``domain.length``,
``width``, ``radius``, ``mesh_size``) are measured in the slope plane. The problem holds its
geometry in the slope frame (``SiteFrame.to_slope``) and keeps the frame in ``Problem.site``.

    [site]
    azimuth = 135.0        # downslope direction, degrees clockwise from north (from the DEM if omitted)
    origin = [E, N]        # the map point that becomes x = (0, 0); default the domain's first point
    crs = "EPSG:32632"     # optional; default the CRS of the DEM or of the survey raster
    elevation = 0.0        # z of the origin (m), for the VTU points; from the DEM when there is one

    [slope]
    dem = "bed.tif"        # instead of angle: the plane fitted to the bed over the domain
    dem_tolerance = 1.0    # largest vertical misfit accepted (m, default 1)
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .errors import ProblemError
from .geometry import domain_polygon
from .problem import Domain, Inflow, Thickness, Wall
from .site import PlaneFit, SiteFrame, fit_plane
from .survey import check_crs, read_grid, same_crs
from .toml_values import no_unknown as _no_unknown
from .toml_values import num as _num
from .toml_values import point as _point
from .toml_values import string as _str
from .validate import check_positive, check_range

SITE_KEYS = {"azimuth", "origin", "crs", "elevation", "pixel_size", "coordinates"}
DEFAULT_DEM_TOLERANCE = 1.0  # m
AZIMUTH_TOLERANCE = 1.0  # degrees between a given site.azimuth and the DEM's fall line
FLAT = 1e-3  # degrees: below this slope a DEM has no fall line


def local_site(site, slope) -> bool:
    """``site.coordinates = "slope"``: the points of the file (domain, walls, inflow, survey files)
    are slope coordinates (x1 downslope from site.origin, x2 across); the site only places them,
    and the outputs, on the map. Needs site.origin and slope.angle (a DEM is in map coordinates)."""
    if not isinstance(site, dict) or "coordinates" not in site:
        return False
    v = site["coordinates"]
    if v not in ("map", "slope"):
        raise ProblemError(f"site.coordinates: {v!r} (expected 'map' or 'slope')")
    if v == "slope":
        if "origin" not in site:
            raise ProblemError("site.origin: required with site.coordinates = 'slope' (the map point of x = (0, 0))")
        if "dem" in slope:
            raise ProblemError("site.coordinates: 'slope' takes slope.angle (a DEM is in map coordinates)")
    return v == "slope"


def domain_on_map(site, raw_domain, domain: Domain) -> Domain:
    """A rectangle without domain.origin (a disc without domain.center) starts at site.origin:
    with a site, (0, 0) is not a place on the map."""
    key = {"rectangle": "origin", "disc": "center"}.get(domain.shape)
    if key is None or key in raw_domain:
        return domain
    if not isinstance(site, dict) or "origin" not in site:
        raise ProblemError(f"domain.{key}: required with a [site] (a point on the map), or give site.origin")
    return replace(domain, **{key: _point("site.origin", site["origin"])})


def read_site(site, slope, domain: Domain, resolve) -> SiteFrame:
    """The site frame of a ``[site]`` table (map-coordinate ``domain``), its angle from
    ``slope.angle`` or fitted to ``slope.dem``."""
    if not isinstance(site, dict):
        raise ProblemError("[site]: must be a table")
    _no_unknown("site", site, SITE_KEYS)
    if domain.dim != 2:
        raise ProblemError("[site]: needs a 2D domain (not shape = 'interval')")
    if domain.shape == "mesh":
        raise ProblemError("domain.shape: 'mesh' with a [site] is not supported (give domain.vertices on the map)")
    azimuth = _num("site.azimuth", site)
    if azimuth is not None:
        check_range("site.azimuth", azimuth, 0.0, 360.0, hi_open=True)
    origin = _point("site.origin", site["origin"]) if "origin" in site else _first_point(domain)
    crs = _str("site.crs", site)
    if crs is not None:
        check_crs("site.crs", crs)
    frame = _frame(site, slope, domain, azimuth, origin, crs, resolve)
    pixel = _num("site.pixel_size", site)
    return replace(frame, pixel_size=pixel) if pixel is not None else frame


def _frame(site, slope, domain, azimuth, origin, crs, resolve) -> SiteFrame:
    if "dem" not in slope:
        if azimuth is None:
            raise ProblemError("site.azimuth: missing (required unless slope.dem gives the fall line)")
        angle = _num("slope.angle", slope, required=True)
        check_range("slope.angle", angle, 0.0, 90.0, hi_open=True)
        elevation = _num("site.elevation", site, default=0.0)
        return SiteFrame(azimuth, origin, elevation, crs, angle)
    if "elevation" in site:
        raise ProblemError("site.elevation: comes from slope.dem (give one or the other)")
    return _frame_from_dem(slope, domain, azimuth, origin, crs, resolve)


def _first_point(domain: Domain) -> tuple[float, float]:
    if domain.shape == "polygon":
        return domain.vertices[0]
    return domain.center if domain.shape == "disc" else domain.origin


def _frame_from_dem(slope, domain, azimuth, origin, crs, resolve) -> SiteFrame:
    name = _str("slope.dem", slope, required=True)
    tolerance = _num("slope.dem_tolerance", slope, default=DEFAULT_DEM_TOLERANCE)
    check_positive("slope.dem_tolerance", tolerance)
    grid = read_grid(resolve(name), "slope.dem")
    if grid.crs is not None and crs is not None and not same_crs(grid.crs, crs):
        raise ProblemError(f"slope.dem: {name} is in {grid.crs}, the site in {crs} (site.crs)")
    fit = dem_plane(grid, domain, azimuth, origin, name, tolerance)
    if fit.max_misfit > tolerance:
        raise ProblemError(
            f"slope.dem: {name} is not a plane over the domain: misfit RMS {fit.rms_misfit:.3g} m, "
            f"max {fit.max_misfit:.3g} m > slope.dem_tolerance = {tolerance:g} m "
            f"(fitted angle {fit.angle_degrees:.2f} deg, azimuth {fit.azimuth_degrees:.1f} deg)"
        )
    if azimuth is None and fit.angle_degrees < FLAT:
        raise ProblemError(f"site.azimuth: the DEM {name} is flat over the domain, so it has no fall line: give it")
    if azimuth is not None and fit.angle_degrees >= FLAT:
        off = abs((azimuth - fit.azimuth_degrees + 180.0) % 360.0 - 180.0)
        if off > AZIMUTH_TOLERANCE:
            raise ProblemError(
                f"site.azimuth: {azimuth:g} deg, but the fall line of {name} is at {fit.azimuth_degrees:.2f} deg "
                f"({off:.1f} deg apart; omit site.azimuth to take the DEM's)"
            )
    az = fit.azimuth_degrees if azimuth is None else azimuth
    return SiteFrame(az, origin, fit.elevation, crs or grid.crs, fit.angle_degrees, fit)


def dem_plane(
    grid, domain: Domain, azimuth, origin, name: str, tolerance: float, iterations: int = 20, horizontal=False
) -> PlaneFit:
    """The least-squares plane through the DEM cells whose centres lie in the domain (map
    coordinates). A rectangle or disc is laid out in the slope plane (``horizontal``: in the
    horizontal plane, the frame of a ``[bed]``), so its map footprint depends on the fitted angle
    and azimuth: fit, lay out, refit until the cells used repeat."""
    X, Y = grid.centres()
    ok = np.isfinite(grid.values)
    if not np.any(ok):
        raise ProblemError(f"slope.dem: {name} has no data (every cell is nodata)")
    used = ok
    fit = fit_plane(X[used], Y[used], grid.values[used], name, tolerance, at=origin)
    for _ in range(iterations):
        angle = 0.0 if horizontal else fit.angle_degrees
        frame = SiteFrame(fit.azimuth_degrees if azimuth is None else azimuth, origin, angle_degrees=angle)
        inside = _inside(domain_to_slope(domain, frame), frame, X, Y) & ok
        if np.array_equal(inside, used):
            break
        used = inside
        if inside.sum() < 3:
            raise ProblemError(f"slope.dem: {name} has {int(inside.sum())} cells with data inside the domain")
        fit = fit_plane(X[used], Y[used], grid.values[used], name, tolerance, at=origin)
    return fit


def _inside(domain_slope: Domain, frame: SiteFrame, X, Y) -> np.ndarray:
    import shapely

    poly = domain_polygon(domain_slope)
    q = frame.to_slope(np.stack([X, Y], axis=-1))
    return shapely.contains_xy(poly, q[..., 0], q[..., 1])


def thickness_to_slope(thickness, raw: dict, frame: SiteFrame):
    """A dome's ``thickness.center`` given in a file with map coordinates, in the slope frame (like
    ``domain.center``); without the key the dome stays centred on x = (0, 0), site.origin. The x, y
    of a ``thickness.expression`` are slope (mesh) coordinates and are not converted."""
    if thickness.kind != "dome" or not isinstance(raw, dict) or "center" not in raw:
        return thickness
    c = frame.to_slope(np.asarray(thickness.center, dtype=float).reshape(1, 2))[0]
    return replace(thickness, center=(float(c[0]), float(c[1])))


def domain_to_slope(domain: Domain, frame: SiteFrame) -> Domain:
    """The domain of a problem file with map coordinates, in the slope frame."""

    def pts(seq):
        return tuple(tuple(map(float, p)) for p in frame.to_slope(np.asarray(seq, dtype=float).reshape(-1, 2)))

    return replace(
        domain,
        vertices=pts(domain.vertices) if domain.vertices else (),
        holes=tuple(pts(h) for h in domain.holes),
        origin=pts([domain.origin])[0],
        center=pts([domain.center])[0],
    )


def wall_to_slope(wall: Wall, frame: SiteFrame) -> Wall:
    a, b = frame.to_slope(np.array([wall.start, wall.end]))
    return replace(wall, start=(float(a[0]), float(a[1])), end=(float(b[0]), float(b[1])))


def inflow_to_slope(inflow: Inflow, frame: SiteFrame) -> Inflow:
    a, b = frame.to_slope(np.array(inflow.segment))
    return replace(inflow, segment=((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))))


def adopt_survey_crs(frame: SiteFrame, thickness: Thickness, resolve) -> SiteFrame:
    """The site frame with the CRS of a survey raster when the site has none yet."""
    if frame.crs is not None or thickness.kind != "raster":
        return frame
    grid = read_grid(resolve(thickness.file), "thickness.file", thickness.band)
    return replace(frame, crs=grid.crs) if grid.crs else frame
