"""Survey data: rasters (ESRI ASCII grids, GeoTIFF) and scattered points (CSV), and their
interpolants, as functions of position (docs/site.md).

- A raster is read with rasterio (any single-band, north-up GDAL raster: ``.asc``, ``.tif``).
  Its values sit at the cell centres; between centres the interpolant is **bilinear**
  (exact for a + b x + c y + d x y); in the outer half cell, between the last centres and the
  edge of the raster, it is constant along the normal to the edge (the bilinear value at the
  nearest point of the centres' rectangle). A nodata cell is missing data: with
  ``outside = "zero"`` its value is taken as 0 in the interpolation (the deposit tapers to its
  edge), with ``outside = "error"`` a point whose bilinear stencil puts a weight on it is an error.
- Points are a CSV file of x, y, h: linear interpolation on the Delaunay triangulation of the
  points (scipy's ``LinearNDInterpolator``; exact for a + b x + c y); a row without a value (an
  empty field or nan) is nodata and left out.
- Outside the data (beyond the raster's edge, outside the points' convex hull, or on nodata):
  ``outside = "error"`` (the default) raises ProblemError, ``outside = "zero"`` gives h = 0.

Coordinates are those of the file: map coordinates (E, N) with a site frame, the slope frame
without one. Files are read once (cached on path, size and modification time).
"""

from __future__ import annotations

import csv
import functools
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ProblemError
from .geometry import domain_polygon
from .inputs import read_bytes, read_text, regular_file

OUTSIDE_RULES = ("error", "zero")
MAX_RASTER_PIXELS = 50_000_000  # 400 MB of float64 values: a survey finer than any mesh can use
MAX_POINTS = 2_000_000  # scattered samples of a CSV
MAX_POINTS_FILE_BYTES = 200 * MAX_POINTS  # bytes of a points CSV (a line of x, y, h needs less than 200)
MAX_ASCII_GRID_BYTES = 1 << 30  # an ESRI ASCII grid is checked in memory


@dataclass(frozen=True, eq=False)
class GridData:
    """A raster: cell-centre coordinates ``x`` (nx,) and ``y`` (ny,) ascending (m), ``values``
    (ny, nx) with NaN on nodata, the cell size (dx, dy) (m) and the CRS (a string, or None)."""

    file: str
    x: np.ndarray
    y: np.ndarray
    values: np.ndarray
    cell: tuple[float, float]
    crs: str | None = None
    units: str = ""  # the band's unit type as the file states it ("m", "ft", ...; "" when it says none)
    resolution: float = 0.0  # half the spacing of the stored number type at the largest |value| (m for a DEM)

    @property
    def footprint(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the raster's cells (m)."""
        dx, dy = self.cell
        return (self.x[0] - dx / 2, self.x[-1] + dx / 2, self.y[0] - dy / 2, self.y[-1] + dy / 2)

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(X, Y) of every cell centre, (ny, nx) each."""
        return np.meshgrid(self.x, self.y)


@dataclass(frozen=True, eq=False)
class PointData:
    """Scattered samples: positions ``xy`` (n, 2) (m) and values ``h`` (n,)."""

    file: str
    xy: np.ndarray
    h: np.ndarray


def read_grid(path, key: str = "thickness.file", band: int = 1, ascii_float64: bool = False) -> GridData:
    """Read band ``band`` of a raster (ESRI ASCII grid, GeoTIFF, any GDAL format) with rasterio.
    ``ascii_float64``: an ESRI ASCII grid's decimals read as float64 (GDAL's default is float32,
    7 digits: 0.1 mm on elevations of 1000 m; a DEM of a plane then stays a plane)."""
    path = Path(path)
    st = regular_file(path, key)  # not a device, pipe or folder (onset.model.inputs)
    return _read_grid_cached(str(path), st.st_mtime_ns, st.st_size, key, band, ascii_float64)


@functools.lru_cache(maxsize=16)
def _read_grid_cached(path: str, _mtime: int, _size: int, key: str, band: int, ascii_float64: bool) -> GridData:
    import rasterio
    from rasterio.errors import RasterioError

    options = {"AAIGRID_DATATYPE": "Float64"} if ascii_float64 else {}
    try:
        with rasterio.Env(**options), rasterio.open(path) as ds:
            if not 1 <= band <= ds.count:
                raise ProblemError(f"{key}: {path} has {ds.count} band(s), band {band} asked")
            check_raster_size(ds.width, ds.height, path, key)  # from the header, before the pixels
            if ds.driver == "AAIGrid":
                check_ascii_grid(path, ds.width * ds.height, key)
            tr = ds.transform
            data = ds.read(band, masked=True)
            crs = ds.crs.to_string() if ds.crs else None
            units = (ds.units[band - 1] or "") if ds.units else ""
            dtype = np.dtype(ds.dtypes[band - 1])
    except RasterioError as exc:
        raise ProblemError(f"{key}: cannot read {path} as a raster ({exc})") from None
    if tr.b != 0 or tr.d != 0 or tr.a <= 0 or tr.e >= 0:
        raise ProblemError(f"{key}: {path} is not a north-up raster (rotated or flipped geotransform {tuple(tr)[:6]})")
    ny, nx = data.shape
    if nx < 2 or ny < 2:
        raise ProblemError(f"{key}: {path} has {ny} x {nx} cells; bilinear interpolation needs at least 2 x 2")
    values = np.ma.filled(data.astype(float), np.nan)[::-1].copy()  # rows from south to north
    values[~np.isfinite(values)] = np.nan
    dx, dy = tr.a, -tr.e
    x = tr.c + dx * (np.arange(nx) + 0.5)
    y = tr.f - dy * (np.arange(ny) + 0.5)
    grid = GridData(
        file=path,
        x=x,
        y=y[::-1].copy(),
        values=values,
        cell=(dx, dy),
        crs=crs,
        units=units,
        resolution=storage_resolution(dtype, values),
    )
    for a in (grid.x, grid.y, grid.values):
        a.setflags(write=False)
    return grid


def storage_resolution(dtype: np.dtype, values: np.ndarray) -> float:
    """The quantisation of a raster's stored values: half the gap between neighbouring numbers of
    its type at the largest |value| (a float32 elevation of 500 m is stored to 3.1e-5 m, an integer
    to 0.5 of its unit; float64 to 5.7e-14 m). Every stored value is within this of the number the
    file's writer meant."""
    finite = values[np.isfinite(values)]
    top = float(np.max(np.abs(finite), initial=0.0))
    if np.issubdtype(dtype, np.floating):
        return 0.5 * float(np.spacing(dtype.type(top)))
    return 0.5


