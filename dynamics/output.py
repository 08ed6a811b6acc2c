"""Output of a flow run: VTU snapshots + a ParaView ``.pvd`` index (through meshio), one restart
state per snapshot, the run log, the summary and the tables (the plots:
``onset.reports.flow_figures``).

Files in the output folder::

    flow.pvd             ParaView index (time -> snapshot)
    snapshot_NNNN.vtu    cell data: h (m), wet (0/1), max_thickness (m), arrival_time (s, NaN:
                         not reached); point data: u (m/s, z = 0), speed (m/s), h_nodal (m, the
                         interpolant whose contour is the front), dynamic_pressure rho |u|^2 (Pa),
                         max_speed (m/s), max_dynamic_pressure (Pa); envelopes so far
    state_NNNN.npz       one FlowState (no history), the velocity solver's warm state (its own
                         arrays, stored as they are), the envelopes and outflow arrays, the run
                         fingerprint (``dynamics.fingerprint``): what a restart needs
    history.jsonl        the run log, one JSON line per output, appended: the output number, t,
                         step, snapshot, the history records since the previous output and one
                         row per step (front, wall forces, outflow; ``dynamics.recorder``)
    envelopes.vtu        the envelopes of the whole run (written at the end)
    wall_forces.csv      every step: per wall (wall1_... is the first [[walls]]) normal / tangential
                         / x1 / x2 force (N), and the momentum balance (N); only with walls
    front.csv            every step: front position (m), whether it is on the boundary, outflow (kg)
    summary.json         the run summary, written atomically: "status" ("incomplete" while the
                         run goes on or after a kill, "complete", "failed", "stopped"), the reason,
                         the stop reason, front, envelopes, walls, outflow, mass balance, history

Writes are ordered so that a run killed at any moment leaves a consistent prefix: snapshot k, then
its log line, then its state (atomically, via a temporary file), then the index. A restart
(``SnapshotWriter(..., keep_existing=True)`` after ``last_state``) continues from the last state
file: it cuts the log after that output and removes snapshots and states written after it.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import zipfile
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from onset.fem.georef import write_vtu as write_map_vtu
from onset.model import ProblemError
from onset.model.inputs import regular_file
from onset.model.jsonable import jsonable
from onset.outdir import append_bytes, write_atomically

from .simulate import FlowSetup, FlowState, SimulationResult

RUN_LOG = "history.jsonl"
# the iteration counts were named after ALG2 before a second velocity solver: read under the new names
OLD_STATE_KEYS = {
    "alg2_iterations_total": "velocity_iterations_total",
    "last_alg2_iterations": "last_velocity_iterations",
}
OLD_RECORD_KEYS = {"alg2_iterations": "velocity_iterations", "alg2_iterations_total": "velocity_iterations_total"}
STATE_FORMAT = "onset-flow-state/3"  # 3: the solver's state as its own arrays (2: ALG2's fields)
STATE_GLOB = "state_[0-9][0-9][0-9][0-9].npz"
SNAPSHOT_GLOB = "snapshot_[0-9][0-9][0-9][0-9].vtu"
# every file a run writes (the plots are named by onset.reports.flow_figures.FIGURES)
RUN_FILES = ("flow.pvd", RUN_LOG, "summary.json", "envelopes.vtu", "wall_forces.csv", "front.csv")


class SnapshotWriter:
    """Callable for ``simulate(on_output=...)``: writes a snapshot, its log line and its state.

    recorder: a ``dynamics.recorder.FlowRecorder`` (envelopes in the VTU files, its arrays in
    the states, its step rows in the log); fingerprint: ``dynamics.fingerprint.run_fingerprint``."""

    def __init__(self, out_dir, keep_existing: bool = False, recorder=None, fingerprint: dict | None = None):
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.recorder = recorder
        self.fingerprint = fingerprint
        self.entries: list[tuple[float, str]] = []
        self.n_records = 0
        if keep_existing:
            self._resume()
        else:
            _atomic_text(self.out / RUN_LOG, "")

    def _resume(self) -> None:
        files = state_files(self.out)
        if not files:
            return
        k = _index(files[-1])
        state, meta, _ = read_state(files[-1])
        lines = [ln for ln in read_log(self.out) if ln["output"] <= k]
        if not lines or lines[-1]["output"] != k:
            raise ProblemError(f"--restart: {self.out / RUN_LOG} lacks output {k} of {files[-1].name}")
        check_time_order(files[-1], k, state, meta, lines)
        _atomic_text(self.out / RUN_LOG, "".join(json.dumps(ln) + "\n" for ln in lines))
        for p in list(self.out.glob(STATE_GLOB)) + list(self.out.glob(SNAPSHOT_GLOB)):
            if _index(p) > k:
                p.unlink()
        for p in temporary_files(self.out):  # left by a kill in the middle of a write
            p.unlink()
        self.entries = [(float(ln["t"]), ln["snapshot"]) for ln in lines]
        self.n_records = int(meta["history_records"])
        write_pvd(self.out / "flow.pvd", self.entries)

    def __call__(self, setup: FlowSetup, state: FlowState) -> None:
        k = len(self.entries)
        name = f"snapshot_{k:04d}.vtu"
        rec = self.recorder
        if rec is not None:
            rec.observe(state)
        write_vtu(self.out / name, setup, state, rec.envelopes if rec is not None else None)
        line = {
            "output": k,
            "t": float(state.t),
            "step": int(state.step),
            "snapshot": name,
            "records": list(state.history[self.n_records :]),
            "steps": rec.take_pending() if rec is not None else [],
        }
        _append_line(self.out / RUN_LOG, json.dumps(jsonable(line)))
        meta = {"output": k, "history_records": len(state.history), "fingerprint": self.fingerprint}
        save_state(self.out / f"state_{k:04d}.npz", state, meta, rec.arrays() if rec is not None else {})
        self.entries.append((float(state.t), name))
        write_pvd(self.out / "flow.pvd", self.entries)
        self.n_records = len(state.history)


# ----------------------------------------------------------------------------- VTU / pvd


def write_vtu(path: Path, setup: FlowSetup, state: FlowState, envelopes=None) -> None:
    """One snapshot (fields: module docstring); written atomically. On a site (a ``[site]`` in the
    problem) the points are map coordinates (E, N, z) and the velocity has map components."""
    speed = np.linalg.norm(state.u, axis=1) if setup.ops.bed is None else setup.ops.bed_speed(state.u)
    wet = (state.h > setup.settings.dry_threshold).astype(float)
    point = {"u": state.u, "speed": speed, "dynamic_pressure": setup.law.density * speed * speed}
    point["h_nodal"] = _nodal_mean(setup.mesh, state.h)
    cell = {"h": state.h, "wet": wet}
    if envelopes is not None:
        cell.update(max_thickness=envelopes.max_thickness, arrival_time=envelopes.arrival_time)
        point.update(max_speed=envelopes.max_speed, max_dynamic_pressure=envelopes.max_dynamic_pressure)
    write_map_vtu(path, setup.mesh, setup.problem.site, point_data=point, cell_data=cell)


def write_envelopes_vtu(path: Path, setup: FlowSetup, envelopes) -> None:
    """envelopes.vtu: the four envelopes of the whole run on the mesh (map coordinates on a site)."""
    write_map_vtu(
        path,
        setup.mesh,
        setup.problem.site,
        point_data={"max_speed": envelopes.max_speed, "max_dynamic_pressure": envelopes.max_dynamic_pressure},
        cell_data={"max_thickness": envelopes.max_thickness, "arrival_time": envelopes.arrival_time},
    )


# GeoTIFFs of a run on a site: name -> (field, location, description, units)
MAP_RASTERS = {
    "final_thickness.tif": ("h", "cell", "final thickness h (m)", "m"),
    "max_thickness.tif": ("max_thickness", "cell", "maximum thickness over the run (m)", "m"),
    "max_speed.tif": ("max_speed", "node", "maximum speed over the run (m/s)", "m/s"),
    "max_dynamic_pressure.tif": ("max_dynamic_pressure", "node", "maximum dynamic pressure rho |u|^2 (Pa)", "Pa"),
    "arrival_time.tif": ("arrival_time", "cell", "time of arrival of the front (s; nodata: never reached)", "s"),
}


def write_map_rasters(
    out_dir: Path, setup: FlowSetup, state: FlowState, envelopes, pixel_size: float | None = None
) -> list[Path]:
    """The final thickness and the envelopes as GeoTIFFs in map coordinates (only on a site), of
    pixel ``pixel_size`` (map m; default ``site.pixel_size``, else ``onset.fem.georef``'s)."""
    site = setup.problem.site
    if site is None or setup.mesh.p.shape[0] != 2:
        return []
    from onset.fem.georef import write_geotiff

    values = {
        "h": state.h,
        **{k: getattr(envelopes, k) for k in ("max_thickness", "max_speed", "max_dynamic_pressure", "arrival_time")},
    }
    # NaN (an arrival that never came) is written as the raster's nodata
    res = pixel_size if pixel_size is not None else site.pixel_size
    return [
        write_geotiff(Path(out_dir) / name, setup.mesh, values[f], site, res, loc, desc, units)
        for name, (f, loc, desc, units) in MAP_RASTERS.items()
    ]


def _nodal_mean(mesh, h):
    from onset.fem.p1 import lumping_matrix

    L = lumping_matrix(mesh)
    return (L @ h) / np.maximum(np.asarray(L.sum(axis=1)).ravel(), 1e-300)


def write_pvd(path: Path, entries) -> None:
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
        "  <Collection>",
    ]
    for t, name in entries:
        lines.append(f'    <DataSet timestep="{t:.12g}" group="" part="0" file="{name}"/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    _atomic_text(path, "\n".join(lines))


def read_pvd(path: Path) -> list[tuple[float, str]]:
    if not path.exists():
        return []
    return [
        (float(m.group(1)), m.group(2)) for m in re.finditer(r'timestep="([^"]+)"[^>]*file="([^"]+)"', path.read_text())
    ]


# ----------------------------------------------------------------------------- states and log


def save_state(path: Path, state: FlowState, meta: dict | None = None, arrays: dict | None = None) -> None:
    """One FlowState (without its history: that is in the run log; its solver state ``warm`` as the
    arrays ``warm.arrays()``, not read here), the metadata and the extra arrays of the observers;
    written atomically."""
    arr, scalars = {}, {}
    for f in fields(FlowState):
        v = getattr(state, f.name)
        if f.name in ("history", "warm"):
            continue
        if isinstance(v, np.ndarray):
            arr[f.name] = v
        else:
            scalars[f.name] = v
    warm = state.warm if isinstance(state.warm, dict) or state.warm is None else state.warm.arrays()
    arr.update({f"w_{k}": v for k, v in (warm or {}).items()})
    scalars["runout"] = None if not math.isfinite(state.runout) else state.runout
    header = {"format": STATE_FORMAT, "state": scalars, "meta": meta or {}}
    extra = {f"x_{k}": v for k, v in (arrays or {}).items()}

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, _header=np.array(json.dumps(jsonable(header))), **arr, **extra)
            fh.flush()
            os.fsync(fh.fileno())

    write_atomically(path, write)


