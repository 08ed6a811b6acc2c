"""Vector outputs: regions of a P1 field as polygons, and GeoPackages in the site's CRS.

``superlevel_region(vertices, values, level)`` is the set {v >= level} of the field that is
linear in every triangle with the vertex values ``values`` (m, 3) at ``vertices`` (m, 3, 2),
exactly: in each triangle it is the triangle itself (every vertex above), nothing (every vertex
below), or the polygon of the vertices above and the two points where the edges cross the level,

    p = p_i + s (p_j - p_i),    s = (level - v_i) / (v_j - v_i)      on the edge (i, j),

the edge always taken from its lower to its higher node number so that the two triangles of an
edge compute the same point (their pieces then share that edge exactly, and the union has no
slivers). Its area is the sum of the pieces' areas (they do not overlap).

``write_geopackage(path, layers, frame)`` writes the layers (``OutLayer``: a name, shapely
geometries in the slope frame, attribute columns) into one GeoPackage: with a site frame the
geometries are taken to map coordinates (``SiteFrame.to_map``) and the file carries the site's
CRS, so a GIS opens it in place; without one they stay in slope coordinates with no CRS.
Written atomically (a temporary name in the folder, then renamed).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from onset.model.site import SiteFrame
from onset.outdir import write_atomically


@dataclass(frozen=True)
class OutLayer:
    """One layer of a GeoPackage: its name, geometries (slope frame) and attribute columns
    (name -> one value per geometry: floats, ints or text)."""

    name: str
    geometries: tuple
    fields: dict = field(default_factory=dict)


def superlevel_pieces(vertices: np.ndarray, values: np.ndarray, level: float, nodes: np.ndarray | None = None):
    """The pieces {v >= level} of every triangle (module docstring) as an array of shapely
    polygons (one per triangle that has a piece); ``nodes`` (m, 3): the node numbers that order
    each edge (default: the local order)."""
    import shapely

    x = np.asarray(vertices, dtype=float)
    v = np.asarray(values, dtype=float)
    if nodes is None:
        nodes = np.tile(np.arange(3), (len(v), 1))
    above = v >= level
    keep = np.flatnonzero(above.any(axis=1))
    x, v, above, nodes = x[keep], v[keep], above[keep], nodes[keep]
    m = len(keep)
    ring = np.zeros((m, 6, 2))  # vertex k, then the crossing of edge (k, k+1): at most 4 are used
    used = np.zeros((m, 6), dtype=bool)
    for k in range(3):
        j = (k + 1) % 3
        ring[:, 2 * k] = x[:, k]
        used[:, 2 * k] = above[:, k]
        lo_first = nodes[:, k] < nodes[:, j]
        a = np.where(lo_first, k, j)
        b = np.where(lo_first, j, k)
        r = np.arange(m)
        va, vb = v[r, a], v[r, b]
        cross = above[:, k] != above[:, j]
        s = np.divide(level - va, vb - va, out=np.zeros(m), where=cross)
        ring[:, 2 * k + 1] = x[r, a] + s[:, None] * (x[r, b] - x[r, a])
        used[:, 2 * k + 1] = cross
    # pad every ring to 4 points by repeating its last one (a repeated point leaves the polygon as it is)
    count = used.sum(axis=1)
    order = np.argsort(~used, axis=1, kind="stable")[:, :4]
    pts = ring[np.arange(m)[:, None], order]
    last = pts[np.arange(m), np.maximum(count, 1) - 1]
    pad = np.arange(4)[None, :] >= count[:, None]
    pts[pad] = np.repeat(last[:, None], 4, axis=1)[pad]
    polys = shapely.polygons(pts)
    return polys[shapely.area(polys) > 0]


def superlevel_region(vertices, values, level: float, nodes=None):
    """The union of ``superlevel_pieces``: a shapely (Multi)Polygon (empty when nothing is above)."""
    import shapely

    pieces = superlevel_pieces(vertices, values, level, nodes)
    if len(pieces) == 0:
        return shapely.Polygon()
    return shapely.union_all(pieces)


def to_map_geometry(geom, frame: SiteFrame | None):
    """A shapely geometry of the slope frame in map coordinates (unchanged without a frame)."""
    import shapely

    if frame is None:
        return geom
    return shapely.transform(geom, lambda p: frame.to_map(p))


def write_geopackage(path, layers: list[OutLayer], frame: SiteFrame | None) -> Path:
    """Write ``layers`` into the GeoPackage ``path`` (module docstring); returns the path."""

    path = Path(path)

    def write(tmp: Path) -> None:
        for lay in layers:
            _write_layer(tmp, lay, frame)

    # through the output folder's own atomic write: the file is recorded as onset's (a rerun
    # replaces it), and a kill leaves the earlier flow.gpkg / mechanism.gpkg as it was
    return write_atomically(path, write)


def _write_layer(tmp: Path, lay: OutLayer, frame: SiteFrame | None) -> None:
    """One layer into the GeoPackage being written (appended after the first); a layer of mixed
    single and multi parts is written as multi parts."""
    import pyogrio.raw
    import shapely

    geoms = np.array([to_map_geometry(g, frame) for g in lay.geometries], dtype=object)
    kinds = {g.geom_type for g in geoms}
    multi = {k.removeprefix("Multi") for k in kinds}
    promote = len(kinds) > 1 and len(multi) == 1  # LineString and MultiLineString: all Multi
    kind = kinds.pop() if len(kinds) == 1 else "Multi" + multi.pop() if promote else "Unknown"
    names = list(lay.fields)
    data = [np.asarray(lay.fields[n]) for n in names]
    for n, d in zip(names, data):
        if len(d) != len(geoms):
            raise ValueError(f"layer {lay.name}: field {n} has {len(d)} values for {len(geoms)} geometries")
    with warnings.catch_warnings():  # slope coordinates have no CRS: said in docs/flow_outputs.md
        warnings.filterwarnings("ignore", message="'crs' was not provided")
        pyogrio.raw.write(
            str(tmp),
            shapely.to_wkb(geoms) if len(geoms) else np.array([], dtype=object),
            data,
            names,
            layer=lay.name,
            driver="GPKG",
            geometry_type=kind if len(geoms) else "Unknown",
            crs=frame.crs if frame is not None else None,
            append=tmp.exists(),
            promote_to_multi=promote or None,
        )
