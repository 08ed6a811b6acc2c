"""Where an onset mechanism is and how much it moves (docs/onset.md, "Reading a mechanism").

The mechanism v of a kinematic method is normalised (L(v) = 1), so only relative speeds
mean something. A point of the layer **moves** when its speed is at least ``MOVING_THRESHOLD``
(10 %) of the fastest point of the material:

    moving = { x : h(x) > 0,  s(x) >= MOVING_THRESHOLD },   s = |v| / max_material |v|

with s interpolated linearly between the vertices of each cell (so the region is exact for
that interpolant: ``superlevel_fraction`` cuts every cell along the line s = threshold). The
material is the cells whose mean thickness is at least ``MATERIAL_FRACTION`` of the largest
one: on dry ground (h = 0) the velocity costs nothing and does no work, so it is arbitrary and
is never part of the answer. From the region:

    area   = sum_T |T| J_T f_T                  (m2; 1D: m)
    volume = sum_T f_T J_T int_T h               (m3; 1D: m3 per metre of width)

(J_T = sqrt(1 + |grad b|^2) the area factor of facet T on a bed, 1 on the plane: the area is
along the bed and h is normal to it)

(f_T the moving fraction of cell T), its extent in x1 and x2, the direction of the
volume-weighted mean velocity and a name ("toe failure", "whole-layer sliding", ...). In 2D the
moving cells fall into patches (cells joined through a common edge, as the polygons of
``mechanism.gpkg`` join); a region of several disjoint patches is named "separate failures" with
their count and the largest patch's place (its volume-weighted centre) and volume, since its extent
then describes the spread of the patches rather than one failure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from onset.mesh import cell_vertices
from onset.mesh.geometry import mesh_facets

MOVING_THRESHOLD = 0.1  # a point moves at >= 10 % of the fastest material point
MATERIAL_FRACTION = 1e-3  # cells thinner than this fraction of the thickest are not material
WHOLE_LAYER = 0.99  # a region holding >= 99 % of the volume is the whole layer
RIGID = 0.95  # ... and slides when 99 % of the volume moves at >= 95 % of the top speed
SMALL_REGION_CELLS = 4  # a region of at most this many cells is at the scale of the mesh
TINY_FRACTION = 1e-6  # ... and so is one releasing less than this share of the layer (refined cells)


@dataclass(frozen=True)
class MovingRegion:
    """The moving part of a mechanism (SI units; in 1D areas are lengths, volumes per m of width)."""

    dim: int
    threshold: float  # relative speed that counts as moving
    area: float
    volume: float
    layer_volume: float
    x1: tuple[float, float]
    x2: tuple[float, float] | None
    n_cells: int  # cells that move over some part of their area (0 for an exact block)
    direction_degrees: float | None  # of the mean velocity, from downslope, counter-clockwise
    coherence: float  # |mean velocity| / mean speed over the region (1: one direction)
    kind: str  # "whole-layer sliding", "toe failure", ...
    at_toe: bool
    at_head: bool
    sides: tuple[str, ...] = ()  # "x2 = min" / "x2 = max" sides reached (2D)
    exact: bool = False  # an exact block of the interval formula, not a discrete field
    patches: int = 1  # disjoint moving patches (2D; cells joined through an edge)
    largest_at: tuple[float, ...] | None = None  # the largest patch's volume-weighted centre (m; patches > 1)
    largest_volume: float | None = None  # its volume (m3; patches > 1)
    cell_fraction: np.ndarray | None = field(default=None, repr=False, compare=False)  # moving share per cell

    @property
    def centre(self) -> tuple[float, ...]:
        """The region's place (m): its extent's centre, or the largest patch's centre when there are several."""
        if self.largest_at is not None:
            return self.largest_at
        mid = [0.5 * (self.x1[0] + self.x1[1])]
        return tuple(mid if self.x2 is None else [*mid, 0.5 * (self.x2[0] + self.x2[1])])

    @property
    def fraction(self) -> float:
        """Share of the layer's volume that moves."""
        return self.volume / self.layer_volume if self.layer_volume > 0 else 0.0

    def to_dict(self) -> dict:
        return {
            "threshold": self.threshold,
            "area": self.area,
            "volume": self.volume,
            "layer_volume": self.layer_volume,
            "fraction": self.fraction,
            "x1": list(self.x1),
            "x2": None if self.x2 is None else list(self.x2),
            "n_cells": self.n_cells,
            "direction_degrees": self.direction_degrees,
            "coherence": self.coherence,
            "kind": self.kind,
            "at_toe": self.at_toe,
            "at_head": self.at_head,
            "sides": list(self.sides),
            "exact": self.exact,
            "patches": self.patches,
            "largest_at": None if self.largest_at is None else list(self.largest_at),
            "largest_volume": self.largest_volume,
            "description": describe_region(self),
        }


