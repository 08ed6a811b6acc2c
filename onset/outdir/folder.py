"""Checking, recovering and committing an output folder (the rules: ``onset.outdir``)."""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

from onset.model import ProblemError

from . import temp
from .manifest import (
    FORMAT,
    LOCK,
    MANIFEST,
    TEMP_PREFIX,
    ManifestError,
    check_output_name,
    file_entry,
    read_manifest_data,
    regular_stat,
    same_file,
)
from .streamlog import adopted, matches_state, stream_states


# ---------------------------------------------------------------------------
# the manifest
# ---------------------------------------------------------------------------
def read_manifest(out: Path) -> dict:
    """The checked manifest of ``out`` ({} when there is none); a ProblemError (the folder is
    not onset's: nothing in it is touched) when it is damaged or names anything but plain files."""
    out = Path(out)
    try:
        return read_manifest_data(out)
    except ManifestError as exc:
        reason = f"not a valid onset manifest: {exc}"
    except OSError as exc:
        reason = f"unreadable: {exc.strerror or exc}"
    raise ProblemError(
        f"--out {out}: its {MANIFEST} is {reason}; onset leaves this folder as it is: choose another --out"
    )


def write_manifest(out: Path, command: str, files: dict, via: Path, **extra) -> None:
    """Write the manifest atomically: a file in onset's temporary folder ``via`` (inside ``out``)
    renamed over it."""
    data = {"format": FORMAT, "command": command, "files": files, **extra}
    tmp = via / MANIFEST
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(data, indent=1, sort_keys=True))
    set_mode(tmp)
    os.replace(tmp, out / MANIFEST)


def set_mode(path: Path) -> None:
    """Give a file written through a private temporary the mode of every output file (0666
    less the umask: 0644 usually)."""
    os.chmod(path, 0o666 & ~_umask())


def _umask() -> int:
    """The process's umask, read without changing it where the system tells (Linux
    /proc/self/status), so that no other thread creates a file meanwhile with a cleared umask."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o077)  # (a file created meanwhile by another thread is private, not open)
    os.umask(mask)
    return mask


# ---------------------------------------------------------------------------
# checks
# ---------------------------------------------------------------------------
def check_output_folder(out: str | Path) -> Path:
    """Refuse (ProblemError, one line) an ``--out`` that onset may not write; writes nothing.

    The folder may be missing, empty, or hold only onset's previous output (``onset.outdir``);
    a folder another onset command is writing into now is refused too.
    """
    out = Path(out)
    _check_location(out)
    if out.exists():
        _check_readable(out)
        if temp.is_busy(out):
            raise ProblemError(busy_message(out))
        foreign = foreign_entries(out, read_manifest(out))
        if foreign:
            raise ProblemError(_foreign_message(out, foreign))
    return out


def busy_message(out: Path) -> str:
    return (
        f"--out {out}: another onset command is writing into this folder now; "
        "wait until it ends or choose another --out"
    )


def _check_location(out: Path) -> None:
    if len(out.name.encode("utf-8", "surrogateescape")) > 255:
        raise ProblemError(f"--out {str(out)[:60]}...: a folder name longer than 255 bytes")
    if out.exists() and not out.is_dir():
        raise ProblemError(f"--out {out}: is an existing file, not a folder")
    probe = out
    while not probe.exists():
        if probe.is_symlink():
            raise ProblemError(f"--out {out}: {probe} is a broken symbolic link")
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise ProblemError(f"--out {out}: lies under {probe}, which is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ProblemError(f"--out {out}: {probe} is not writable")


def _check_readable(out: Path) -> None:
    if not os.access(out, os.R_OK | os.X_OK):
        raise ProblemError(f"--out {out}: the folder is not readable (permissions)")


def foreign_entries(out: Path, manifest: dict) -> list[str]:
    """Names in ``out`` that are not onset's (sorted): anything but its manifest, its lock, its
    marked temporary folders and regular files holding what onset recorded writing there."""
    out = Path(out)
    files = manifest.get("files", {})
    previous = manifest.get("journal", {}).get("previous", {})
    streamed = stream_states(out, manifest)
    bad = []
    for p in out.iterdir():
        name = p.name
        if name in (MANIFEST, LOCK) and regular_stat(p) is not None:
            continue
        if name.startswith(TEMP_PREFIX) and (temp.is_own_temp(p) or temp.is_empty_temp(p)):
            continue
        if same_file(p, files.get(name)) or same_file(p, previous.get(name)):
            continue  # (previous: a file a killed commit had not replaced yet)
        if name in streamed and matches_state(p, streamed[name]):
            continue  # written by a run that was killed
        bad.append(name)
    return sorted(bad)


def _foreign_message(out: Path, names: list[str]) -> str:
    shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
    return (
        f"--out {out}: the folder holds files onset did not write ({shown}); "
        "onset writes only into an empty folder or its own earlier output: choose another --out"
    )


def refuse_foreign(out: Path, manifest: dict) -> None:
    foreign = foreign_entries(out, manifest)
    if foreign:
        raise ProblemError(_foreign_message(out, foreign))


# ---------------------------------------------------------------------------
# recovery (the caller holds the lock)
# ---------------------------------------------------------------------------
def recover(out: Path) -> dict:
    """``recover_locked`` under the folder's lock (a ProblemError when another command holds it)."""
    out = Path(out)
    try:
        lock = temp.lock_folder(out)
    except temp.Busy:
        raise ProblemError(busy_message(out)) from None
    try:
        return recover_locked(out)
    finally:
        temp.unlock(lock)


