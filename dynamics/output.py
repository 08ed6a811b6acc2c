"""Output of a flow run: VTU snapshots + a ParaView ``.pvd`` index (through meshio), the
restart state of every snapshot (``state_NNNN.npz``), ``summary.json`` and plots.

Files in the output folder::

    flow.pvd                  ParaView index (time -> snapshot)
    snapshot_NNNN.vtu         h (cell data, m), u (point data, m/s, z = 0), speed (m/s), wet (0/1)
    state_NNNN.npz            full FlowState (h, u, ALG2 multipliers, counters, history)
    summary.json              the run summary (dynamics.simulate.summary_dict), written atomically
    thickness.png             h at a few output times (colour bar / axis units)
    front_energy.png          front position (m) and kinetic energy (J) against time (s)
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import fields
from pathlib import Path

import numpy as np

from onset.jsonable import jsonable
from onset.plotting import plan_view_axes

from .simulate import FlowSetup, FlowState, SimulationResult


class SnapshotWriter:
    """Callable for ``simulate(on_output=...)``: writes a snapshot and its restart state."""

    def __init__(self, out_dir: str | Path, keep_existing: bool = False):
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.entries: list[tuple[float, str]] = []
        if keep_existing:
            self.entries = read_pvd(self.out / "flow.pvd")

    def __call__(self, setup: FlowSetup, state: FlowState) -> None:
        k = len(self.entries)
        name = f"snapshot_{k:04d}.vtu"
        write_vtu(self.out / name, setup, state)
        save_state(self.out / f"state_{k:04d}.npz", state)
        self.entries.append((float(state.t), name))
        write_pvd(self.out / "flow.pvd", self.entries)


def write_vtu(path: Path, setup: FlowSetup, state: FlowState) -> None:
    import meshio
    mesh = setup.mesh
    dim = mesh.p.shape[0]
    pts = np.zeros((mesh.p.shape[1], 3))
    pts[:, :dim] = mesh.p.T
    u3 = np.zeros((mesh.p.shape[1], 3))
    u3[:, :dim] = state.u
    ctype = "line" if dim == 1 else "triangle"
    wet = (state.h > setup.settings.dry_threshold).astype(float)
    m = meshio.Mesh(pts, [(ctype, mesh.t.T.astype(np.int64))],
                    point_data={"u": u3, "speed": np.linalg.norm(state.u, axis=1)},
                    cell_data={"h": [state.h], "wet": [wet]})
    tmp = path.with_suffix(".tmp.vtu")
    meshio.write(tmp, m, file_format="vtu")
    os.replace(tmp, path)


def write_pvd(path: Path, entries) -> None:
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', "  <Collection>"]
    for t, name in entries:
        lines.append(f'    <DataSet timestep="{t:.12g}" group="" part="0" file="{name}"/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    _atomic_text(path, "\n".join(lines))


def read_pvd(path: Path) -> list[tuple[float, str]]:
    if not path.exists():
        return []
    import re
    out = []
    for m in re.finditer(r'timestep="([^"]+)"[^>]*file="([^"]+)"', path.read_text()):
        out.append((float(m.group(1)), m.group(2)))
    return out


def save_state(path: Path, state: FlowState) -> None:
    arrays, scalars = {}, {}
    for f in fields(FlowState):
        v = getattr(state, f.name)
        if isinstance(v, np.ndarray):
            arrays[f.name] = v
        elif f.name == "history":
            scalars[f.name] = list(v)
        else:
            scalars[f.name] = v
    scalars["runout"] = None if not math.isfinite(state.runout) else state.runout
    tmp = path.with_suffix(".tmp.npz")
    with open(tmp, "wb") as fh:
        np.savez(fh, _scalars=np.array(json.dumps(scalars)), **arrays)
    os.replace(tmp, path)


def load_state(path: Path) -> FlowState:
    with np.load(path, allow_pickle=False) as d:
        scalars = json.loads(str(d["_scalars"]))
        arrays = {k: d[k] for k in d.files if k != "_scalars"}
    if scalars.get("runout") is None:
        scalars["runout"] = -math.inf
    scalars["history"] = tuple(scalars.get("history", ()))
    return FlowState(**arrays, **scalars)


def last_state(out_dir: str | Path) -> FlowState:
    """The state of the last snapshot in ``out_dir`` (for a restart)."""
    from onset.problem import ProblemError
    files = sorted(Path(out_dir).glob("state_[0-9][0-9][0-9][0-9].npz"))
    if not files:
        raise ProblemError(f"--restart: no state_NNNN.npz snapshot in {out_dir}")
    try:
        return load_state(files[-1])
    except (OSError, ValueError, KeyError, TypeError) as exc:   # truncated, foreign or older file
        raise ProblemError(f"--restart: cannot read the flow state {files[-1]}: {exc}") from exc


def write_summary(result: SimulationResult, out_dir: str | Path) -> Path:
    path = Path(out_dir) / "summary.json"
    _atomic_text(path, json.dumps(jsonable(result.summary), indent=2))
    return path


def _atomic_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def plot_run(result: SimulationResult, out_dir: str | Path, n_panels: int = 4) -> list[Path]:
    """thickness.png (h at a few output times) and front_energy.png."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    out = Path(out_dir)
    setup = result.setup
    mesh = setup.mesh
    states = sorted(out.glob("state_[0-9][0-9][0-9][0-9].npz"))
    pick = [states[i] for i in np.unique(np.linspace(0, len(states) - 1, min(n_panels, len(states)))
                                         .round().astype(int))] if states else []
    loaded = [load_state(p) for p in pick]
    paths = []
    if loaded:
        if mesh.p.shape[0] == 1:
            fig, ax = plt.subplots(figsize=(8, 3.5))
            xc = mesh.p[0][mesh.t].mean(axis=0)
            order = np.argsort(xc)
            for st in loaded:
                ax.plot(xc[order], st.h[order], label=f"t = {st.t:.3g} s")
            ax.set_xlabel("x1, downslope (m)")
            ax.set_ylabel("thickness h (m)")
            ax.legend()
        else:
            x0, y0 = mesh.p.min(axis=1)
            x1, y1 = mesh.p.max(axis=1)
            aspect = (y1 - y0) / max(x1 - x0, 1e-300)
            ncol = min(2, len(loaded))
            nrow = int(math.ceil(len(loaded) / ncol))
            fig, axs = plt.subplots(nrow, ncol, figsize=(5.5 * ncol + 1.0, (5.5 * aspect + 0.9) * nrow),
                                    squeeze=False, layout="constrained")
            for ax in axs.ravel()[len(loaded):]:
                ax.set_visible(False)
            tri = Triangulation(mesh.p[0], mesh.p[1], mesh.t.T)
            vmax = max(float(st.h.max()) for st in loaded)
            for ax, st in zip(axs.ravel(), loaded):
                c = ax.tripcolor(tri, facecolors=st.h, cmap="YlOrBr", vmin=0, vmax=vmax)
                ax.set_title(f"t = {st.t:.3g} s")
                plan_view_axes(ax, setup.problem.walls)
            fig.colorbar(c, ax=axs.ravel().tolist(), label="thickness h (m)")
        p = out / "thickness.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    hist = result.summary.get("history", [])
    if hist:
        t = [r["t"] for r in hist]
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        a1.plot(t, [r["front"] for r in hist], "o-")
        a1.set_ylabel("front position x1 (m)")
        a2.plot(t, [r["kinetic_energy"] for r in hist], "o-", color="tab:red")
        a2.set_ylabel("kinetic energy (J)" if mesh.p.shape[0] == 2 else "kinetic energy (J/m)")
        a2.set_xlabel("time t (s)")
        at = result.summary.get("arrest_time")
        if at is not None:
            for a in (a1, a2):
                a.axvline(at, color="gray", ls="--", label="arrest")
            a2.legend()
        p = out / "front_energy.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths
