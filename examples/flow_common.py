"""What the flow examples (dome_spreading.py, barriers.py, reservoir.py) share: a run through the
flow driver (``dynamics.driver``, the one ``onset simulate`` uses) that records every step
(``dynamics.recorder``: envelopes, the smooth front, the force on the walls, the outflow), keeps
the thickness at the output times, and the figures.

Figures follow one convention (``onset.reports.flow_figures``): x1 downslope (m) to the right
with an arrow "downslope", x2 across (m), thickness h on a log colour scale (m) with dry ground
grey, the front (red: the contour h = h_f, 1 cm) and the initial deposit (dashed) outlined,
walls drawn as thick black lines.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynamics.driver import plan_run
from dynamics.driver import run_flow as run_flow_in_memory
from dynamics.progress import progress_display
from dynamics.recorder import FlowRecorder
from dynamics.simulate import FlowSetup, SimulationResult, final_safety_factor
from onset.model import Problem
from onset.reports.flow_figures import plot_thickness_panels


@dataclass(frozen=True)
class FlowRun:
    """A finished run with what the figures need."""

    label: str
    result: SimulationResult
    initial_factor: float  # P1 safety factor of h0 on the run's mesh
    times: np.ndarray  # (k,) time of every step (s), starting at 0
    front: np.ndarray  # (k,) front position at that time: furthest x1 of the contour h = h_f (m)
    snapshots: tuple  # ((t, h), ...) at the output times
    recorder: FlowRecorder  # envelopes, outflow of the run
    rows: tuple  # one dict per step (dynamics.recorder)
    report: dict  # front, envelopes, walls, outflow sections (FlowRecorder.report)

    @property
    def setup(self) -> FlowSetup:
        return self.result.setup

    @property
    def summary(self) -> dict:
        return self.result.summary

    @property
    def runout(self) -> float | None:
        """Runout from the smooth front (m); None if the front reached the domain boundary."""
        return self.report["front"]["runout_m"]


def run_flow(problem: Problem, label: str, h0: np.ndarray | None = None, progress: bool = True, mesh=None) -> FlowRun:
    """A run from rest through the flow driver (``dynamics.driver``, in memory), recording every
    step; progress on stderr (a bar on a terminal, one line per output time otherwise)."""
    plan = plan_run(problem, h0=h0, mesh=mesh)
    lam0 = final_safety_factor(plan.setup, plan.state.h)
    run = run_flow_in_memory(plan, progress_display(enabled=progress, file=sys.stderr, label=label))
    rows, report = run.rows, run.report
    f0 = report["front"]["initial_front_m"]
    front = [f0 if f0 is not None else -math.inf] + [
        r["front_m"] if r["front_m"] is not None else -math.inf for r in rows
    ]
    return FlowRun(
        label=label,
        result=run.result,
        initial_factor=lam0,
        times=np.array([0.0] + [r["t"] for r in rows]),
        front=np.array(front),
        snapshots=run.snapshots,
        recorder=run.recorder,
        rows=rows,
        report=report,
    )


def cell_centroids(setup: FlowSetup) -> np.ndarray:
    """(m, 2) cell centroids (m)."""
    return setup.mesh.p[:, setup.mesh.t].mean(axis=1).T


def mass_where(setup: FlowSetup, h: np.ndarray, mask: np.ndarray) -> float:
    """rho sum_{T in mask} h_T |T| (kg)."""
    return float(setup.law.density * np.sum((h * setup.ops.area)[mask]))


def example_parser(doc: str, default_out: str, quick_mesh: float) -> argparse.ArgumentParser:
    """The options every flow example takes: --out, --quick, --mesh-size, --no-progress."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--out", default=default_out, help="output folder")
    ap.add_argument("--quick", action="store_true", help=f"coarse mesh ({quick_mesh} m) for tests")
    ap.add_argument("--mesh-size", type=float, default=None, help="mesh size (m), overrides --quick")
    ap.add_argument("--no-progress", action="store_true")
    return ap


# --------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_panels(path: Path, panels, suptitle: str, ncol: int = 2) -> Path:
    """panels: [(setup, h, title, walls or None, h0 or None), ...] on a common log scale for h,
    with the front and (h0 given) the initial deposit outlined."""
    return plot_thickness_panels(path, panels, suptitle, ncol)


def plot_fronts(path: Path, runs, title: str, ylabel: str = "front position x1, downslope (m)", marks=None) -> Path:
    """Front position against time for every run; the arrest time of each marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    for k, run in enumerate(runs):
        col = f"C{k}"
        ax.plot(run.times, run.front, color=col, label=run.label)
        at = run.summary["arrest_time"]
        if at is not None:
            ax.axvline(at, color=col, ls=":", lw=1)
            ax.plot([at], [np.interp(at, run.times, run.front)], "o", color=col)
    for y, text in marks or ():
        ax.axhline(y, color="k", lw=1.5)
        ax.text(ax.get_xlim()[0], y, " " + text, va="bottom", fontsize=8)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title + "\n(dots and dotted lines: arrest)", fontsize=10)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def write_markdown(path: Path, title: str, command: str, lines, figures) -> Path:
    """A short summary: command, findings (bullets), figures (relative links). Written atomically."""
    import os

    text = [f"# {title}", "", f"Command: `{command}`", ""] + [f"- {x}" for x in lines] + [""]
    text += [f"![{Path(f).stem}]({Path(f).name})" for f in figures] + [""]
    tmp = path.with_suffix(".tmp")
    tmp.write_text("\n".join(text))
    os.replace(tmp, path)
    return path
