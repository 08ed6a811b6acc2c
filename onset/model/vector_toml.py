"""The ``file = "x.gpkg"`` (+ ``layer = "..."``) forms of a problem file: the domain, walls and
inflow edges read from a vector file (GeoPackage, shapefile, GeoJSON: ``onset.model.vector``).

    [domain]                       # one polygon feature (holes: its interior rings)
    shape = "polygon"
    file = "site.gpkg"
    layer = "domain"               # optional: the file's first layer
    mesh_size = 2.0

    [[walls]]                      # every straight piece of every line feature is one wall
    file = "site.gpkg"
    layer = "walls"
    height_field = "height"        # optional: the wall's crest above the bed (m) per feature
    # or height = 2.0              # one height for all (also with segment = ...)

    [[inflow]]                     # every straight piece of every line feature is one inflow edge
    file = "site.gpkg"
    layer = "inflow"
    discharge = 0.5                # the same series on every edge

The coordinates of the files are those of the rest of the problem file: map coordinates with a
``[site]``, slope coordinates without one. Each file's CRS is remembered (``VectorSource``) and
checked against the site's once the site is known (``check_sources``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import ProblemError
from .problem import Wall
from .vector import LINES, POLYGONS, check_vector_crs, line_segments, number_field, polygon_parts, read_layer


@dataclass(frozen=True)
class VectorSource:
    """A vector file a problem read: the key that named it, its path, its CRS (None: none)."""

    key: str
    path: str
    crs: str | None


def domain_rings(d, resolve) -> tuple[tuple, tuple, VectorSource]:
    """(vertices, holes, source) of ``[domain] shape = "polygon", file = ...``: one polygon."""
    path = resolve(d["file"])
    vl = read_layer(path, "domain.file", _layer("domain", d), POLYGONS)
    parts = [p for g in vl.geometries for p in polygon_parts(g)]
    if len(parts) != 1:
        raise ProblemError(f"domain.file: {path} layer {vl.layer!r} holds {len(parts)} polygons; the domain is one")
    poly = parts[0]

    def ring(r):
        c = [tuple(map(float, p[:2])) for p in r.coords]
        return tuple(c[:-1] if c[0] == c[-1] else c)

    return ring(poly.exterior), tuple(ring(h) for h in poly.interiors), VectorSource("domain.file", str(path), vl.crs)


def walls_from_file(w, key: str, resolve, height: float | None) -> tuple[list[Wall], VectorSource]:
    """The walls of a ``[[walls]] file = ...`` table: one Wall per straight piece of every line."""
    path = resolve(w["file"])
    vl = read_layer(path, f"{key}.file", _layer(key, w), LINES)
    heights = None
    if "height_field" in w:
        field = w["height_field"]
        if not isinstance(field, str):
            raise ProblemError(f"{key}.height_field: must be a field name (text)")
        heights = number_field(vl, f"{key}.height_field", field, path, required=True)
    walls = []
    for i, g in enumerate(vl.geometries):
        hk = height
        if heights is not None and np.isfinite(heights[i]):
            hk = float(heights[i])
        for j, (a, b) in enumerate(line_segments(g)):
            label = f"{key} {path.name} feature {i} segment {j}"
            walls.append(Wall(start=a, end=b, height=hk, label=label))
    if not walls:
        raise ProblemError(f"{key}.file: {path} layer {vl.layer!r} has no line of positive length")
    return walls, VectorSource(f"{key}.file", str(path), vl.crs)


def inflow_segments(w, key: str, resolve) -> tuple[list, VectorSource]:
    """The segments ((x, y), (x, y)) of a ``[[inflow]] file = ...`` table."""
    path = resolve(w["file"])
    vl = read_layer(path, f"{key}.file", _layer(key, w), LINES)
    segs = [s for g in vl.geometries for s in line_segments(g)]
    if not segs:
        raise ProblemError(f"{key}.file: {path} layer {vl.layer!r} has no line of positive length")
    return segs, VectorSource(f"{key}.file", str(path), vl.crs)


def release_source(t, resolve) -> VectorSource | None:
    """The release polygons' file of ``[thickness] kind = "release"`` (its CRS, for the site)."""
    import pyogrio

    if t.get("kind") != "release" or not isinstance(t.get("file"), str):
        return None
    path = resolve(t["file"])
    try:
        crs = pyogrio.read_info(path, layer=t.get("layer"))["crs"]
    except Exception:  # unreadable: named with its key when the thickness is read
        crs = None
    return VectorSource("thickness.file", str(path), crs)


def check_sources(sources: list[VectorSource], site, local: bool = False):
    """Every vector file's CRS against the site's (``check_vector_crs``); a site without a CRS
    takes the first file's. With ``local`` (site.coordinates = "slope") the files hold slope
    coordinates and a georeferenced one is refused. Returns the site (None without one)."""
    if local:
        for s in sources:
            if s.crs is not None:
                raise ProblemError(
                    f"{s.key}: {s.path} is georeferenced ({s.crs}), but site.coordinates = 'slope' says the "
                    "problem's points are slope coordinates"
                )
        return site
    if site is not None and site.crs is None:
        first = next((s.crs for s in sources if s.crs), None)
        if first is not None:
            site = replace(site, crs=first)
    for s in sources:
        check_vector_crs(s.key, s.path, s.crs, site.crs if site else None, site is not None)
    return site


def _layer(key: str, table) -> str | None:
    if "layer" not in table:
        return None
    v = table["layer"]
    if not isinstance(v, str):
        raise ProblemError(f"{key}.layer: must be a layer name (text), got {v!r}")
    return v
