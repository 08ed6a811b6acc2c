"""Pictures of a flow run: thickness maps, envelopes, front and energy, forces on the walls.

Thickness and the envelopes are drawn on a perceptual colour map (viridis, magma) whose scale,
linear or logarithmic, is chosen by the data's range (``onset.reports.colour_scale``) and written
on the colour bar, so that a thin film and a pile-up at a wall are both visible; dry ground
(h <= dry threshold) is grey, distinct from the thinnest film (the darkest colour). Plan views
carry the outline of the initial deposit (dashed, the contour h = h_f of the initial thickness),
the front (red, h = h_f now), the walls and the downslope arrow, and on a site they are maps
(E, N, scale bar, north arrow, the bed's hillshade and contours: ``onset.reports.map_frame``);
every colour bar names its quantity and unit.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from dynamics.front import front_contour, front_geometry, front_thickness
from dynamics.output import load_state, state_files
from dynamics.simulate import SimulationResult
from onset.outdir import write_atomically

from .colour_scale import ColourScale, choose_scale
from .map_frame import PlotFrame, plot_frame
from .plan_view import (
    SLOPE,
    draw_dashed,
    draw_domain_outline,
    draw_isolines,
    plan_view_axes,
    set_extent,
    triangulation,
)

FIGURES = ("thickness.png", "front_energy.png", "envelopes.png", "wall_force.png")
DRY_COLOUR = "0.85"  # grey: dry ground (h <= dry threshold)
THICKNESS_CMAP = "viridis"


BAR_LABEL_WIDTH = 42  # characters: a longer colour-bar label is wrapped (it ran into the next panel)


def save_figure(fig, path: Path, dpi: int) -> None:
    """Save ``fig`` to ``path`` atomically (a temporary renamed into place, recorded by the
    output folder open there: ``onset.outdir``); the format follows the suffix."""
    write_atomically(Path(path), lambda tmp: fig.savefig(tmp, dpi=dpi, format=Path(path).suffix.lstrip(".") or None))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def thickness_norm(dry_threshold: float, h_max: float):
    """LogNorm from max(dry threshold, 1e-4 h_max) to h_max (m); a layer with nothing wet (an
    empty dome, h_max = 0) gets the decade above the dry threshold."""
    from matplotlib.colors import LogNorm

    h_max = max(float(h_max), 10.0 * max(float(dry_threshold), 1e-9))
    lo = min(max(float(dry_threshold), 1e-4 * h_max), 0.5 * h_max)
    return LogNorm(vmin=lo, vmax=h_max, clip=True)


def draw_contours(ax, setup, h, h0=None, geom=None, frame: PlotFrame = SLOPE) -> None:
    """The front (red, h = h_f of h) and, if h0 is given, the initial deposit outline (dashed)."""
    from matplotlib.collections import LineCollection

    mesh = setup.mesh
    geom = geom or front_geometry(mesh, setup.problem.walls)
    level = front_thickness(setup.settings)
    if h0 is not None:
        draw_dashed(ax, front_contour(mesh, geom, h0, level).segments, frame, colors="k", linewidths=1.0)
    if h is not None:
        segs = front_contour(mesh, geom, h, level).segments
        if len(segs):
            ax.add_collection(LineCollection(frame.segments(segs), colors="red", linewidths=1.3))


def _dry_ground(ax, tri, dry, frame: PlotFrame) -> None:
    """Dry cells in grey (translucent over the bed's hillshade on a map)."""
    ax.tripcolor(
        tri,
        facecolors=np.where(dry, 1.0, np.nan),
        cmap=_grey_map(),
        vmin=0,
        vmax=1,
        alpha=0.55 if frame.on_map else 1,
        antialiased=False,  # translucent cells drawn antialiased show every mesh edge as a seam
    )


def thickness_map(ax, setup, h, norm, h0=None, walls=None, geom=None, frame: PlotFrame | None = None):
    """h per cell on a plan view: colours above the dry threshold on ``norm`` (a matplotlib
    normalisation or a ``ColourScale``), grey dry ground, the front and the initial deposit
    outline, the walls; a map on a site. Returns the mappable for a colour bar."""
    mesh = setup.mesh
    frame = plot_frame(setup.problem) if frame is None else frame
    norm = norm.norm() if isinstance(norm, ColourScale) else norm
    window = frame.extent(mesh)
    frame.background(ax, window)
    tri = triangulation(mesh, frame)
    dry = h <= setup.settings.dry_threshold
    _dry_ground(ax, tri, dry, frame)
    c = ax.tripcolor(tri, facecolors=np.ma.masked_where(dry, np.maximum(h, norm.vmin)), cmap=THICKNESS_CMAP, norm=norm)
    from matplotlib.colors import LogNorm

    if isinstance(norm, LogNorm):  # the thick part's values back, in m
        draw_isolines(ax, mesh, np.where(dry, 0.0, h), frame, top=norm.vmax)
    draw_contours(ax, setup, h, h0, geom, frame)
    set_extent(ax, mesh, frame, window)
    draw_domain_outline(ax, mesh, frame)
    plan_view_axes(ax, setup.problem.walls if walls is None else walls, frame=frame)
    return c


def _grey_map():
    from matplotlib.colors import ListedColormap

    return ListedColormap([DRY_COLOUR])


def thickness_colorbar(fig, mappable, axes, scale: ColourScale | None = None, **kw):
    """The colour bar of a thickness map, naming the scale (``scale``; log without one)."""
    what = scale.label("thickness h (m)") if scale is not None else "thickness h (m, log scale)"
    what += "; white lines: h (m)" if scale is None or scale.kind == "log" else ""
    return fig.colorbar(mappable, ax=axes, label=f"{what}; grey: dry", **kw)


def _figure_aspect(frame: PlotFrame, mesh) -> float:
    x0, x1, y0, y1 = frame.extent(mesh)
    return (y1 - y0) / max(x1 - x0, 1e-300)


def plot_thickness_panels(path: Path, panels, suptitle: str, ncol: int = 2) -> Path:
    """panels: [(setup, h, title, walls or None, h0 or None), ...] on one log scale for h, each with
    its front and (h0 given) the outline of its initial deposit."""
    plt = _plt()
    setup0 = panels[0][0]
    frame = plot_frame(setup0.problem)
    aspect = _figure_aspect(frame, setup0.mesh)
    ncol = min(ncol, len(panels))
    nrow = int(math.ceil(len(panels) / ncol))
    fig, axs = plt.subplots(
        nrow, ncol, figsize=(4.8 * ncol + 1.2, 4.8 * aspect * nrow + 1.2), squeeze=False, layout="constrained"
    )
    scale = choose_scale(np.concatenate([p[1] for p in panels]), floor=setup0.settings.dry_threshold)
    c = None
    for ax, (setup, h, title, walls, h0) in zip(axs.ravel(), panels):
        c = thickness_map(ax, setup, h, scale, h0, walls, frame=plot_frame(setup.problem))
        ax.set_title(title, fontsize=9)
    for ax in axs.ravel()[len(panels) :]:
        ax.set_visible(False)
    thickness_colorbar(fig, c, axs.ravel().tolist(), scale, shrink=0.9)
    level = front_thickness(setup0.settings)
    fig.suptitle(f"{suptitle}\n(red: front, h = {level * 100:g} cm; dashed: initial deposit)", fontsize=10)
    save_figure(fig, path, 90)
    plt.close(fig)
    return path


def plot_profiles_1d(path: Path, setup, snapshots) -> Path:
    """1D: h(x) of a few snapshots on a linear or log axis (chosen by the range, as the maps'
    colours), the front level marked; the legend beside the plot."""
    plt = _plt()
    mesh = setup.mesh
    xc = mesh.p[0][mesh.t].mean(axis=0)
    order = np.argsort(xc)
    fig, ax = plt.subplots(figsize=(8, 3.8), layout="constrained")
    dry = setup.settings.dry_threshold
    for title, h in snapshots:
        ax.plot(xc[order], np.where(h[order] > dry, h[order], np.nan), label=title)
    if _thickness_axis(ax, np.concatenate([h for _, h in snapshots]), dry, "thickness h (m") == "log":
        ax.axhline(front_thickness(setup.settings), color="red", lw=0.8, ls=":", label="front level h_f")
    ax.set_xlabel("x1, downslope (m)  →")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    save_figure(fig, path, 100)
    plt.close(fig)
    return path


def _thickness_axis(ax, h, dry: float, what: str) -> str:
    """A thickness axis on the scale ``choose_scale`` picks for h: log (clipped, from its vmin) or
    linear from 0, said in the label ``what`` + "...; gaps: dry)"."""
    scale = choose_scale(h, floor=dry)
    if scale.kind == "log":
        ax.set_yscale("log")
        ax.set_ylim(scale.vmin, 1.5 * scale.vmax)
        ax.set_ylabel(f"{what}, log; gaps: dry)")
    else:
        ax.set_ylim(0.0, 1.08 * scale.vmax)
        ax.set_ylabel(f"{what}, linear; gaps: dry)")
    return scale.kind


def _envelope_panels(setup, envelopes) -> list[tuple]:
    """(title, cell values, quantity and unit, unit, colour map, fixed scale or None) per panel."""
    cells = setup.mesh.t.T
    return [
        ("maximum thickness", envelopes.max_thickness, "thickness h (m)", "m", THICKNESS_CMAP, None),
        ("maximum speed", envelopes.max_speed[cells].mean(axis=1), "speed |u| (m/s)", "m/s", "magma_r", None),
        (
            "maximum dynamic pressure",
            envelopes.max_dynamic_pressure[cells].mean(axis=1) / 1e3,
            "rho |u|^2 (kPa)",
            "kPa",
            "magma_r",
            None,
        ),
        (
            f"arrival of the front (h > {envelopes.level * 100:g} cm)",
            envelopes.arrival_time,
            "time of arrival t (s)",
            "s",
            "magma_r",
            "linear",
        ),
    ]


def plot_envelopes(path: Path, setup, envelopes, h0) -> Path:
    """Four maps (2D) or profiles (1D): max thickness, max speed, max dynamic pressure, arrival;
    each on a colour scale chosen by its range (linear or log, on the bar)."""
    if setup.mesh.p.shape[0] == 1:
        return _plot_envelopes_1d(path, setup, envelopes)
    plt = _plt()
    mesh = setup.mesh
    frame = plot_frame(setup.problem)
    aspect = _figure_aspect(frame, mesh)
    fig, axs = plt.subplots(2, 2, figsize=(11.5, 9.6 * aspect + 1.6), squeeze=False, layout="constrained")
    tri = triangulation(mesh, frame)
    reached = envelopes.max_thickness > setup.settings.dry_threshold
    geom = front_geometry(mesh, setup.problem.walls)
    window = frame.extent(mesh)
    for ax, (title, val, label, unit, cmap, fixed) in zip(axs.ravel(), _envelope_panels(setup, envelopes)):
        frame.background(ax, window)
        _dry_ground(ax, tri, ~reached, frame)
        show = reached & np.isfinite(val)
        floor = setup.settings.dry_threshold if unit == "m" else 0.0
        top = float(val[show].max(initial=1.0))
        scale = ColourScale("linear", 0.0, top) if fixed else choose_scale(val[show], floor)
        c = ax.tripcolor(tri, facecolors=np.ma.masked_where(~show, val), cmap=cmap, norm=scale.norm())
        bar = scale.label(label, unit)
        if unit == "m" and scale.kind == "log":
            draw_isolines(ax, mesh, np.where(show, val, 0.0), frame)
            bar += "; white lines: h (m)"
        draw_contours(ax, setup, None, h0, geom, frame)
        set_extent(ax, mesh, frame, window)
        draw_domain_outline(ax, mesh, frame)
        plan_view_axes(ax, setup.problem.walls, frame=frame)
        ax.set_title(title, fontsize=10)
        fig.colorbar(c, ax=ax, label=textwrap.fill(bar, BAR_LABEL_WIDTH), shrink=0.85)
    fig.suptitle(
        "Envelopes over the whole run (grey: never wet; white in the arrival map: wet but never thicker "
        f"than {envelopes.level * 100:g} cm; dashed: initial deposit)",
        fontsize=10,
    )
    save_figure(fig, path, 90)
    plt.close(fig)
    return path


def _plot_envelopes_1d(path: Path, setup, env) -> Path:
    plt = _plt()
    mesh = setup.mesh
    xc = mesh.p[0][mesh.t].mean(axis=0)
    oc, xn = np.argsort(xc), mesh.p[0]
    on = np.argsort(xn)
    fig, axs = plt.subplots(4, 1, figsize=(8, 9), sharex=True, layout="constrained")
    dry = setup.settings.dry_threshold
    axs[0].plot(xc[oc], np.where(env.max_thickness[oc] > dry, env.max_thickness[oc], np.nan))
    _thickness_axis(axs[0], env.max_thickness, dry, "max h (m")
    axs[1].plot(xn[on], env.max_speed[on])
    axs[1].set_ylabel("max speed (m/s)")
    axs[2].plot(xn[on], env.max_dynamic_pressure[on] / 1e3)
    axs[2].set_ylabel("max rho |u|^2 (kPa)")
    axs[3].plot(xc[oc], env.arrival_time[oc], ".")
    axs[3].set_ylabel(f"arrival (s), h > {env.level * 100:g} cm")
    axs[3].set_xlabel("x1, downslope (m)  →")
    fig.suptitle("Envelopes over the whole run", fontsize=11)
    save_figure(fig, path, 100)
    plt.close(fig)
    return path


def plot_front_energy(path: Path, rows, history, front0, arrest_time, dim: int) -> Path:
    """Front position (contour h = h_f, every step) and kinetic energy (outputs) against time."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, layout="constrained")
    t = [0.0] + [r["t"] for r in rows]
    x = [front0] + [r["front_m"] if r["front_m"] is not None else np.nan for r in rows]
    a1.plot(t, x, "-")
    a1.set_ylabel("front position x1 (m)")
    a1.set_title("front: furthest x1 of the contour h = h_f", fontsize=9)
    a2.plot([r["t"] for r in history], [r["kinetic_energy"] for r in history], "o-", color="tab:red", ms=3)
    a2.set_ylabel("kinetic energy (J)" if dim == 2 else "kinetic energy (J/m)")
    a2.set_xlabel("time t (s)")
    if arrest_time is not None:
        for a in (a1, a2):
            a.axvline(arrest_time, color="gray", ls="--", label="arrest")
        a2.legend()
    save_figure(fig, path, 100)
    plt.close(fig)
    return path


def plot_wall_forces(path: Path, walls_report: dict, dim: int) -> Path:
    """Normal (solid) and tangential (dashed) force on every wall against time (kN), peaks marked,
    and the momentum balance of the whole layer (grey) against the sum of the x1 forces."""
    plt = _plt()
    s = walls_report["series"]
    t = np.array(s["t"])
    fig, ax = plt.subplots(figsize=(7.2, 4.2), layout="constrained")
    for k, w in enumerate(walls_report["per_wall"]):
        col = f"C{k}"
        fn = np.array(s["normal_N"][k]) / 1e3
        ax.plot(t, fn, color=col, label=f"wall {k + 1}: normal" + _overtopping_label(w.get("overtopping")))
        if (w.get("overtopping") or {}).get("overtopped"):  # from here on its overtopped nodes take nothing
            ax.axvline(w["overtopping"]["first_time_s"], color=col, ls=":", lw=1.0)
        if dim == 2:
            ax.plot(
                t, np.array(s["tangential_N"][k]) / 1e3, color=col, ls="--", lw=0.8, label=f"wall {k + 1}: tangential"
            )
        if "peak_normal_N" in w:
            ax.plot([w["peak_normal_time_s"]], [w["peak_normal_N"] / 1e3], "v", color=col)
            ax.annotate(
                f"{w['peak_normal_N'] / 1e3:.3g} kN",
                (w["peak_normal_time_s"], w["peak_normal_N"] / 1e3),
                textcoords="offset points",
                xytext=(-4, 6),
                ha="right",
                fontsize=8,
                color=col,
            )
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("force of the layer on the wall (kN)")
    ax.set_title("Force on the walls (▼: peak; dotted: first overtopping)", fontsize=10)
    ax.margins(y=0.12)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # beside the curves
    save_figure(fig, path, 100)
    plt.close(fig)
    return path


def _overtopping_label(o: dict | None) -> str:
    """The legend's note on a wall with a height: its crest and the volume over it."""
    if not o:
        return ""
    if not o["overtopped"]:
        return f" (H = {o['height_m']:.3g} m, not overtopped)"
    return f" (H = {o['height_m']:.3g} m, {o['volume_m3']:.3g} m3 over the crest)"


def plot_run(result: SimulationResult, out_dir, n_panels: int = 4, recorder=None, rows=None, report=None) -> list[Path]:
    """thickness.png and front_energy.png, and with a recorder envelopes.png and wall_force.png."""
    out = Path(out_dir)
    setup = result.setup
    files = state_files(out)
    pick = np.unique(np.linspace(0, len(files) - 1, min(n_panels, len(files))).round().astype(int)) if files else []
    loaded = [load_state(files[i], with_history=False) for i in pick]
    h0 = loaded[0].h if loaded and loaded[0].t == 0.0 else None
    paths = []
    if loaded:
        snaps = [(f"t = {st.t:.3g} s", st.h) for st in loaded]
        if setup.mesh.p.shape[0] == 1:
            paths.append(plot_profiles_1d(out / "thickness.png", setup, snaps))
        else:
            panels = [(setup, h, title, None, h0) for title, h in snaps]
            paths.append(plot_thickness_panels(out / "thickness.png", panels, "Thickness h at a few output times"))
    history = result.summary.get("history", [])
    if history:
        rows = rows or []
        f0 = (report or {}).get("front", {}).get("initial_front_m")
        front0 = f0 if f0 is not None else (history[0].get("front", np.nan))
        if not rows:
            rows = [{"t": r["t"], "front_m": r.get("front")} for r in history[1:]]
        paths.append(
            plot_front_energy(
                out / "front_energy.png",
                rows,
                history,
                front0,
                result.summary.get("arrest_time"),
                setup.mesh.p.shape[0],
            )
        )
    if recorder is not None:
        paths.append(
            plot_envelopes(
                out / "envelopes.png", setup, recorder.envelopes, h0 if h0 is not None else result.state.h * 0
            )
        )
    if report and "walls" in report:
        paths.append(plot_wall_forces(out / "wall_force.png", report["walls"], setup.mesh.p.shape[0]))
    return paths
