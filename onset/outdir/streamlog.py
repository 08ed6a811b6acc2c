"""The stream log of a running command: what it wrote into its folder, recorded before it is there.

A command that writes files one at a time (``onset simulate``, ``onset sweep``) records each
write in ``stream.jsonl`` inside its marked temporary folder, before the file appears under its
name: ``{"name": N, "entry": E}`` for a file renamed into place (E: size and SHA-256 of the
finished temporary), ``{"name": N, "base": B, "new": E}`` for bytes appended to N (B: the file
before, E: after). After a kill the next command adopts a file only when it holds a state the log
recorded (for an append: the state before, the state after, or the state before followed by part
of the appended bytes, a write cut by the kill). A file changed after the kill, by a person or a
program, matches no recorded state: it is not onset's, and the folder is refused.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from . import temp
from .manifest import ManifestError, check_entry, check_output_name, file_entry, hash_fd, open_regular, regular_stat

LOG = "stream.jsonl"
MAX_LOG_BYTES = 256 << 20


def read_log(folder: Path) -> dict[str, list]:
    """The states the log of temporary folder ``folder`` recorded: name -> list of
    ``("entry", E)`` / ``("append", B, E)``. A last line cut by a kill is left out; any other
    line that is not a checked record is a ManifestError."""
    path = folder / LOG
    if regular_stat(path) is None:
        return {}
    with os.fdopen(open_regular(path, MAX_LOG_BYTES), "rb") as fh:
        raw = fh.read()
    states: dict[str, list] = {}
    lines = raw.split(b"\n")
    for line in lines[:-1]:  # the part after the last newline is cut (or empty)
        try:
            rec = json.loads(line.decode("utf-8"))
            name = check_output_name(rec["name"])
            if "entry" in rec:
                state = ("entry", check_entry(rec["entry"]))
            else:
                base = None if rec["base"] is None else check_entry(rec["base"])
                state = ("append", base, check_entry(rec["new"]))
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
            raise ManifestError(f"its stream log has a damaged record ({type(exc).__name__})") from None
        states.setdefault(name, []).append(state)
    return states


def running_temp(out: Path, manifest: dict) -> Path | None:
    """The marked temporary folder of the run the manifest says is going on (or was killed)."""
    name = (manifest.get("running") or {}).get("temp")
    if name is None or not temp.is_own_temp(out / name):
        return None
    return out / name


def stream_states(out: Path, manifest: dict) -> dict[str, list]:
    """The states recorded by the running (or killed) stream of ``out``'s manifest."""
    folder = running_temp(out, manifest)
    if folder is None:
        return {}
    try:
        return read_log(folder)
    except (ManifestError, OSError) as exc:
        from onset.model import ProblemError

        raise ProblemError(f"--out {out}: {exc}; onset leaves this folder as it is: choose another --out") from None


def matches_state(path: Path, states: list, strict: bool = True) -> bool:
    """Whether the regular file ``path`` holds one of the recorded ``states``."""
    st = regular_stat(path)
    if st is None:
        return False
    for state in states:
        entries = [state[1]] if state[0] == "entry" else [e for e in state[1:] if e is not None]
        if any(_same(path, st, e) for e in entries):
            return True
        if state[0] == "append" and state[1] is not None and state[1]["size"] < st.st_size < state[2]["size"]:
            if _prefix_matches(path, state[1]):
                return True  # an append cut by a kill
    return False


def _same(path: Path, st, entry: dict) -> bool:
    if st.st_size != entry["size"]:
        return False
    try:
        return file_entry(path)["sha256"] == entry["sha256"]
    except (OSError, ManifestError):
        return False


def _prefix_matches(path: Path, base: dict) -> bool:
    try:
        fd = open_regular(path)
    except (OSError, ManifestError):
        return False
    try:
        return hash_fd(fd, base["size"]).hexdigest() == base["sha256"]
    finally:
        os.close(fd)


def adopted(out: Path, manifest: dict, files: dict) -> dict:
    """Entries of the files the killed stream recorded that hold a recorded state (to adopt)."""
    found = {}
    for name, states in stream_states(out, manifest).items():
        path = out / name
        if name in files and regular_stat(path) is not None and _same(path, os.lstat(path), files[name]):
            continue
        if matches_state(path, states):
            found[name] = file_entry(path)
    return found