def cell_vertex_velocities(mesh, mechanism) -> np.ndarray:
    """The mechanism's velocity at the vertices of every cell, (n_cells, nv, dim)."""
    v = np.asarray(mechanism.velocity, dtype=float)
    if mechanism.discontinuous:
        return v
    return np.transpose(v[mesh.t], (1, 0, 2))


def superlevel_fraction(s: np.ndarray, c: float) -> np.ndarray:
    """Share of each cell where the linear interpolant of the vertex values s (n_cells, nv) is
    >= c: exact for intervals (nv = 2) and triangles (nv = 3)."""
    s = np.sort(np.asarray(s, dtype=float), axis=1)
    lo, hi = s[:, 0], s[:, -1]
    out = np.where(lo >= c, 1.0, 0.0)
    cut = (lo < c) & (hi > c)
    if s.shape[1] == 2:
        out[cut] = (hi[cut] - c) / (hi[cut] - lo[cut])
        return out
    mid = s[:, 1]
    low = cut & (c <= mid)  # the part below c is a corner triangle at the lowest vertex
    out[low] = 1.0 - (c - lo[low]) ** 2 / ((mid[low] - lo[low]) * (hi[low] - lo[low]))
    high = cut & (c > mid)  # the part above c is a corner triangle at the highest vertex
    out[high] = (hi[high] - c) ** 2 / ((hi[high] - lo[high]) * (hi[high] - mid[high]))
    return out


def superlevel_points(x: np.ndarray, s: np.ndarray, c: float) -> np.ndarray:
    """Corners of the super-level sets {s >= c} of every cell: the vertices with s >= c and the
    points where an edge crosses s = c. x is (n_cells, nv, dim), s (n_cells, nv); returns (k, dim)."""
    nv = s.shape[1]
    pts = [x[s >= c]]
    for i, j in [(0, 1)] if nv == 2 else [(0, 1), (1, 2), (2, 0)]:
        si, sj = s[:, i], s[:, j]
        cross = (si - c) * (sj - c) < 0
        t = (c - si[cross]) / (sj[cross] - si[cross])
        pts.append(x[cross, i] + t[:, None] * (x[cross, j] - x[cross, i]))
    return np.concatenate(pts, axis=0)


def relative_speed(disc, mechanism):
    """(s, material, vel, vmax): the speed at every cell vertex relative to its maximum over the
    material, s (m, nv; on a bed the speed along it, |Q_T v|); the cells carrying material (h >=
    MATERIAL_FRACTION h_max); the (projected) vertex velocities (m, nv, dim); the maximum speed.
    None when nothing moves."""
    layer = disc.layer
    if mechanism is None or not np.any(layer.h_mean * layer.area > 0):
        return None
    material = layer.h_mean >= MATERIAL_FRACTION * layer.h_mean.max()
    vel = cell_vertex_velocities(disc.mesh, mechanism)
    speed = np.linalg.norm(_along_bed(layer, vel), axis=2)
    vmax = float(speed[material].max())
    if not vmax > 0:
        return None
    return speed / vmax, material, vel, vmax


def moving_region(disc, mechanism, threshold: float = MOVING_THRESHOLD) -> MovingRegion | None:
    """The moving region of a discrete mechanism on its discretisation (None: nothing moves)."""
    mesh, layer = disc.mesh, disc.layer
    dim = mesh.p.shape[0]
    bed_area = bed_cell_areas(layer)
    volume_cells = layer.h_mean * bed_area
    rel = relative_speed(disc, mechanism)
    if rel is None:
        return None
    s, material, vel, vmax = rel
    frac = np.where(material, superlevel_fraction(s, threshold), 0.0)
    x = cell_vertices(mesh)
    moving = frac > 0
    pts = superlevel_points(x[moving], s[moving], threshold)
    weight = frac * volume_cells
    mean_v = (weight @ vel.mean(axis=1)) / weight.sum()
    mean_speed = float(weight @ np.linalg.norm(vel, axis=2).mean(axis=1)) / weight.sum()
    geometry = _region_geometry(x[material], pts, dim, _cell_size(layer.area[material], dim))
    whole = weight.sum() >= WHOLE_LAYER * volume_cells.sum()
    fast = np.where(material, superlevel_fraction(s, RIGID), 0.0) @ volume_cells
    rigid = bool(fast >= WHOLE_LAYER * volume_cells.sum())
    parts = _patches(mesh, moving, weight) if dim == 2 and not whole else {}
    kind = "separate failures" if parts else _kind(whole, rigid, geometry)
    return MovingRegion(
        dim=dim,
        threshold=threshold,
        area=float(frac @ bed_area),
        volume=float(weight.sum()),
        layer_volume=float(volume_cells.sum()),
        n_cells=int(moving.sum()),
        direction_degrees=math.degrees(math.atan2(mean_v[1], mean_v[0]))
        if dim == 2
        else (0.0 if mean_v[0] > 0 else 180.0),
        coherence=float(np.linalg.norm(mean_v) / mean_speed) if mean_speed > 0 else 0.0,
        kind=kind,
        cell_fraction=frac,
        **geometry,
        **parts,
    )


