"""The fingerprint of a run: everything that defines it, to refuse a restart that changes it.

``run_fingerprint(problem, mesh)`` maps every key of the problem (the names of the problem
file: ``slope.angle``, ``material.density``, ``dynamics.output_interval``, ``walls``, ...) to a
canonical JSON text of its value, after the defaults are filled in, plus

- ``mesh``: a SHA-256 of the node coordinates and the cells (a mesh file's contents, or the
  generator's output, changed);
- ``thickness.file (contents)``, ``thickness.raster (contents)``, ``domain.file (contents)``: a
  SHA-256 of the files named there (the vector files of the domain, walls and inflow edges enter
  through the geometry they give, which is in the problem's keys).

``dynamics.output_interval`` is the interval in use (t_end / 20 when the key is absent, so that a
new t_end without an explicit interval is caught as a changed interval).

Keys that may change on a restart (``RESTART_MAY_CHANGE``): ``dynamics.t_end`` (to continue a run
further), ``dynamics.stop_at_arrest`` (to follow an arrested layer on) and
``dynamics.velocity.max_iterations`` (to continue a run that failed for want of iterations: a
converged step does not depend on it). ``domain.max_cells`` (``--max-cells``) is a limit, not
part of the run: it is left out (a mesh it changes is caught by the mesh's hash). Every other
change (density, yield stress, output interval, dt_max, tolerance, mesh, ...) gives a different
run; ``check_restart`` refuses it naming the first changed key.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from onset.model import Problem, ProblemError

RESTART_MAY_CHANGE = ("dynamics.t_end", "dynamics.stop_at_arrest", "dynamics.velocity.max_iterations")
_RENAMED = {"slope.angle_degrees": "slope.angle"}
# not part of the run: a limit on the mesh (the mesh itself is hashed), so --restart --max-cells N works
_DROPPED = {"slope.angle_radians", "source", "domain.max_cells"}
_WHOLE = {"walls", "inflow"}  # lists kept as one key each


def run_fingerprint(problem: Problem, mesh) -> dict[str, str]:
    """{key: canonical JSON of its value} (module docstring)."""
    flat: dict[str, object] = {}
    _flatten("", problem.to_dict(), flat)
    if problem.dynamics is not None:
        s = problem.dynamics
        flat["dynamics.output_interval"] = s.output_interval or s.t_end / 20.0
    for key in RESTART_MAY_CHANGE:
        flat.pop(key, None)
    out = {k: json.dumps(v, sort_keys=True) for k, v in flat.items()}
    named = (
        ("thickness.file", problem.thickness.file),
        ("thickness.raster", problem.thickness.raster),
        ("domain.file", problem.domain.file),
    )
    for key, name in named:
        if name:
            out[f"{key} (contents)"] = _file_hash(problem.resolve(name))
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.p, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.t, dtype=np.int64).tobytes())
    out["mesh"] = h.hexdigest()[:20]
    return out


def check_restart(saved: dict[str, str] | None, current: dict[str, str], where: str) -> None:
    """Raise ProblemError naming the first key whose value differs (one line)."""
    if saved is None:
        raise ProblemError(f"--restart: {where} has no run fingerprint (an older or foreign file); start a new run")
    keys = list(current) + [k for k in saved if k not in current]
    for key in (k for k in keys if k not in _DROPPED):  # (a state written before they were dropped)
        old, new = saved.get(key), current.get(key)
        if old != new:
            allowed = ", ".join(RESTART_MAY_CHANGE)
            raise ProblemError(
                f"{key}: changed since the run in {where} started ({_short(old)} -> {_short(new)}); "
                f"a restart may change only {allowed} (start a new run without --restart)"
            )


def _flatten(prefix: str, value, out: dict) -> None:
    if isinstance(value, dict) and prefix not in _WHOLE:
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else k, v, out)
        return
    if prefix in _DROPPED:
        return
    out[_RENAMED.get(prefix, prefix)] = value


def _file_hash(path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()[:20]
    except OSError:
        return "unreadable"


def _short(text: str | None, n: int = 40) -> str:
    if text is None:
        return "absent"
    return text if len(text) <= n else text[: n - 3] + "..."