def read_state(path: Path) -> tuple[FlowState, dict, dict]:
    """(state with no history, metadata, observer arrays) of a state file; its ``warm`` is the dict
    of the solver's arrays (``simulate`` hands it to the solver). A truncated, empty, older or
    foreign file is a ProblemError naming it (one line), and so is one that is not a regular file."""
    regular_file(path, "--restart")  # a FIFO or a device named like a state would hang or fill memory
    try:
        with np.load(path, allow_pickle=False) as d:
            header = json.loads(str(d["_header"]))
            names = {f.name for f in fields(FlowState)}
            arrays = {k: d[k] for k in d.files if k in names}
            warm = {k[2:]: d[k] for k in d.files if k.startswith("w_")}
            extra = {k[2:]: d[k] for k in d.files if k.startswith("x_")}
        if header.get("format") == "onset-flow-state/2":
            raise ProblemError(
                f"--restart: {path} was written by an older onset simulate (state format 2, before the "
                "velocity solver's state had its own arrays); start a new run"
            )
        if header.get("format") != STATE_FORMAT:
            raise KeyError("format")
        scalars = _renamed(dict(header["state"]), OLD_STATE_KEYS)
        if scalars.get("runout") is None:
            scalars["runout"] = -math.inf
        state = FlowState(**arrays, **scalars, warm=warm or None)
    except (zipfile.BadZipFile, EOFError) as exc:
        raise ProblemError(f"--restart: {path} is truncated or empty ({type(exc).__name__}); start a new run") from None
    except ProblemError:
        raise
    except (KeyError, TypeError, ValueError, OSError) as exc:
        raise ProblemError(
            f"--restart: {path} is not a flow state written by this version of onset simulate ({exc})"
        ) from None
    return state, header.get("meta", {}), extra


