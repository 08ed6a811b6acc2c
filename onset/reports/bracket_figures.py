"""Pictures of a certified bracket: the static stress field and the refinement history."""

from __future__ import annotations

import numpy as np

from onset.bounds.bracket import BracketStep

from .map_frame import plot_frame
from .plan_view import draw_domain_outline, plan_view_axes, set_extent, triangulation


def plot_history(history, path, title: str = "") -> None:
    """Lower and upper bounds and the relative gap against the number of cells."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [h.n_cells for h in history]
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    nan = float("nan")  # a side that failed at a step is not drawn there
    axs[0].plot(
        n, [nan if h.upper is None else h.upper for h in history], "v-", color="tab:red", label="upper (kinematic)"
    )
    axs[0].plot(
        n, [nan if h.lower is None else h.lower for h in history], "^-", color="tab:blue", label="lower (static)"
    )
    axs[0].set_xscale("log")
    axs[0].set_xlabel("cells (log scale)")
    axs[0].set_ylabel("safety factor lambda (-)")
    axs[0].legend(loc="best")
    gaps = [nan if h.gap is None else max(h.gap, 1e-16) for h in history]
    axs[1].loglog(n, gaps, "o-", color="black")
    axs[1].set_xlabel("cells (log scale)")
    axs[1].set_ylabel("relative gap (upper - lower) / upper (-, log scale)")
    for ax in axs:
        ax.grid(True, which="both", alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_stress(result, problem, path) -> None:
    """The static field: yield utilisation ||A^{-1} N'||_s / kbar, mean pressure-like part and basal shear."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stress = result.stress
    disc = result.discretisation
    if stress is None or disc is None:
        fig, ax = plt.subplots(figsize=(5, 3))
        ax.text(0.5, 0.5, "no static field (no load)", ha="center", va="center")
        ax.set_axis_off()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        return
    mesh = disc.mesh
    title = f"static field: lower bound {result.lower:.4g}" if result.lower is not None else "static field"
    if mesh.p.shape[0] == 1:
        x = mesh.p[0][mesh.t].T  # (m, 2)
        fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        order = np.argsort(x.mean(axis=1))
        xs = x[order].ravel()
        axs[0].plot(xs, stress.membrane[order, :, 0].ravel(), color="tab:blue", label="N'11")
        axs[0].plot(xs, stress.total[order, :, 0].ravel(), color="tab:gray", ls="--", label="S = N'11 - lambda pbar")
        axs[0].set_ylabel("N/m")
        axs[0].legend(loc="best")
        xc = x.mean(axis=1)
        axs[1].bar(xc, stress.yield_utilisation, width=np.abs(np.diff(x, axis=1)[:, 0]), color="tab:red")
        axs[1].set_ylabel("yield utilisation")
        axs[2].bar(xc, stress.basal_shear[:, 0], width=np.abs(np.diff(x, axis=1)[:, 0]), color="tab:green")
        axs[2].set_ylabel("basal shear tau_b (Pa)")
        axs[2].set_xlabel("x1, downslope (m)  →")
        axs[0].set_title(title)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return
    frame = plot_frame(problem)
    tri = triangulation(mesh, frame)
    N = stress.membrane.mean(axis=1)
    x0, x1, y0, y1 = frame.extent(mesh)
    fig, axs = plt.subplots(
        1, 3, figsize=(16, float(np.clip(5.2 * (y1 - y0) / (x1 - x0), 2.5, 7.0)) + 1.6), layout="constrained"
    )
    c0 = axs[0].tripcolor(tri, facecolors=stress.yield_utilisation, cmap="inferno", vmin=0, vmax=1)
    fig.colorbar(c0, ax=axs[0], label="yield utilisation (-; 1 = at yield); linear", location="bottom", shrink=0.8)
    axs[0].set_title(title)
    c1 = axs[1].tripcolor(tri, facecolors=0.5 * (N[:, 0] + N[:, 1]), cmap="coolwarm")
    fig.colorbar(c1, ax=axs[1], label="(N'11 + N'22) / 2 (N/m); linear", location="bottom", shrink=0.8)
    axs[1].set_title("mean membrane stress")
    tb = np.linalg.norm(stress.basal_shear, axis=1)
    c2 = axs[2].tripcolor(tri, facecolors=tb, cmap="viridis")
    fig.colorbar(c2, ax=axs[2], label="basal shear |tau_b| (Pa); linear", location="bottom", shrink=0.8)
    axs[2].set_title("basal shear")
    for ax in axs:
        set_extent(ax, mesh, frame, (x0, x1, y0, y1))
        draw_domain_outline(ax, mesh, frame)
        plan_view_axes(ax, problem.walls, frame=frame)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report_figures(result, problem) -> dict:
    """Extra pictures for ``write_report``: the static field and, when refined, the history."""
    figs = {}
    if result.stress is not None or result.method in ("static", "bracket"):
        figs["stress.png"] = lambda path: plot_stress(result, problem, path)
    hist = result.details.get("history") if result.details else None
    if hist and len(hist) > 1:
        steps = [BracketStep(**h) for h in hist]
        figs["history.png"] = lambda path: plot_history(
            steps,
            path,
            title=f"{result.details.get('refine')} refinement: lower static, "
            f"upper {result.details.get('upper_method')}",
        )
    return figs
