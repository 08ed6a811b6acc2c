"""Command line: ``onset report | simulate | dvds`` (one module per sub-command).

Exit codes: 0 success, 1 an unexpected internal error (one line; ``ONSET_TRACEBACK=1`` shows the
traceback), 2 bad input (one line naming the key, option or file), 3 solver failure, 130
interrupted. Nothing is written when the command fails, and an output folder only ever receives
onset's own files (``onset.outdir``).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import logging
import os
import sys
import warnings
import zipfile

from onset.conic import SolverError
from onset.model import ProblemError

# Modules that add sub-commands: each has add_parser(subparsers) setting func=run(args) -> int.
SUBCOMMANDS: tuple[str, ...] = ("onset.cli.report", "onset.cli.simulate", "onset.cli.dvds", "onset.cli.sweep")

# Errors reading a file the user gave (a truncated .npz state, a damaged archive): bad input.
UNREADABLE_INPUT = (zipfile.BadZipFile, EOFError, UnicodeDecodeError)
# Errors of the system a command runs on, not of onset (a full disk, a denied write, a name too
# long): bad input, one line, exit 2.
ENVIRONMENT_ERRNOS = {
    errno.ENOSPC,
    errno.EDQUOT,
    errno.EACCES,
    errno.EPERM,
    errno.EROFS,
    errno.ENAMETOOLONG,
    errno.ENOENT,
    errno.ENOTDIR,
    errno.EISDIR,
    errno.ELOOP,
    errno.EMFILE,
    errno.EFBIG,
}


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad option in one line (``onset report: error: argument --method:
    invalid choice ...``, exit 2) instead of the whole usage; ``--help`` still shows it."""

    def error(self, message: str):
        text = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {text} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="onset", description="Onset and shallow flow of a viscoplastic layer on a plane slope")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for name in SUBCOMMANDS:
        importlib.import_module(name).add_parser(sub)
    return parser


def _fail(message: str, code: int) -> int:
    print(" ".join(str(message).split()), file=sys.stderr)
    return code


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush does not fail again."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a bad option (one line printed, code 2) or --help (0)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        with _deferred_warnings() as flush:
            code = args.func(args)
            if code == 0:
                flush()
            return code
    except ProblemError as exc:
        return _fail(f"onset: error: {exc}", 2)
    except SolverError as exc:
        return _fail(f"onset: solver failed: {exc}", 3)
    except UNREADABLE_INPUT as exc:
        return _fail(f"onset: error: unreadable input file ({type(exc).__name__}: {exc})", 2)
    except KeyboardInterrupt:
        return _fail("onset: interrupted", 130)
    except BrokenPipeError:  # the reader of the output went away (``onset report P | head``): not an error
        _silence_stdout()
        return 0
    except RecursionError:
        return _fail("onset: error: an input is nested too deeply (a table or list within itself, hundreds deep)", 2)
    except OSError as exc:
        if exc.errno not in ENVIRONMENT_ERRNOS:
            return _internal(exc)
        where = f" ({exc.filename})" if exc.filename else ""
        return _fail(f"onset: error: {exc.strerror or exc}{where}; files written before are intact", 2)
    except MemoryError:
        return _fail("onset: error: out of memory (a smaller mesh, --max-cells, or fewer outputs)", 1)
    except Exception as exc:  # the last resort: never a traceback for a user
        if os.environ.get("ONSET_TRACEBACK"):
            raise
        return _internal(exc)


def _internal(exc: BaseException) -> int:
    if os.environ.get("ONSET_TRACEBACK"):
        raise exc
    return _fail(
        f"onset: internal error: {type(exc).__name__}: {exc} (please report it; ONSET_TRACEBACK=1 shows where)", 1
    )


@contextlib.contextmanager
def _deferred_warnings():
    """Hold the run's Python warnings and library log lines (GDAL's, through rasterio) back:
    ``flush()`` prints them after a successful run; after a failure only the one-line error is
    printed."""
    held: list[str] = []

    class Hold(logging.Handler):
        def emit(self, record):
            held.append(f"{record.name}: {record.getMessage()}")

    handler, logger = Hold(logging.WARNING), logging.getLogger("rasterio")
    old_propagate = logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        with warnings.catch_warnings(record=True) as caught:  # (the filters in force decide what is shown)

            def flush():
                for w in caught:
                    held.append(warnings.formatwarning(w.message, w.category, w.filename, w.lineno).rstrip())
                caught.clear()
                for line in held:
                    print(line, file=sys.stderr)
                held.clear()

            yield flush
    finally:
        logger.removeHandler(handler)
        logger.propagate = old_propagate


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
