"""A sweep: a base problem, a method, and either a grid or a sample over numeric keys.

Sweep files (TOML; docs/sweep.md)::

    problem = "../uniform_layer.toml"   # the base problem file (relative to this file), or a table
    method = "bracket"               # any method of onset.method_names() (default "p1")
    format = "parquet"               # results table: "parquet" (default) or "csv"
    chart = ["slope.angle", "material.yield_stress"]   # optional: the chart's two keys

    [options]                        # the method's options (as for onset.safety_factor)
    upper_method = "p1"              # a bracket is refined as `onset report` refines it
    # refine = "none"                # (adaptive to target_gap = 0.02 within max_cells = 20000)

    [grid]                           # either a grid: values, or start/stop/num (+ spacing = "log")
    "slope.angle" = { start = 10.0, stop = 40.0, num = 7 }
    "material.yield_stress" = [500.0, 1000.0, 2000.0]

    [sample]                         # or a sample: n points, a seed, a design
    n = 200
    seed = 1
    design = "latin-hypercube"       # "random" (default) | "latin-hypercube" | "sobol"
    "material.yield_stress" = { distribution = "lognormal", median = 2000.0, sigma = 0.3 }

Every key is checked; a bad one is a ``ProblemError`` naming it (exit code 2), before any point
is computed. Every point's problem is built (and so checked) when the sweep is read.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from onset.methods.defaults import method_options
from onset.methods.registry import get_method, make_options, method_names
from onset.model import Problem, ProblemError, load_problem, parse_problem
from onset.model.inputs import read_text
from onset.model.toml import MAX_PROBLEM_FILE_BYTES
from onset.model.vary import numeric_value, vary

from .distributions import Distribution, parse_distribution
from .points import SweepPoint, point_id, problem_fingerprint
from .sampling import DESIGNS, grid_values, sample_values

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

FORMATS = ("parquet", "csv")
MAX_POINTS = 1_000_000
_TOP_KEYS = {"problem", "method", "format", "chart", "options", "grid", "sample"}
_AXIS_KEYS = {"start", "stop", "num", "spacing", "values"}
_SAMPLE_KEYS = {"n", "seed", "design"}


@dataclass(frozen=True)
class Sample:
    """n points of independent keys with the given distributions, drawn by ``design`` from ``seed``."""

    n: int
    seed: int
    design: str
    distributions: tuple[tuple[str, Distribution], ...]


@dataclass(frozen=True)
class Sweep:
    """A base problem, a method with its options, and a grid (key -> values) or a ``Sample``.

    ``points`` are the sweep's points (built and checked once); ``point_problem(point)`` is the
    problem of one point. ``chart`` names the chart's two keys (default: the first two)."""

    problem: Problem
    method: str = "p1"
    options: dict = field(default_factory=dict)
    grid: tuple[tuple[str, tuple[float, ...]], ...] = ()
    sample: Sample | None = None
    table_format: str = "parquet"
    chart: tuple[str, ...] | None = None
    name: str = "sweep"

    def __post_init__(self):
        if self.method not in method_names():
            raise ProblemError(f"method: unknown method {self.method!r} (expected one of {method_names()})")
        # the options the points run with: a bracket is refined as `onset report` refines it
        object.__setattr__(self, "options", method_options(self.method, self.options))
        try:
            make_options(get_method(self.method), dict(self.options))
        except (TypeError, ValueError) as exc:
            raise ProblemError(f"options: {exc}") from None
        if bool(self.grid) == (self.sample is not None):
            raise ProblemError("grid: give either a [grid] or a [sample] table (exactly one)")
        if self.table_format not in FORMATS:
            raise ProblemError(f"format: unknown table format {self.table_format!r} (expected one of {FORMATS})")
        if len(set(self.keys)) != len(self.keys):
            raise ProblemError(f"{self.where}: a key is given twice ({', '.join(self.keys)})")
        for key in self.keys:
            try:
                numeric_value(self.problem, key)
            except ProblemError as exc:
                raise ProblemError(f"{self.where}.{exc}") from None
        if self.chart is not None and (len(self.chart) != 2 or any(k not in self.keys for k in self.chart)):
            raise ProblemError(f"chart: must name two of the swept keys {list(self.keys)}, got {list(self.chart)}")

    @property
    def where(self) -> str:
        return "grid" if self.grid else "sample"

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in (self.grid or self.sample.distributions))

    def values(self) -> np.ndarray:
        """(n, d) input values of the points, in the order of ``keys``."""
        if self.grid:
            n = math.prod(len(v) for _, v in self.grid)
            if n > MAX_POINTS:
                raise ProblemError(f"grid: {n} points, more than {MAX_POINTS}")
            return grid_values([v for _, v in self.grid])
        s = self.sample
        return sample_values(s.design, s.n, s.seed, [d for _, d in s.distributions])

    @cached_property
    def points(self) -> tuple[SweepPoint, ...]:
        vals = self.values()
        base = (self.problem, problem_fingerprint(self.problem))
        out = []
        for i, row in enumerate(vals):
            problem = self.point_problem(row, index=i)
            pid = point_id(problem, self.method, self.options, base)
            out.append(SweepPoint(i, pid, tuple(float(v) for v in row)))
        return tuple(out)

    def point_problem(self, values, index: int | None = None) -> Problem:
        """The base problem with the swept keys set to ``values`` (a point's or any)."""
        values = values.values if isinstance(values, SweepPoint) else values
        try:
            return vary(self.problem, dict(zip(self.keys, values)))
        except ProblemError as exc:
            at = f"point {index}" if index is not None else "point"
            raise ProblemError(f"{self.where}: {at} ({_describe(self.keys, values)}): {exc}") from None


