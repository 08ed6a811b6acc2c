"""Walls with a height: the part of the layer above the crest passes (docs/flow_outputs.md, "Walls
with a height").

A wall k of height H_k (m, normal to the bed, ``Wall.height``) runs along mesh edges like a full
wall. On every stage of a step:

- velocity step: a node on the wall is *held* (v = 0, as on a full wall) while every cell around it
  has h_T <= H + d (the layer there is below the crest; d the run's dry threshold), and *released*
  (a free node of the velocity problem, as if the wall were absent) when a cell around it is
  thicker than H + d
  (``released_nodes``; a node on several walls takes the highest crest, a node on a full wall is
  never released);
- transport: across a facet e of the wall only the excess over the crest flows,

      F_e = (h_up - H)_+ (u_e . n) |e|                                   (m3/s)

  (h_up the upwind cell's thickness, or its limited reconstruction at the facet with order 2;
  ``dynamics.transport.facet_fluxes`` with ``FVGeometry.crest``). F_e leaves one cell and enters
  the other, so the mass is conserved exactly; |F_e| is at most the flux without the wall, so the
  positivity test of the step holds as without it; h_up <= H gives F_e = 0: the wall holds exactly.

H = 0: every wall node of a wet cell is released and F_e = h_up (u_e . n) |e|: the run without the
wall. H above the layer everywhere: nothing is released and F_e = 0: the run with a full wall.

The volume over the crest of each wall per step, (forward, backward) along the wall's normal n_k
(``dynamics.wall_force.wall_frames``), is dt sum_e max(+-F_e (n_e . n_k), 0)
(``crossing_volumes``). A wall with a height on the domain's boundary is refused (the flow over its
crest would leave the domain through it: not modelled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onset.mesh import Mesh, wall_facet_lists, wall_node_lists
from onset.model import ProblemError, Wall


@dataclass(frozen=True)
class Crests:
    """The walls with a height on a mesh (module docstring)."""

    walls: np.ndarray  # (k,) indices in problem.walls of the walls with a height
    height: np.ndarray  # (k,) their heights H (m)
    facet_wall: np.ndarray  # (nf,) position in ``walls`` of the wall a facet lies on, -1 elsewhere
    facet_crest: np.ndarray  # (nf,) H on those facets, 0 elsewhere (m)
    node_crest: np.ndarray  # (n,) the crest of the wall nodes: inf on full walls and off walls (m)
    sign: np.ndarray  # (nf,) n_e . n_k of the wall facets (+-1), 0 elsewhere


def wall_crests(mesh: Mesh, walls: tuple[Wall, ...], facets, normals: np.ndarray) -> Crests | None:
    """The ``Crests`` of the walls with a height (None without one). ``facets``: the mesh's facets
    (``onset.mesh.mesh_facets``); ``normals`` (n_walls, dim): the walls' normals n_k."""
    have = np.array([k for k, w in enumerate(walls) if w.height is not None], dtype=int)
    if len(have) == 0:
        return None
    nf, n = len(facets.nodes), mesh.p.shape[1]
    facet_wall = -np.ones(nf, dtype=int)
    facet_crest = np.zeros(nf)
    sign = np.zeros(nf)
    node_crest = np.full(n, -np.inf)
    lists, nodes = wall_facet_lists(mesh, walls), wall_node_lists(mesh, walls)
    for k, w in enumerate(walls):
        crest = np.inf if w.height is None else float(w.height)
        node_crest[nodes[k]] = np.maximum(node_crest[nodes[k]], crest)
        if w.height is None:
            continue
        f = lists[k]
        if np.any(facets.cells[f, 1] < 0):
            raise ProblemError(
                f"{w.label or f'walls[{k}]'}.height: a wall with a height must lie inside the domain "
                "(on its boundary the flow over the crest would leave through it: not modelled); "
                "move it inside or remove the height (a full wall)"
            )
        j = int(np.searchsorted(have, k))
        facet_wall[f], facet_crest[f] = j, crest
        sign[f] = np.where(facets.normal[f] @ normals[k] >= 0.0, 1.0, -1.0)
    node_crest[node_crest == -np.inf] = np.inf  # off the walls
    heights = np.array([walls[k].height for k in have], dtype=float)
    return Crests(have, heights, facet_wall, facet_crest, node_crest, sign)


def released_nodes(
    crests: Crests | None, h: np.ndarray, cell_nodes: np.ndarray, dry_threshold: float = 0.0
) -> np.ndarray | None:
    """(n,) bool: the wall nodes with a cell around them thicker than their crest by more than the
    run's dry threshold (h (m,) m, ``cell_nodes`` (nv, m) = mesh.t, ``dry_threshold`` m); None
    without walls with a height.

    An excess over the crest thinner than the dry threshold is not material (as a dry cell is not):
    the node stays held. Without the margin a pile resting at h = H + 3e-8 m released its wall
    nodes, whose velocity then grew without bound (the velocity step saw no wall) while the
    transport passed almost nothing over the crest (3e-8 m times that velocity)."""
    if crests is None:
        return None
    top = np.zeros(len(crests.node_crest))
    for row in cell_nodes:
        np.maximum.at(top, row, h)
    return top > crests.node_crest + dry_threshold


def crossing_volumes(crests: Crests | None, fluxes: np.ndarray, dt: float) -> np.ndarray | None:
    """(2, k): the volume (m3) over the crest of every wall with a height in a step of fluxes F
    (nf,) (m3/s) over dt (s): row 0 along the wall's normal n_k, row 1 against it."""
    if crests is None:
        return None
    k = len(crests.walls)
    on = crests.facet_wall >= 0
    along = crests.sign[on] * fluxes[on] * dt
    w = crests.facet_wall[on]
    forward = np.bincount(w, weights=np.maximum(along, 0.0), minlength=k)
    backward = np.bincount(w, weights=np.maximum(-along, 0.0), minlength=k)
    return np.stack([forward, backward])


def overtopping_summary(wall: Wall, k: int, rows: list[dict], density: float) -> dict:
    """The overtopping of wall k (JSON-ready) from the step rows' ``overtopping_m3`` (2, walls with a
    height) at its position k among them: the volume over the crest (m3) and its mass (kg), along
    the wall's normal and against it, the first step with a crossing and the largest rate. A wall
    that was never overtopped says so ("overtopped": false, volume 0)."""
    steps = [
        (r["t"], r["dt"], r["overtopping_m3"][0][k], r["overtopping_m3"][1][k]) for r in rows if "overtopping_m3" in r
    ]
    t = np.array([s[0] for s in steps])
    dt = np.array([s[1] for s in steps])
    fwd, bwd = np.array([s[2] for s in steps]), np.array([s[3] for s in steps])
    both = fwd + bwd
    out = {"height_m": float(wall.height), "overtopped": bool(np.any(both > 0))}
    out.update(
        volume_m3=float(both.sum()),
        mass_kg=float(density * both.sum()),
        along_normal_m3=float(fwd.sum()),
        against_normal_m3=float(bwd.sum()),
    )
    if not out["overtopped"]:
        out["overtopping"] = "not overtopped"
        return out
    out["force_note"] = "the wall force leaves out its nodes while they are overtopped (free there)"
    i = int(np.argmax(both > 0))
    rate = np.divide(both, dt, out=np.zeros_like(both), where=dt > 0)
    j = int(np.argmax(rate))
    out.update(
        first_time_s=float(t[i] - dt[i]),  # the start of the first step with a crossing
        first_step_end_s=float(t[i]),
        peak_rate_m3_s=float(rate[j]),
        peak_rate_time_s=float(t[j]),
    )
    return out
