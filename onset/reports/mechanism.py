"""The onset mechanism of a safety-factor result: thickness, relative speed and dissipation.

The mechanism is normalised (L(v) = 1), so its speeds and dissipation are drawn relative to
their largest value on the material; dry ground (h = 0), where the velocity is arbitrary, is
left blank. The moving region (``onset.reports.mechanism_summary``) is outlined in red, the
deposit outline dashed, the walls black.
"""

from __future__ import annotations

import math

import numpy as np

from onset.methods import SafetyFactor
from onset.model import Problem
from onset.model.thickness import problem_thickness

from .colour_scale import choose_scale
from .map_frame import PlotFrame, plot_frame
from .mechanism_summary import MOVING_THRESHOLD, MovingRegion
from .plan_view import (
    colorbar_below,
    draw_deposit_outline,
    draw_domain_outline,
    draw_isolines,
    material_arrows,
    material_triangulation,
    plan_view_axes,
    set_extent,
)

REGION_COLOR = "tab:red"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _title(result: SafetyFactor) -> str:
    f = result.safety_factor
    return f"{result.method}: safety factor {f:.4g}" if math.isfinite(f) else f"{result.method}: no load"


def plot_mechanism(result: SafetyFactor, problem: Problem, path, region: MovingRegion | None = None) -> None:
    """Thickness, onset mechanism and dissipation; the moving region ``region`` marked."""
    disc = result.discretisation
    if disc is None:
        _plot_block(result, problem, path)
    elif disc.mesh.p.shape[0] == 1:
        _plot_profile(result, problem, path, region)
    else:
        _plot_plan(result, problem, path, region)


