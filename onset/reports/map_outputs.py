"""Georeferenced outputs of a result on a site (a problem with a ``[site]``): GeoTIFF rasters in map
coordinates (``onset.fem.georef.write_geotiff``), for ``write_report``'s ``figures``."""

from __future__ import annotations

import numpy as np

from onset.fem.georef import write_geotiff
from onset.methods import SafetyFactor
from onset.model import Problem


def mechanism_rasters(result: SafetyFactor, problem: Problem, pixel_size: float | None = None) -> dict:
    """name -> writer(path): the thickness (m) and the mechanism's relative speed |v| / max|v| on the
    map grid; empty without a site, on intervals, or without a mechanism on the plan-view mesh."""
    disc, mech = result.discretisation, result.mechanism
    if problem.site is None or disc is None or disc.mesh.p.shape[0] != 2:
        return {}
    mesh, frame = disc.mesh, problem.site
    res = pixel_size if pixel_size is not None else frame.pixel_size
    out = {
        "thickness.tif": lambda path: write_geotiff(
            path, mesh, disc.layer.h_mean, frame, res, "cell", "thickness h (m)", "m"
        )
    }
    if mech is not None and hasattr(mech, "nodal_velocity"):
        speed = np.linalg.norm(mech.nodal_velocity(mesh), axis=1)
        rel = speed / speed.max() if speed.max() > 0 else speed
        out["mechanism_speed.tif"] = lambda path: write_geotiff(
            path, mesh, rel, frame, res, "node", "onset mechanism speed (relative to its maximum)", "1"
        )
    return out


def moving_polygon(result: SafetyFactor, region):
    """The moving region {|v| / max |v| >= threshold} of the mechanism over the cells carrying
    material, as a shapely geometry of the slope frame (``onset.fem.vector_out``); None without
    a plan-view mechanism. Its area is ``region.area`` (both are exact for the P1 speed field)."""
    from onset.fem.vector_out import superlevel_region
    from onset.mesh import cell_vertices

    from .mechanism_summary import relative_speed

    disc, mech = result.discretisation, result.mechanism
    if region is None or disc is None or disc.mesh.p.shape[0] != 2 or not hasattr(mech, "nodal_velocity"):
        return None
    rel = relative_speed(disc, mech)
    if rel is None:
        return None
    s, material, _, _ = rel
    mesh = disc.mesh
    return superlevel_region(cell_vertices(mesh)[material], s[material], region.threshold, mesh.t.T[material])


def mechanism_vectors(result: SafetyFactor, problem: Problem, content=None) -> dict:
    """On a site: name -> writer(path) of mechanism.gpkg, the layers "moving_region" (polygon:
    the factor, the moving threshold, area in the slope plane and on the map (m2), moving volume
    (m3), the mean direction as a map azimuth (degrees clockwise from north)) and "centre" (the
    centre of the moving region's extent, with its E, N (m)); empty elsewhere."""
    import math

    import shapely

    from onset.fem.vector_out import OutLayer, write_geopackage

    region = getattr(content, "region", None)
    frame = problem.site
    poly = moving_polygon(result, region) if frame is not None else None
    if poly is None or poly.is_empty:
        return {}
    centre = map_centre(problem, region)
    az = None
    if region.direction_degrees is not None:
        d = math.radians(region.direction_degrees)
        v = frame.map_vector(np.array([math.cos(d), math.sin(d)]))[:2]
        az = math.degrees(math.atan2(v[0], v[1])) % 360.0
    fields = {
        "safety_factor": [float(result.safety_factor)],
        "upper_bound": [np.nan if result.upper is None else float(result.upper)],
        "lower_bound": [np.nan if result.lower is None else float(result.lower)],
        "threshold": [region.threshold],
        "area_slope_m2": [poly.area if problem.bed is None else region.area],  # on a bed: along it
        "area_map_m2": [poly.area * math.cos(frame.theta)],
        "volume_m3": [region.volume],
        "direction_azimuth_deg": [np.nan if az is None else az],
        "kind": [region.kind],
    }
    x = region.centre
    layers = [
        OutLayer("moving_region", (poly,), fields),
        OutLayer("centre", (shapely.Point(*x),), {"east_m": [centre["east_m"]], "north_m": [centre["north_m"]]}),
    ]
    return {"mechanism.gpkg": lambda path: write_geopackage(path, layers, frame)}


def map_centre(problem: Problem, region) -> dict | None:
    """On a site: the centre of the moving region's extent on the map, {"east_m", "north_m", "crs"}."""
    frame = problem.site
    if frame is None or region is None or region.x2 is None:
        return None
    east, north = frame.to_map(np.array(region.centre))
    return {"east_m": float(east), "north_m": float(north), "crs": frame.crs}
