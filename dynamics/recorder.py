"""What a flow run reports besides its snapshots, observed after every step (``on_step``).

``FlowRecorder(setup, state)`` bundles the observers of a run:

- envelopes (``dynamics.envelopes``): maximum thickness, speed, dynamic pressure, arrival time;
- the front (``dynamics.front``): position of the contour h = h_f every step, the runout;
- the force on every wall (``dynamics.wall_force``): normal and tangential components every
  step, and the momentum balance of the whole layer that checks their sum;
- the mass leaving the domain (``dynamics.outflow``): how much, when, through which segment;
- the volume over the crest of every wall with a height (``dynamics.overtopping``), step by step.

Each step adds one row (``StepRow``: JSON-ready) to ``pending``; the snapshot writer takes them
at every output into the run log, so that the log holds every step once. The arrays to continue
(envelopes, outflow per edge) are ``arrays()`` / ``restore()``; everything else is the last state
(the thickness and velocity before the next step), so a restart from an output continues every
series bit for bit. ``report(rows, ...)`` turns the whole series into the summary's sections.
"""

from __future__ import annotations

import math

import numpy as np

from .envelopes import Envelopes
from .front import front_contour, front_geometry, front_thickness, nodal_thickness
from .outflow import OutflowTracker, open_edges
from .overtopping import overtopping_summary
from .wall_design import WallDesign, wall_lines
from .wall_force import frame_components, momentum_balance


