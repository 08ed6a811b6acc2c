"""The ``[bed]`` table of a problem file (docs/bed.md, "Giving the bed").

    [bed]
    expression = "0.2 * x - 0.001 * x**2"   # b(x, y) (m) over the mesh coordinates x, y (m)
    file = "data/bed.tif"                    # or: a DEM of elevations (m) on the site's map
    max_slope = 70                           # deg: the steepest facet accepted (default 70)

The reference plane: with ``file`` it is the horizontal, the mesh is the site's horizontal frame
(x1 along ``site.azimuth``, x2 across), so ``[slope]`` may be omitted (angle 0; it may still give
``gravity``) and an angle other than 0 is refused; ``slope.dem`` (a plane fitted to a DEM) is
refused beside a ``[bed]``. With ``expression`` any ``slope.angle`` is allowed without a site
(the bed rises b above the inclined plane), on a site only 0. The DEM's CRS must be the site's
(the site takes it when ``site.crs`` is not given); ``site.elevation`` is refused with a DEM (the
elevations are the DEM's); without ``site.azimuth`` the mesh's x1 follows the fall line of the
plane fitted to the DEM over the domain. Every error names its key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

from .bed import DEFAULT_MAX_SLOPE, Bed
from .errors import ProblemError
from .toml_values import no_unknown, num, point, string

BED_KEYS = {"expression", "file", "max_slope"}


def slope_table(data: Mapping) -> Mapping | None:
    """``[slope]`` as the rest of the reader takes it: with a ``[bed]`` it may be omitted or
    give no angle (angle 0: the horizontal reference plane); ``slope.dem`` is refused there."""
    s = data.get("slope")
    if "bed" not in data or (s is not None and not isinstance(s, Mapping)):
        return s
    s = {} if s is None else s
    if "dem" in s:
        raise ProblemError("slope.dem: fits a plane to a DEM; with a [bed] give the DEM as bed.file instead")
    return s if "angle" in s else {**s, "angle": 0.0}


def parse_bed(raw) -> Bed:
    """The Bed of a ``[bed]`` table (keys checked, one of expression or file)."""
    if not isinstance(raw, Mapping):
        raise ProblemError("[bed]: must be a table")
    no_unknown("bed", raw, BED_KEYS)
    given = [k for k in ("expression", "file") if k in raw]
    if len(given) != 1:
        raise ProblemError(
            "bed.expression: give the bed as expression = 'b(x, y)' (m) or file = 'bed.tif' (a DEM), one of them"
        )
    return Bed(
        expression=string("bed.expression", raw),
        file=string("bed.file", raw),
        max_slope=num("bed.max_slope", raw, default=DEFAULT_MAX_SLOPE),
    )


def check_bed_site(bed: Bed, raw_site) -> None:
    """Before the site is read: a DEM bed needs a ``[site]`` and takes no ``site.elevation``."""
    if bed.file is None:
        return
    if raw_site is None:
        raise ProblemError("bed.file: needs a [site] (a DEM is in map coordinates: site.azimuth, site.origin)")
    if isinstance(raw_site, Mapping) and "elevation" in raw_site:
        raise ProblemError("site.elevation: with bed.file the elevations are the DEM's (remove site.elevation)")


def site_with_azimuth(bed: Bed, raw_site, domain, resolve):
    """``[site]`` with a DEM bed and no ``site.azimuth``: the azimuth of the fall line of the plane
    fitted to the DEM over the (map-coordinate) ``domain``, laid out in the horizontal frame (the
    x1 of the mesh then runs down the mean slope; any azimuth would be as right, this one is the
    natural one). A DEM flat over the domain has no fall line: give site.azimuth then."""
    if bed.file is None or not isinstance(raw_site, Mapping) or "azimuth" in raw_site:
        return raw_site
    from .bed_dem import read_dem
    from .site_toml import FLAT, _first_point, dem_plane

    origin = point("site.origin", raw_site["origin"]) if "origin" in raw_site else _first_point(domain)
    try:
        fit = dem_plane(read_dem(bed.file, resolve), domain, None, origin, bed.file, math.inf, horizontal=True)
    except ProblemError as exc:
        raise ProblemError(f"site.azimuth: missing, and not found from bed.file ({exc})") from None
    if fit.angle_degrees < FLAT:
        raise ProblemError(f"site.azimuth: missing, and the DEM {bed.file} is flat over the domain (no fall line)")
    return {**raw_site, "azimuth": fit.azimuth_degrees}


def bed_site_crs(bed: Bed, site, resolve):
    """The site frame with the DEM's CRS when it has none; a DEM in another CRS is refused."""
    if bed.file is None or site is None:
        return site
    from .bed_dem import check_dem_crs, dem_crs

    if site.crs is None:
        crs = dem_crs(bed.file, resolve)
        return replace(site, crs=crs) if crs else site
    check_dem_crs(bed.file, resolve, site.crs)
    return site