def recover_locked(out: Path) -> dict:
    """Finish a commit a killed run left half done, adopt the files a killed stream recorded,
    remove onset's marked temporary folders; returns the manifest afterwards. Only files that
    hold what onset recorded are moved over or removed; a folder holding anything else is refused
    before anything changes."""
    out = Path(out)
    manifest = read_manifest(out)
    refuse_foreign(out, manifest)
    files = dict(manifest.get("files", {}))
    journal = manifest.get("journal")
    if journal:
        _finish_commit(out, journal, files)
    if manifest.get("running"):
        files.update(adopted(out, manifest, files))
    if journal or manifest.get("running"):
        files = {n: e for n, e in files.items() if regular_stat(out / n) is not None}
        via = temp.make_temp(out)
        write_manifest(out, manifest.get("command", ""), files, via)
        temp.remove_temp(via)
        manifest = read_manifest(out)
    temp.remove_temporaries(out)
    return manifest


def _finish_commit(out: Path, journal: dict, files: dict) -> None:
    staging = out / journal["staging"]
    previous = journal["previous"]
    own_staging = temp.is_own_temp(staging)
    for name in journal["move"]:
        src, dst = staging / name, out / name
        if not own_staging or not same_file(src, files.get(name), strict=True):
            continue  # moved already (or never staged)
        if os.path.lexists(dst) and not same_file(dst, previous.get(name), strict=True):
            raise ProblemError(_foreign_message(out, [name]))
        os.replace(src, dst)
    for name in journal["remove"]:
        if name not in files and same_file(out / name, previous.get(name), strict=True):
            (out / name).unlink()


def remove_own(out: Path, entries: dict) -> None:
    """Remove the files of ``entries`` from ``out``: every one is checked (size and SHA-256) to
    hold what onset wrote before any is removed; a ProblemError naming the others else."""
    changed = [n for n, e in entries.items() if os.path.lexists(out / n) and not same_file(out / n, e, strict=True)]
    if changed:
        raise ProblemError(_foreign_message(out, sorted(changed)))
    for name in entries:
        if os.path.lexists(out / name):
            (out / name).unlink()


def prepare(out: Path) -> tuple[dict, bool, tuple]:
    """Check ``out``, create it if missing, lock it, recover it: (manifest, created, lock)."""
    check_output_folder(out)
    created = not out.exists()
    lock = None
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = temp.lock_folder(out)
        manifest = recover_locked(out)
        refuse_foreign(out, manifest)  # changed between the check and now
    except temp.Busy:
        raise ProblemError(busy_message(out)) from None
    except OSError as exc:
        temp.unlock(lock)
        raise ProblemError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    except BaseException:
        temp.unlock(lock)
        raise
    return manifest, created, lock


