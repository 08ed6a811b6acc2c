"""Wall design values of a flow run: the force per metre along every wall, its maximum, the
distribution along the wall at the peak of the total force, and whether the flow reached it.

From the nodal reactions R_i (N) of the wall nodes (``dynamics.wall_force``, the force the layer
exerts on the wall at node i) the force per metre of wall k at its node i is

    q_ki = w_ki (R_i . n_k) / l_ki                                   (N/m)

with w_ki the node's share of wall k (1 / number of walls through it), n_k the wall's normal and
l_ki the node's tributary length on wall k: half the length of the wall-k facets at node i (the
sum over the nodes of a wall resolved by the mesh is its length). So the lumped integral
sum_i q_ki l_ki is the wall's normal force F_k . n_k exactly: the profile and the total are one
set of numbers. The mean pressure over the depth at the node is q_ki / h_i (Pa), h_i the thickness
of the flow at the node (the nodal mean of the cells around it, ``dynamics.front``).

A wall is *reached* when the flow's maximum thickness over the run, in a cell that touches the
wall, exceeds the front's level h_f (``dynamics.front.front_thickness``); an untouched wall has no
design value ("not reached").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onset.mesh import mesh_facets, wall_nodes


@dataclass(frozen=True)
class WallLines:
    """The wall nodes along every wall: arc length from the wall's start (m), tributary length
    (m) and share, all (n_walls, n_w) over the nodes ``rops.wall``; ``touching`` (n_walls, m):
    the cells with a vertex on the wall."""

    s: np.ndarray
    tributary: np.ndarray
    share: np.ndarray
    touching: np.ndarray


def wall_lines(mesh, walls, rops) -> WallLines:
    """Arc lengths, tributary lengths and shares of the wall nodes (module docstring)."""
    fac = mesh_facets(mesh)
    nw = len(rops.wall)
    where = np.full(mesh.p.shape[1], -1)
    where[rops.wall] = np.arange(nw)
    s = np.zeros((len(walls), nw))
    trib = np.zeros((len(walls), nw))
    touching = np.zeros((len(walls), mesh.t.shape[1]), dtype=bool)
    P = mesh.p.T
    for k, w in enumerate(walls):
        on = wall_nodes(mesh, (w,))
        mine = np.all(on[fac.nodes], axis=1)
        for a in range(fac.nodes.shape[1]):
            np.add.at(trib[k], where[fac.nodes[mine, a]], 0.5 * fac.measure[mine])
        if P.shape[1] == 2:
            s[k] = (P[rops.wall] - np.asarray(w.start)) @ rops.frame.tangent[k]
        else:
            trib[k, on[rops.wall]] = 1.0  # a point wall: the force is per metre of width already
        touching[k] = np.any(on[mesh.t], axis=0)
    return WallLines(s=s, tributary=trib, share=rops.share_wall.toarray(), touching=touching)


def force_per_metre(lines: WallLines, normal: np.ndarray, R: np.ndarray) -> np.ndarray:
    """q_ki = w_ki (R_i . n_k) / l_ki (n_walls, n_w) (N/m); 0 off wall k."""
    Rn = normal @ R  # (n_walls, n_w): R_i . n_k
    return np.divide(lines.share * Rn, lines.tributary, out=np.zeros_like(Rn), where=lines.tributary > 0)


class WallDesign:
    """Running peaks of the walls over a run (restartable through ``arrays`` / ``restore``)."""

    KEYS = ("peak_total", "peak_time", "peak_q", "peak_h", "max_q", "max_q_time", "max_q_node")

    def __init__(self, lines: WallLines, normal: np.ndarray, tangent: np.ndarray):
        self.lines, self.normal, self.tangent = lines, normal, tangent
        k, nw = lines.s.shape
        self.peak_total = np.full(k, -np.inf)
        self.peak_time = np.full(k, np.nan)
        self.peak_q = np.zeros((k, nw))
        self.peak_h = np.zeros((k, nw))
        self.max_q = np.full(k, -np.inf)
        self.max_q_time = np.full(k, np.nan)
        self.max_q_node = np.zeros(k, dtype=int)

    def update(self, t: float, R: np.ndarray, h_wall: np.ndarray) -> None:
        """Include one step: R (dim, n_w) the nodal reactions (N), h_wall (n_w,) the thickness (m)."""
        q = force_per_metre(self.lines, self.normal, R)
        total = (q * self.lines.tributary).sum(axis=1)
        up = total > self.peak_total
        self.peak_total[up], self.peak_time[up] = total[up], t
        self.peak_q[up], self.peak_h[up] = q[up], h_wall[None, :]
        on = self.lines.tributary > 0
        qm = np.where(on, q, -np.inf)
        j = np.argmax(qm, axis=1)
        best = qm[np.arange(len(j)), j]
        up = best > self.max_q
        self.max_q[up], self.max_q_time[up], self.max_q_node[up] = best[up], t, j[up]

    def arrays(self) -> dict[str, np.ndarray]:
        return {f"wd_{k}": getattr(self, k) for k in self.KEYS}

    def restore(self, arrays: dict) -> None:
        for k in self.KEYS:
            if f"wd_{k}" in arrays:
                setattr(self, k, np.array(arrays[f"wd_{k}"]))

    def summary(self, k: int, reached: bool, frame=None, start=None) -> dict:
        """The design values of wall k (JSON-ready; module docstring)."""
        lines = self.lines
        on = lines.tributary[k] > 0
        length = float(lines.tributary[k].sum())
        if not reached or not np.isfinite(self.peak_total[k]):
            return {"reached": False, "design": "not reached", "resolved_length_m": length}
        order = np.flatnonzero(on)[np.argsort(lines.s[k, on])]
        q, h = self.peak_q[k, order], self.peak_h[k, order]
        p = np.where(h > 0, np.divide(q, h, out=np.zeros_like(q), where=h > 0), np.nan)
        j = int(self.max_q_node[k])
        out = {
            "reached": True,
            "resolved_length_m": length,
            "peak_normal_N": float(self.peak_total[k]),
            "peak_time_s": float(self.peak_time[k]),
            "mean_force_per_metre_at_peak_N_m": float(self.peak_total[k] / length) if length > 0 else None,
            "max_force_per_metre_N_m": float(self.max_q[k]),
            "max_force_per_metre_time_s": float(self.max_q_time[k]),
            "max_force_per_metre_at_s_m": float(lines.s[k, j]),
            "profile_at_peak": {
                "s_m": lines.s[k, order].tolist(),
                "tributary_m": lines.tributary[k, order].tolist(),
                "force_per_metre_N_m": q.tolist(),
                "thickness_m": h.tolist(),
                "mean_pressure_Pa": [None if not np.isfinite(v) else float(v) for v in p],
            },
        }
        if frame is not None and start is not None:
            pts = np.asarray(start) + lines.s[k, order][:, None] * self.tangent[k]
            en = frame.to_map(pts)
            out["profile_at_peak"]["east_m"] = en[:, 0].tolist()
            out["profile_at_peak"]["north_m"] = en[:, 1].tolist()
            e, n = frame.to_map(np.asarray(start) + lines.s[k, j] * self.tangent[k])
            out["max_force_per_metre_at"] = {"east_m": float(e), "north_m": float(n)}
        return out
