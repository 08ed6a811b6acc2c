"""Checked option types and shared options of the sub-commands (one-line errors naming the option).

An ``argparse`` type function raising ``ArgumentTypeError`` makes the parser print
``onset report: error: argument --target-gap: must be ... , got 'nan'`` and exit 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

from onset.mesh import DEFAULT_MAX_CELLS
from onset.model.validate import MAX_CELLS_LIMIT


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None


def nonnegative_float(text: str) -> float:
    v = _number(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def positive_float(text: str) -> float:
    v = _number(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def int_between(lo: int, hi: int):
    """A type accepting whole numbers lo <= n <= hi (the upper end refuses absurd work)."""

    def parse(text: str) -> int:
        v = _integer(text)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {text!r}")
        return v

    parse.__name__ = "integer"
    return parse


max_cells_type = int_between(1, MAX_CELLS_LIMIT)  # the bound of [domain] max_cells too


def add_out_option(parser, default_text: str) -> None:
    parser.add_argument(
        "--out",
        help=f"output folder (default {default_text}); it must be missing, empty or hold onset's own "
        "earlier output (listed in its .onset-manifest.json), which is replaced: nothing else is ever deleted",
    )


def add_pixel_size_option(parser) -> None:
    parser.add_argument(
        "--pixel-size",
        type=positive_float,
        default=None,
        help="cell of the GeoTIFF outputs on a site, in map metres (default [site] pixel_size, "
        "else half the median mesh edge projected on the map)",
    )


def check_pixel_size(problem, mesh, pixel_size: float | None) -> None:
    """Refuse, before anything runs, a raster grid of more than MAX_PIXELS cells (one line naming
    --pixel-size or site.pixel_size)."""
    from onset.fem.georef import MAX_PIXELS, map_grid
    from onset.model import ProblemError

    site = problem.site
    if site is None or mesh.p.shape[0] != 2:
        return
    res = pixel_size if pixel_size is not None else site.pixel_size
    *_, nx, ny = map_grid(mesh, site, res)
    if nx * ny > MAX_PIXELS:
        key = "--pixel-size" if pixel_size is not None else "site.pixel_size"
        raise ProblemError(f"{key}: {res:g} m gives a {nx} x {ny} raster, more than {MAX_PIXELS} cells")


def add_max_cells_option(parser, extra: str = "") -> None:
    parser.add_argument(
        "--max-cells",
        type=max_cells_type,
        default=None,
        help=f"largest mesh to build, in cells (default [domain] max_cells, else {DEFAULT_MAX_CELLS}){extra}",
    )


def output_path(args, default: Path) -> Path:
    """``--out`` or the default, checked before any work (``onset.outdir``), and where it can be
    written (``probe_writable``): a report of many minutes does not end on a folder it cannot make."""
    from onset.outdir import check_output_folder

    out = check_output_folder(Path(args.out) if args.out else default)
    probe_writable(out)
    return out


def probe_writable(out: Path) -> None:
    """ProblemError naming --out unless a folder can be made in the nearest existing folder on the
    way to ``out`` (tried with a temporary folder of onset's, removed at once)."""
    import os
    import tempfile

    from onset.model import ProblemError
    from onset.outdir import TEMP_PREFIX

    base = Path(out)
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        return  # check_output_folder and the writer name what is wrong
    try:
        os.rmdir(tempfile.mkdtemp(prefix=TEMP_PREFIX, dir=base))
    except OSError as exc:
        raise ProblemError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None


def with_max_cells(problem, max_cells: int | None):
    """The problem with ``[domain] max_cells`` replaced by ``--max-cells`` (when given)."""
    if max_cells is None:
        return problem
    return dataclasses.replace(problem, domain=dataclasses.replace(problem.domain, max_cells=max_cells))
