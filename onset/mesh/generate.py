"""Meshes of the plan-view domain (intervals and triangles), as scikit-fem meshes.

Nothing here knows about materials. ``build_mesh`` turns a ``Domain`` (and the
walls, which must lie on mesh edges) into a ``skfem.MeshLine`` or
``skfem.MeshTri``: structured tensor meshes for intervals and rectangles,
Shewchuk's Triangle (through the ``triangle`` package) for discs and polygons
with holes and interior wall segments, and meshio for mesh files (gmsh ``.msh``,
VTU, XDMF, ...).

Before anything is allocated, ``check_cell_budget`` estimates the number of cells (from the
domain's length or area and the mesh size; for a mesh file from the file's size, then from
its cell count) and refuses a mesh above ``[domain] max_cells`` (default ``DEFAULT_MAX_CELLS``;
the commands' ``--max-cells`` overrides it) with a one-line ``ProblemError`` naming the key.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import skfem

from onset.model import Domain, ProblemError, Wall
from onset.model.geometry import domain_polygon
from onset.model.inputs import regular_file

from .geometry import Mesh, cell_measures
from .walls import param_on_segment, walls_resolved

# Default cell limit. A P1 factor of a rectangle peaked at 206 MB (12 s) at 1.0e4 cells and 958 MB
# (107 s) at 1.0e5 cells, 118 MB of it the imports (python benchmarks/memory_per_cell.py, shared 2-core
# machine): about 9 kB per cell. 2.5e5 cells is then about 2.3 GB and several minutes: the most a
# workstation should be asked for without the user saying so ([domain] max_cells, --max-cells).
DEFAULT_MAX_CELLS = 250_000
# A triangle quality mesh ('pq30a', maximum area sqrt(3)/4 s^2) has 1.56 to 1.59 times as many
# cells as the area divided by that maximum area (measured on two discs and two polygons).
TRIANGLE_FILL = 1.6
# Bytes a cell takes at most in a mesh file (ASCII gmsh / VTU with its share of the nodes):
# a file of B bytes holds at least about B / 200 cells.
MESH_FILE_BYTES_PER_CELL = 200
# Every vertex of a polygon (or of its holes, or a wall's end) is a node of Triangle's mesh, and the
# quality constraint grades the mesh around closely spaced ones: a 200000-vertex polygon with a
# coarse mesh_size gave 1.1e6 triangles (5.5 per vertex). Each vertex counts 6 cells more.
VERTEX_CELLS = 6
# A VTU file declares its cell count in its first bytes (NumberOfCells="N"); read before the file.
VTU_HEADER_BYTES = 1 << 16


def max_cells_of(domain: Domain) -> int:
    return DEFAULT_MAX_CELLS if domain.max_cells is None else int(domain.max_cells)


def _too_many(key: str, estimate: float, limit: int, what: str) -> ProblemError:
    fix = "a coarser mesh file" if key == "domain.file" else "a larger domain.mesh_size"
    return ProblemError(
        f"{key}: {what} gives about {estimate:.3g} cells, above the limit of {limit} "
        f"({fix}, or raise the limit with [domain] max_cells or --max-cells)"
    )


def estimate_cells(domain: Domain, walls: tuple[Wall, ...] = ()) -> float:
    """Cells a generated mesh of ``domain`` will have: exact for structured meshes (intervals,
    rectangles without walls), ``TRIANGLE_FILL`` area / (sqrt(3)/4 mesh_size^2) for Triangle's
    (a rectangle with walls may need it), and at least perimeter / mesh_size."""
    s = domain.mesh_size
    if domain.shape == "interval":
        return math.ceil(domain.length / s) + len(walls)
    if domain.shape == "rectangle" and not walls:
        return 2.0 * math.ceil(domain.length / s) * math.ceil(domain.width / s)
    if domain.shape == "disc":
        area, perimeter = math.pi * domain.radius**2, 2 * math.pi * domain.radius
    else:
        poly = domain_polygon(domain)
        area, perimeter = poly.area, poly.length
    vertices = len(domain.vertices or ()) + sum(len(h) for h in (domain.holes or ())) + 2 * len(walls)
    return max(TRIANGLE_FILL * area / (math.sqrt(3) / 4 * s**2), perimeter / s) + VERTEX_CELLS * vertices


def declared_cells(path) -> int | None:
    """The cell count a VTU file declares in its header (the sum over its pieces; None for other
    formats or when the header does not say), read without reading the file's data."""
    if not str(path).lower().endswith(".vtu"):
        return None
    import re

    with open(path, "rb") as fh:
        head = fh.read(VTU_HEADER_BYTES)
    counts = [int(n) for n in re.findall(rb'NumberOfCells\s*=\s*"\s*(\d{1,30})\s*"', head)]
    return sum(counts) if counts else None


