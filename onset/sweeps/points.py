"""The points of a sweep and their stable identifiers.

A point is identified by a hash of its inputs: SHA-256 of the canonical JSON (sorted keys,
shortest round-trip float representation) of the point's whole problem (``Problem.to_dict``,
without the folder the file names refer to), the method and its options. The same inputs give
the same id on any machine and in any order, so a rerun recognises the points already in the
results table. (Files the problem names, such as a mesh, are identified by their names, not
their contents.)
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, fields

from onset.model import Problem
from onset.model.jsonable import jsonable

ID_VERSION = "onset-sweep-point-1"  # changes when what a point's number means changes
ID_LENGTH = 16  # hex digits kept (64 bits)


@dataclass(frozen=True)
class SweepPoint:
    """Point ``index`` of a sweep: the swept keys' ``values`` (in the sweep's key order)."""

    index: int
    point_id: str
    values: tuple[float, ...]


def canonical_json(data) -> str:
    return json.dumps(jsonable(data), sort_keys=True, separators=(",", ":"), allow_nan=True)


def problem_fingerprint(problem: Problem) -> dict:
    """What identifies a problem: its data, without the folder that file names refer to."""
    d = problem.to_dict()
    d.pop("source", None)
    return d


def point_id(problem: Problem, method: str, options: dict, base: tuple[Problem, dict] | None = None) -> str:
    """The stable identifier of one point (module docstring). ``base``: (a problem, its
    ``problem_fingerprint``): the sections that ``problem`` shares with it (the same objects: a
    point changes only the sections of its swept keys) are taken from its fingerprint instead of
    being converted again (the same id, a fraction of the time on a large sweep)."""
    fp = problem_fingerprint(problem) if base is None else _fingerprint_from(problem, *base)
    data = {"v": ID_VERSION, "problem": fp, "method": method, "options": jsonable(options)}
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)  # fp is JSON data already
    return hashlib.sha256(text.encode()).hexdigest()[:ID_LENGTH]


def _fingerprint_from(problem: Problem, base: Problem, base_fp: dict) -> dict:
    """``problem_fingerprint(problem)``, with the sections identical to ``base``'s copied from ``base_fp``."""
    fp = dict(base_fp)
    for f in fields(problem):
        if f.name not in fp:
            continue
        value = getattr(problem, f.name)
        if value is getattr(base, f.name):
            continue
        if not hasattr(value, "__dataclass_fields__"):  # a tuple of walls, a site...: the whole conversion
            return problem_fingerprint(problem)
        fp[f.name] = jsonable(asdict(value))
        if f.name == "slope":
            fp["slope"]["angle_radians"] = problem.slope.angle_radians
    return fp
