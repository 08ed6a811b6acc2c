"""Picture of a DVDS result: the best split over the thickness map, with the pieces' rigid motions
drawn only where there is material (the velocity of dry ground is not a result)."""

from __future__ import annotations

import math

import numpy as np

from onset.methods import SafetyFactor

from .map_frame import PlotFrame, plot_frame
from .plan_view import (
    colorbar_below,
    draw_deposit_outline,
    draw_domain_outline,
    material_triangulation,
    plan_view_axes,
    quiver_clear_of_walls,
    set_extent,
)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _title(result: SafetyFactor) -> str:
    det = result.details
    if not math.isfinite(result.safety_factor):
        return "DVDS: no load"
    title = f"DVDS ({det.get('family')}): factor {result.safety_factor:.4g}"
    if det.get("p1_factor") is not None:
        title += f"   (P1 FE: {det['p1_factor']:.4g})"
    return title


def plot_split(result: SafetyFactor, problem, path) -> None:
    """The best split over the thickness map, with the rigid velocity field of each piece."""
    if result.discretisation.mesh.p.shape[0] == 1:
        _plot_intervals(result, problem, path)
    else:
        _plot_pieces(result, problem, path)


def _plot_intervals(result: SafetyFactor, problem, path) -> None:
    """1D: the thickness and the rigid velocity of every piece (sub-interval)."""
    plt = _pyplot()
    mesh, layer = result.discretisation.mesh, result.discretisation.layer
    pieces = result.details.get("pieces", [])
    fig, ax = plt.subplots(figsize=(8, 3.5), layout="constrained")
    x = mesh.p[0]
    o = np.argsort(x)
    ax.fill_between(x[o], 0, layer.h_nodes[o], color="tan", alpha=0.6, label="thickness h (m)")
    ax2 = ax.twinx()
    top = max([abs(pc["motion"][0]) for pc in pieces] + [0.0]) or 1.0
    for k, pc in enumerate(pieces):
        a, b = pc["interval"]
        v = pc["motion"][0] / top
        v = 0.0 if abs(v) < 1e-6 else v
        ax2.plot([a, b], [v, v], lw=3, label=f"piece {k}: v = {v:+.2f}" if v else f"piece {k}: at rest")
    for w in problem.walls:
        ax.axvline(w.start[0], color="k", lw=3)
    ax2.set_ylim(-1.15 if any(pc["motion"][0] < 0 for pc in pieces) else -0.1, 1.15)
    ax2.set_ylabel("relative rigid velocity v / max|v|")
    ax2.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=min(4, max(1, len(pieces))), fontsize=8)
    ax.set_xlabel("x1, downslope (m)  →")
    ax.set_ylabel("h (m)")
    ax.set_title(_title(result))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _piece_velocity(pc: dict, pts: np.ndarray, ell: float) -> np.ndarray:
    """Rigid velocity a + (w / ell) e3 x (x - x_k) of a piece at the points (n, 2)."""
    z = np.asarray(pc["motion"], dtype=float)
    w = z[2] if len(z) == 3 else 0.0
    d = (pts - np.asarray(pc["centroid"], dtype=float)) / ell
    return np.stack([z[0] - w * d[:, 1], z[1] + w * d[:, 0]], axis=1)


def _grid_on_material(tri, mesh, h_cells, n_long: int = 24):
    """Grid points over the material (cells with h > 0) and the spacing (m)."""
    x0, y0 = mesh.p.min(axis=1)
    x1, y1 = mesh.p.max(axis=1)
    d = max(x1 - x0, y1 - y0) / n_long
    gx, gy = np.meshgrid(np.arange(x0 + d / 2, x1, d), np.arange(y0 + d / 2, y1, d))
    G = np.stack([gx.ravel(), gy.ravel()], axis=1)
    cell = tri.get_trifinder()(G[:, 0], G[:, 1])
    return G[cell >= 0], d


