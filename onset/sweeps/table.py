"""The results table of a sweep, appended to as the points arrive (pandas + pyarrow).

Parquet (the default): each flush writes one part file ``results.part-*.parquet`` (written under
a temporary name and renamed, so a part is either whole or absent); at the end of a run, or of
an interrupted one, the parts are merged into ``results.parquet`` (again written aside and
renamed) and removed. CSV: rows are appended to ``results.csv``; a line torn by a crash is cut
off before the next append. A row is stored at most ``FLUSH_SECONDS`` after it arrives (at once
when the last store is older than that, else by a timer; and at the end), so an interruption
loses at most the rows of the last second. Reading takes every stored row, the first one of each
point id. Temporaries go into the output folder's marked temporary folder and every write is
recorded in its stream log before it appears (``onset.outdir``): a killed sweep's table is
adopted by the next run, a table edited since is refused.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from onset.outdir import append_bytes, record, write_atomically

PARQUET = "results.parquet"
CSV = "results.csv"
PART_GLOB = "results.part-*.parquet"  # parts, beside the table (no sub-folder)
FLUSH_SECONDS = 1.0
FLUSH_ROWS = 1000
RESULT_COLUMNS = (
    "method",
    "factor",
    "lower",
    "upper",
    "verdict",
    "no_load",
    "outcome",
    "converged",
    "certified",
    "bracket_gap",
    "iterations",
    "n_cells",
    "n_dofs",
    "warnings",
    "refinement",
    "levels",
    "seconds",
    "cpu_seconds",
    "compiled",
    "worker",
    "error",
)
TEXT_COLUMNS = ("point_id", "method", "verdict", "outcome", "warnings", "refinement", "worker", "error")


def table_files(fmt: str) -> tuple[str, ...]:
    """The names (glob patterns) of the files a table of format ``fmt`` writes as rows arrive."""
    return (CSV,) if fmt == "csv" else (PARQUET, PART_GLOB)


def table_columns(keys) -> list[str]:
    """The columns of a sweep over ``keys``: id, index, one per key, then RESULT_COLUMNS."""
    return ["point_id", "index", *keys, *RESULT_COLUMNS]


def _replace_atomically(write, path: Path) -> None:
    write_atomically(path, write)  # recorded by the output folder open there (onset.outdir)


class ResultTable:
    """Rows of a sweep in ``folder`` (format "parquet" or "csv"), or in memory (folder None)."""

    def __init__(self, folder: Path | None, fmt: str, columns: list[str]):
        self.folder = None if folder is None else Path(folder)
        self.fmt = fmt
        self.columns = list(columns)
        self.buffer: list[dict] = []
        self.memory: list[dict] = []
        self.last_flush = time.monotonic()
        self.lock = threading.RLock()  # the flush timer's thread and the caller's
        self.timer: threading.Timer | None = None
        if self.folder is not None:
            self._clean()

    # ---------------------------------------------------------------- reading
    def read(self):
        """Every stored row (and the buffered ones), one per point id, as a DataFrame."""
        import pandas as pd

        with self.lock:
            frames = [f for f in self._stored_frames() if len(f)]
            if self.buffer:
                frames.append(pd.DataFrame(self.buffer, columns=self.columns))
        if not frames:
            return pd.DataFrame(columns=self.columns)
        df = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
        return df.drop_duplicates("point_id", keep="first").reset_index(drop=True)

    def _stored_frames(self) -> list:
        """The stored tables; a damaged or foreign one is a one-line ProblemError naming it."""
        try:
            frames = self._read_frames()
        except (ValueError, KeyError, OSError, RuntimeError, TypeError) as exc:  # (ArrowInvalid is a ValueError)
            from onset.model import ProblemError

            why = " ".join(str(exc).split())[:200]
            raise ProblemError(
                f"--out {self.folder}: its results table is damaged ({type(exc).__name__}: {why}); choose another --out"
            ) from None
        for df in frames:
            missing = [c for c in ("point_id",) if c not in df.columns]
            if missing and len(df.columns):
                from onset.model import ProblemError

                raise ProblemError(
                    f"--out {self.folder}: its results table has no {missing[0]} column; choose another --out"
                )
        return frames

    def _read_frames(self) -> list:
        import pandas as pd

        if self.folder is None:
            return [pd.DataFrame(self.memory, columns=self.columns)] if self.memory else []
        if self.fmt == "csv":
            path = self.folder / CSV
            if not path.exists() or path.stat().st_size == 0:
                return []
            df = pd.read_csv(path, dtype={c: str for c in TEXT_COLUMNS})
            for c in TEXT_COLUMNS:
                if c in df:
                    df[c] = df[c].fillna("")
            return [df]
        files = [self.folder / PARQUET] if (self.folder / PARQUET).exists() else []
        files += sorted(self.folder.glob(PART_GLOB)) if self.folder.is_dir() else []
        return [pd.read_parquet(f) for f in files]

    # ---------------------------------------------------------------- writing
    def append(self, row: dict) -> None:
        """Buffer a row; the buffer is stored at once when FLUSH_SECONDS have passed since the
        last flush, else by a timer at the latest FLUSH_SECONDS after this row."""
        with self.lock:
            self.buffer.append(row)
            if len(self.buffer) >= FLUSH_ROWS or time.monotonic() - self.last_flush >= FLUSH_SECONDS:
                self.flush()
            elif self.timer is None:
                self.timer = threading.Timer(FLUSH_SECONDS, self.flush)
                self.timer.daemon = True
                self.timer.start()

    def flush(self) -> None:
        """Store the buffered rows."""
        with self.lock:
            if self.timer is not None:
                self.timer.cancel()
                self.timer = None
            self.last_flush = time.monotonic()
            if not self.buffer:
                return
            rows, self.buffer = self.buffer, []
            if self.folder is None:
                self.memory += rows
                return
            self._store(rows)

    def _store(self, rows: list[dict]) -> None:
        import pandas as pd

        df = pd.DataFrame(rows, columns=self.columns)
        self.folder.mkdir(parents=True, exist_ok=True)
        if self.fmt == "csv":
            self._append_csv(df)
        else:
            name = PART_GLOB.replace("*", f"{time.time_ns():020d}-{os.getpid()}")
            _replace_atomically(lambda p: df.to_parquet(p, index=False), self.folder / name)

    def _append_csv(self, df) -> None:
        path = self.folder / CSV
        new = not path.exists() or path.stat().st_size == 0
        if not new:
            with open(path, encoding="utf-8") as f:
                header = f.readline().rstrip("\n").split(",")
            if header != self.columns:
                raise RuntimeError(f"{path}: its columns {header} are not this sweep's {self.columns}")
        text = df.to_csv(header=new, index=False, na_rep="nan", lineterminator="\n")
        append_bytes(path, text.encode("utf-8"))  # recorded first by the output folder (onset.outdir)

    def finish(self) -> None:
        """Flush, and merge the parquet parts into results.parquet."""
        with self.lock:
            self.flush()
            if self.folder is None or self.fmt != "parquet" or not self.folder.is_dir():
                return
            parts = sorted(self.folder.glob(PART_GLOB))
            if parts:
                df = self.read()
                _replace_atomically(lambda p: df.to_parquet(p, index=False), self.folder / PARQUET)
                for p in parts:
                    p.unlink()

    def _clean(self) -> None:
        """Cut off the torn last line a crash left in a CSV table (its temporary files are the
        output folder's to remove: ``onset.outdir.recover``)."""
        path = self.folder / CSV
        if self.fmt == "csv" and path.exists() and path.stat().st_size:
            data = path.read_bytes()
            if not data.endswith(b"\n"):
                with open(path, "r+b") as f:
                    f.truncate(data.rfind(b"\n") + 1)
                record(path)


# what each column holds (the report and docs/sweep.md list them)
COLUMN_DOCS = {
    "point_id": "stable hash of the point's inputs (problem, method, options): how a rerun finds it",
    "index": "position of the point in the sweep (grid order, last key fastest; sample order)",
    "<key>": "one column per swept key, named by it (e.g. material.yield_stress), in the file's units",
    "method": "the method that computed the point",
    "factor": "the method's number (upper bound of a kinematic method or of bracket, lower bound of "
    "static, exact value of sheet); inf: no driving load; NaN: the solver failed",
    "lower": "certified lower bound (NaN where the method gives none)",
    "upper": "upper bound of an admissible mechanism (NaN where the method gives none)",
    "verdict": '"flows" (upper < 1), "at rest" (lower >= 1 or no load) or "not decided"',
    "no_load": "true when nothing drives the layer (factor inf)",
    "outcome": 'the solver\'s outcome ("optimal", "inaccurate", ..., "exact" without a solver, "failed"); '
    "the worst of the two solves of a bracket",
    "converged": "every solve reached the discrete optimum within its tolerance",
    "certified": "every reported bound is rigorous",
    "bracket_gap": "(upper - lower) / upper where both bounds are known",
    "iterations": "solver iterations (both solves of a bracket)",
    "n_cells": "cells of the mesh (the last one of a refinement)",
    "n_dofs": "unknowns of the conic program(s)",
    "warnings": "the method's warnings, joined by '; ' (those `onset report` prints for the same point)",
    "refinement": 'a bracket\'s refinement: "target reached" (gap <= target_gap), "target not reached" (the cell '
    'budget or a failed level stopped it first) or "off" (refine = "none": the problem\'s own mesh); empty for '
    "other methods",
    "levels": "meshes solved (1 without refinement; -1 when the solver failed)",
    "seconds": "wall time of the point on its worker (discretisation and solve)",
    "cpu_seconds": "CPU time of the worker's process during the point (below seconds when the machine is shared)",
    "compiled": "a conic program was compiled for this point (false: a compiled one was reused)",
    "worker": "the Dask worker's address, or 'local'",
    "error": "the solver's message when it gave no usable answer, else empty",
}