def check_cell_budget(domain: Domain, resolve=None, walls: tuple[Wall, ...] = ()) -> None:
    """Refuse (ProblemError naming the key) a mesh estimated above the domain's cell limit."""
    limit = max_cells_of(domain)
    if domain.shape == "mesh":
        path = resolve(domain.file) if resolve else domain.file
        size = regular_file(path, "domain.file").st_size  # not a device, pipe or folder
        if size / MESH_FILE_BYTES_PER_CELL > limit:
            raise _too_many("domain.file", size / MESH_FILE_BYTES_PER_CELL, limit, f"a mesh file of {size} bytes")
        declared = declared_cells(path)
        if declared is not None and declared > limit:
            raise _too_many("domain.file", declared, limit, f"a mesh file declaring {declared} cells")
        return
    est = estimate_cells(domain, walls)
    if est > limit:
        raise _too_many("domain.mesh_size", est, limit, f"mesh_size = {domain.mesh_size:g} m on this {domain.shape}")


# ---------------------------------------------------------------------------
# generation
# ---------------------------------------------------------------------------
def build_mesh(domain: Domain, walls: tuple[Wall, ...] = (), resolve=None) -> Mesh:
    """Mesh the domain so that every wall runs along mesh edges (or, in 1D, sits on a node).

    Refuses a mesh above the cell limit before allocating it (``check_cell_budget``)."""
    check_cell_budget(domain, resolve, walls)
    if domain.shape == "interval":
        n = max(1, int(math.ceil(domain.length / domain.mesh_size)))
        x = domain.origin[0] + np.linspace(0.0, domain.length, n + 1)
        extra = [w.start[0] for w in walls]
        if extra:
            x = _merge_points(x, np.array(extra), tol=1e-9 * domain.length)
        return skfem.MeshLine(x)
    if domain.shape == "rectangle":
        mesh = structured_rectangle(domain.length, domain.width, domain.mesh_size, domain.origin)
        inside = parts_inside(domain_polygon(domain), walls)
        if all(walls_resolved(mesh, inside)):
            return mesh
        return triangulate(domain_polygon(domain), domain.mesh_size, inside)
    if domain.shape in ("disc", "polygon"):
        polygon = domain_polygon(domain)
        return triangulate(polygon, domain.mesh_size, parts_inside(polygon, walls))
    if domain.shape == "mesh":
        path = resolve(domain.file) if resolve else domain.file
        mesh = read_mesh(path, max_cells=max_cells_of(domain))
        for i, ok in enumerate(walls_resolved(mesh, walls)):
            if not ok:
                raise ProblemError(f"walls[{i}].segment: does not run along edges of the mesh {path}")
        return mesh
    raise ProblemError(f"domain.shape: {domain.shape!r}")


def parts_inside(polygon, walls: tuple[Wall, ...]) -> tuple[Wall, ...]:
    """The walls clipped to the domain (a wall may cross its boundary: the part outside holds no
    material and changes nothing); a wall crossing it several times gives several pieces. The mesh
    nodes on a piece are the nodes on the wall, so ``wall_nodes`` of the whole wall finds them."""
    from shapely.geometry import LineString

    tol = 1e-9 * max(1.0, max(abs(c) for c in polygon.bounds))
    area = polygon.buffer(tol)
    out = []
    for w in walls:
        line = LineString([w.start, w.end])
        if area.covers(line):
            out.append(w)
            continue
        g = polygon.intersection(line)
        for piece in getattr(g, "geoms", [g]):
            if piece.geom_type == "LineString" and piece.length > tol:
                c = list(piece.coords)
                out.append(dataclasses.replace(w, start=tuple(c[0]), end=tuple(c[-1])))
    return tuple(out)


def structured_rectangle(length: float, width: float, mesh_size: float, origin=(0.0, 0.0)) -> skfem.MeshTri:
    """Tensor mesh of [x0, x0+length] x [y0, y0+width], every cell split along the same diagonal."""
    nx = max(1, int(math.ceil(length / mesh_size)))
    ny = max(1, int(math.ceil(width / mesh_size)))
    x = origin[0] + np.linspace(0.0, length, nx + 1)
    y = origin[1] + np.linspace(0.0, width, ny + 1)
    return skfem.MeshTri.init_tensor(x, y)


