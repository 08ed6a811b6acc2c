"""Vector results of a flow run: the release, the deposit outline, the area reached, the front
over time, the run-out point and the walls, as one GeoPackage ``flow.gpkg`` (in the site's CRS
on a site; slope coordinates otherwise), and the run-out point as numbers for summary.json.

Every region is a super-level set {h > h_f} of the P1 interpolant of a cell field that the front
uses (``dynamics.front``: the nodal mean on each side of walls), at the front's level h_f, made
exact per triangle by ``onset.fem.vector_out.superlevel_region``:

- release: the initial thickness (the flow region at t = 0); the inflow edges are the layer
  "inflow" (lines);
- deposit: the final thickness;
- reached: the maximum thickness over the run (the envelope: every point the flow covered);
- front: the level line {h = h_f} at every output time (the snapshots' states);
- runout: the furthest point downslope the front reached at any step (max x1 over the flow
  regions of all steps, ``FlowRecorder.report``), with its travel distance from the release:
  the straight distance in the slope plane from the nearest point of the release region (a path
  around an obstacle is longer: this is the shortest possible travel; ``dynamics.travel_path`` gives
  the path around walls and holes inside the region reached), and its downslope travel,
  x1 of the point minus the release's furthest x1 (the front's advance).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from onset.fem.vector_out import OutLayer, superlevel_region, write_geopackage
from onset.mesh import cell_vertices

from .front import front_contour, vertex_thickness

GPKG = "flow.gpkg"


def level_region(recorder, h: np.ndarray):
    """{h > h_f} of the front's interpolant of the cell field h, as a shapely geometry (slope frame)."""
    import shapely

    mesh = recorder.setup.mesh
    hv = vertex_thickness(recorder.front_geom, h)
    if mesh.p.shape[0] == 2:
        return superlevel_region(cell_vertices(mesh), hv, recorder.level, mesh.t.T)
    # an interval: the part of every cell [a, b] where the linear interpolant is above the level
    x = cell_vertices(mesh)[..., 0]
    va, vb, c = hv[:, 0], hv[:, 1], recorder.level
    keep = (va >= c) | (vb >= c)
    s = np.clip(np.divide(c - va, vb - va, out=np.zeros_like(va), where=vb != va), 0.0, 1.0)
    cut = x[:, 0] + s * (x[:, 1] - x[:, 0])
    lo = np.where(va >= c, x[:, 0], cut)
    hi = np.where(vb >= c, x[:, 1], cut)
    segs = [shapely.LineString([(a, 0.0), (b, 0.0)]) for a, b in zip(lo[keep], hi[keep]) if b > a]
    return shapely.union_all(segs) if segs else shapely.LineString()


def release_geometry(recorder, h0: np.ndarray):
    """The release: the initial flow region and the inflow edges (a shapely geometry)."""
    import shapely

    parts = [level_region(recorder, h0)]
    parts += [shapely.LineString(f.segment) for f in recorder.setup.problem.inflow]
    return shapely.union_all([p for p in parts if not p.is_empty]) if any(not p.is_empty for p in parts) else parts[0]


def runout_point(front: dict, release, site) -> dict | None:
    """The run-out point of a run (module docstring) from the front section of the summary."""
    import shapely
    import shapely.ops

    x1, x2 = front.get("furthest_m"), front.get("furthest_x2_m")
    if x1 is None:
        return None
    x2 = 0.0 if x2 is None else x2
    p = shapely.Point(x1, x2)
    travel = 0.0 if release.is_empty or release.covers(p) else float(release.distance(p))
    toe = None if release.is_empty else float(shapely.bounds(release)[2])
    out = {
        "x1_m": float(x1),
        "x2_m": float(x2),
        "time_s": front.get("furthest_time_s"),
        "travel_m": travel if not release.is_empty else None,
        "downslope_travel_m": None if toe is None else float(x1) - toe,
        "reaches_boundary": bool(front.get("reaches_boundary")),
        "measured_from": "the release (initial flow region h > h_f and the inflow edges), straight in the slope plane "
        "(travel_m) and along a path in the region reached around walls and holes (travel_path_m, "
        "dynamics.travel_path)",
    }
    if site is not None:
        e, n = site.to_map(np.array([x1, x2], dtype=float))
        out.update(east_m=float(e), north_m=float(n), crs=site.crs)
        if not release.is_empty:  # the release point nearest to the run-out point, on the map
            q = shapely.ops.nearest_points(release, p)[0] if travel > 0 else p
            out["elevation_drop_m"] = float(site.elevation(np.array([q.x, q.y])) - site.elevation(np.array([x1, x2])))
    return out


