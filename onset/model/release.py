"""Release areas: a thickness given by polygons of a vector file (``[thickness] kind = "release"``).

Each polygon P_k of the layer carries a thickness: either its attribute t_k (m, the field
``thickness.field``, default "thickness"), so that

    h(x) = t_k  for x in P_k,      h(x) = 0  outside every polygon,

or, with ``thickness.raster``, the survey raster h_r (bilinear, ``onset.model.survey``) inside the
polygons and 0 outside: h(x) = h_r(x) 1[x in union P_k]. Polygons must not overlap (then h is
well defined); their coordinates are the site's map coordinates (slope coordinates without a
site), and the file's CRS is checked against the site's.

Proved ranges on a cell T (for the certified bounds, ``ThicknessFunction.cell_range``): with
"covered" = T inside the union of the polygons and "touched" = T meets a polygon,

    h_max(T) = max over the touched polygons of t_k   (the raster's proved maximum on T),  0 if none,
    h_min(T) = min over the touched polygons of t_k   (the raster's proved minimum) if covered, else 0,

and the remainder e = h - h_I of the affine interpolant h_I of vertex values hv lies in
[h_min - max hv, h_max - min hv] (the raster's own proved remainder on covered cells).
"""

from __future__ import annotations

import numpy as np

from .errors import ProblemError
from .problem import Thickness
from .validate import MAX_THICKNESS
from .vector import POLYGONS, check_vector_crs, number_field, read_layer


def release_polygons(spec: Thickness, resolve=None):
    """(polygons in the file's coordinates, thickness per polygon (m) or None with a raster)."""
    import shapely

    path = resolve(spec.file) if resolve else spec.file
    frame = spec.frame
    vl = read_layer(path, "thickness.file", spec.layer, POLYGONS)
    check_vector_crs("thickness.file", path, vl.crs, frame.crs if frame else None, frame is not None)
    polys = list(vl.geometries)
    t = None
    if spec.raster is None:
        t = number_field(vl, "thickness.field", spec.field, path, required=True)
        for i, v in enumerate(t):
            if not np.isfinite(v) or v < 0 or v > MAX_THICKNESS:
                raise ProblemError(
                    f"thickness.field: {path} feature {i}: {spec.field} = {v!r} is not a thickness "
                    f"in [0, {MAX_THICKNESS:g}] m"
                )
    areas = np.array([p.area for p in polys])
    union = shapely.union_all(polys)
    if areas.sum() - union.area > 1e-9 * areas.sum():
        raise ProblemError(f"thickness.file: {path}: release polygons overlap (h would have two values there)")
    return polys, t


def release_thickness(spec: Thickness, resolve=None):
    """The ThicknessFunction of release areas (module docstring)."""
    import shapely

    from .thickness import ThicknessFunction, _planar, survey_thickness

    polys, t = release_polygons(spec, resolve)
    frame = spec.frame
    on_map = frame is not None and spec.coordinates == "map"  # site.coordinates = "slope": slope points
    to_vec = frame.to_map if on_map else (lambda p: np.asarray(p, dtype=float))
    union = shapely.union_all(polys)
    shapely.prepare(union)
    for p in polys:
        shapely.prepare(p)
    raster = survey_thickness(spec, resolve, key="thickness.raster") if spec.raster is not None else None

    def h(x, y):
        pts = np.stack(np.broadcast_arrays(x, y), axis=-1)
        q = to_vec(pts)
        out = np.zeros(q.shape[:-1])
        if raster is not None:  # the raster only inside the polygons (it need not cover the rest)
            inside = shapely.contains_xy(union, q[..., 0], q[..., 1])
            if np.any(inside):
                out[inside] = raster.func(pts[..., 0][inside], pts[..., 1][inside])
            return out
        for p, tk in zip(polys, t):
            out = np.where(shapely.contains_xy(p, q[..., 0], q[..., 1]), tk, out)
        return out

    def shapes(verts):  # cells (m, 3, dim) as polygons, edges (m, 2, dim) as segments (the static bound's facets)
        q = to_vec(_planar(verts))
        return shapely.linestrings(q) if q.shape[-2] == 2 else shapely.polygons(q)

    def cells(verts):
        cell = shapes(verts)
        covered = shapely.covers(union, cell)
        touched = np.stack([shapely.intersects(p, cell) for p in polys])  # (k, m)
        if raster is not None:
            lo, hi = raster.cell_range(verts)
            return np.where(covered, lo, 0.0), np.where(touched.any(axis=0), hi, 0.0)
        tk = np.asarray(t)[:, None]
        hi = np.where(touched, tk, 0.0).max(axis=0)
        lo = np.where(touched, tk, np.inf).min(axis=0)
        return np.where(covered, lo, 0.0), hi

    def remainders(verts, hv):
        lo, hi = cells(verts)
        e_lo, e_hi = lo - hv.max(axis=1), hi - hv.min(axis=1)
        if raster is not None:
            covered = shapely.covers(union, shapes(verts))
            if np.any(covered):
                r_lo, r_hi = raster.remainder_range(verts[covered], hv[covered])
                e_lo[covered], e_hi[covered] = np.maximum(e_lo[covered], r_lo), np.minimum(e_hi[covered], r_hi)
        return e_lo, e_hi

    name = f"release {spec.file}" + (f" x raster {spec.raster}" if raster is not None else "")
    return ThicknessFunction(h, name, cells, remainders, None, interpolates_data=raster is not None)