def check_raster_size(width: int, height: int, path, key: str) -> None:
    """Refuse a raster declaring more than MAX_RASTER_PIXELS pixels (read from its header)."""
    if width * height > MAX_RASTER_PIXELS:
        raise ProblemError(
            f"{key}: {path} declares {height} x {width} pixels, above the limit of {MAX_RASTER_PIXELS} "
            "(resample it to a coarser grid)"
        )


_ASC_HEADER = re.compile(rb"[ \t]*([A-Za-z_]+)[ \t]+(\S+)[ \t]*\r?\n")
_NOT_NUMERIC = re.compile(rb"[^-+.0-9eE \t\r\n]")


def check_ascii_grid(path, n_values: int, key: str) -> None:
    """Refuse an ESRI ASCII grid whose values are not all numbers, or not ``n_values`` of them
    (GDAL reads a word such as ``abc`` as 0). Linear in the file's size."""
    raw = read_bytes(path, key, MAX_ASCII_GRID_BYTES)
    pos = 0
    while m := _ASC_HEADER.match(raw, pos):
        pos = m.end()
    bad = _NOT_NUMERIC.search(raw, pos)
    if bad is not None:
        start = max(raw.rfind(b" ", pos, bad.start()), raw.rfind(b"\n", pos, bad.start())) + 1
        word = raw[start:].split(None, 1)[0].decode("utf-8", "replace")[:40]
        line = raw.count(b"\n", 0, bad.start()) + 1
        raise ProblemError(f"{key}: {path} line {line}: the grid value {word!r} is not a number")
    b = np.frombuffer(raw, dtype=np.uint8, offset=pos)
    space = (b == 32) | (b == 9) | (b == 10) | (b == 13)
    n = int(np.count_nonzero(~space[1:] & space[:-1])) + int(b.size > 0 and not space[0])
    if n != n_values:
        raise ProblemError(f"{key}: {path}: {n} grid values, its header declares {n_values}")