class FlowRecorder:
    """Observers of one run (module docstring). Call ``on_step(state, status)`` after every step."""

    def __init__(self, setup, state):
        self.setup = setup
        s = setup.settings
        self.level = front_thickness(s)
        self.front_geom = front_geometry(setup.mesh, setup.problem.walls)
        n_cells, n_nodes = setup.mesh.t.shape[1], setup.mesh.p.shape[1]
        self.envelopes = Envelopes.empty(n_cells, n_nodes, setup.law.density, self.level)
        walls = setup.problem.walls
        self.walls = setup.reactions if walls else None
        self.design = None
        if self.walls is not None:
            fr = self.walls.frame
            self.design = WallDesign(wall_lines(setup.mesh, walls, self.walls), fr.normal, fr.tangent)
        self.edges = open_edges(setup.mesh, walls)
        self.outflow = OutflowTracker(self.edges, setup.law.density, s.dry_threshold)
        self._open = None
        if self.walls is not None:
            from onset.mesh import mesh_facets

            fac = mesh_facets(setup.mesh)
            is_open = np.zeros(len(fac.nodes), dtype=bool)
            is_open[self.edges.facet] = True
            self._open = (fac, is_open)
        self.pending: list[dict] = []
        self.prev = state
        self.observe(state)

    def observe(self, state) -> None:
        """Include a state in the envelopes (idempotent: the initial state, restart states)."""
        ops = self.setup.ops
        along = None if ops.bed is None else ops.bed_speed(state.u)  # the speed along the bed
        self.envelopes.update(float(state.t), state.h, state.u, along)

    def front(self, h):
        return front_contour(self.setup.mesh, self.front_geom, h, self.level)

    def on_step(self, state, status=None) -> None:
        prev = self.prev
        dt = float(state.t - prev.t)
        self.observe(state)
        fr = self.front(state.h)
        row = {
            "t": float(state.t),
            "step": int(state.step),
            "dt": dt,
            "front_m": fr.position if math.isfinite(fr.position) else None,
            "front_at_boundary": fr.at_boundary,
            "front_x2_m": fr.point[1] if fr.point is not None and len(fr.point) > 1 else None,
        }
        if self.walls is not None and dt > 0:
            R = state.wall_reaction  # the scheme's own, every stage included
            F = np.asarray(self.walls.share_wall @ R.T)
            self.design.update(float(state.t), R, nodal_thickness(self.front_geom, state.h)[self.walls.wall])
            fn, ft = frame_components(self.walls.frame, F)
            bal = momentum_balance(self.setup, self.walls, prev.h, prev.u, state, dt, self._open)
            row["wall_force_N"] = F.tolist()
            row["wall_normal_N"] = fn.tolist()
            row["wall_tangential_N"] = ft.tolist()
            row["balance_N"] = bal.tolist()
            # the step that arrests the layer sets its residual velocity (<= 10 tol g dt) to exactly 0:
            # a momentum change that is not a force of the step (left out of the balance check)
            row["arrest_step"] = bool(state.arrest_time is not None and prev.arrest_time is None)
        if state.wall_crossing is not None and dt > 0:  # walls with a height: the volume over the crest
            row["overtopping_m3"] = np.asarray(state.wall_crossing).tolist()
        step_out = float(state.mass_outflow - prev.mass_outflow)
        self.outflow.update(float(state.t), prev.h, state, step_out)
        row["outflow_kg"] = step_out
        self.pending.append(row)
        self.prev = state

    def _envelope_points(self) -> dict:
        """Where each envelope peaks: the cell's centroid (thickness) or the node (speed, dynamic
        pressure), {"x1_m", "x2_m"} in the slope frame and {"east_m", "north_m"} on a site."""
        mesh, env, site = self.setup.mesh, self.envelopes, self.setup.problem.site
        centroids = mesh.p[:, mesh.t].mean(axis=1).T
        pts = {
            "max_thickness": centroids[int(np.argmax(env.max_thickness))],
            "max_speed": mesh.p.T[int(np.argmax(env.max_speed))],
            "max_dynamic_pressure": mesh.p.T[int(np.argmax(env.max_dynamic_pressure))],
        }
        out = {}
        for name, x in pts.items():
            d = {"x1_m": float(x[0])}
            if len(x) > 1:
                d["x2_m"] = float(x[1])
            if site is not None:
                e, n = site.to_map(np.asarray(x, dtype=float))
                d.update(east_m=float(e), north_m=float(n))
            out[name] = d
        return out

    def take_pending(self) -> list[dict]:
        rows, self.pending = self.pending, []
        return rows

    def arrays(self) -> dict[str, np.ndarray]:
        out = {f"env_{k}": v for k, v in self.envelopes.arrays().items()}
        out.update(self.outflow.arrays())
        if self.design is not None:
            out.update(self.design.arrays())
        return out

    def restore(self, arrays, state) -> None:
        """Continue from the arrays saved with ``state`` (a restart)."""
        self.envelopes.restore({k[4:]: v for k, v in arrays.items() if k.startswith("env_")})
        self.outflow.restore(arrays)
        if self.design is not None:
            self.design.restore(arrays)
        self.prev = state

    def report(self, rows: list[dict], initial_state, mass_reference: float) -> dict:
        """The summary sections of the whole run: front, envelopes, walls, outflow."""
        front0 = self.front(initial_state.h)
        xs = [
            (r["front_m"], r["front_at_boundary"], r["t"], r.get("front_x2_m"))
            for r in rows
            if r["front_m"] is not None
        ]
        if math.isfinite(front0.position):
            x2 = front0.point[1] if len(front0.point) > 1 else None
            xs.insert(0, (front0.position, front0.at_boundary, float(initial_state.t), x2))
        best = max(xs, key=lambda x: x[0]) if xs else None
        front = {
            "front_thickness_m": self.level,
            "initial_front_m": front0.position if math.isfinite(front0.position) else None,
            "runout_m": None if best is None or best[1] else best[0],
            "furthest_m": None if best is None else best[0],
            "furthest_time_s": None if best is None else best[2],
            "furthest_x2_m": None if best is None else best[3],
            "reaches_boundary": bool(best is not None and best[1]),
        }
        out = {"front": front, "envelopes": {**self.envelopes.summary(), "where": self._envelope_points()}}
        if self.walls is not None:
            reached = [bool(np.any(self.envelopes.max_thickness[c] > self.level)) for c in self.design.lines.touching]
            out["walls"] = wall_report(
                self.setup.problem.walls, self.walls.frame, rows, self.design, reached, self.setup.problem.site
            )
            crests = self.setup.crests
            for j, k in enumerate([] if crests is None else crests.walls):
                w = self.setup.problem.walls[k]
                out["walls"]["per_wall"][k]["overtopping"] = overtopping_summary(w, j, rows, self.setup.law.density)
            if self.setup.problem.site is not None:
                for w, e in zip(self.setup.problem.walls, out["walls"]["per_wall"]):
                    e["map_ends"] = self.setup.problem.site.to_map(np.array([w.start, w.end])).tolist()
        out["outflow"] = self.outflow.summary(mass_reference)
        site = self.setup.problem.site
        if site is not None:  # every outflow segment's middle on the map too
            for seg in out["outflow"]["segments"]:
                if "x2_m" in seg:
                    e, n = site.to_map(np.array([np.mean(seg["x1_m"]), np.mean(seg["x2_m"])]))
                    seg["middle_map"] = {"east_m": float(e), "north_m": float(n)}
        return out


