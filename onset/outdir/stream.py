"""An output folder written one file at a time (``onset simulate``, ``onset sweep``), and the
writes that record themselves in its stream log (``onset.outdir.streamlog``).

``OutputFolder(out, command, keep=restart)`` checks, locks and recovers ``out``; without
``keep`` it removes onset's previous output there (each file checked to hold what onset wrote).
While it is open, the writers of the run write through ``temporary_path`` + ``install`` (a file
renamed into place), ``append_bytes`` (a growing log or table) or ``record`` (a file written in
place), which log each write in the folder's marked temporary folder before the file appears.
``close()`` (call it in a ``finally``) adopts the files that still hold what the run recorded;
after a kill the next command does the same from the log. Writes into a folder that is not open
here are plain atomic writes.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import threading
from collections.abc import Callable, Iterable
from pathlib import Path

from . import temp
from .folder import (
    commit,
    prepare,
    read_manifest,
    remove_created,
    remove_own,
    set_mode,
    stage,
    write_error,
    write_manifest,
)
from .manifest import TEMP_PREFIX, file_entry, hash_fd, open_regular, regular_stat
from .streamlog import LOG, matches_state

_ACTIVE: dict[tuple[int, int], OutputFolder] = {}
_ACTIVE_LOCK = threading.Lock()


def _key(folder: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(folder)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _folder_of(path: Path) -> OutputFolder | None:
    key = _key(Path(path).parent)
    with _ACTIVE_LOCK:
        return _ACTIVE.get(key) if key is not None else None


class OutputFolder:
    """An output folder open for a run (module docstring). ``streaming``: the names or patterns
    of the run's files (documentation of the running mark; what is adopted is what the run
    recorded). ``scratch`` is accepted for compatibility: temporaries live in the folder's
    marked temporary folder now. ``created``: whether this call created ``out``."""

    def __init__(self, out: str | Path, command: str, keep: bool = False, streaming: Iterable[str] = (), scratch=()):
        self.out = Path(out)
        self.command = command
        self.patterns = [str(p) for p in streaming]
        self._mutex = threading.RLock()
        self._states: dict[str, list] = {}
        self._hashes: dict[str, tuple] = {}
        manifest, self.created, self._lock = prepare(self.out)
        try:
            if not keep:
                remove_own(self.out, manifest.get("files", {}))
                manifest = {"files": {}}
            self.files = dict(manifest.get("files", {}))
            self._open_temp()
        except OSError as exc:
            temp.unlock(self._lock)
            raise write_error(self.out, exc) from None
        except BaseException:
            temp.unlock(self._lock)
            raise

    def _open_temp(self) -> None:
        self.temp = temp.make_temp(self.out)
        self._log_fd = os.open(self.temp / LOG, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW, 0o644)
        self._write(running=True)
        with _ACTIVE_LOCK:
            _ACTIVE[_key(self.out)] = self

    def _write(self, running: bool) -> None:
        extra = {"running": {"patterns": self.patterns, "temp": self.temp.name}} if running else {}
        write_manifest(self.out, self.command, self.files, self.temp, **extra)

    def path(self, name: str) -> Path:
        return self.out / name

    # ----------------------------------------------------------- the stream log
    def _log(self, name: str, state: tuple) -> None:
        rec = {"name": name, "entry": state[1]} if state[0] == "entry" else {"name": name, "base": state[1]}
        if state[0] == "append":
            rec["new"] = state[2]
        with self._mutex:
            os.write(self._log_fd, (json.dumps(rec) + "\n").encode())
            self._states.setdefault(name, []).append(state)

    def _hash_state(self, path: Path):
        """(size, SHA-256 object) of ``path`` now (None, None when missing), cached for appends."""
        st = regular_stat(path)
        if st is None:
            return 0, None
        cached = self._hashes.get(path.name)
        if cached is not None and cached[0] == st.st_size:
            return cached
        fd = open_regular(path)
        try:
            return st.st_size, hash_fd(fd)
        finally:
            os.close(fd)

    def _fold(self) -> None:
        """Take the files the run recorded that still hold their last recorded state into ``files``."""
        with self._mutex:
            for name, states in self._states.items():
                if matches_state(self.out / name, states[-1:]):
                    self.files[name] = file_entry(self.out / name)

    # ----------------------------------------------------------- batches
    def write_file(self, name: str, writer: Callable[[Path], None]) -> Path:
        """``writer(path)`` writes the file at a staging path; it is then moved to ``out/name``."""
        self.write_files(lambda staging: writer(staging / name))
        return self.out / name

    def write_files(self, write: Callable[[Path], None]) -> list[str]:
        """``write(staging)`` writes flat files into an empty staging folder; they are then moved
        into ``out`` as one commit (beside the output's other files, replacing those of the same
        names), so that a failure or a kill leaves all of them or none. Returns their names."""
        staging, names = stage(self.out, write)
        with self._mutex:
            self._fold()
            running = {"patterns": self.patterns, "temp": self.temp.name}
            commit(self.out, self.command, staging, names, {"files": self.files, "running": running}, False)
            self.files = dict(read_manifest(self.out)["files"])
            for name in names:
                self._states.pop(name, None)
        return names

    # ----------------------------------------------------------- the end
    def close(self) -> None:
        """Adopt the files the run recorded, clear the running mark, remove the temporaries and
        release the folder. A second call does nothing."""
        if self._lock is None:
            return
        with self._mutex:
            self._fold()
            self.files = {n: e for n, e in self.files.items() if regular_stat(self.out / n) is not None}
            self._release(running=False)

    def _release(self, running: bool) -> None:
        with _ACTIVE_LOCK:
            _ACTIVE.pop(_key(self.out), None)
        try:
            self._write(running=running)
        except BaseException:  # (a full disk) the temporary folder and its log stay for the next run
            os.close(self._log_fd)
            temp.unlock(self._lock)
            self._lock = None
            raise
        os.close(self._log_fd)
        temp.remove_temp(self.temp)
        temp.unlock(self._lock)
        self._lock = None

    def discard(self) -> None:
        """Remove every file of this output, streamed ones included (a failed run that keeps
        nothing), and clear the running mark; nothing else in the folder is touched. A folder
        this output created is removed when nothing but onset's bookkeeping is left in it."""
        if self._lock is None:  # closed already: take the folder again
            self._lock = temp.lock_folder(self.out)
            self._open_temp()
        with self._mutex:
            self._fold()
            for name, states in self._states.items():
                if name not in self.files and matches_state(self.out / name, states[-1:]):
                    (self.out / name).unlink()
            remove_own(self.out, self.files)
            self.files = {}
            self._release(running=False)
        if self.created:
            remove_created(self.out)


