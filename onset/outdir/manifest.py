"""The manifest of an output folder, ``DIR/.onset-manifest.json``: data that cannot point anywhere.

Every name in it is checked before anything is read, moved or removed: a plain name of an entry
directly in DIR (no separator, no ``..``, not absolute, at most 255 bytes, not one of onset's own
bookkeeping names), every file entry ``{"size": int, "mtime_ns": int | null, "sha256": 64 hex}``.
A manifest that fails a check is not onset's: the folder is refused (``ManifestError``), and
nothing in it is touched.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat
from pathlib import Path

MANIFEST = ".onset-manifest.json"
LOCK = ".onset-lock"
TEMP_PREFIX = ".onset-tmp-"
FORMAT = "onset-output/1"
MAX_MANIFEST_BYTES = 64 << 20
_HEX64 = re.compile(r"[0-9a-f]{64}")


class ManifestError(ValueError):
    """A manifest (or a temporary folder's stream log) that is not onset's."""


# ---------------------------------------------------------------------------
# names and entries
# ---------------------------------------------------------------------------
def is_plain_name(name) -> bool:
    """Whether ``name`` names an entry directly in a folder: a non-empty string without a path
    separator or NUL, not ``.`` or ``..``, at most 255 bytes in UTF-8."""
    if not isinstance(name, str) or not name or name in (".", ".."):
        return False
    if "/" in name or "\\" in name or "\x00" in name or os.path.isabs(name):
        return False
    try:
        return len(name.encode("utf-8")) <= 255
    except UnicodeEncodeError:
        return False


def check_output_name(name) -> str:
    """``name`` if it may name one of onset's output files (a plain name, not a bookkeeping one)."""
    if not is_plain_name(name) or name in (MANIFEST, LOCK) or name.startswith(TEMP_PREFIX):
        raise ManifestError(f"{name!r} is not a plain output file name")
    return name


def check_temp_name(name) -> str:
    """``name`` if it may name one of onset's temporary folders (plain, with onset's prefix)."""
    if not is_plain_name(name) or not name.startswith(TEMP_PREFIX):
        raise ManifestError(f"{name!r} is not an onset temporary folder name")
    return name


def check_entry(entry) -> dict:
    """``entry`` if it is a file entry ``{"size", "mtime_ns", "sha256"}`` (types checked)."""
    if not isinstance(entry, dict):
        raise ManifestError(f"a file entry is {type(entry).__name__}, not an object")
    size, mtime, digest = entry.get("size"), entry.get("mtime_ns"), entry.get("sha256")
    if type(size) is not int or size < 0:
        raise ManifestError(f"a file entry's size is {size!r}")
    if mtime is not None and type(mtime) is not int:
        raise ManifestError(f"a file entry's mtime_ns is {mtime!r}")
    if not isinstance(digest, str) or not _HEX64.fullmatch(digest):
        raise ManifestError("a file entry's sha256 is not 64 hexadecimal digits")
    return {"size": size, "mtime_ns": mtime, "sha256": digest}


def check_files(files) -> dict:
    """A ``{name: entry}`` table with every name and entry checked."""
    if not isinstance(files, dict):
        raise ManifestError("its file table is not an object")
    return {check_output_name(name): check_entry(entry) for name, entry in files.items()}


def check_names(names) -> list[str]:
    if not isinstance(names, list):
        raise ManifestError("a journal list is not a list")
    return [check_output_name(n) for n in names]


def check_manifest(data) -> dict:
    """The manifest ``data`` with every field checked (module docstring); a ManifestError else.
    Unknown fields are dropped."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ManifestError("not an onset manifest")
    command = data.get("command", "")
    if not isinstance(command, str):
        raise ManifestError("its command is not a string")
    out = {"format": FORMAT, "command": command, "files": check_files(data.get("files"))}
    journal = data.get("journal")
    if journal is not None:
        if not isinstance(journal, dict):
            raise ManifestError("its journal is not an object")
        out["journal"] = {
            "staging": check_temp_name(journal.get("staging")),
            "move": check_names(journal.get("move", [])),
            "remove": check_names(journal.get("remove", [])),
            "previous": check_files(journal.get("previous", {})),
        }
    running = data.get("running")
    if running is not None:
        if not isinstance(running, dict):
            raise ManifestError("its running mark is not an object")
        patterns = running.get("patterns", [])
        if not isinstance(patterns, list) or not all(isinstance(p, str) for p in patterns):
            raise ManifestError("its running patterns are not a list of strings")
        temp = running.get("temp")
        out["running"] = {"patterns": patterns, "temp": None if temp is None else check_temp_name(temp)}
    return out


# ---------------------------------------------------------------------------
# files on disk (no symbolic link followed)
# ---------------------------------------------------------------------------
def open_regular(path: Path, max_bytes: int | None = None) -> int:
    """A read-only descriptor of ``path`` if it is a regular file (not a symbolic link, device,
    FIFO or folder) of at most ``max_bytes``; OSError / ManifestError else."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ManifestError(f"{Path(path).name} is not a regular file")
        if max_bytes is not None and st.st_size > max_bytes:
            raise ManifestError(f"{Path(path).name} is larger than {max_bytes} bytes")
    except BaseException:
        os.close(fd)
        raise
    return fd


def hash_fd(fd: int, limit: int | None = None):
    """SHA-256 object of the (first ``limit`` bytes of the) file open at ``fd``, read from 0."""
    h = hashlib.sha256()
    os.lseek(fd, 0, os.SEEK_SET)
    left = limit
    while left is None or left > 0:
        block = os.read(fd, 1 << 20 if left is None else min(1 << 20, left))
        if not block:
            break
        h.update(block)
        if left is not None:
            left -= len(block)
    return h


def file_entry(path: Path) -> dict:
    """Size (bytes), modification time (ns) and SHA-256 of a regular file (no link followed)."""
    fd = open_regular(path)
    try:
        st = os.fstat(fd)
        return {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "sha256": hash_fd(fd).hexdigest()}
    finally:
        os.close(fd)


def regular_stat(path: Path) -> os.stat_result | None:
    """``lstat`` of ``path`` if it is a regular file (not a link), else None."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    return st if stat.S_ISREG(st.st_mode) else None


def same_file(path: Path, entry: dict | None, strict: bool = False) -> bool:
    """Whether ``path`` is a regular file holding what ``entry`` recorded: the same size and
    SHA-256 (``strict``: always hashed; else an unchanged size and modification time suffice)."""
    if entry is None:
        return False
    st = regular_stat(path)
    if st is None or st.st_size != entry["size"]:
        return False
    if not strict and entry.get("mtime_ns") is not None and st.st_mtime_ns == entry["mtime_ns"]:
        return True
    try:
        return file_entry(path)["sha256"] == entry["sha256"]
    except (OSError, ManifestError):
        return False


def read_manifest_data(out: Path) -> dict:
    """The checked manifest of ``out`` ({} when there is none); ManifestError or OSError else."""
    path = out / MANIFEST
    if not os.path.lexists(path):
        return {}
    with os.fdopen(open_regular(path, MAX_MANIFEST_BYTES), "rb") as fh:
        raw = fh.read(MAX_MANIFEST_BYTES + 1)
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ManifestError(f"not JSON ({type(exc).__name__})") from None
    return check_manifest(data)