def _area_fields(geoms, theta: float | None) -> dict:
    a = np.array([g.area for g in geoms])
    out = {"area_slope_m2": a}
    if theta is not None:
        out["area_map_m2"] = a * math.cos(theta)
    return out


def flow_layers(recorder, h0, h_final, t_final: float, states, runout: dict | None) -> list[OutLayer]:
    """The layers of flow.gpkg (docs/flow_outputs.md lists them and their fields)."""
    import shapely

    setup = recorder.setup
    site = setup.problem.site
    theta = site.theta if site is not None else None
    level = recorder.level
    release = level_region(recorder, h0)  # the polygons (the inflow edges are their own layer)
    deposit = level_region(recorder, h_final)
    reached = level_region(recorder, recorder.envelopes.max_thickness)
    layers = []
    for name, geom, t in (("release", release, 0.0), ("deposit", deposit, t_final), ("reached", reached, t_final)):
        if geom.is_empty:
            continue
        fields = {"level_m": [level], "t_s": [t], **{k: v.tolist() for k, v in _area_fields([geom], theta).items()}}
        layers.append(OutLayer(name, (geom,), fields))
    inflow = setup.problem.inflow
    if inflow:
        layers.append(
            OutLayer("inflow", tuple(shapely.LineString(f.segment) for f in inflow), {"edge": list(range(len(inflow)))})
        )
    fronts, times, pos = [], [], []
    for t, h in states:
        fr = front_contour(setup.mesh, recorder.front_geom, h, level)
        if len(fr.segments) == 0:
            continue
        lines = shapely.line_merge(shapely.multilinestrings(shapely.linestrings(fr.segments)))
        fronts.append(lines)
        times.append(float(t))
        pos.append(fr.position)
    if fronts:
        layers.append(OutLayer("front", tuple(fronts), {"t_s": times, "level_m": [level] * len(times), "x1_m": pos}))
    if runout is not None:
        keys = ("x1_m", "x2_m", "east_m", "north_m", "time_s", "travel_m", "travel_path_m", "downslope_travel_m")
        f = {k: [np.nan if runout.get(k) is None else float(runout[k])] for k in keys if k in runout}
        f["reaches_boundary"] = [int(runout["reaches_boundary"])]
        layers.append(OutLayer("runout", (shapely.Point(runout["x1_m"], runout["x2_m"]),), f))
    return layers


def wall_layer(problem, walls_report: dict) -> OutLayer | None:
    """The walls as lines with their design values (N, N/m, N s; NaN: not reached) and, for a wall
    with a height, the volume over its crest (m3; NaN: no height) and when it began (s; NaN: never)."""
    import shapely

    if not problem.walls or not walls_report:
        return None
    per = walls_report["per_wall"]

    def num(d, key):
        v = d.get(key)
        return np.nan if v is None else float(v)

    return OutLayer(
        "walls",
        tuple(shapely.LineString([w.start, w.end]) for w in problem.walls),
        {
            "wall": [e["wall"] for e in per],
            "label": [e.get("label") or f"walls[{e['wall'] - 1}]" for e in per],
            "reached": [int(e["reached"]) for e in per],
            "peak_normal_N": [num(e, "peak_normal_N") for e in per],
            "max_force_per_metre_N_m": [num(e.get("design", {}), "max_force_per_metre_N_m") for e in per],
            "impulse_normal_Ns": [num(e, "impulse_normal_Ns") for e in per],
            "height_m": [np.nan if w.height is None else w.height for w in problem.walls],
            "overtopped_m3": [num(e.get("overtopping", {}), "volume_m3") for e in per],
            "first_overtopping_s": [num(e.get("overtopping", {}), "first_time_s") for e in per],
        },
    )


def output_states(out_dir) -> list[tuple[float, np.ndarray]]:
    """(t, h) of every snapshot state of a run folder, in order."""
    from .output import read_state, state_files

    out = []
    for p in state_files(out_dir):
        st = read_state(p)[0]
        out.append((float(st.t), st.h))
    return out


def write_flow_geopackage(out_dir, recorder, h0, final_state, report: dict, runout) -> Path:
    """flow.gpkg of a finished run (module docstring)."""
    setup = recorder.setup
    layers = flow_layers(recorder, h0, final_state.h, float(final_state.t), output_states(out_dir), runout)
    wl = wall_layer(setup.problem, report.get("walls"))
    if wl is not None:
        layers.append(wl)
    return write_geopackage(Path(out_dir) / GPKG, layers, setup.problem.site)
