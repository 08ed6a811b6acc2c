"""The registry of safety-factor methods and the one entry point that dispatches through it.

A method module registers a ``Method``: its name, the function that computes it and the frozen
dataclass of its options (typed, with defaults). ``safety_factor(problem, method, **options)``
checks the options against that dataclass (an unknown option is an error naming it) and calls
the method. The method modules are imported on first use from ``METHOD_MODULES`` (the DVDS
package and the section model included), so that this layer never imports a higher one
statically: each module registers itself when it is imported.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from onset.model import Problem
from onset.model.flow_state import is_flow_output

from .basal_cap import basal_cap_note, with_strength_cap
from .result import SafetyFactor

# the modules that register methods, in the order the methods are listed
METHOD_MODULES = (
    "onset.methods.kinematic",
    "onset.methods.sheet",
    "dvds.method",
    "onset.methods.bracket",
    "onset.section.method",
)


@dataclass(frozen=True)
class Method:
    """A safety-factor method: ``compute(problem, options, mesh=, thickness=, discretisation=)``."""

    name: str
    compute: Callable[..., SafetyFactor]
    options: type
    summary: str
    bound: str  # what its number is: "upper", "lower", "bracket" or "exact"


_REGISTRY: dict[str, Method] = {}
_loaded = False


def register(method: Method) -> Method:
    """Add a method (a module calls this at import time)."""
    if not dataclasses.is_dataclass(method.options):
        raise TypeError(f"method {method.name!r}: options must be a dataclass")
    _REGISTRY[method.name] = method
    return method


def _load() -> None:
    global _loaded
    if not _loaded:
        _loaded = True
        for name in METHOD_MODULES:
            importlib.import_module(name)


def method_names() -> tuple[str, ...]:
    """The registered methods, in registration order."""
    _load()
    return tuple(_REGISTRY)


def get_method(name: str) -> Method:
    _load()
    if name not in _REGISTRY:
        raise ValueError(f"unknown method {name!r} (expected one of {tuple(_REGISTRY)})")
    return _REGISTRY[name]


def make_options(method: Method, options: dict):
    """The method's options dataclass from keywords; an unknown keyword is a ValueError naming it."""
    allowed = [f.name for f in dataclasses.fields(method.options)]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(f"method {method.name!r}: unknown option(s) {unknown} (allowed: {allowed})")
    return method.options(**options)


def safety_factor(
    problem: Problem, method: str = "p1", *, mesh=None, thickness=None, discretisation=None, **options
) -> SafetyFactor:
    """Safety factor lambda_c of the layer at rest (docs/model.md, section 3) by ``method``.

    ``method_names()`` lists the methods; ``options`` are the fields of the method's options
    dataclass (``get_method(name).options``). ``mesh``, ``thickness`` or a whole
    ``discretisation`` replace the problem's own (the shallow methods share them). Where the basal
    friction exceeds the material's shear strength at the base the result carries a warning
    (``onset.methods.basal_cap``)."""
    m = get_method(method)
    opts = make_options(m, options)
    result = m.compute(problem, opts, mesh=mesh, thickness=thickness, discretisation=discretisation)
    return flow_output_note(problem, basal_cap_note(problem, result, thickness=thickness), thickness)


def flow_output_note(problem: Problem, result: SafetyFactor, thickness=None) -> SafetyFactor:
    """The result with a note of what its thickness is when it is a flow's output (a state or a
    snapshot of ``onset simulate``): values per cell read as the mean of the cells at each node
    (``onset.fem.thickness``), so the factor and its bounds are those of that continuous reading."""
    th = problem.thickness
    if thickness is not None or th.kind != "file" or not is_flow_output(th.file or ""):
        return result
    note = (
        f"the thickness is a flow's output ({Path(th.file).name}), given per cell and read as the mean of "
        "the cells at each node (a continuous deposit): the factor and its bounds are those of that reading"
    )
    return dataclasses.replace(result, warnings=(*result.warnings, note))


def paper_and_capped(problem: Problem, method: str = "p1", **options) -> tuple[SafetyFactor, SafetyFactor]:
    """The factor of ``method`` with the paper's basal threshold and with the strength cap
    (``onset.methods.basal_cap``; two solves), for a report that shows both."""
    return (
        safety_factor(with_strength_cap(problem, False), method, **options),
        safety_factor(with_strength_cap(problem, True), method, **options),
    )