def _patches(mesh, moving: np.ndarray, weight: np.ndarray) -> dict:
    """{patches, largest_at, largest_volume} when the moving cells form more than one patch
    (cells joined through a common edge), else {}. ``weight``: each cell's moving volume (m3)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    fac = mesh_facets(mesh)
    a, b = fac.cells[:, 0], fac.cells[:, 1]
    link = (b >= 0) & moving[a] & moving[np.maximum(b, 0)]
    m = len(moving)
    graph = sp.coo_matrix((np.ones(int(link.sum())), (a[link], b[link])), shape=(m, m))
    _, label = connected_components(graph, directed=False)
    cells = np.flatnonzero(moving)
    ids, lab = np.unique(label[cells], return_inverse=True)
    if len(ids) < 2:
        return {}
    vol = np.bincount(lab, weights=weight[cells])
    big = cells[lab == int(np.argmax(vol))]
    centres = mesh.p[:, mesh.t[:, big]].mean(axis=1)  # (dim, k)
    at = centres @ weight[big] / weight[big].sum() if weight[big].sum() > 0 else centres.mean(axis=1)
    return {"patches": len(ids), "largest_at": tuple(float(c) for c in at), "largest_volume": float(vol.max())}


def _along_bed(layer, vel: np.ndarray) -> np.ndarray:
    """The vertex velocities' components along each cell's facet, w = Q_T v (m, nv, dim), whose
    norm is the speed along the bed |V| (the projected velocities ``vel`` on the plane)."""
    bed = getattr(layer, "bed", None)
    return vel if bed is None else np.einsum("mij,mvj->mvi", bed.frame, vel)


def bed_cell_areas(layer) -> np.ndarray:
    """|T| J_T: each cell's area on the bed (m2; 1D: its length along the bed), |T| on the plane."""
    bed = getattr(layer, "bed", None)
    return layer.area if bed is None else layer.area * bed.area_factor


def _cell_size(area: np.ndarray, dim: int) -> float:
    """A typical cell diameter (m): the largest cell length (1D) or sqrt(2 |T|) (2D)."""
    return float(area.max() if dim == 1 else np.sqrt(2 * area.max()))