def _renamed(values: dict, old_keys: dict) -> dict:
    """The dict with the keys of an older onset simulate under their present names."""
    return {old_keys.get(k, k): v for k, v in values.items()}


def check_time_order(path: Path, k: int, state: FlowState, meta: dict, lines: list[dict]) -> None:
    """Refuse a restart from state file ``path`` (output ``k``) that is not the run's output k:
    its recorded output number or time differs from the log's, or the log's times do not
    increase (state files renamed or swapped)."""
    times = [float(ln["t"]) for ln in lines]
    if int(meta.get("output", -1)) != k or not math.isclose(float(state.t), times[-1], rel_tol=1e-12, abs_tol=1e-300):
        raise ProblemError(
            f"--restart: {path.name} is not output {k} of the run (state files renamed?); start a new run"
        )
    if any(b <= a for a, b in zip(times, times[1:])) or [int(ln["output"]) for ln in lines] != list(range(len(lines))):
        raise ProblemError(f"--restart: the outputs in {path.parent / RUN_LOG} are not in time order; start a new run")


def temporary_files(out_dir) -> list[Path]:
    """Files a write in progress leaves if it is killed (removed by the next run in the folder)."""
    out = Path(out_dir)
    return list(out.glob("*.tmp.npz")) + list(out.glob("*.tmp.vtu")) + list(out.glob(".tmp-*"))