def _plot_block(result: SafetyFactor, problem: Problem, path) -> None:
    """Analytical sheet factor: the thickness and the critical block."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5), layout="constrained")
    dom = problem.domain
    x = np.linspace(dom.origin[0], dom.origin[0] + dom.length, 400)
    try:
        th = problem_thickness(problem, 1)
        ax.fill_between(x, 0, th(x[:, None]), color="tan", alpha=0.6, label="thickness h (m)")
    except TypeError:  # values attached to a mesh: no function to draw
        pass
    det = result.details or {}
    if det.get("interval"):
        a, b = det["interval"]
        label = "critical block" if b > a else "edge collapse (zero width)"
        ax.axvspan(a, b if b > a else a + 4e-3 * dom.length, color=REGION_COLOR, alpha=0.3, label=label)
    for w in problem.walls:
        ax.axvline(w.start[0], color="k", lw=3, label="wall")
    ax.set_xlabel("x1, downslope (m)  →")
    ax.set_ylabel("h (m)")
    ax.set_title(_title(result) + (f" ({det.get('mechanism', '')})" if det.get("mechanism") else ""))
    ax.legend(loc="best", fontsize=8)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _relative_profile(mesh, mech):
    """(x, v / max|v|) for a line plot: one segment per cell for a discontinuous field."""
    x = mesh.p[0]
    if mech.discontinuous:
        nan = np.full(mesh.t.shape[1], np.nan)
        xs = np.c_[x[mesh.t].T, nan].ravel()
        vs = np.c_[mech.velocity[:, :, 0], nan].ravel()
    else:
        o = np.argsort(x)
        xs, vs = x[o], mech.velocity[o, 0]
    top = float(np.nanmax(np.abs(vs))) or 1.0
    return xs, vs / top


def _plot_profile(result: SafetyFactor, problem: Problem, path, region: MovingRegion | None) -> None:
    """1D: thickness, relative velocity and relative plastic dissipation along x1."""
    plt = _pyplot()
    disc, mech = result.discretisation, result.mechanism
    mesh, layer = disc.mesh, disc.layer
    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True, layout="constrained")
    x = mesh.p[0]
    o = np.argsort(x)
    axs[0].fill_between(x[o], 0, layer.h_nodes[o], color="tan", alpha=0.7)
    axs[0].set_ylabel("thickness h (m)")
    if mech is not None:
        xs, vs = _relative_profile(mesh, mech)
        axs[1].plot(xs, vs, color="tab:blue")
        for c in (MOVING_THRESHOLD, -MOVING_THRESHOLD):
            axs[1].axhline(c, color="0.5", lw=0.8, ls=":")
        dens = mech.dissipation / layer.area
        top = float(dens.max())
        xc = x[mesh.t].mean(axis=0)
        axs[2].bar(xc, dens / top if top > 0 else dens, width=layer.area, color="tab:red")
    axs[1].set_ylabel("relative velocity\nv / max|v| (+ downslope)")
    axs[2].set_ylabel("relative plastic\ndissipation density")
    axs[2].set_xlabel("x1, downslope (m)  →")
    for ax in axs:
        if region is not None:
            ax.axvspan(*region.x1, color=REGION_COLOR, alpha=0.15, lw=0)
        for w in problem.walls:
            ax.axvline(w.start[0], color="k", lw=3)
    title = _title(result)
    if region is not None:
        title += f"; shaded: moving (|v| >= {100 * region.threshold:.3g} % of max)"
    axs[0].set_title(title, fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _panel_size(frame: PlotFrame, mesh, n: int) -> tuple[float, float]:
    x0, x1, y0, y1 = frame.extent(mesh)
    aspect = (y1 - y0) / max(x1 - x0, 1e-300)
    w = 5.2
    return n * w, float(np.clip(0.95 * w * aspect, 1.8, 6.5)) + 1.45 + 0.4 * frame.on_map


def zoom_window(region: MovingRegion | None, mesh) -> tuple[float, float, float, float] | None:
    """A window (x0, x1, y0, y1) around a small moving region (its box grown by half its size and
    by 3 cells each way), or None when the region covers a quarter of the domain's box or more."""
    if region is None or region.x2 is None:
        return None
    lo, hi = mesh.p.min(axis=1), mesh.p.max(axis=1)
    cell = 3 * float(np.sqrt(2 * np.max(np.abs(np.diff(mesh.p[:, mesh.t[:2]], axis=1)).prod(axis=0)) + 1e-300))
    x0, x1 = region.x1
    y0, y1 = region.x2
    m = max(0.5 * max(x1 - x0, y1 - y0), cell)
    box = (max(x0 - m, lo[0]), min(x1 + m, hi[0]), max(y0 - m, lo[1]), min(y1 + m, hi[1]))
    if (box[1] - box[0]) * (box[3] - box[2]) >= 0.25 * float(np.prod(hi - lo)):
        return None
    return box


def _nodal_speed(mesh, mech):
    """(nodal velocity, nodal speed) of the mechanism (cell values averaged when discontinuous)."""
    v = mech.nodal_velocity(mesh)
    speed = np.linalg.norm(v, axis=1)
    return v, speed