def wall_report(walls, frame, rows: list[dict], design=None, reached=None, site=None) -> dict:
    """Peaks and series of the wall forces (JSON-ready), the design values of the walls the flow
    reached (``dynamics.wall_design``; an untouched wall: "reached": false, no peak), and the
    momentum-balance check."""
    rows = [r for r in rows if "wall_normal_N" in r]
    t = np.array([r["t"] for r in rows])
    dt = np.array([r["dt"] for r in rows])
    fn = np.array([r["wall_normal_N"] for r in rows]).reshape(len(rows), len(walls))
    ft = np.array([r["wall_tangential_N"] for r in rows]).reshape(len(rows), len(walls))
    F = np.array([r["wall_force_N"] for r in rows]).reshape(len(rows), len(walls), -1)
    bal = np.array([r["balance_N"] for r in rows]).reshape(len(rows), -1)
    per = []
    for k, w in enumerate(walls):
        entry = {
            "wall": k + 1,  # its number in the problem file (1: the first [[walls]]), as in the onset report
            "start": list(w.start),
            "end": list(w.end),
            "normal": frame.normal[k].tolist(),
            "tangent": frame.tangent[k].tolist(),
            "label": w.label,
            "length_m": float(frame.length[k]),
            "height_m": w.height,  # None: higher than any flow
        }
        hit = reached is None or reached[k]
        entry["reached"] = bool(hit and len(rows) > 0)
        if design is not None:
            entry["design"] = design.summary(k, entry["reached"], site, w.start)
        if len(rows) and hit:
            i, j = int(np.argmax(fn[:, k])), int(np.argmax(np.abs(ft[:, k])))
            entry.update(
                peak_normal_N=float(fn[i, k]),
                peak_normal_time_s=float(t[i]),
                peak_tangential_N=float(ft[j, k]),
                peak_tangential_time_s=float(t[j]),
                final_normal_N=float(fn[-1, k]),
                final_tangential_N=float(ft[-1, k]),
                impulse_normal_Ns=float(fn[:, k] @ dt),
            )
        per.append(entry)
    total = F.sum(axis=1) if len(rows) else np.zeros((0, 1))
    check = {}
    flowing = np.array([not r.get("arrest_step", False) for r in rows], dtype=bool)
    if flowing.any():
        check = {
            "impulse_walls_x1_Ns": float(total[flowing, 0] @ dt[flowing]),
            "impulse_balance_x1_Ns": float(bal[flowing, 0] @ dt[flowing]),
            "peak_walls_x1_N": float(total[flowing, 0].max()),
            "peak_balance_x1_N": float(bal[flowing, 0].max()),
            "final_walls_N": total[-1].tolist(),
            "final_balance_N": bal[-1].tolist(),
        }
    series = {"t": t.tolist(), "normal_N": fn.T.tolist(), "tangential_N": ft.T.tolist()}
    return {"per_wall": per, "momentum_check": check, "series": series}
