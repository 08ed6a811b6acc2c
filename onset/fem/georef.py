"""Georeferenced outputs of a field on the mesh: a GeoTIFF on a north-up map grid and VTU files
whose points are map coordinates (docs/site.md).

``write_geotiff(path, mesh, values, frame)`` resamples a P1 field (one value per node: linear
inside each triangle) or a P0 field (one value per cell) at the centres of a north-up grid of
the map (cell ``resolution`` in map metres, default half the mesh's median edge length times
cos(theta); the grid's corner on a multiple of it), through the site frame: a grid centre
(E, N) is taken to the slope point ``frame.to_slope((E, N))``, located in the mesh and
interpolated there; a centre outside the mesh is nodata. The CRS of the frame is written into
the file. Without a frame the grid is laid in the slope frame itself (x1 east-ward, x2
north-ward, no CRS).

``write_vtu(path, mesh, frame, point_data, cell_data)`` writes the mesh with points
(E, N, z) on the bed plane (``SiteFrame.to_map_3d``) and the vectors of ``vector_names`` in map
components (vE, vN, vz), so ParaView or a GIS shows it where it is.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from onset.mesh.geometry import Mesh
from onset.model.site import SiteFrame, map_points, map_vectors
from onset.outdir import write_atomically

from .quadrature import barycentric_coordinates

NODATA = -9999.0
MAX_PIXELS = 100_000_000  # one GeoTIFF of float32: 400 MB


def field_location(mesh: Mesh, values: np.ndarray, location: str = "auto") -> str:
    """ "node" (P1) or "cell" (P0) for values of that length; a length that fits neither is an error."""
    n_nodes, n_cells = mesh.p.shape[1], mesh.t.shape[1]
    if location == "auto":
        location = "node" if len(values) == n_nodes else "cell" if len(values) == n_cells else "?"
    expected = {"node": n_nodes, "cell": n_cells}.get(location)
    if expected != len(values):
        raise ValueError(f"{len(values)} values for a mesh of {n_nodes} nodes and {n_cells} cells")
    return location


def sample_at(mesh: Mesh, values: np.ndarray, points: np.ndarray, location: str = "auto") -> np.ndarray:
    """A P1 (node) or P0 (cell) field at slope points (n, 2); NaN outside the mesh."""
    from matplotlib.tri import Triangulation

    values = np.asarray(values, dtype=float)
    location = field_location(mesh, values, location)
    tri = Triangulation(mesh.p[0], mesh.p[1], mesh.t.T)
    cell = tri.get_trifinder()(points[:, 0], points[:, 1])
    out = np.full(len(points), np.nan)
    found = cell >= 0
    c = cell[found]
    if location == "cell":
        out[found] = values[c]
        return out
    verts = mesh.p[:, mesh.t[:, c]].transpose(2, 1, 0)  # (n, 3, 2)
    lam = barycentric_coordinates(verts, points[found])
    out[found] = np.einsum("nk,nk->n", lam, values[mesh.t[:, c]].T)
    return out


def map_grid(mesh: Mesh, frame: SiteFrame | None, resolution: float | None = None):
    """(west, north, resolution, nx, ny) of the north-up grid covering the mesh on the map."""
    corners = frame.to_map(mesh.p.T) if frame is not None else mesh.p.T
    if resolution is None:
        edges = np.linalg.norm(mesh.p[:, mesh.t[0]] - mesh.p[:, mesh.t[1]], axis=0)
        resolution = 0.5 * float(np.median(edges)) * (math.cos(frame.theta) if frame is not None else 1.0)
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0, got {resolution}")
    (w, s), (e, n) = corners.min(axis=0), corners.max(axis=0)
    w, n = math.floor(w / resolution) * resolution, math.ceil(n / resolution) * resolution  # whole cells
    nx = max(1, int(math.ceil((e - w) / resolution)))
    ny = max(1, int(math.ceil((n - s) / resolution)))
    return float(w), float(n), float(resolution), nx, ny


def resample_to_grid(mesh, values, frame=None, resolution=None, location="auto"):
    """(array (ny, nx) from north to south with NaN outside the mesh, (west, north, resolution))."""
    west, north, res, nx, ny = map_grid(mesh, frame, resolution)
    E, N = np.meshgrid(west + res * (np.arange(nx) + 0.5), north - res * (np.arange(ny) + 0.5))
    q = np.stack([E.ravel(), N.ravel()], axis=1)
    slope_points = frame.to_slope(q) if frame is not None else q
    return sample_at(mesh, values, slope_points, location).reshape(ny, nx), (west, north, res)


def write_geotiff(
    path,
    mesh: Mesh,
    values,
    frame: SiteFrame | None = None,
    resolution: float | None = None,
    location: str = "auto",
    description: str = "",
    units: str = "",
) -> Path:
    """Write a field on the mesh (P1 node values or P0 cell values) as a single-band float32
    GeoTIFF on the map grid (nodata = -9999 outside the mesh), atomically; returns the path.
    ``description`` and ``units`` ("m", "m/s", "Pa", "s", "1" for a ratio) are written as the
    band's description and unit type (GDAL's metadata, shown by QGIS), and as the tags
    ``units`` and ``nodata`` of the band."""
    import rasterio
    from affine import Affine

    grid, (west, north, res) = resample_to_grid(mesh, values, frame, resolution, location)
    path = Path(path)
    profile = dict(
        driver="GTiff",
        width=grid.shape[1],
        height=grid.shape[0],
        count=1,
        dtype="float32",
        crs=frame.crs if frame is not None else None,
        transform=Affine(res, 0.0, west, 0.0, -res, north),
        nodata=NODATA,
        compress="deflate",
    )

    def write(tmp: Path) -> None:
        with rasterio.open(tmp, "w", **profile) as ds:
            ds.write(np.where(np.isnan(grid), NODATA, grid).astype("float32"), 1)
            if description:
                ds.set_band_description(1, description)
            if units:
                ds.units = (units,)
            ds.update_tags(1, units=units or "unknown", nodata=repr(NODATA), quantity=description or "")

    return write_atomically(path, write)


def write_vtu(
    path,
    mesh: Mesh,
    frame: SiteFrame | None = None,
    point_data: dict | None = None,
    cell_data: dict | None = None,
    vector_names: tuple[str, ...] = ("u", "velocity"),
    heights=None,
) -> Path:
    """Write the mesh as VTU with map points (E, N, z) (slope points (x1, x2, 0) without a
    frame; ``heights``: a bed's nodal heights b (m), the points then on the bed, z = z0 + b on a
    horizontal site frame); the point or cell fields named in ``vector_names`` ((n, dim)
    slope-plane vectors) are written in map components (vE, vN, vz). Atomic; returns the path."""
    import meshio

    def convert(data):
        out = {}
        for name, v in (data or {}).items():
            v = np.asarray(v, dtype=float)
            out[name] = map_vectors(v, frame) if name in vector_names and v.ndim == 2 else v
        return out

    dim = mesh.p.shape[0]
    m = meshio.Mesh(
        map_points(mesh.p.T, frame, heights),
        [("line" if dim == 1 else "triangle", mesh.t.T.astype(np.int64))],
        point_data=convert(point_data),
        cell_data={k: [v] for k, v in convert(cell_data).items()},
    )
    return write_atomically(Path(path), lambda tmp: meshio.write(tmp, m, file_format="vtu"))