# ---------------------------------------------------------------------------
# the writes of a run
# ---------------------------------------------------------------------------
def temporary_path(final: str | Path) -> Path:
    """Where to write the temporary of ``final`` before ``install``: in the marked temporary
    folder of the output folder open for ``final``'s folder, else beside ``final`` (with onset's
    prefix). The name ends with ``final``'s, so that writers that go by the suffix still can."""
    final = Path(final)
    folder = _folder_of(final)
    if folder is not None:
        return folder.temp / f"{secrets.token_hex(6)}-{final.name}"
    return final.with_name(f"{TEMP_PREFIX}{secrets.token_hex(6)}-{final.name}")


def install(tmp: str | Path, final: str | Path) -> Path:
    """Rename the finished temporary ``tmp`` to ``final`` (mode 0666 less the umask), recorded
    first in the stream log when ``final``'s folder is open."""
    tmp, final = Path(tmp), Path(final)
    set_mode(tmp)
    folder = _folder_of(final)
    if folder is None:
        os.replace(tmp, final)
        return final
    with folder._mutex:
        folder._log(final.name, ("entry", file_entry(tmp)))
        os.replace(tmp, final)
        folder._hashes.pop(final.name, None)
    return final


def write_atomically(final: str | Path, write: Callable[[Path], None]) -> Path:
    """``write(tmp)`` writes the content of ``final`` to a temporary path, which is then
    installed; on an exception the temporary is removed and ``final`` is unchanged."""
    tmp = temporary_path(final)
    try:
        write(tmp)
        return install(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def append_bytes(final: str | Path, data: bytes) -> None:
    """Append ``data`` to ``final`` (created if missing) and fsync; when ``final``'s folder is
    open the states before and after are recorded first."""
    final = Path(final)
    folder = _folder_of(final)
    if folder is None:
        _append(final, data)
        return
    with folder._mutex:
        size, h = folder._hash_state(final)
        base = None if h is None else {"size": size, "mtime_ns": None, "sha256": h.hexdigest()}
        h2 = h.copy() if h is not None else hashlib.sha256()
        h2.update(data)
        new = {"size": size + len(data), "mtime_ns": None, "sha256": h2.hexdigest()}
        folder._log(final.name, ("append", base, new))
        _append(final, data)
        folder._hashes[final.name] = (new["size"], h2)


def _append(final: Path, data: bytes) -> None:
    fd = os.open(final, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o666)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
        os.fsync(fd)
    finally:
        os.close(fd)


def record(path: str | Path) -> None:
    """Record the file ``path`` as the run wrote it (after a write in place, e.g. a truncation)."""
    path = Path(path)
    folder = _folder_of(path)
    if folder is not None:
        with folder._mutex:
            folder._log(path.name, ("entry", file_entry(path)))
            folder._hashes.pop(path.name, None)