def _describe(keys, values) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in zip(keys, values))


# --------------------------------------------------------------------------
# sweep files
# --------------------------------------------------------------------------
def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file (module docstring). Raises ProblemError naming the bad key."""
    path = Path(path)
    text = read_text(path, "sweep file", MAX_PROBLEM_FILE_BYTES)  # a regular file, UTF-8 (a BOM dropped)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ProblemError(f"{path}: not valid TOML (nested too deeply)") from None
    return parse_sweep(data, folder=path.parent, name=path.stem)


def parse_sweep(data: Mapping, folder: str | Path = ".", name: str = "sweep") -> Sweep:
    """A ``Sweep`` from a TOML-like mapping; file names are relative to ``folder``."""
    for k in data:
        if k not in _TOP_KEYS:
            raise ProblemError(f"{k}: unknown key (allowed: {', '.join(sorted(_TOP_KEYS))})")
    if "grid" in data and "sample" in data:
        raise ProblemError("sample: give either a [grid] or a [sample] table, not both")
    if "grid" not in data and "sample" not in data:
        raise ProblemError("grid: missing (give a [grid] or a [sample] table)")
    options = data.get("options", {})
    if not isinstance(options, Mapping):
        raise ProblemError("options: must be a table")
    sweep = Sweep(
        problem=_base_problem(data, Path(folder)),
        method=_string("method", data.get("method", "p1")),
        options=dict(options),
        grid=_grid(data["grid"]) if "grid" in data else (),
        sample=_sample(data["sample"]) if "sample" in data else None,
        table_format=_string("format", data.get("format", "parquet")),
        chart=_chart(data.get("chart")),
        name=name,
    )
    sweep.points  # noqa: B018 -- builds and checks every point's problem now
    return sweep


def _string(key, v) -> str:
    if not isinstance(v, str):
        raise ProblemError(f"{key}: must be a string, got {v!r}")
    return v


def _base_problem(data, folder: Path) -> Problem:
    if "problem" not in data:
        raise ProblemError("problem: missing (the base problem file, or a [problem] table)")
    p = data["problem"]
    if isinstance(p, Mapping):
        try:
            return parse_problem(p, source=str(folder.resolve()))
        except ProblemError as exc:
            raise ProblemError(f"problem.{exc}") from None
    path = folder / _string("problem", p)
    if not path.is_file():
        raise ProblemError(f"problem: no problem file {str(path)!r}")
    return load_problem(path)


def _chart(v):
    if v is None:
        return None
    if not isinstance(v, list) or not all(isinstance(k, str) for k in v):
        raise ProblemError(f"chart: must be a list of two key names, got {v!r}")
    return tuple(v)


def _flatten(where: str, table, is_leaf, skip=()) -> list[tuple[str, object]]:
    """(dotted key, value) of a table whose keys may be dotted ("a.b") or nested ([x.a] b = ...)."""
    if not isinstance(table, Mapping):
        raise ProblemError(f"{where}: must be a table")
    out = []
    for k, v in table.items():
        if k in skip:
            continue
        if is_leaf(v):
            out.append((k, v))
        elif isinstance(v, Mapping):
            out += [(f"{k}.{kk}", vv) for kk, vv in _flatten(f"{where}.{k}", v, is_leaf)]
        else:
            raise ProblemError(f"{where}.{k}: must be a list of values or a table, got {v!r}")
    return out


def _number(key, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ProblemError(f"{key}: must be a finite number, got {v!r}")
    return float(v)


def _integer(key, v, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ProblemError(f"{key}: must be an integer >= {low}, got {v!r}")
    return v


def _grid(table) -> tuple[tuple[str, tuple[float, ...]], ...]:
    def leaf(v):
        return isinstance(v, list) or (isinstance(v, Mapping) and bool(set(v) & _AXIS_KEYS))

    axes = tuple((k, _axis(f"grid.{k}", v)) for k, v in _flatten("grid", table, leaf))
    if not axes:
        raise ProblemError('grid: no key to sweep (e.g. "slope.angle" = [10.0, 20.0])')
    return axes


def _axis(where: str, v) -> tuple[float, ...]:
    if isinstance(v, Mapping):
        for k in v:
            if k not in _AXIS_KEYS:
                raise ProblemError(f"{where}.{k}: unknown key (allowed: {', '.join(sorted(_AXIS_KEYS))})")
        if "values" in v:
            if set(v) != {"values"}:
                raise ProblemError(f"{where}: give values, or start/stop/num, not both")
            return _axis(where + ".values", v["values"])
        return _range(where, v)
    if not isinstance(v, list) or not v:
        raise ProblemError(f"{where}: must be a non-empty list of numbers")
    if len(v) > MAX_POINTS:
        raise ProblemError(f"{where}: at most {MAX_POINTS} values, got {len(v)}")
    return tuple(_number(f"{where}[{i}]", x) for i, x in enumerate(v))


def _range(where: str, v) -> tuple[float, ...]:
    for k in ("start", "stop", "num"):
        if k not in v:
            raise ProblemError(f"{where}.{k}: missing (a range needs start, stop, num)")
    start, stop = _number(f"{where}.start", v["start"]), _number(f"{where}.stop", v["stop"])
    num = _integer(f"{where}.num", v["num"], 1)
    if num > MAX_POINTS:  # before the values are made
        raise ProblemError(f"{where}.num: at most {MAX_POINTS} points, got {num}")
    spacing = v.get("spacing", "linear")
    if spacing not in ("linear", "log"):
        raise ProblemError(f"{where}.spacing: must be 'linear' or 'log', got {spacing!r}")
    if spacing == "log":
        if not (start > 0 and stop > 0):
            raise ProblemError(f"{where}.start: a log range needs start > 0 and stop > 0")
        return tuple(float(x) for x in np.geomspace(start, stop, num))
    return tuple(float(x) for x in np.linspace(start, stop, num))


def _sample(table) -> Sample:
    if not isinstance(table, Mapping):
        raise ProblemError("sample: must be a table")
    if "n" not in table:
        raise ProblemError("sample.n: missing (the number of points)")
    n = _integer("sample.n", table["n"], 1)
    if n > MAX_POINTS:
        raise ProblemError(f"sample.n: at most {MAX_POINTS}, got {n}")
    seed = _integer("sample.seed", table.get("seed", 0), 0)
    design = table.get("design", "random")
    if design not in DESIGNS:
        raise ProblemError(f"sample.design: unknown design {design!r} (expected one of {DESIGNS})")
    dists = tuple(
        (k, parse_distribution(f"sample.{k}", v))
        for k, v in _flatten("sample", table, lambda v: isinstance(v, Mapping) and "distribution" in v, _SAMPLE_KEYS)
    )
    if not dists:
        raise ProblemError('sample: no key to sample (e.g. "material.yield_stress" = {distribution = "uniform", ...})')
    return Sample(n=n, seed=seed, design=design, distributions=dists)