def bilinear(grid: GridData, xq, yq, extrapolate: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(values, missing) at points (xq, yq) (any equal shapes): the bilinear interpolant of the
    cell-centre values, nodata taken as 0; ``missing`` marks points outside the raster or whose
    stencil puts a positive weight on a nodata cell. In the outer half cell the value is constant
    along the edge's normal, or with ``extrapolate`` the bilinear form of the last cell continued
    there (exact for a + b x + c y + d x y up to the raster's edge: a DEM's slope kept)."""
    xq, yq = np.broadcast_arrays(np.asarray(xq, dtype=float), np.asarray(yq, dtype=float))
    x0, x1, y0, y1 = grid.footprint
    outside = ~((xq >= x0) & (xq <= x1) & (yq >= y0) & (yq <= y1))
    ix, tx = _cell_index(grid.x, xq, not extrapolate)
    iy, ty = _cell_index(grid.y, yq, not extrapolate)
    v = grid.values
    nodata = np.isnan(v)
    filled = np.where(nodata, 0.0, v)
    w = ((1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty)
    corners = ((iy, ix), (iy, ix + 1), (iy + 1, ix), (iy + 1, ix + 1))
    val = sum(wk * filled[c] for wk, c in zip(w, corners))
    on_nodata = sum((wk != 0) & nodata[c] for wk, c in zip(w, corners)) > 0
    return np.where(outside, 0.0, val), outside | on_nodata


def _cell_index(centres: np.ndarray, q: np.ndarray, clip: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Index i of the interval [c_i, c_i+1] holding q (clamped) and the local coordinate, in
    [0, 1] (``clip``) or continued beyond the first and last centres."""
    i = np.clip(np.searchsorted(centres, q, side="right") - 1, 0, len(centres) - 2)
    t = (q - centres[i]) / (centres[i + 1] - centres[i])
    return i, (np.clip(t, 0.0, 1.0) if clip else t)


def read_points(path, key: str = "thickness.file") -> PointData:
    """Read a CSV of x, y, h (a header naming the columns x|easting, y|northing, h|thickness, or
    three unnamed numeric columns in that order; '#' starts a comment line)."""
    path = Path(path)
    st = regular_file(path, key, MAX_POINTS_FILE_BYTES)
    return _read_points_cached(str(path), st.st_mtime_ns, st.st_size, key)


_COLUMN_NAMES = {"x": ("x", "easting", "e"), "y": ("y", "northing", "n"), "h": ("h", "thickness", "value")}


@functools.lru_cache(maxsize=16)
def _read_points_cached(path: str, _mtime: int, _size: int, key: str) -> PointData:
    text = read_text(path, key, MAX_POINTS_FILE_BYTES)  # a BOM dropped
    try:
        rows = [r for r in csv.reader(io.StringIO(text, newline="")) if r and not r[0].lstrip().startswith("#")]
    except csv.Error as exc:
        raise ProblemError(f"{key}: cannot read {path} as CSV ({exc})") from None
    if len(rows) > MAX_POINTS + 1:
        raise ProblemError(f"{key}: {path} has {len(rows)} rows, above the limit of {MAX_POINTS} points")
    if not rows:
        raise ProblemError(f"{key}: {path} has no rows")
    columns, first = _csv_columns(rows[0], path, key)
    table = np.full((len(rows) - first, 3), np.nan)
    for i, row in enumerate(rows[first:]):
        if len(row) < max(columns) + 1:
            raise ProblemError(f"{key}: {path} line {i + 1 + first}: {len(row)} columns, expected x, y, h")
        for j, c in enumerate(columns):
            table[i, j] = _csv_number(row[c], j == 2, path, i + 1 + first, key)
    xy, h = table[:, :2], table[:, 2]
    if not np.all(np.isfinite(xy)):
        raise ProblemError(f"{key}: {path}: a point has no x or y, or an infinite one")
    if np.any(np.isinf(h)):
        line = int(np.flatnonzero(np.isinf(h))[0]) + 1 + first
        raise ProblemError(f"{key}: {path} line {line}: h is infinite (give a number, or leave it empty for nodata)")
    keep = np.isfinite(h)
    return _checked_points(PointData(file=path, xy=xy[keep], h=h[keep]), key)


def _csv_columns(header, path, key) -> tuple[tuple[int, int, int], int]:
    """Indices of the x, y, h columns and the first data row (1 after a header, else 0)."""
    names = [c.strip().lower() for c in header]
    try:
        [float(c) for c in names[:3]]
        if len(names) != 3:
            raise ProblemError(f"{key}: {path}: {len(names)} unnamed columns, expected x, y, h (or a header)")
        return (0, 1, 2), 0
    except ValueError:
        pass
    idx = []
    for col, aliases in _COLUMN_NAMES.items():
        hits = [i for i, n in enumerate(names) if n in aliases]
        if len(hits) != 1:
            raise ProblemError(f"{key}: {path}: the header {header} needs one column {col} (one of {aliases})")
        idx.append(hits[0])
    return tuple(idx), 1


def _csv_number(text: str, may_be_empty: bool, path, line: int, key) -> float:
    text = text.strip()
    if may_be_empty and text.lower() in ("", "nan", "nodata"):
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise ProblemError(f"{key}: {path} line {line}: {text!r} is not a number") from None


def _checked_points(pts: PointData, key: str) -> PointData:
    if len(pts.h) < 3:
        raise ProblemError(f"{key}: {pts.file}: {len(pts.h)} points with a value; linear interpolation needs 3")
    _, first, counts = np.unique(pts.xy, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        p = pts.xy[first[counts > 1][0]]
        raise ProblemError(f"{key}: {pts.file}: the point ({p[0]:.6g}, {p[1]:.6g}) appears more than once")
    scale = float(np.abs(pts.xy).max()) or 1.0  # scaled first: huge coordinates do not overflow
    spread = pts.xy / scale - (pts.xy / scale).mean(axis=0)
    if np.linalg.matrix_rank(spread, tol=1e-12 * max(1e-300, float(np.abs(spread).max()))) < 2:
        raise ProblemError(f"{key}: {pts.file}: the points are on one line (no triangle to interpolate on)")
    return pts


@functools.lru_cache(maxsize=16)
def _interpolator(pts: PointData):
    from scipy.interpolate import LinearNDInterpolator

    return LinearNDInterpolator(pts.xy, pts.h, fill_value=np.nan)


def delaunay(pts: PointData):
    """The Delaunay triangulation (scipy.spatial.Delaunay) that ``scattered_linear`` interpolates on."""
    return _interpolator(pts).tri


def scattered_linear(pts: PointData, xq, yq) -> tuple[np.ndarray, np.ndarray]:
    """(values, missing) at points (xq, yq): the piecewise-linear interpolant on the Delaunay
    triangulation of the samples; ``missing`` marks points outside their convex hull."""
    xq, yq = np.broadcast_arrays(np.asarray(xq, dtype=float), np.asarray(yq, dtype=float))
    val = _interpolator(pts)(xq, yq)
    missing = ~np.isfinite(val)
    # a convex combination of samples >= 0 is >= 0: a negative value is the barycentric weights'
    # round-off (seen: -5e-17 m on a thinning rim), so it is the interpolant's value 0
    floor = 0.0 if np.all(pts.h >= 0) else -np.inf
    return np.where(missing, 0.0, np.maximum(val, floor)), missing


@functools.lru_cache(maxsize=64)
def same_crs(a: str, b: str) -> bool:
    """Whether two CRS descriptions (EPSG codes, WKT, PROJ strings) name the same system."""
    from rasterio.crs import CRS

    return CRS.from_user_input(a) == CRS.from_user_input(b)


def check_crs(key: str, text: str) -> str:
    """A CRS description rasterio understands ("EPSG:32632", WKT, PROJ), as given."""
    from rasterio.crs import CRS
    from rasterio.errors import CRSError

    try:
        CRS.from_user_input(text)
    except CRSError as exc:
        raise ProblemError(f"{key}: {text!r} is not a coordinate reference system ({exc})") from None
    return text


def domain_samples(domain, max_points: int = 40000) -> np.ndarray:
    """Points (n, 2) of a generated domain (slope frame) where a survey is checked: its boundary
    sampled at mesh_size and a grid of spacing mesh_size inside (coarser past ``max_points``)."""
    if domain.dim == 1:
        n = max(2, int(math.ceil(domain.length / domain.mesh_size)) + 1)
        x = domain.origin[0] + np.linspace(0.0, domain.length, min(n, max_points))
        return np.stack([x, np.zeros_like(x)], axis=1)
    import shapely

    poly = domain_polygon(domain)
    x0, y0, x1, y1 = poly.bounds
    step = max(domain.mesh_size, math.sqrt((x1 - x0) * (y1 - y0) / max_points))
    rings = [poly.exterior, *poly.interiors]
    edge = np.concatenate([np.asarray(shapely.segmentize(r, step).coords)[:, :2] for r in rings])
    X, Y = np.meshgrid(np.arange(x0, x1, step) + step / 2, np.arange(y0, y1, step) + step / 2)
    inside = shapely.contains_xy(poly, X, Y)
    return np.concatenate([edge, np.stack([X[inside], Y[inside]], axis=1)])