def _region_geometry(x_material: np.ndarray, pts: np.ndarray, dim: int, cell: float) -> dict:
    """Extent of the region and the ends / sides of the material it reaches (within 1.5 cells)."""
    xm = x_material.reshape(-1, dim)
    lo_m, hi_m = xm.min(axis=0), xm.max(axis=0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    tol = 1.5 * cell + 1e-9 * float(np.max(hi_m - lo_m))
    sides = ()
    if dim == 2:
        sides = tuple(
            name for name, hit in (("x2 = min", lo[1] <= lo_m[1] + tol), ("x2 = max", hi[1] >= hi_m[1] - tol)) if hit
        )
    return {
        "x1": (float(lo[0]), float(hi[0])),
        "x2": (float(lo[1]), float(hi[1])) if dim == 2 else None,
        "at_toe": bool(hi[0] >= hi_m[0] - tol),
        "at_head": bool(lo[0] <= lo_m[0] + tol),
        "sides": sides,
    }


def _kind(whole: bool, rigid: bool, g: dict) -> str:
    if whole:
        return "whole-layer sliding" if rigid else "the whole layer deforms"
    if g["at_toe"] and g["at_head"]:
        return "failure over the whole length" if g["x2"] is not None else "failures at both ends"
    if g["at_toe"]:
        if len(g["sides"]) == 2:
            return "toe failure across the whole width"
        return "toe failure at a corner" if g["sides"] else "toe failure"
    if g["at_head"]:
        return "failure at the upslope end (head)"
    if g["sides"]:
        return "failure of a side"
    return "internal failure"


def moving_block(h, a: float, b: float, sign: int, layer_ends: tuple[float, float], stretch=None) -> MovingRegion:
    """The exact critical block v = sign on [a, b] of the interval formula (method "sheet"),
    h a vectorised function of x1: volume int_a^b h J dx (m3 per m of width; 0 for an edge
    collapse), length int_a^b J dx (m); ``stretch`` the bed's J(x) = sqrt(1 + b'(x)^2) (None: 1)."""
    c, d = layer_ends

    def along(f):
        return f if stretch is None else (lambda x: f(x) * stretch(x))

    layer_volume = _integral(along(h), c, d)
    vol = _integral(along(h), a, b)
    length = b - a if stretch is None else _integral(stretch, a, b)
    tol = 1e-9 * (d - c)
    whole = b - a >= (1 - 1e-9) * (d - c)
    g = {"x1": (a, b), "x2": None, "at_toe": b >= d - tol, "at_head": a <= c + tol, "sides": ()}
    return MovingRegion(
        dim=1,
        threshold=1.0,
        area=length,
        volume=vol,
        layer_volume=layer_volume,
        n_cells=0,
        direction_degrees=0.0 if sign > 0 else 180.0,
        coherence=1.0,
        kind="edge collapse" if b - a <= tol else _kind(whole, whole, g),
        exact=True,
        **g,
    )


def _integral(h, a: float, b: float, n: int = 4001) -> float:
    """int_a^b h dx by the trapezoidal rule on n points (m2)."""
    x = np.linspace(a, b, n)
    y = np.asarray(h(x), dtype=float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def direction_words(region: MovingRegion) -> str:
    """'downslope', 'across the slope (towards +x2)', ..., or 'spreading' when there is no common
    direction (the mean velocity is below a third of the mean speed)."""
    if region.direction_degrees is None:
        return ""
    if region.coherence < 1 / 3:
        return "spreading (no common direction)"
    a = region.direction_degrees
    a = 0.0 if abs(a) < 0.5 else a  # no "-0 deg"
    if region.dim == 1:
        return "downslope" if abs(a) < 90 else "upslope"
    side = "+x2" if a > 0 else "-x2"
    b = abs(a)
    if b <= 22.5:
        return f"downslope ({a:+.0f} deg)"
    if b <= 67.5:
        return f"obliquely downslope, towards {side} ({a:+.0f} deg)"
    if b <= 112.5:
        return f"across the slope, towards {side} ({a:+.0f} deg)"
    if b <= 157.5:
        return f"obliquely upslope, towards {side} ({a:+.0f} deg)"
    return f"upslope ({a:+.0f} deg)"


def _num(x: float) -> str:
    return f"{x:.3g}"


def describe_region(region: MovingRegion, scale_note: bool = True) -> str:
    """One line, e.g. 'toe failure, x1 = 31-39 m, x2 = 0-12 m, 120 m^3 released (8 % of the
    layer), moving downslope (+3 deg)'."""
    r = region
    where = f"x1 = {_num(r.x1[0])}-{_num(r.x1[1])} m"
    if r.x2 is not None:
        where += f", x2 = {_num(r.x2[0])}-{_num(r.x2[1])} m"
    unit = "m^3" if r.dim == 2 else "m^3 per m of width"
    if r.kind == "edge collapse":
        end = "downslope" if r.at_toe else "upslope"
        return (
            f"edge collapse at the {end} free end, x1 = {_num(r.x1[0])} m: a block of zero width "
            f"(the free edge bulges out under its own pressure; no volume is released at onset)"
        )
    if r.patches > 1:
        at = ", ".join(_num(c) for c in r.largest_at)
        where = (
            f"{r.patches} disjoint patches, the largest ({_num(r.largest_volume)} {unit}) at (x1, x2) = ({at}) m; "
            f"together {where}"
        )
    text = (
        f"{r.kind}, {where}, {_num(r.volume)} {unit} released ({100 * r.fraction:.3g} % of the layer), "
        f"moving {direction_words(r)}"
    )
    if scale_note and at_mesh_scale(r):
        few = f"only {r.n_cells} cell(s) move" if r.n_cells <= SMALL_REGION_CELLS else f"{r.n_cells} small cells move"
        text += (
            f"; {few}: the mechanism is at the scale of the mesh (a collapse narrower than a cell, such as an "
            "edge collapse, has zero width in the continuum)"
        )
    return text


def at_mesh_scale(r: MovingRegion) -> bool:
    """A discrete region of a few cells, or of a vanishing share of the layer (refined cells)."""
    small = r.n_cells <= SMALL_REGION_CELLS or r.fraction < TINY_FRACTION
    return not r.exact and small and r.kind != "whole-layer sliding"
