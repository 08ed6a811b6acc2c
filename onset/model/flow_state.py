"""The thickness of a flow's output as a thickness file: a state (``state_NNNN.npz``) or a snapshot
(``snapshot_NNNN.vtu``) that ``onset simulate`` writes, read as one value per cell of its mesh.

The flow's own final safety factor counts cells at or below its dry threshold as dry (h = 0), and so
does this reader: a state knows the threshold of its run (its fingerprint), a snapshot marks its wet
cells (cell data ``wet``). The values belong to the mesh of the problem that ran the flow: the
problem that reads them must have the same domain, mesh size and walls (the count of cells is
checked where the mesh is known, ``onset.fem.thickness.mesh_values``).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from .errors import ProblemError

STATE_SUFFIX = ".npz"
SNAPSHOT_SUFFIX = ".vtu"
FLOW_SUFFIXES = (STATE_SUFFIX, SNAPSHOT_SUFFIX)
DRY_KEY = "dynamics.dry_threshold"  # the fingerprint's key of the run's dry threshold


def is_flow_output(path) -> bool:
    return str(path).endswith(FLOW_SUFFIXES)


def read_flow_thickness(path) -> np.ndarray:
    """h per cell (m) of a flow state or snapshot, dry cells set to 0 (module docstring)."""
    path = Path(path)
    try:
        h, dry = _read_vtu(path) if path.suffix == SNAPSHOT_SUFFIX else _read_state(path)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        why = " ".join(str(getattr(exc, "strerror", None) or exc).split())
        raise ProblemError(
            f"thickness.file: cannot read {path} as a flow's output (state_NNNN.npz or snapshot_NNNN.vtu of "
            f"onset simulate: {why})"
        ) from None
    h = np.asarray(h, dtype=float).ravel()
    return np.where(dry, 0.0, h)


def _read_state(path: Path):
    with np.load(path, allow_pickle=False) as d:
        header = json.loads(str(d["_header"]))
        h = np.array(d["h"], dtype=float)
    finger = (header.get("meta") or {}).get("fingerprint") or {}
    threshold = float(json.loads(finger[DRY_KEY])) if DRY_KEY in finger else 0.0
    return h, h <= threshold


def _read_vtu(path: Path):
    import meshio

    mesh = meshio.read(path)
    h = np.concatenate([np.asarray(b, dtype=float).ravel() for b in mesh.cell_data["h"]])
    if "wet" in mesh.cell_data:
        wet = np.concatenate([np.asarray(b, dtype=float).ravel() for b in mesh.cell_data["wet"]])
        return h, wet <= 0.5
    return h, np.zeros(h.shape, dtype=bool)
