"""Thickness fields h(x) >= 0 (m): from a problem's [thickness] table, vectorised.

A thickness is either a function of position (uniform, dome, expression, and the survey kinds
raster and points, interpolated from a file: ``onset.model.survey``) or values attached to a
mesh (file: one value per cell, or per node). Both are turned into numbers at quadrature points
by ``onset.fem``; only a function of position can follow an adaptive refinement.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .enclosure import (
    dome_paraboloid,
    dome_quadratic_remainder_range,
    dome_range,
    dome_remainder_range,
    grid_range,
    grid_remainder_range,
    points_range,
    points_remainder_range,
)
from .errors import ProblemError
from .expression import compile_expression
from .flow_state import is_flow_output, read_flow_thickness
from .problem import SURVEY_KINDS, Thickness
from .survey import GridData, bilinear, read_grid, read_points, same_crs, scattered_linear
from .validate import MAX_THICKNESS

# A thickness file holds one number per line (per cell or per node of a mesh of at most
# ``max_cells`` cells, see onset.mesh): no line of a number needs more than 64 bytes.
MAX_THICKNESS_FILE_BYTES = 64 * 4_000_000


@dataclass(frozen=True)
class ThicknessFunction:
    """h(x) as a vectorised function of points of shape (..., dim), and, where the formula allows,
    ``cell_range``: vertices (m, nv, dim) of convex cells -> (h_min, h_max) (m,) each, a proved
    enclosure of h on every cell (``onset.model.enclosure``); None: only samples are known.
    ``remainder_range``: (vertices, vertex values hv (m, nv)) -> a proved (e_min, e_max) of
    e = h - h_I on every cell, h_I the affine interpolant of hv; None: only samples are known.
    ``quadratic_remainder_range``: (vertices, hv, h at the edge midpoints) -> a proved range of
    r = h - h_Q, h_Q the quadratic interpolant; None: bounded from ``remainder_range`` if any.
    ``positive_part_of``: where h = max(q, 0) with q one quadratic polynomial (a dome): vertices
    (m, nv, dim) -> q at the vertices (m, nv) and at the edge midpoints (m, ne); None otherwise.
    ``interpolates_data``: h interpolates survey data (a raster, scattered points, values on a
    mesh), so its gradient jumps along every data cell or triangle edge. ``discontinuous``: h itself
    jumps there (values per cell of a data mesh): a cell's vertices and edge points are evaluated
    from inside the cell (``onset.fem.thickness.values_in_cells``)."""

    func: Callable[[np.ndarray, np.ndarray], np.ndarray]
    description: str = ""
    cell_range: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    remainder_range: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    quadratic_remainder_range: Callable[..., tuple[np.ndarray, np.ndarray]] | None = None
    positive_part_of: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    interpolates_data: bool = False
    discontinuous: bool = False

    def __call__(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=float)
        x = points[..., 0]
        y = points[..., 1] if points.shape[-1] > 1 else np.zeros_like(x)
        h = np.asarray(self.func(x, y), dtype=float)
        if not np.all(np.isfinite(h)):
            raise ProblemError(f"thickness: {self.description} is not finite on the domain")
        if np.any(h < 0):
            raise ProblemError(f"thickness: {self.description} is negative on the domain (min {h.min():.3g} m)")
        if np.any(h > MAX_THICKNESS):
            raise ProblemError(
                f"thickness: {self.description} reaches {h.max():.3g} m on the domain, "
                f"beyond the physical range (<= {MAX_THICKNESS:g} m)"
            )
        return h


MESH_LOCATIONS = ("cell", "node", "auto", "cell-to-node")


@dataclass(frozen=True)
class MeshThickness:
    """h given on a mesh: ``cell`` values (P0, one per cell) or ``node`` values (P1); "cell-to-node":
    values per cell read as their area-weighted mean at the nodes (P1: a flow's continuous surface,
    the interpolant whose contour is its front; ``onset.model.flow_state``)."""

    values: np.ndarray
    location: str = "auto"  # one of MESH_LOCATIONS ("auto": decided by the mesh's sizes)

    def __post_init__(self):
        v = np.asarray(self.values, dtype=float)
        if self.location not in MESH_LOCATIONS:
            raise ValueError(f"location must be one of {MESH_LOCATIONS}")
        if not np.all(np.isfinite(v)):
            raise ProblemError("thickness: values are not finite")
        if np.any(v < 0):
            raise ProblemError(f"thickness: negative value {v.min():.3g} m")
        if np.any(v > MAX_THICKNESS):
            raise ProblemError(
                f"thickness: value {v.max():.3g} m is beyond the physical range (<= {MAX_THICKNESS:g} m)"
            )


def uniform(value: float) -> ThicknessFunction:
    def cells(verts):
        return np.full(len(verts), float(value)), np.full(len(verts), float(value))

    def remainders(verts, hv, h_mid=None):  # h = h_I = h_Q exactly
        return np.zeros(len(verts)), np.zeros(len(verts))

    return ThicknessFunction(
        lambda x, y: np.full(np.broadcast(x, y).shape, float(value)),
        f"uniform {value} m",
        cells,
        remainders,
        remainders,
    )


def dome(center, radius: float, height: float, dim: int = 2) -> ThicknessFunction:
    """Paraboloid cap h = height * max(0, 1 - |x - c|^2 / radius^2) (a parabola on an interval)."""
    cx, cy = center

    def f(x, y):
        r2 = (x - cx) ** 2 + ((y - cy) ** 2 if dim == 2 else 0.0)
        return height * np.maximum(0.0, 1.0 - r2 / radius**2)

    def cells(verts):
        return dome_range(verts, (cx, cy), radius, height)

    def remainders(verts, hv):
        return dome_remainder_range(verts, (cx, cy), radius, height, hv)

    def quadratic_remainders(verts, hv, h_mid):
        return dome_quadratic_remainder_range(verts, (cx, cy), radius, height, hv, h_mid)

    def paraboloid(verts):  # h = max(q, 0)
        return dome_paraboloid(verts, (cx, cy), radius, height)

    return ThicknessFunction(
        f, f"dome (height {height} m, radius {radius} m)", cells, remainders, quadratic_remainders, paraboloid
    )


def thickness_from_spec(spec: Thickness, dim: int = 2, resolve=None):
    """A ThicknessFunction (uniform, dome, expression, raster, points) or MeshThickness (file)."""
    if spec.kind == "uniform":
        return uniform(spec.value)
    if spec.kind == "dome":
        return dome(spec.center, spec.radius, spec.height, dim)
    if spec.kind == "expression":
        return ThicknessFunction(compile_expression(spec.expression), f"expression {spec.expression!r}")
    if spec.kind in SURVEY_KINDS:
        return survey_thickness(spec, resolve)
    if spec.kind == "release":
        from .release import release_thickness

        return release_thickness(spec, resolve)
    if spec.kind == "file":
        path = resolve(spec.file) if resolve else spec.file
        return MeshThickness(read_thickness_file(path), "cell-to-node" if is_flow_output(path) else "auto")
    raise ProblemError(f"thickness.kind: {spec.kind!r}")


def problem_thickness(problem, dim: int | None = None):
    """``thickness_from_spec`` of a problem's [thickness]; over a [bed], depths measured vertically
    (``thickness.measured = "vertical"``) are turned into the thickness normal to the bed,
    h = d cos(alpha(x)) with alpha the bed's inclination to the horizontal at the point
    (``onset.model.bed.bed_normal_cosine``). The factor varies with x, so the result has no proved
    ranges and is sampled as an expression is."""
    th = thickness_from_spec(problem.thickness, problem.domain.dim if dim is None else dim, resolve=problem.resolve)
    if problem.bed is None or problem.thickness.measured != "vertical" or not isinstance(th, ThicknessFunction):
        return th
    from .bed import bed_normal_cosine

    def func(x, y):
        return bed_normal_cosine(problem, x, y) * th.func(x, y)

    return ThicknessFunction(
        func,
        f"{th.description} (vertical depths x cos of the bed's slope)",
        interpolates_data=th.interpolates_data,
        discontinuous=th.discontinuous,
    )


def read_thickness_file(path) -> np.ndarray:
    """The values of a thickness file (m): one number per line (text), a 1D ``.npy`` array, or the
    thickness per cell of a flow's state or snapshot (``onset.model.flow_state``).

    A table of several columns, an empty file, a file larger than ``MAX_THICKNESS_FILE_BYTES``
    or a value that is not a number is a ProblemError naming ``thickness.file``.
    """
    import warnings

    from .inputs import regular_file

    size = regular_file(path, "thickness.file").st_size  # not a device, pipe or folder
    if size > MAX_THICKNESS_FILE_BYTES:
        raise ProblemError(
            f"thickness.file: {path} is {size} bytes, more than one value per cell of the "
            f"largest mesh needs ({MAX_THICKNESS_FILE_BYTES} bytes)"
        )
    try:
        if is_flow_output(path):
            return read_flow_thickness(path)
        if str(path).endswith(".npy"):
            vals = np.load(path, allow_pickle=False)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # "input contained no data": refused below
                vals = np.loadtxt(path, ndmin=2, dtype=float)
    except (OSError, ValueError, EOFError) as exc:
        why = " ".join(str(getattr(exc, "strerror", None) or exc).split())
        raise ProblemError(f"thickness.file: cannot read {path} ({why})") from None
    if vals.ndim == 2 and vals.shape[1] == 1:
        vals = vals[:, 0]
    if vals.ndim != 1:
        raise ProblemError(
            f"thickness.file: {path} holds a table of shape {vals.shape}; give one value per line "
            "(per mesh cell or per mesh node)"
        )
    if vals.size == 0:
        raise ProblemError(f"thickness.file: {path} holds no values")
    if not np.issubdtype(vals.dtype, np.number) or np.issubdtype(vals.dtype, np.complexfloating):
        raise ProblemError(f"thickness.file: {path} does not hold real numbers")
    return vals.astype(float)


def survey_thickness(spec: Thickness, resolve=None, key: str = "thickness.file") -> ThicknessFunction:
    """h(x) interpolated from a survey file (kind "raster": bilinear, "points": linear on the
    Delaunay triangulation); slope points are taken to the file's coordinates by
    ``survey_coordinates`` (the site's map, the slope frame itself, or a local grid placed by
    ``spec.transform``). ``outside`` = "error": a point outside the data (or on nodata) is a
    ProblemError; "zero": h = 0 there. ``measured`` = "vertical": h = cos(theta) * the file's
    vertical depth. ``key`` names the file's key in messages."""
    name = spec.raster if spec.kind == "release" else spec.file
    path = resolve(name) if resolve else name
    frame = spec.frame
    raster = spec.kind in ("raster", "release")
    if raster:
        data = read_grid(path, key, spec.band)
        interpolate = bilinear
    else:
        data = read_points(path, key)
        interpolate = scattered_linear
    values = data.values if isinstance(data, GridData) else data.h
    local = spec.coordinates == "slope" or spec.transform is not None
    _check_survey_values(path, values, getattr(data, "crs", None), frame, key, local)
    factor = math.cos(frame.theta) if spec.measured == "vertical" else 1.0
    to_file = survey_coordinates(spec)
    on_map = frame is not None and not local

    def h(x, y):
        pts = np.stack(np.broadcast_arrays(x, y), axis=-1)
        q = to_file(pts)
        val, missing = interpolate(data, q[..., 0], q[..., 1])
        if spec.outside == "error" and np.any(missing):
            _raise_outside(path, q[missing], missing.size, on_map, key)
        return factor * val

    def cells(verts):
        q = to_file(_planar(verts))
        lo, hi = (grid_range if raster else points_range)(data, q[..., 0], q[..., 1])
        return factor * lo, factor * hi

    def remainders(verts, hv):
        q = to_file(_planar(verts))
        lo, hi = (grid_remainder_range if raster else points_remainder_range)(data, q, hv / factor)
        return factor * lo, factor * hi

    return ThicknessFunction(h, f"{spec.kind} {Path(path).name}", cells, remainders, None, interpolates_data=True)