def structured_interval(length: float, n: int, origin: float = 0.0) -> skfem.MeshLine:
    return skfem.MeshLine(origin + np.linspace(0.0, length, n + 1))


def triangulate(polygon, mesh_size: float, walls: tuple[Wall, ...] = (), min_angle: float = 30.0) -> skfem.MeshTri:
    """Quality triangulation (Triangle, 'pq') of a shapely polygon with holes and wall segments."""
    import triangle as tr
    from shapely.geometry import Point

    rings = [np.asarray(polygon.exterior.coords)[:-1]] + [np.asarray(r.coords)[:-1] for r in polygon.interiors]
    wall_pts = [np.array([w.start, w.end], dtype=float) for w in walls]
    cuts_on = _end_points_on_edges(wall_pts)
    verts, segs = [], []

    def add_chain(points, closed):
        pts = np.asarray(points, dtype=float)
        m = len(pts)
        ends = range(m if closed else m - 1)
        for k in ends:
            a, b = pts[k], pts[(k + 1) % m]
            cuts = np.unique(np.clip([0.0, 1.0, *cuts_on(a, b)], 0, 1))  # at wall end points on the edge
            for t0, t1 in zip(cuts[:-1], cuts[1:]):
                p0, p1 = a + t0 * (b - a), a + t1 * (b - a)
                n = max(1, int(math.ceil(np.linalg.norm(p1 - p0) / mesh_size)))
                for s in range(n):
                    verts.append(p0 + (p1 - p0) * s / n)
                    segs.append((len(verts) - 1, len(verts)))
        if not closed:
            verts.append(pts[-1])

    for ring in rings:
        start = len(verts)
        add_chain(ring, closed=True)
        segs[-1] = (segs[-1][0], start)
    for wp in wall_pts:
        start = len(verts)
        add_chain(wp, closed=False)
    V = np.array(verts)
    S = np.array(segs, dtype=int)
    V, S = _dedupe(V, S, tol=1e-10 * max(1.0, np.abs(V).max()))
    data = {"vertices": V, "segments": S}
    holes = [
        np.asarray(Point(*r.representative_point().coords[0]).coords[0])
        for r in (_hole_polygon(h) for h in polygon.interiors)
    ]
    if holes:
        data["holes"] = np.array(holes)
    area = math.sqrt(3) / 4 * mesh_size**2
    out = tr.triangulate(data, f"pq{min_angle:g}a{area:.12g}Q")
    if "triangles" not in out or len(out["triangles"]) == 0:
        raise ProblemError("domain: the mesh generator produced no triangles")
    return skfem.MeshTri(out["vertices"].T.copy(), out["triangles"].T.copy())


def _end_points_on_edges(wall_pts: list[np.ndarray]):
    """``params(a, b)``: the parameters t in [0, 1] of the wall end points lying on the segment
    [a, b] (``param_on_segment``'s test), found through a k-d tree of the end points (only those
    within half the segment's length of its midpoint are tested): linear in the number of walls
    for short segments, where a test of every end point on every edge was quadratic."""
    if not wall_pts:
        return lambda a, b: []
    from scipy.spatial import cKDTree

    Q = np.vstack(wall_pts)
    tree = cKDTree(Q)

    def params(a, b):
        L = float(np.linalg.norm(b - a))
        near = tree.query_ball_point(0.5 * (a + b), 0.5 * L * (1 + 1e-6) + 1e-9 * L)
        found = (param_on_segment(Q[i], a, b) for i in near)
        return [t for t in found if t is not None]

    return params