def _piece_fields(pieces, G, ell):
    """(piece index, points, rigid velocities) for every piece, at the grid points inside it."""
    import shapely
    from shapely.geometry import Polygon

    fields = []
    for k, pc in enumerate(pieces):
        inside = np.zeros(len(G), dtype=bool)
        for r in pc["rings"]:  # exterior rings and holes: even-odd rule
            inside ^= shapely.contains_xy(Polygon(np.asarray(r)), G[:, 0], G[:, 1])
        fields.append((k, G[inside], _piece_velocity(pc, G[inside], ell)))
    return fields


def _piece_arrows(ax, fields, d: float, walls, colors, frame: PlotFrame) -> None:
    """Arrows of each piece's rigid motion (the fastest 0.9 of the grid spacing d), none across
    walls, in the plotted frame."""
    fields = [(k, frame.xy(p), frame.vectors(v)) for k, p, v in fields]
    walls = [frame.xy([w.start, w.end]) for w in walls]
    top = max([float(np.linalg.norm(v, axis=1).max()) for _, _, v in fields if len(v)] + [0.0])
    for k, pts, v in fields:
        moving = np.linalg.norm(v, axis=1) > 1e-6 * top if top > 0 else np.zeros(len(v), dtype=bool)
        ax.plot([], [], color=colors[k % 10], lw=2, label=f"piece {k}" + ("" if np.any(moving) else " (at rest)"))
        if np.any(moving):
            p, u = pts[moving], v[moving]
            quiver_clear_of_walls(
                ax,
                p[:, 0],
                p[:, 1],
                u[:, 0],
                u[:, 1],
                walls,
                0.9 * d / top,
                color=colors[k % 10],
                width=0.004,
                edgecolor="k",
                linewidth=0.3,
            )


def _plot_pieces(result: SafetyFactor, problem, path) -> None:
    """2D: thickness, the outlines of the pieces, their rigid motions on the material."""
    plt = _pyplot()
    mesh, layer = result.discretisation.mesh, result.discretisation.layer
    det = result.details
    pieces = det.get("pieces", [])
    frame = plot_frame(problem)
    x0, x1, y0, y1 = frame.extent(mesh)
    aspect = (y1 - y0) / max(x1 - x0, 1e-300)
    fig, ax = plt.subplots(figsize=(9, float(np.clip(7 * aspect, 2.5, 8)) + 1.4), layout="constrained")
    frame.background(ax, (x0, x1, y0, y1))
    c0 = ax.tripcolor(material_triangulation(mesh, layer.h_mean, frame), facecolors=layer.h_mean, cmap="YlOrBr", vmin=0)
    colorbar_below(fig, c0, ax, "thickness h (m); linear scale")
    colors = plt.cm.tab10.colors
    for k, pc in enumerate(pieces):
        for r in pc["rings"]:
            r = frame.xy(np.asarray(r))
            ax.plot(r[:, 0], r[:, 1], color=colors[k % 10], lw=2)
    tri = material_triangulation(mesh, layer.h_mean)  # the slope frame: the pieces' own
    G, d = _grid_on_material(tri, mesh, layer.h_mean)
    fields = _piece_fields(pieces, G, float(det.get("ell", 1.0)))
    _piece_arrows(ax, fields, d * (math.cos(frame.site.theta) if frame.on_map else 1.0), problem.walls, colors, frame)
    draw_deposit_outline(ax, mesh, layer.h_mean, frame=frame)
    set_extent(ax, mesh, frame, (x0, x1, y0, y1))
    draw_domain_outline(ax, mesh, frame)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0.0)  # off the map
    plan_view_axes(ax, problem.walls, frame=frame)
    ax.set_title(
        _title(result) + "\narrows: rigid motion of each piece on the material (longest = fastest)", fontsize=10
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report_figures(result: SafetyFactor, problem) -> dict:
    """Extra figures of a DVDS report for ``onset.reports.report.write_report``."""
    return {"dvds_split.png": lambda path: plot_split(result, problem, path)}
