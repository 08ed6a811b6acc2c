"""Example 6: a site study from survey files, end to end, in map coordinates.

    python examples/site_study.py --out out/site_study            # ~15 s (mesh 2 m, adaptive bracket, 6 s of flow)
    python examples/site_study.py --quick --out out/site_quick     # a few s (mesh 5 m, one bracket, 1 s of flow)

The problem is examples/site_study.toml: an irregular deposit of mud surveyed on a 2.5 m grid
(examples/data/site_deposit.asc, ESRI ASCII, thickness normal to the slope), on a slope whose
angle and fall line come from the plane fitted to a DEM of the bed (examples/data/site_bed.tif,
GeoTIFF in UTM 32N, EPSG:32632), a Bingham mud, and a wall across the slope below the deposit; the
outline and the wall are given in map coordinates (easting, northing). The survey files are made
by examples/data/make_site_survey.py.

It prints and writes into --out:

- the site frame: fitted angle and azimuth, the DEM misfit (RMS and maximum, m), the CRS;
- the deposit: area (in the slope plane and on the map) and volume (m^3);
- the safety factor as a certified bracket (lower <= lambda_c <= upper, adaptive refinement
  unless --quick) and its verdict;
- if the layer flows, a short flow (``[dynamics]`` of the file, ``--t-end`` to change it):
  runout, whether the mass reaches the wall, the final factor;
- ``thickness.tif`` (initial h, m), ``mechanism_speed.tif`` (|v| of the onset mechanism,
  relative: L(v) = 1), ``flow_thickness.tif`` (h at the end of the flow, m): GeoTIFFs on a
  north-up grid of the map, with the CRS;
- ``mechanism.vtu`` and ``flow_final.vtu``: the mesh with map points (E, N, z on the bed plane)
  and velocities in map components, for ParaView or a GIS;
- ``site_map.png`` (initial thickness and mechanism, final thickness, on the map) and
  ``summary.md``, ``summary.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import onset  # noqa: E402
from onset.fem.georef import write_geotiff, write_vtu  # noqa: E402
from onset.fem.quadrature import cell_quadrature  # noqa: E402
from onset.model.site import map_points  # noqa: E402

PROBLEM = HERE / "site_study.toml"
QUICK = dict(mesh_size=5.0, t_end=1.0)
RESOLUTION = 1.0  # m: cell of the GeoTIFFs on the map
FULL = dict(target_gap=0.05, max_cells=8000)


def build_problem(quick: bool, mesh_size: float | None = None, t_end: float | None = None) -> onset.Problem:
    """The shipped problem, coarser with --quick; every change is one ``with_`` call."""
    pb = onset.load_problem(PROBLEM)
    changes = {}
    if mesh_size or quick:
        changes["domain__mesh_size"] = mesh_size or QUICK["mesh_size"]
    if t_end or quick:
        changes["dynamics__t_end"] = t_end or QUICK["t_end"]
    return pb.with_(**changes) if changes else pb


def deposit_measures(disc) -> dict:
    """Area where h > 0 (slope plane and map, m^2) and volume int h dA (m^3) by quadrature."""
    pts, w, _ = cell_quadrature(disc.mesh)
    h = disc.thickness(pts)
    volume = float(np.sum(w * h))
    wet_area = float(np.sum(w * (h > 0)))
    cos_t = math.cos(math.radians(disc.problem.slope.angle_degrees))
    return {"volume_m3": volume, "area_slope_m2": wet_area, "area_map_m2": wet_area * cos_t}


def safety_bracket(problem: onset.Problem, quick: bool) -> onset.SafetyFactor:
    """lower <= lambda_c <= upper: one mesh with --quick, adaptive refinement otherwise."""
    if quick:
        return onset.safety_factor(problem, method="bracket")
    return onset.safety_factor(problem, method="bracket", refine="adaptive", **FULL)


def write_onset_outputs(out: Path, result: onset.SafetyFactor, problem: onset.Problem) -> list[Path]:
    """GeoTIFFs of the initial thickness and of the mechanism speed, and the mechanism as VTU."""
    disc = result.discretisation
    mesh, frame = disc.mesh, problem.site
    h_nodes = disc.thickness(mesh.p.T)
    speed = np.linalg.norm(result.mechanism.nodal_velocity(mesh), axis=1)
    return [
        write_geotiff(
            out / "thickness.tif", mesh, h_nodes, frame, RESOLUTION, description="thickness h (m), normal to the slope"
        ),
        write_geotiff(
            out / "mechanism_speed.tif", mesh, speed, frame, RESOLUTION, description="mechanism speed (relative)"
        ),
        write_vtu(
            out / "mechanism.vtu",
            mesh,
            frame,
            point_data={"velocity": result.mechanism.nodal_velocity(mesh), "speed": speed, "h": h_nodes},
        ),
    ]


def short_flow(problem: onset.Problem, out: Path) -> tuple[dict, list[Path], object]:
    """The [dynamics] run from rest; its final thickness and velocity in map coordinates."""
    from dynamics.simulate import simulate

    res = simulate(problem)
    mesh, st = res.setup.mesh, res.state
    frame = problem.site
    files = [
        write_geotiff(out / "flow_thickness.tif", mesh, st.h, frame, RESOLUTION, "cell", "thickness h (m)"),
        write_vtu(out / "flow_final.vtu", mesh, frame, point_data={"u": st.u}, cell_data={"h": st.h}),
    ]
    s = res.summary
    wall_x = min(min(w.start[0], w.end[0]) for w in problem.walls) if problem.walls else math.inf
    wet = st.h > res.setup.settings.dry_threshold
    touching = wet & res.setup.ops.wall[mesh.t].any(axis=0)  # wet cells with a vertex on a wall
    keys = ("t_final", "arrest_time", "runout", "steps", "final_safety_factor", "mass_balance_error", "mass_initial")
    summary = {k: s[k] for k in keys} | {"reaches_wall": bool(touching.any()), "wall_x1": wall_x}
    summary["volume_at_wall_m3"] = float(np.sum((st.h * res.setup.ops.area)[touching]))
    return summary, files, res


def plot_site_map(path: Path, problem, result, flow) -> Path:
    """Initial thickness with the mechanism's moving region, and the final thickness, on the map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    frame = problem.site
    E0, N0 = frame.origin
    panels = [("initial thickness, onset mechanism (contours: relative speed)", result.discretisation.mesh, None)]
    if flow is not None:
        panels.append((f"thickness at t = {flow.state.t:.3g} s", flow.setup.mesh, flow.state.h))
    fig, axs = plt.subplots(
        1, len(panels), figsize=(5.2 * len(panels), 5.0), squeeze=False, layout="constrained", sharex=True, sharey=True
    )
    for ax, (title, mesh, h_cells) in zip(axs[0], panels):
        xy = map_points(mesh.p.T, frame)
        tri = Triangulation(xy[:, 0] - E0, xy[:, 1] - N0, mesh.t.T)
        if h_cells is None:
            h = result.discretisation.thickness(mesh.p[:, mesh.t].mean(axis=1).T)
            c = ax.tripcolor(tri, facecolors=np.ma.masked_less_equal(h, 0.0), cmap="YlOrBr", vmin=0)
            speed = np.linalg.norm(result.mechanism.nodal_velocity(mesh), axis=1)
            ax.tricontour(tri, speed / speed.max(), levels=[0.1, 0.5, 0.9], colors="C0", linewidths=0.8)
        else:
            c = ax.tripcolor(tri, facecolors=np.ma.masked_less_equal(h_cells, 1e-3), cmap="YlOrBr", vmin=0)
        _map_decorations(ax, problem, frame)
        ax.set_title(title, fontsize=9)
        fig.colorbar(c, ax=ax, label="thickness h (m)", shrink=0.7)
    fig.suptitle(f"site study ({frame.crs or 'no CRS'}), origin E {E0:.0f} m, N {N0:.0f} m", fontsize=10)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _map_decorations(ax, problem, frame):
    from onset.model.geometry import domain_polygon

    E0, N0 = frame.origin
    ring = np.asarray(domain_polygon(problem.domain).exterior.coords)
    m = frame.to_map(ring)
    ax.plot(m[:, 0] - E0, m[:, 1] - N0, color="0.3", lw=1)
    for w in problem.walls:
        ab = frame.to_map(np.array([w.start, w.end]))
        ax.plot(ab[:, 0] - E0, ab[:, 1] - N0, color="k", lw=3, solid_capstyle="butt")
    d = frame.downslope * 12.0
    ax.annotate("downslope", xy=(d[0], d[1]), xytext=(0, 0), arrowprops=dict(arrowstyle="->"), fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("easting - E0 (m)")
    ax.set_ylabel("northing - N0 (m)")


def summary_lines(report: dict) -> list[str]:
    fit, site, dep, sf = report["plane_fit"], report["site"], report["deposit"], report["safety_factor"]
    lines = [
        f"site: downslope azimuth {site['azimuth_degrees']:.2f} deg (clockwise from north), CRS {site['crs']}",
        f"slope from the DEM ({fit['points']} cells over the domain): {fit['angle_degrees']:.3f} deg, "
        f"misfit RMS {fit['rms_misfit']:.3f} m, max {fit['max_misfit']:.3f} m (tolerance {fit['tolerance']:g} m)",
        f"deposit: {dep['volume_m3']:.0f} m^3 over {dep['area_slope_m2']:.0f} m^2 of slope "
        f"({dep['area_map_m2']:.0f} m^2 on the map)",
        f"safety factor: {sf['lower']:.4f} <= lambda_c <= {sf['upper']:.4f} ({sf['cells']} cells): {sf['verdict']}",
    ]
    fl = report.get("flow")
    if fl:
        lines.append(
            f"flow to t = {fl['t_final']:.3g} s: runout x1 = {fl['runout']:.1f} m, "
            f"{'reaches' if fl['reaches_wall'] else 'does not reach'} the wall at x1 = {fl['wall_x1']:.1f} m "
            f"({fl['volume_at_wall_m3']:.1f} m^3 in the cells along it), "
            f"final P1 factor {fl['final_safety_factor']:.4g}"
        )
    return lines


def run(quick: bool = False, out: Path | str = "out/site_study", progress: bool = True, **kw) -> dict:
    """The whole study; returns what summary.json holds plus the result objects."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    problem = build_problem(quick, kw.get("mesh_size"), kw.get("t_end"))
    result = safety_bracket(problem, quick)
    files = write_onset_outputs(out, result, problem)
    report = {
        "site": {k: getattr(problem.site, k) for k in ("azimuth_degrees", "origin", "origin_elevation", "crs")},
        "plane_fit": vars(problem.site.plane_fit),
        "deposit": deposit_measures(result.discretisation),
        "safety_factor": {
            "lower": result.lower,
            "upper": result.upper,
            "verdict": result.verdict,
            "cells": result.n_cells,
        },
    }
    flow = None
    if result.flows:
        report["flow"], flow_files, flow = short_flow(problem, out)
        files += flow_files
    files.append(plot_site_map(out / "site_map.png", problem, result, flow))
    report["seconds"] = time.perf_counter() - t0
    report["files"] = [f.name for f in files]
    _write(out / "summary.json", json.dumps(onset.model.jsonable.jsonable(report), indent=2))
    cmd = "python examples/site_study.py" + (" --quick" if quick else "")
    lines = summary_lines(report)
    md = [f"# Site study\n\nCommand: `{cmd}`\n"] + [f"- {x}" for x in lines] + ["", "![site map](site_map.png)", ""]
    _write(out / "summary.md", "\n".join(md))
    if progress:
        print("\n".join(lines))
        print(f"written to {out}/: {', '.join(report['files'])} ({report['seconds']:.1f} s)")
    return report | {"result": result, "flow_result": flow, "problem": problem}


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/site_study", help="output folder")
    ap.add_argument("--quick", action="store_true", help="coarse mesh, one bracket, 1 s of flow (tests)")
    ap.add_argument("--mesh-size", type=float, default=None, help="mesh size (m, slope plane)")
    ap.add_argument("--t-end", type=float, default=None, help="end of the flow (s)")
    args = ap.parse_args(argv)
    run(args.quick, args.out, mesh_size=args.mesh_size, t_end=args.t_end)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