def state_files(out_dir) -> list[Path]:
    return sorted(Path(out_dir).glob(STATE_GLOB))


def read_log(out_dir) -> list[dict]:
    """The run log's lines (a last line cut by a kill is left out)."""
    path = Path(out_dir) / RUN_LOG
    if not path.exists():
        return []
    regular_file(path, "--restart")
    lines = []
    for raw in path.read_text().splitlines(keepends=True):
        if not raw.endswith("\n"):
            break
        try:
            lines.append(json.loads(raw))
        except json.JSONDecodeError:
            break
    return lines


def load_state(path: Path, with_history: bool = True) -> FlowState:
    """The state of a state file, with its history rebuilt from the run log beside it."""
    state, meta, _ = read_state(Path(path))
    if not with_history:
        return state
    upto = int(meta.get("output", -1))
    lines = read_log(Path(path).parent)
    records = [_renamed(r, OLD_RECORD_KEYS) for ln in lines if ln["output"] <= upto for r in ln["records"]]
    if len(records) != int(meta.get("history_records", len(records))):
        raise ProblemError(f"--restart: {Path(path).parent / RUN_LOG} does not match {Path(path).name}")
    return replace(state, history=tuple(records))


def last_state(out_dir) -> FlowState:
    """The state of the last snapshot in ``out_dir`` (for a restart), history included."""
    files = state_files(out_dir)
    if not files:
        raise ProblemError(f"--restart: no state_NNNN.npz snapshot in {out_dir}")
    return load_state(files[-1])


def last_state_record(out_dir) -> tuple[FlowState, dict, dict]:
    """(state with history, metadata, observer arrays) of the last state file in ``out_dir``."""
    files = state_files(out_dir)
    if not files:
        raise ProblemError(f"--restart: no state_NNNN.npz snapshot in {out_dir}")
    _, meta, extra = read_state(files[-1])
    return load_state(files[-1]), meta, extra


def step_rows(out_dir) -> list[dict]:
    """Every step row of the run log, in order."""
    return [r for ln in read_log(out_dir) for r in ln["steps"]]


# ----------------------------------------------------------------------------- summary and tables


def write_summary(result: SimulationResult | None, out_dir, extra: dict | None = None) -> Path:
    """summary.json: the run summary (``result.summary``, if any) updated with ``extra``."""
    path = Path(out_dir) / "summary.json"
    data = dict(result.summary) if result is not None else {}
    data.update(extra or {})
    _atomic_text(path, json.dumps(jsonable(data), indent=2))
    return path


def write_tables(out_dir, rows: list[dict], n_walls: int) -> list[Path]:
    """front.csv and (with walls) wall_forces.csv from the step rows (module docstring)."""
    out = Path(out_dir)
    paths = [out / "front.csv"]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["t_s", "step", "front_x1_m", "front_at_boundary", "outflow_kg"])
    for r in rows:
        w.writerow(
            [
                repr(r["t"]),
                r["step"],
                "" if r["front_m"] is None else repr(r["front_m"]),
                int(r["front_at_boundary"]),
                repr(r["outflow_kg"]),
            ]
        )
    _atomic_text(paths[0], buf.getvalue())
    if n_walls:
        buf = io.StringIO()
        w = csv.writer(buf)
        head = ["t_s", "step"]
        for k in range(n_walls):
            head += [f"wall{k + 1}_normal_N", f"wall{k + 1}_tangential_N", f"wall{k + 1}_x1_N", f"wall{k + 1}_x2_N"]
        w.writerow(head + ["balance_x1_N", "balance_x2_N"])
        for r in rows:
            if "wall_normal_N" not in r:
                continue
            line = [repr(r["t"]), r["step"]]
            for k in range(n_walls):
                F = list(r["wall_force_N"][k]) + [0.0]
                line += [repr(r["wall_normal_N"][k]), repr(r["wall_tangential_N"][k]), repr(F[0]), repr(F[1])]
            b = list(r["balance_N"]) + [0.0]
            w.writerow(line + [repr(b[0]), repr(b[1])])
        paths.append(out / "wall_forces.csv")
        _atomic_text(paths[1], buf.getvalue())
    return paths


def _index(path: Path) -> int:
    return int(path.stem.split("_")[1])


def _append_line(path: Path, text: str) -> None:
    append_bytes(path, (text + "\n").encode("utf-8"))


def _atomic_text(path: Path, text: str) -> None:
    write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