def remove_created(out: Path) -> None:
    """Remove a folder a failed command created, if nothing but onset's bookkeeping is in it."""
    names = {p.name for p in out.iterdir()}
    if names <= {MANIFEST, LOCK}:
        for name in names:
            (out / name).unlink()
        out.rmdir()


# ---------------------------------------------------------------------------
# writing a batch
# ---------------------------------------------------------------------------
def write_output(out: str | Path, command: str, write: Callable[[Path], None]) -> Path:
    """Replace onset's previous output in ``out`` by the files ``write(staging)`` creates.

    ``write`` gets an empty staging folder inside ``out`` and writes flat files there; they
    replace the previous output as one commit (``onset.outdir``). On an exception nothing in
    ``out`` changes (a folder this call created is removed again).
    """
    out = Path(out)
    manifest, created, lock = prepare(out)
    try:
        try:
            staging, names = stage(out, write)
        except BaseException:
            if created:
                remove_created(out)
            raise
        commit(out, command, staging, names, manifest, replace_all=True)
    finally:
        temp.unlock(lock)
    return out


def stage(out: Path, write: Callable[[Path], None]) -> tuple[Path, list[str]]:
    """A new staging folder in ``out`` with the flat files ``write(staging)`` creates, and their
    names; on an exception (or a file that is not a plain output file) the staging folder is
    removed again. A full disk or a denied write is a one-line ProblemError."""
    staging = temp.make_temp(out)
    try:
        write(staging)
        names = sorted(p.name for p in staging.iterdir() if p.name != temp.MARKER)
        for name in names:
            p = staging / name
            check_output_name(name)
            if regular_stat(p) is None:
                raise ValueError(f"output files: {name!r} is not a plain file (write only flat files)")
            set_mode(p)
    except ManifestError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise ValueError(f"output files: {exc}") from None
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise write_error(out, exc) from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return staging, names


def write_error(out: Path, exc: OSError) -> ProblemError:
    """The one-line error of a write into ``out`` that the system refused (disk full, ...)."""
    return ProblemError(f"--out {out}: cannot write there ({exc.strerror or exc}); the earlier output is intact")


def commit(out: Path, command: str, staging: Path, names: list[str], manifest: dict, replace_all: bool) -> None:
    """Move ``names`` from ``staging`` into ``out`` under a journal (the manifest written first).

    ``replace_all``: the previous output's other files are removed (a new report replaces the
    whole earlier one); otherwise they stay (one more file of a stream). Every file replaced or
    removed is checked first to hold what onset wrote.
    """
    old = dict(manifest.get("files", {}))
    files = {} if replace_all else dict(old)
    for name in names:
        files[name] = file_entry(staging / name)  # a rename keeps size and modification time
    remove = sorted(set(old) - set(names)) if replace_all else []
    replaced = {n: old[n] for n in [*names, *remove] if n in old}
    try:
        changed = [n for n, e in replaced.items() if os.path.lexists(out / n) and not same_file(out / n, e, True)]
        if changed:
            raise ProblemError(_foreign_message(out, sorted(changed)))
        fresh = [n for n in names if n not in old and os.path.lexists(out / n)]
        if fresh:
            raise ProblemError(_foreign_message(out, fresh))
        journal = {"staging": staging.name, "move": names, "remove": remove, "previous": old}
        extra = {k: v for k, v in manifest.items() if k == "running"}
        write_manifest(out, command, files, staging, journal=journal, **extra)  # the commit point
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    for name in names:
        os.replace(staging / name, out / name)
    for name in remove:
        if os.path.lexists(out / name):
            (out / name).unlink()
    write_manifest(out, command, files, staging, **extra)
    shutil.rmtree(staging, ignore_errors=True)