def survey_coordinates(spec: Thickness):
    """The map from slope points (..., 2) to the coordinates of the survey file (..., 2): the
    site's map (``frame.to_map``) by default; the identity for ``coordinates = "slope"`` or
    without a site; with ``transform`` = (a, b, c, d, e, f) the local (x, y) of the file with
    (E, N) = A (x, y) + (c, f), A = [[a, b], [d, e]], so (x, y) = A^-1 ((E, N) - (c, f)). Every
    one is affine, so a convex cell stays convex in the file's coordinates."""
    frame = spec.frame
    if frame is None or spec.coordinates == "slope":
        return lambda p: np.asarray(p, dtype=float)
    if spec.transform is None:
        return frame.to_map
    a, b, c, d, e, f = spec.transform
    inverse = np.linalg.inv(np.array([[a, b], [d, e]]))
    shift = np.array([c, f])
    return lambda p: (frame.to_map(p) - shift) @ inverse.T


def _planar(verts) -> np.ndarray:
    """Cell vertices (m, nv, dim) as points (m, nv, 2) (an interval: y = 0)."""
    v = np.asarray(verts, dtype=float)
    if v.shape[-1] == 1:
        v = np.concatenate([v, np.zeros_like(v)], axis=-1)
    return v


def _check_survey_values(path, values, crs, frame, key: str = "thickness.file", local: bool = False) -> None:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        raise ProblemError(f"{key}: {path} has no data (every value is nodata)")
    if finite.min() < 0:
        raise ProblemError(f"{key}: {path} has a negative thickness ({finite.min():.4g} m)")
    if crs is not None:
        if local:
            raise ProblemError(
                f"{key}: {path} is georeferenced ({crs}), but thickness.coordinates / thickness.transform "
                "say it is a local survey: remove them to read it in map coordinates"
            )
        if frame is None:
            raise ProblemError(
                f"{key}: {path} is georeferenced ({crs}): add a [site] (azimuth, origin) "
                "to place the slope frame on the map"
            )
        if frame.crs is not None and not same_crs(crs, frame.crs):
            raise ProblemError(f"{key}: {path} is in {crs}, the site in {frame.crs} (site.crs)")


def _raise_outside(path, points, total: int, on_map: bool, key: str = "thickness.file"):
    e, n = points[0]
    where = f"(E, N) = ({e:.2f}, {n:.2f})" if on_map else f"(x, y) = ({e:.4g}, {n:.4g})"
    raise ProblemError(
        f"{key}: {len(points)} of {total} points of the domain are outside the data of {path} "
        f"or on nodata, e.g. {where}; set thickness.outside = 'zero' to take h = 0 there"
    )
