"""Input files are opened as regular files, and their size is known before they are read.

Every file a user names (a problem or sweep file, a survey raster or CSV, a mesh, a thickness
file) is opened here first: a path that is not a regular file (a folder, a device such as
``/dev/zero`` behind a symbolic link, a named pipe, a socket) is a one-line ProblemError naming
the key, before a byte is read (a FIFO is opened without blocking, so it cannot hang), and a file
larger than the reader's limit is refused before it is read. A UTF-8 byte-order mark at the
start of a text file is dropped.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import ProblemError

BOM = "\ufeff"


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def regular_file(path, key: str, max_bytes: int | None = None) -> os.stat_result:
    """The status of ``path`` (symbolic links followed) if it is a regular file of at most
    ``max_bytes``; a ProblemError naming ``key`` else. Opening a FIFO this way does not block."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise ProblemError(f"{key}: cannot read {path} ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
    finally:
        os.close(fd)
    if not stat.S_ISREG(st.st_mode):
        raise ProblemError(f"{key}: {path} is {_kind(st.st_mode)}, not a regular file")
    if max_bytes is not None and st.st_size > max_bytes:
        raise ProblemError(
            f"{key}: {path} is larger than the limit of {max_bytes} bytes for this input ({st.st_size} bytes)"
        )
    return st


def read_bytes(path, key: str, max_bytes: int) -> bytes:
    """The content of the regular file ``path`` (at most ``max_bytes``; ProblemError else)."""
    regular_file(path, key, max_bytes)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ProblemError(f"{key}: cannot read {path} ({exc.strerror or exc})") from None
    if len(raw) > max_bytes:  # it grew meanwhile
        raise ProblemError(f"{key}: {path} is larger than the limit of {max_bytes} bytes for this input")
    return raw


def read_text(path, key: str, max_bytes: int) -> str:
    """The UTF-8 text of ``path`` (a leading byte-order mark dropped); ProblemError else."""
    raw = read_bytes(path, key, max_bytes)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProblemError(
            f"{key}: {path} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); save it as UTF-8"
        ) from None
    return text[1:] if text.startswith(BOM) else text