def read_mesh(path, max_cells: int = DEFAULT_MAX_CELLS) -> Mesh:
    """Read a triangle (or line) mesh file with meshio; z coordinates must be constant.

    Every failure is a ProblemError naming ``domain.file``: an unreadable or foreign file (meshio's
    own messages and its ``sys.exit`` are caught), non-finite coordinates, a cell index out of
    range, more than ``max_cells`` cells, degenerate triangles.
    """
    regular_file(path, "domain.file")  # not a device, pipe or folder
    declared = declared_cells(path)
    if declared is not None and declared > max_cells:  # before meshio allocates them
        raise ProblemError(
            f"domain.file: mesh {path} has {declared} cells, above the limit of {max_cells} "
            "(declared in its header; raise the limit with [domain] max_cells or --max-cells)"
        )
    m = _meshio_read(path)
    pts = np.asarray(m.points, dtype=float)
    if pts.ndim != 2 or pts.shape[0] == 0 or not np.all(np.isfinite(pts)):
        raise ProblemError(f"domain.file: mesh {path} has no points, or coordinates that are not finite numbers")
    tri = [np.asarray(c.data) for c in m.cells if c.type == "triangle"]
    lines = [np.asarray(c.data) for c in m.cells if c.type == "line"]
    cells = tri or lines
    if not cells:
        raise ProblemError(f"domain.file: mesh {path} has no triangles")
    t = np.vstack(cells)
    if len(t) > max_cells:
        raise ProblemError(
            f"domain.file: mesh {path} has {len(t)} cells, above the limit of {max_cells} "
            "(raise it with [domain] max_cells or --max-cells)"
        )
    if t.size == 0 or not np.issubdtype(t.dtype, np.integer) or t.min() < 0 or t.max() >= len(pts):
        raise ProblemError(f"domain.file: mesh {path} has a cell whose node index is out of range 0..{len(pts) - 1}")
    if not tri:
        return skfem.MeshLine(np.unique(pts[:, 0]))
    xy = pts[:, :2]
    if pts.shape[1] > 2 and np.ptp(pts[:, 2]) > 1e-12 * max(1.0, np.ptp(xy)):
        raise ProblemError(f"domain.file: mesh {path} is not planar (z varies)")
    used = np.unique(t)
    remap = -np.ones(len(xy), dtype=int)
    remap[used] = np.arange(len(used))
    mesh = skfem.MeshTri(xy[used].T.copy(), remap[t].T.copy())
    if np.any(cell_measures(mesh) <= 1e-14 * np.ptp(xy) ** 2):
        raise ProblemError(f"domain.file: mesh {path} has degenerate triangles")
    check_triangulation(mesh.p, mesh.t, f"domain.file: mesh {path}")
    return mesh


def check_triangulation(p: np.ndarray, t: np.ndarray, what: str) -> None:
    """Refuse triangles (``t`` (3, m) into points ``p`` (2, n)) that are not a triangulation of a
    plane region: a triangle given twice, an edge of more than two triangles, two triangles on the
    same side of their shared edge (they overlap), or triangles overlapping elsewhere (a vertex
    inside another triangle: matplotlib's triangle finder, what the plots use, refuses them)."""
    tri = np.sort(t.T, axis=1)
    if len(np.unique(tri, axis=0)) < len(tri):
        raise ProblemError(f"{what} has a triangle given twice (duplicate triangles)")
    # orient every triangle counter-clockwise, then every interior edge must be met once each way
    a, b, c = (p[:, t[k]] for k in range(3))
    ccw = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) > 0
    tt = np.where(ccw, t, t[[0, 2, 1]])
    directed = np.concatenate([tt[[0, 1]], tt[[1, 2]], tt[[2, 0]]], axis=1).T
    _, counts = np.unique(directed, axis=0, return_counts=True)
    if np.any(counts > 1):
        raise ProblemError(f"{what} has overlapping triangles (two on the same side of an edge)")
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    if np.any(counts > 2):
        raise ProblemError(f"{what} has an edge shared by more than two triangles (overlapping triangles)")
    import matplotlib.tri as mtri

    try:
        mtri.Triangulation(p[0], p[1], tt.T).get_trifinder()
    except (RuntimeError, ValueError):
        raise ProblemError(f"{what} has overlapping triangles") from None


def _meshio_read(path):
    """meshio.read with its printed messages and its sys.exit turned into one ProblemError."""
    import contextlib
    import io

    import meshio

    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            return meshio.read(path)
    except (Exception, SystemExit) as exc:  # meshio raises many types, and exits on a foreign file
        why = " ".join((str(exc) if not isinstance(exc, SystemExit) else "").split() + said.getvalue().split())
        raise ProblemError(f"domain.file: cannot read mesh {path} ({why or type(exc).__name__})") from None


def _merge_points(x, extra, tol):
    allx = np.sort(np.concatenate([x, extra]))
    keep = np.concatenate([[True], np.diff(allx) > tol])
    return allx[keep]


def _dedupe(V, S, tol):
    key = np.round(V / tol).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()
    V2 = V[first]
    S2 = inv[S]
    S2 = S2[S2[:, 0] != S2[:, 1]]
    S2 = np.unique(np.sort(S2, axis=1), axis=0)
    return V2, S2


def _hole_polygon(ring):
    from shapely.geometry import Polygon

    return Polygon(ring)
