"""Where, when and how much mass leaves the domain (an ``on_step`` observer).

The boundary edges that are not walls (open edges, and inflow edges once their inflow has
stopped) are where mass can leave. After every step the mass that left through each of them is
added up (kg; kg per metre of width in 1D), with the time it first left. The scheme reports it per
boundary facet (``state.boundary_outflow``, kg in the last step) where it does; otherwise it is
the step's increase of ``state.mass_outflow`` shared among the open edges in proportion to the
upwind flux of the first-order scheme, rho h_T max(0, u_e . n) |e| (h_T the wet cell inside,
u_e the mean velocity of the edge's nodes after the step), which is that flux when the scheme is
the upwind one and an estimate otherwise.

Edges are grouped into *segments* of the boundary: connected chains whose outward normals turn
by less than 30 degrees from edge to edge (the sides of a rectangle, a stretch of a disc). The
report gives, per segment through which mass left, the mass, the first time and the extent
(x1 and x2 ranges, m) of the edges that passed mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from onset.mesh import Mesh, mesh_facets, wall_facets
from onset.model import Wall

SEGMENT_TURN_DEGREES = 30.0


@dataclass(frozen=True)
class OpenEdges:
    """The boundary facets that are not walls, in the order of ``onset.mesh.mesh_facets``."""

    facet: np.ndarray  # (k,) index into mesh_facets
    boundary_position: np.ndarray  # (k,) index among the boundary facets (mesh_facets order)
    n_facets: int
    n_boundary: int
    nodes: np.ndarray  # (k, 2 or 1)
    cell: np.ndarray  # (k,) the cell inside
    normal: np.ndarray  # (k, dim) outward
    measure: np.ndarray  # (k,) m (1 in 1D)
    end_points: np.ndarray  # (k, 2 or 1, dim) m
    segment: np.ndarray  # (k,) segment index


def open_edges(mesh: Mesh, walls: tuple[Wall, ...]) -> OpenEdges:
    fac = mesh_facets(mesh)
    wall = wall_facets(mesh, walls) if walls else np.zeros(len(fac.nodes), dtype=bool)
    bnd = np.flatnonzero(fac.boundary)
    keep = ~wall[bnd]
    idx = bnd[keep]
    nodes = fac.nodes[idx]
    ends = np.moveaxis(mesh.p[:, nodes], 0, -1)  # (k, ne, dim)
    return OpenEdges(
        facet=idx,
        boundary_position=np.flatnonzero(keep),
        n_facets=len(fac.nodes),
        n_boundary=len(bnd),
        nodes=nodes,
        cell=fac.cells[idx, 0],
        normal=fac.normal[idx],
        measure=fac.measure[idx],
        end_points=ends,
        segment=_segments(nodes, fac.normal[idx], mesh.p.shape[1]),
    )


def _segments(nodes: np.ndarray, normal: np.ndarray, n_nodes: int) -> np.ndarray:
    """Connected chains of edges sharing a node whose normals differ by < SEGMENT_TURN_DEGREES."""
    k = len(nodes)
    if k == 0:
        return np.zeros(0, dtype=int)
    inc = sp.csr_matrix((np.ones(nodes.size), (np.repeat(np.arange(k), nodes.shape[1]), nodes.ravel())), (k, n_nodes))
    adj = (inc @ inc.T).tocoo()
    cos = np.einsum("kd,kd->k", normal[adj.row], normal[adj.col])
    ok = (adj.row != adj.col) & (cos > math.cos(math.radians(SEGMENT_TURN_DEGREES)))
    graph = sp.csr_matrix((np.ones(ok.sum()), (adj.row[ok], adj.col[ok])), (k, k))
    return connected_components(graph, directed=False)[1]


class OutflowTracker:
    """Mass through every open edge so far (kg) and the first time it passed mass (s)."""

    def __init__(self, edges: OpenEdges, density: float, dry_threshold: float):
        self.edges = edges
        self.density = float(density)
        self.dry = float(dry_threshold)
        self.mass = np.zeros(len(edges.facet))
        self.first_time = np.full(len(edges.facet), np.nan)
        self.unattributed = 0.0  # kg that left with no open edge passing flux (should stay 0)

    def update(self, t: float, h_old: np.ndarray, state, step_outflow: float) -> None:
        """Add the step that ended at time t (h_old: the thickness before it)."""
        e = self.edges
        per = self._from_scheme(state)
        if per is None:
            hw = np.where(h_old > self.dry, h_old, 0.0)[e.cell]
            ue = state.u[e.nodes].mean(axis=1)
            flux = hw * np.maximum(np.einsum("kd,kd->k", ue, e.normal), 0.0) * e.measure
            tot = float(flux.sum())
            if step_outflow <= 0.0:
                return
            if tot <= 0.0:
                self.unattributed += step_outflow
                return
            per = step_outflow * flux / tot
        self.mass += per
        self.first_time[np.isnan(self.first_time) & (per > 0)] = t

    def _from_scheme(self, state) -> np.ndarray | None:
        per = getattr(state, "boundary_outflow", None)
        if per is None:
            return None
        per = np.asarray(per, dtype=float).ravel()
        if len(per) == self.edges.n_facets:
            return per[self.edges.facet]
        if len(per) == self.edges.n_boundary:
            return per[self.edges.boundary_position]
        return None

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "outflow_mass": self.mass,
            "outflow_first_time": self.first_time,
            "outflow_unattributed": np.array([self.unattributed]),
        }

    def restore(self, arrays) -> None:
        if np.shape(arrays["outflow_mass"]) != self.mass.shape:
            raise ValueError("outflow: saved edges do not fit the mesh")
        self.mass = np.array(arrays["outflow_mass"], dtype=float)
        self.first_time = np.array(arrays["outflow_first_time"], dtype=float)
        self.unattributed = float(np.asarray(arrays["outflow_unattributed"]).ravel()[0])

    def summary(self, mass_reference: float) -> dict:
        """JSON-ready: total, fraction of ``mass_reference``, first time, segments (module docstring)."""
        e = self.edges
        total = float(self.mass.sum()) + self.unattributed
        passed = self.mass > 0
        segs = []
        for s in np.unique(e.segment[passed]):
            sel = passed & (e.segment == s)
            pts = e.end_points[sel].reshape(-1, e.end_points.shape[2])
            seg = {
                "mass_kg": float(self.mass[sel].sum()),
                "first_time_s": float(np.nanmin(self.first_time[sel])),
                "outward_normal": [round(float(c), 6) for c in e.normal[sel].mean(axis=0)],
                "x1_m": [float(pts[:, 0].min()), float(pts[:, 0].max())],
            }
            if pts.shape[1] == 2:
                seg["x2_m"] = [float(pts[:, 1].min()), float(pts[:, 1].max())]
            seg["edges"] = int(sel.sum())
            segs.append(seg)
        segs.sort(key=lambda d: -d["mass_kg"])
        fraction = total / mass_reference if mass_reference > 0 else None
        return {
            "mass_left_domain": bool(total > 0.0),
            "mass_kg": total,
            "fraction": fraction,
            "warning": bool(total > 0.0 and (fraction is None or fraction > OUTFLOW_WARNING_FRACTION)),
            "warning_threshold_fraction": OUTFLOW_WARNING_FRACTION,
            "first_time_s": float(np.nanmin(self.first_time)) if np.any(passed) else None,
            "unattributed_kg": self.unattributed,
            "segments": segs,
        }


# An outflow is a warning when it carries more than this fraction of the mass (initial + inflow):
# below it, it is round-off and the film the dry threshold leaves (5.7e-10 kg out of 1e6 kg, say),
# reported as a number, not as a warning.
OUTFLOW_WARNING_FRACTION = 1e-6


def describe_segment(seg: dict) -> str:
    """'x1 = 12 m, 0.5 <= x2 <= 5.5 m' (or one coordinate range per axis)."""
    parts = []
    for name in ("x1_m", "x2_m"):
        if name not in seg:
            continue
        lo, hi = seg[name]
        axis = name[:2]
        parts.append(
            f"{axis} = {lo:.4g} m" if math.isclose(lo, hi, abs_tol=1e-9) else f"{lo:.4g} <= {axis} <= {hi:.4g} m"
        )
    return ", ".join(parts)
