"""onset's temporary folders inside an output folder, and the folder's lock.

A temporary folder ``DIR/.onset-tmp-XXXXXXXXXXXX/`` holds a marker file written first, whose
content names the folder; onset removes a temporary folder only when it holds that marker (or
is empty), never because of its name alone. The lock ``DIR/.onset-lock`` (an ``flock`` on a file
of onset's own, never removed while the folder is used) serialises the commands writing into one
folder: a second one is refused with a one-line message while the first runs.
"""

from __future__ import annotations

import errno
import fcntl
import os
import secrets
import shutil
import stat
from pathlib import Path

from .manifest import LOCK, TEMP_PREFIX, regular_stat

MARKER = ".onset-temporary"


def _marker_text(name: str) -> bytes:
    return f"onset temporary folder {name}\n".encode()


def make_temp(out: Path) -> Path:
    """A new, empty temporary folder in ``out`` with its marker."""
    path = out / f"{TEMP_PREFIX}{secrets.token_hex(6)}"
    path.mkdir()
    fd = os.open(path / MARKER, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
    try:
        os.write(fd, _marker_text(path.name))
    finally:
        os.close(fd)
    return path


def is_own_temp(path: Path) -> bool:
    """Whether ``path`` is one of onset's temporary folders: a real folder (not a link) named
    with onset's prefix that holds onset's marker naming it."""
    try:
        if not path.name.startswith(TEMP_PREFIX) or not stat.S_ISDIR(os.lstat(path).st_mode):
            return False
    except OSError:
        return False
    marker = path / MARKER
    st = regular_stat(marker)
    expected = _marker_text(path.name)
    if st is None or st.st_size != len(expected):
        return False
    try:
        fd = os.open(marker, os.O_RDONLY | os.O_NOFOLLOW)
        try:
            return os.read(fd, len(expected) + 1) == expected
        finally:
            os.close(fd)
    except OSError:
        return False


def is_empty_temp(path: Path) -> bool:
    """An empty real folder with onset's prefix (a kill between its creation and its marker)."""
    try:
        return path.name.startswith(TEMP_PREFIX) and stat.S_ISDIR(os.lstat(path).st_mode) and not os.listdir(path)
    except OSError:
        return False


def remove_temp(path: Path) -> None:
    """Remove ``path`` if it is onset's temporary folder (marked, or empty); else leave it."""
    if is_own_temp(path):
        shutil.rmtree(path, ignore_errors=True)
    elif is_empty_temp(path):
        try:
            path.rmdir()
        except OSError:
            pass


def remove_temporaries(out: Path, keep=()) -> None:
    """Remove onset's temporary folders in ``out`` (marked or empty), except the names in ``keep``."""
    keep = set(keep)
    for p in out.iterdir():
        if p.name.startswith(TEMP_PREFIX) and p.name not in keep:
            remove_temp(p)


class Busy(Exception):
    """Another process holds the folder's lock."""


def lock_folder(out: Path) -> tuple[int, Path]:
    """Take the lock of ``out`` (an existing folder): the lock to pass to ``unlock``. Raises
    Busy when another command holds it, OSError when the lock file cannot be opened (ELOOP: it
    is a symbolic link). The lock file is removed by ``unlock``; a lock taken on a file another
    command removed meanwhile is taken again on the new one."""
    path = out / LOCK
    for _ in range(100):
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o666)
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                raise OSError(errno.EINVAL, "the lock is not a regular file", str(path))
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            now = os.lstat(path) if os.path.lexists(path) else None
        except BlockingIOError:
            os.close(fd)
            raise Busy(str(out)) from None
        except BaseException:
            os.close(fd)
            raise
        if now is not None and (now.st_dev, now.st_ino) == (st.st_dev, st.st_ino):
            return fd, path
        os.close(fd)  # removed by the command that held it: lock the new file
    raise Busy(str(out))


def unlock(lock: tuple[int, Path] | None) -> None:
    """Remove the lock file and release the lock (in that order, so that a command waiting on
    the old file takes the lock again on a new one)."""
    if lock is None:
        return
    fd, path = lock
    try:
        st, now = os.fstat(fd), os.lstat(path)
        if (now.st_dev, now.st_ino) == (st.st_dev, st.st_ino):
            os.unlink(path)
    except OSError:
        pass
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def is_busy(out: Path) -> bool:
    """Whether another command holds the lock of ``out`` now (nothing is created)."""
    if regular_stat(out / LOCK) is None:
        return False
    try:
        fd = os.open(out / LOCK, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