def _plot_plan(result: SafetyFactor, problem: Problem, path, region: MovingRegion | None) -> None:
    """2D: thickness with the moving region, relative speed with arrows, relative dissipation;
    on a site in map coordinates over the bed (``onset.reports.map_frame``)."""
    plt = _pyplot()
    disc, mech = result.discretisation, result.mechanism
    mesh, layer = disc.mesh, disc.layer
    frame = plot_frame(problem)
    fig, axs = plt.subplots(1, 3, figsize=_panel_size(frame, mesh, 3), layout="constrained")
    zoom = zoom_window(region, mesh)
    window = frame.window(zoom) if zoom else None
    full = frame.extent(mesh)
    for k, ax in enumerate(axs):
        frame.background(ax, window if window and k else full)
    tri = material_triangulation(mesh, layer.h_mean, frame)
    scale = choose_scale(layer.h_mean)
    c0 = axs[0].tripcolor(tri, facecolors=np.maximum(layer.h_mean, scale.vmin), cmap="YlOrBr", norm=scale.norm())
    log = scale.kind == "log"
    colorbar_below(fig, c0, axs[0], scale.label("thickness h (m)") + ("; white lines: h (m)" if log else ""))
    if log:  # the thick part's values back
        draw_isolines(axs[0], mesh, layer.h_mean, frame)
    axs[0].set_title("thickness; red: moving region; dashed: deposit outline", fontsize=10)
    if mech is not None:
        _speed_panel(fig, axs[1], tri, mesh, layer, mech, window, problem.walls, frame)
        _dissipation_panel(fig, axs[2], tri, layer, mech, friction=result.method == "dvds")
    axs[1].set_title(_title(result) + (" (zoom on the moving region)" if window else ""), fontsize=10)
    for k, ax in enumerate(axs):
        set_extent(ax, mesh, frame, window if window and k else full)
        draw_deposit_outline(ax, mesh, layer.h_mean, frame=frame)
        if frame.on_map:
            draw_domain_outline(ax, mesh, frame)
        if region is not None and mech is not None:
            _region_outline(ax, tri, mesh, layer, mech, region, fill=k == 0)
        plan_view_axes(ax, problem.walls, arrow=not (window and k), frame=frame)
    if window:
        x0, x1, y0, y1 = window
        axs[0].plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="tab:blue", lw=1)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _material_top_speed(mesh, layer, speed) -> float:
    wet_nodes = np.zeros(mesh.p.shape[1], dtype=bool)
    wet_nodes[mesh.t[:, layer.h_mean > 0].ravel()] = True
    top = float(speed[wet_nodes].max()) if wet_nodes.any() else 0.0
    return top or 1.0


def _speed_panel(fig, ax, tri, mesh, layer, mech, window, walls, frame: PlotFrame) -> None:
    v, speed = _nodal_speed(mesh, mech)
    top = _material_top_speed(mesh, layer, speed)
    c = ax.tripcolor(tri, speed / top, shading="gouraud", cmap="viridis", vmin=0, vmax=1)
    colorbar_below(fig, c, ax, "relative speed |v| / max|v| (mechanism normalised: L(v) = 1)")
    material_arrows(ax, tri, v / top, n_long=14 if window else 24, window=window, walls=walls, frame=frame)


def _dissipation_panel(fig, ax, tri, layer, mech, friction: bool = False) -> None:
    """Relative plastic dissipation per unit area (log scale); ``friction``: the mechanism carries
    the basal friction dissipation instead (DVDS: rigid pieces, the plastic work is on the cuts)."""
    from matplotlib.colors import LogNorm

    dens = mech.dissipation / layer.area
    top = float(dens[layer.h_mean > 0].max()) if np.any(layer.h_mean > 0) else 0.0
    if not top > 0:
        ax.text(
            0.5,
            0.5,
            "no plastic dissipation:\nthe material moves rigidly\n(basal friction only)",
            ha="center",
            va="center",
            transform=ax.transAxes,
        )
        ax.set_title("plastic dissipation", fontsize=10)
        return
    rel = np.clip(dens / top, 1e-4, 1.0)
    c = ax.tripcolor(tri, facecolors=rel, cmap="magma", norm=LogNorm(vmin=1e-4, vmax=1.0))
    what = "basal friction" if friction else "plastic"
    colorbar_below(fig, c, ax, f"relative {what} dissipation density (log scale)")
    ax.set_title(
        "basal friction (the pieces yield on the cuts)" if friction else "where the material yields", fontsize=10
    )


def _region_outline(ax, tri, mesh, layer, mech, region: MovingRegion, fill: bool = False) -> None:
    """The level line |v| = threshold * max|v| of the nodal speed over the material (and, with
    ``fill``, the region itself shaded)."""
    _, speed = _nodal_speed(mesh, mech)
    s = speed / _material_top_speed(mesh, layer, speed)
    if fill and s.max() >= region.threshold:
        ax.tricontourf(tri, s, levels=[region.threshold, max(s.max(), 1.0) + 1e-9], colors=[REGION_COLOR], alpha=0.3)
    if s.min() < region.threshold < s.max():
        ax.tricontour(tri, s, levels=[region.threshold], colors=REGION_COLOR, linewidths=1.4)
