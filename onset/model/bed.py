"""The bed under the layer: a surface given by its height b over the mesh plane (SI units).

The mesh lives in a reference plane, the plane of ``[slope]`` (angle theta, usually 0 with a
bed: the horizontal). The bed is the surface x3 = b(x1, x2) above it (m, normal to the reference
plane; with theta = 0 the elevation z(x, y)). The thickness h is measured normal to the bed. On a
mesh the bed is taken piecewise linear (its nodal values): every cell is a flat facet with its own
slope (``onset.fem.bed``); b = 0 is the plane model exactly.

    [bed]   expression = "..."   b as a function of x, y (m; x, y the mesh coordinates, m)
            file = "bed.tif"     a DEM of elevations on the site's map (GeoTIFF or ESRI ASCII)
            max_slope = 70       steepest facet allowed (deg): a cliff steeper than this is refused
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from .errors import ProblemError
from .expression import compile_expression
from .validate import check_range

DEFAULT_MAX_SLOPE = 70.0  # deg: steeper facets are cliffs, outside a shallow model
SLOPE_STEP = 0.01  # half step of the central differences of the bed's slope at a point, per domain.mesh_size


@dataclass(frozen=True)
class Bed:
    """A bed given by ``expression`` (b(x, y) in m over the mesh coordinates) or ``file`` (a DEM
    on the site's map; read by ``onset.model.bed_dem``). ``max_slope`` (deg, 0 < . < 90): the
    steepest facet (relative to the reference plane) the problem accepts."""

    expression: str | None = None
    file: str | None = None
    max_slope: float = DEFAULT_MAX_SLOPE

    def __post_init__(self):
        if (self.expression is None) == (self.file is None):
            raise ProblemError("bed: give exactly one of 'expression' or 'file'")
        check_range("bed.max_slope", self.max_slope, 0.0, 90.0, lo_open=True, hi_open=True)
        if self.expression is not None:
            _compiled(self.expression)  # a bad expression is refused on construction

    def heights(self, x: np.ndarray, y: np.ndarray | None = None) -> np.ndarray:
        """b at points (m), from the expression (``file`` beds: ``onset.model.bed_dem``)."""
        if self.expression is None:
            raise ProblemError("bed.file: the DEM is read through the problem (bed_heights)")
        x = np.asarray(x, dtype=float)
        y = np.zeros_like(x) if y is None else np.asarray(y, dtype=float)
        with _named_bed():
            b = np.broadcast_to(np.asarray(_compiled(self.expression)(x, y), dtype=float), x.shape)
        bad = ~np.isfinite(b)
        if bad.any():
            k = int(np.flatnonzero(bad.ravel())[0])
            raise ProblemError(
                f"bed.expression: not a finite height at x = {x.ravel()[k]:.6g}, y = {y.ravel()[k]:.6g} m"
            )
        return np.array(b, dtype=float)


@contextmanager
def _named_bed():
    """The expression reader's errors, named after the bed's key (it names thickness.expression)."""
    try:
        yield
    except ProblemError as exc:
        raise ProblemError(str(exc).replace("thickness.expression", "bed.expression", 1)) from None


def _compiled(expression: str):
    with _named_bed():
        return compile_expression(expression)


def bed_heights(bed: Bed, x: np.ndarray, y: np.ndarray | None = None, resolve=None, site=None) -> np.ndarray:
    """The bed's height b (m) at mesh points (x, y) (m): from the expression, or from the DEM of
    ``file`` on the site's map (``resolve`` turns the file name into a path; ``site`` the frame)."""
    if bed.expression is not None:
        return bed.heights(x, y)
    from .bed_dem import dem_heights

    return dem_heights(bed.file, x, y, resolve, site)


def bed_normal_cosine(problem, x: np.ndarray, y: np.ndarray | None = None) -> np.ndarray:
    """cos(alpha) at points (x, y) (m) of the mesh plane: alpha the angle between the bed's normal
    and the vertical (the gravity), so that a depth d measured vertically is the thickness
    h = d cos(alpha) normal to the bed. With gravity g (sin theta, 0, -cos theta) in the reference
    frame and the bed's normal (-c1, -c2, 1) / J (c = grad b, J = sqrt(1 + |c|^2)):

        cos(alpha) = (cos theta + c1 sin theta) / J       (= g_n / g, the facet formula)

    c is the bed's own slope at the point (the DEM's bilinear surface or the expression), by
    central differences of half step SLOPE_STEP * domain.mesh_size (a hundredth of a cell: relief
    finer than that is finer than the mesh's facets too, and map coordinates of 1e5-1e6 m round
    the DEM's bilinear weights to ~1e-10 m, which a step of 1e-3 m would turn into 1e-8 of slope):
    exact on a plane, the mean of the two sides across a DEM pixel's edge. b = 0 gives cos(theta),
    the plane model's conversion."""
    x = np.asarray(x, dtype=float)
    y = np.zeros_like(x) if y is None else np.asarray(y, dtype=float)
    bed, d = problem.bed, SLOPE_STEP * problem.domain.mesh_size

    def b(px, py):
        return bed_heights(bed, px, py, resolve=problem.resolve, site=problem.site)

    c1 = (b(x + d, y) - b(x - d, y)) / (2 * d)
    c2 = (b(x, y + d) - b(x, y - d)) / (2 * d)
    theta = problem.slope.angle_radians
    return (np.cos(theta) + c1 * np.sin(theta)) / np.sqrt(1.0 + c1 * c1 + c2 * c2)


def check_bed_frame(bed: Bed | None, angle_degrees: float, site) -> None:
    """The reference-plane rule of a problem with a bed (docs/bed.md): a DEM (``file``) needs a
    site and the horizontal as reference plane (slope.angle = 0; the mesh is the site's horizontal
    frame); an expression on a site too (its map outputs place the mesh plane on the map); a
    plane fitted by slope.dem is not a bed. (A survey depth measured vertically is turned normal
    to the bed: ``bed_normal_cosine``.)"""
    if bed is None:
        return
    if site is not None and site.plane_fit is not None:
        raise ProblemError("slope.dem: fits a plane to a DEM; with a [bed] give the DEM as bed.file instead")
    if bed.file is not None and site is None:
        raise ProblemError("bed.file: needs a [site] (a DEM is in map coordinates)")
    if site is not None and angle_degrees != 0.0:
        key = "bed.file" if bed.file is not None else "bed.expression"
        raise ProblemError(
            f"slope.angle: must be 0 with {key} on a [site] (the mesh is the site's horizontal frame and the bed "
            f"gives the slope), got {angle_degrees:g} deg"
        )
