"""The site frame: map coordinates (easting, northing, elevation) <-> the slope frame (x1, x2).

Conventions (docs/site.md derives them):

- The map is the horizontal projection, east E and north N in metres (the coordinates of the
  survey files and of a problem file with a ``[site]`` table); z is the elevation (m).
- ``azimuth_degrees`` a is the downslope direction, clockwise from north (0 = north,
  90 = east, 180 = south). The horizontal unit vector downslope is d = (sin a, cos a) and the
  one across is c = (-cos a, sin a): d turned a quarter turn counter-clockwise seen from above,
  so that (x1, x2, x3) is right-handed with x3 the upward normal of the slope.
- ``origin`` is the map point (E0, N0) that is the slope point (0, 0), at elevation z0.
- The slope frame measures lengths in the inclined plane. A slope point (x1, x2) is the 3D
  point O + x1 (cos(theta) d, -sin(theta)) + x2 (c, 0), so

      (E, N) = (E0, N0) + x1 cos(theta) d + x2 c,     z = z0 - x1 sin(theta),
      x1 = ((E, N) - (E0, N0)) . d / cos(theta),      x2 = ((E, N) - (E0, N0)) . c.

  A map distance along the fall line is cos(theta) times the slope distance (x1 is stretched
  by 1 / cos(theta) from the map); across the slope they are equal; a map area is cos(theta)
  times the area in the slope plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ProblemError
from .validate import check_finite, check_range


@dataclass(frozen=True)
class PlaneFit:
    """A least-squares plane z = z0 + b (E - E0) + c (N - N0) through a DEM of the bed.

    angle_degrees = atan(sqrt(b^2 + c^2)); azimuth_degrees = the direction of -grad z, clockwise
    from north; rms_misfit and max_misfit are the vertical residuals |z - plane| (m) over the
    ``points`` DEM cells used (those inside the domain); ``tolerance`` is the largest max_misfit
    accepted (m); ``elevation`` is z of the plane at ``at`` (E, N).
    """

    file: str
    angle_degrees: float
    azimuth_degrees: float
    rms_misfit: float
    max_misfit: float
    points: int
    tolerance: float
    at: tuple[float, float]
    elevation: float


@dataclass(frozen=True)
class SiteFrame:
    """The map frame of a site: downslope azimuth (degrees clockwise from north), origin (E0, N0)
    (m) and its elevation z0 (m), the coordinate reference system (``crs``, e.g. "EPSG:32632",
    or None), and the slope angle theta (degrees; a ``Problem`` sets it from its slope).

    ``to_slope`` and ``to_map`` convert points of shape (..., 2); see the module docstring for
    the formulas.
    """

    azimuth_degrees: float
    origin: tuple[float, float] = (0.0, 0.0)
    origin_elevation: float = 0.0
    crs: str | None = None
    angle_degrees: float | None = None
    plane_fit: PlaneFit | None = None
    pixel_size: float | None = None  # map m: the cell of the GeoTIFF outputs (None: from the mesh)

    def __post_init__(self):
        check_range("site.azimuth", self.azimuth_degrees, -360.0, 360.0)
        for c in self.origin:
            check_finite("site.origin", c)
        check_finite("site.origin", self.origin_elevation)
        if self.angle_degrees is not None:
            check_range("slope.angle", self.angle_degrees, 0.0, 90.0, hi_open=True)
        if self.pixel_size is not None:
            check_range("site.pixel_size", self.pixel_size, 0.0, 1e5, lo_open=True)

    @property
    def theta(self) -> float:
        if self.angle_degrees is None:
            raise ProblemError("site: the slope angle is not set (a Problem sets it from slope.angle)")
        return math.radians(self.angle_degrees)

    @property
    def downslope(self) -> np.ndarray:
        """d = (sin a, cos a): the horizontal unit vector downslope, in (E, N)."""
        a = math.radians(self.azimuth_degrees)
        return np.array([math.sin(a), math.cos(a)])

    @property
    def across(self) -> np.ndarray:
        """c = (-cos a, sin a): the unit vector of x2, in (E, N)."""
        a = math.radians(self.azimuth_degrees)
        return np.array([-math.cos(a), math.sin(a)])

    def to_slope(self, points) -> np.ndarray:
        """Map points (E, N) (..., 2) -> slope points (x1, x2) (..., 2), m."""
        q = np.asarray(points, dtype=float) - np.asarray(self.origin)
        x1 = q @ self.downslope / math.cos(self.theta)
        x2 = q @ self.across
        return np.stack([x1, x2], axis=-1)

    def to_map(self, points) -> np.ndarray:
        """Slope points (x1, x2) (..., 2) -> map points (E, N) (..., 2), m."""
        x = np.asarray(points, dtype=float)
        x1, x2 = x[..., 0:1], x[..., 1:2]
        return np.asarray(self.origin) + x1 * math.cos(self.theta) * self.downslope + x2 * self.across

    def elevation(self, points) -> np.ndarray:
        """z (m) of slope points (..., 2) on the plane of the bed: z0 - x1 sin(theta)."""
        x = np.asarray(points, dtype=float)
        return self.origin_elevation - x[..., 0] * math.sin(self.theta)

    def to_map_3d(self, points, heights=None) -> np.ndarray:
        """Slope points (..., 2) -> (E, N, z) (..., 3) on the bed plane (for VTU points); with
        ``heights`` b (...,) (m, a bed's height normal to the reference plane) the point b above
        it: (E, N) + b sin(theta) d and z + b cos(theta) (z = z0 + b on a horizontal frame)."""
        en, z = self.to_map(points), self.elevation(points)
        if heights is not None:
            b = np.asarray(heights, dtype=float)
            en = en + (b * math.sin(self.theta))[..., None] * self.downslope
            z = z + b * math.cos(self.theta)
        return np.concatenate([en, z[..., None]], axis=-1)

    def map_vector(self, vectors) -> np.ndarray:
        """Slope-plane vectors (v1, v2) (..., 2) -> their 3D components (vE, vN, vz) (..., 3)."""
        v = np.asarray(vectors, dtype=float)
        v1, v2 = v[..., 0:1], v[..., 1:2]
        horiz = v1 * math.cos(self.theta) * self.downslope + v2 * self.across
        return np.concatenate([horiz, -v1 * math.sin(self.theta)], axis=-1)


def map_points(points, frame: SiteFrame | None, heights=None) -> np.ndarray:
    """Points (n, dim) of a mesh as (n, 3) for a VTU file: (E, N, z) on the bed plane with a
    site frame, (x1, x2, 0) in the slope frame without one; with ``heights`` (n,) (a bed's nodal
    heights b, m) the points on the bed (``SiteFrame.to_map_3d``; x3 = b without a frame)."""
    p = np.asarray(points, dtype=float)
    if frame is None:
        out = np.zeros((p.shape[0], 3))
        out[:, : p.shape[1]] = p
        if heights is not None:
            out[:, p.shape[1]] = heights
        return out
    if p.shape[1] != 2:
        raise ProblemError("site: map coordinates need a 2D mesh")
    return frame.to_map_3d(p, heights)


def map_vectors(vectors, frame: SiteFrame | None) -> np.ndarray:
    """Vectors (n, dim) in the slope frame as (n, 3): (vE, vN, vz) with a site frame."""
    v = np.asarray(vectors, dtype=float)
    if frame is None:
        out = np.zeros((v.shape[0], 3))
        out[:, : v.shape[1]] = v
        return out
    return frame.map_vector(v)


def fit_plane(east, north, z, file: str = "", tolerance: float = math.inf, at=None) -> PlaneFit:
    """Least-squares plane through DEM samples (m): z ~ z0 + b (E - Em) + c (N - Nm).

    tan(theta) = sqrt(b^2 + c^2), downslope azimuth = atan2(-b, -c) (clockwise from north);
    the misfits are the vertical residuals. ``at`` (E, N) is where ``elevation`` is evaluated
    (default the centroid of the samples).
    """
    e, n, z = (np.asarray(a, dtype=float).ravel() for a in (east, north, z))
    if e.size < 3:
        raise ProblemError(f"slope.dem: {file}: {e.size} DEM cells over the domain, a plane needs 3")
    em, nm = e.mean(), n.mean()
    A = np.stack([np.ones_like(e), e - em, n - nm], axis=1)
    if np.linalg.matrix_rank(A) < 3:
        raise ProblemError(f"slope.dem: {file}: the DEM cells over the domain are on one line")
    coef, *_ = np.linalg.lstsq(A, z, rcond=None)
    res = z - A @ coef
    z0, b, c = coef
    at = (em, nm) if at is None else (float(at[0]), float(at[1]))
    return PlaneFit(
        file=file,
        angle_degrees=math.degrees(math.atan(math.hypot(b, c))),
        azimuth_degrees=math.degrees(math.atan2(-b, -c)) % 360.0,
        rms_misfit=float(np.sqrt(np.mean(res**2))),
        max_misfit=float(np.max(np.abs(res))),
        points=int(e.size),
        tolerance=float(tolerance),
        at=at,
        elevation=float(z0 + b * (at[0] - em) + c * (at[1] - nm)),
    )
