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

from dataclasses import dataclass

import numpy as np

from .errors import ProblemError
from .expression import compile_expression
from .validate import check_range

DEFAULT_MAX_SLOPE = 70.0  # deg: steeper facets are cliffs, outside a shallow model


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
            compile_expression(self.expression)  # a bad expression is refused on construction

    def heights(self, x: np.ndarray, y: np.ndarray | None = None) -> np.ndarray:
        """b at points (m), from the expression (``file`` beds: ``onset.model.bed_dem``)."""
        if self.expression is None:
            raise ProblemError("bed.file: the DEM is read through the problem (bed_heights)")
        x = np.asarray(x, dtype=float)
        y = np.zeros_like(x) if y is None else np.asarray(y, dtype=float)
        b = np.broadcast_to(np.asarray(compile_expression(self.expression)(x, y), dtype=float), x.shape)
        bad = ~np.isfinite(b)
        if bad.any():
            k = int(np.flatnonzero(bad.ravel())[0])
            raise ProblemError(
                f"bed.expression: not a finite height at x = {x.ravel()[k]:.6g}, y = {y.ravel()[k]:.6g} m"
            )
        return np.array(b, dtype=float)


def bed_heights(bed: Bed, x: np.ndarray, y: np.ndarray | None = None, resolve=None, site=None) -> np.ndarray:
    """The bed's height b (m) at mesh points (x, y) (m): from the expression, or from the DEM of
    ``file`` on the site's map (``resolve`` turns the file name into a path; ``site`` the frame)."""
    if bed.expression is not None:
        return bed.heights(x, y)
    raise ProblemError("bed.file: DEM beds are not read yet")
