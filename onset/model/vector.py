"""Vector files in (GeoPackage, shapefile, GeoJSON, any OGR format): features read with pyogrio as
shapely geometries and their attributes, the file's CRS checked against the site's.

``read_layer(path, key, layer, kinds)`` returns a ``VectorLayer``: the geometries (in the file's
coordinates: map coordinates on a site, slope coordinates without one), one attribute table
(field name -> numpy array), the CRS and the layer's name; ``check_vector_crs`` compares its CRS
with the site's. The checks, each a ProblemError naming ``key`` (the TOML key that gave the
file): the file cannot be read or has no such layer, no feature, a geometry of another kind
than ``kinds``, an empty or invalid geometry, a georeferenced file without a ``[site]``, or a CRS
other than the site's. A file without a CRS on a site is taken to be in the site's (as a raster
without one is).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ProblemError
from .survey import same_crs

POLYGONS = ("Polygon", "MultiPolygon")
LINES = ("LineString", "MultiLineString")
MAX_FEATURES = 100_000  # a domain, walls or release areas: a few; more is the wrong file or layer
MAX_VECTOR_FILE_BYTES = 512 * 2**20  # far above any outline or wall layer: a larger file is not one


@dataclass(frozen=True)
class VectorLayer:
    """The features of one layer: shapely geometries, attributes (name -> array), CRS, layer name."""

    geometries: tuple
    attributes: dict
    crs: str | None
    layer: str


def read_layer(path, key: str, layer: str | None, kinds) -> VectorLayer:
    """The features of ``layer`` (default: the file's only or first layer) of a vector file."""
    import os
    import stat

    import pyogrio
    import shapely
    from pyogrio.errors import DataLayerError, DataSourceError

    path = Path(path)
    if not path.exists():
        raise ProblemError(f"{key}: {path} does not exist")
    st = os.stat(path)
    gdb = stat.S_ISDIR(st.st_mode) and path.suffix.lower() == ".gdb"  # an ESRI file geodatabase is a folder
    if not stat.S_ISREG(st.st_mode) and not gdb:
        raise ProblemError(f"{key}: {path} is not a regular file")
    if st.st_size > MAX_VECTOR_FILE_BYTES:
        raise ProblemError(f"{key}: {path} is {st.st_size} bytes, larger than a vector input ({MAX_VECTOR_FILE_BYTES})")
    try:
        layers = [str(n) for n in pyogrio.list_layers(path)[:, 0]]
        name = layer if layer is not None else (layers[0] if layers else None)
        if name not in layers:
            raise ProblemError(f"{key}: {path} has no layer {name!r} (layers: {', '.join(layers) or 'none'})")
        info = pyogrio.read_info(path, layer=name)
        if info["features"] > MAX_FEATURES:
            raise ProblemError(f"{key}: {path} layer {name!r} has {info['features']} features (at most {MAX_FEATURES})")
        meta, _, wkb, values = pyogrio.raw.read(path, layer=name, force_2d=True)
    except (DataSourceError, DataLayerError, OSError) as exc:
        raise ProblemError(f"{key}: cannot read {path} as a vector file ({exc})") from None
    crs = meta.get("crs")
    if wkb is None or len(wkb) == 0:
        raise ProblemError(f"{key}: {path} layer {name!r} has no feature")
    geoms = shapely.from_wkb(wkb)
    for i, g in enumerate(geoms):
        if g is None or g.is_empty:
            raise ProblemError(f"{key}: {path} layer {name!r}: feature {i} has no geometry")
        if g.geom_type not in kinds:
            raise ProblemError(f"{key}: {path} layer {name!r}: feature {i} is a {g.geom_type}, expected {kinds[0]}")
        if not g.is_valid:
            raise ProblemError(f"{key}: {path} layer {name!r}: feature {i} is not a valid {g.geom_type}")
    attrs = {str(f): np.asarray(v) for f, v in zip(meta["fields"], values)}
    return VectorLayer(tuple(geoms), attrs, crs, name)


def check_vector_crs(key: str, path, crs: str | None, site_crs: str | None, on_site: bool) -> None:
    """A vector file's CRS against the site's: none is taken to be the site's; one without a site,
    or another than the site's, is a ProblemError naming ``key``."""
    if crs is None:
        return
    if not on_site:
        raise ProblemError(f"{key}: {path} is georeferenced ({crs}): add a [site] to place the slope frame on the map")
    if site_crs is not None and not same_crs(crs, site_crs):
        raise ProblemError(f"{key}: {path} is in {crs}, the site in {site_crs} (site.crs)")


def polygon_parts(geom) -> list:
    """The polygons of a Polygon or MultiPolygon."""
    return list(geom.geoms) if geom.geom_type.startswith("Multi") else [geom]


def line_segments(geom) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The straight segments of a LineString or MultiLineString, in order: ((x, y), (x, y))."""
    out = []
    for part in geom.geoms if geom.geom_type.startswith("Multi") else [geom]:
        c = [tuple(map(float, p[:2])) for p in part.coords]
        out += [(a, b) for a, b in zip(c[:-1], c[1:]) if a != b]
    return out


def number_field(vl: VectorLayer, key: str, field: str, path, required: bool) -> np.ndarray | None:
    """The numeric attribute ``field`` of every feature (float array; NaN where it is empty), or
    None when the layer has no such field and it is not required."""
    if field not in vl.attributes:
        if required:
            have = ", ".join(vl.attributes) or "none"
            raise ProblemError(f"{key}: {path} layer {vl.layer!r} has no field {field!r} (fields: {have})")
        return None
    v = vl.attributes[field]
    try:
        out = np.array([np.nan if x is None else float(x) for x in v], dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"{key}: {path} layer {vl.layer!r}: field {field!r} is not numeric") from None
    return out
