"""Reading the values of a problem file's tables: numbers, whole numbers, strings, points, with
a one-line ProblemError naming the key; shared by ``onset.model.toml`` and ``onset.model.site_toml``."""

from __future__ import annotations

from .errors import ProblemError
from .validate import check_finite


def no_unknown(prefix, table, allowed):
    for k in table:
        if k not in allowed:
            where = f"{prefix}.{k}" if prefix else k
            raise ProblemError(f"{where}: unknown key (allowed: {', '.join(sorted(allowed))})")


def as_float(key, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ProblemError(f"{key}: must be a number, got {v!r}")
    v = float(v)
    check_finite(key, v)
    return v


def num(key, table, required=False, default=None):
    name = key.rsplit(".", 1)[-1]
    if name not in table:
        if required:
            raise ProblemError(f"{key}: missing (required)")
        return default
    return as_float(key, table[name])


def whole(key, table, default=None):
    name = key.rsplit(".", 1)[-1]
    if name not in table:
        return default
    v = table[name]
    if isinstance(v, bool) or not isinstance(v, int):
        raise ProblemError(f"{key}: must be a whole number, got {v!r}")
    return v


def string(key, table, required=False, default=None):
    name = key.rsplit(".", 1)[-1]
    if name not in table:
        if required:
            raise ProblemError(f"{key}: missing (required)")
        return default
    v = table[name]
    if not isinstance(v, str):
        raise ProblemError(f"{key}: must be a string, got {v!r}")
    return v


def point(key, v) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ProblemError(f"{key}: must be a pair [x, y], got {v!r}")
    return (as_float(key, v[0]), as_float(key, v[1]))


def points(key, v) -> tuple[tuple[float, float], ...]:
    if not isinstance(v, (list, tuple)):
        raise ProblemError(f"{key}: must be a list of [x, y] pairs")
    return tuple(point(key, p) for p in v)
