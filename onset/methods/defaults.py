"""How ``onset report`` computes a certified bracket by default, for every command that should give
the same answer (``onset report``, ``onset sweep``): refined adaptively until the relative gap is at
most TARGET_GAP, within REFINE_CELLS cells. ``refine = "none"`` turns the refinement off (the bracket
of the problem's own mesh)."""

from __future__ import annotations

from collections.abc import Mapping

REFINE_CELLS = 20000  # the cell budget of a refined bracket
TARGET_GAP = 0.02  # the relative gap a refined bracket aims at
REFINE_OFF = "none"


def bracket_options(options: Mapping) -> dict:
    """The options of method "bracket" with the report's defaults filled in (module docstring)."""
    out = {"refine": "adaptive", "target_gap": TARGET_GAP, "max_cells": REFINE_CELLS, **options}
    if out["refine"] == REFINE_OFF:
        out["refine"] = None
    return out


def method_options(method: str, options: Mapping) -> dict:
    """The options a method runs with: the report's defaults for "bracket", the given ones otherwise."""
    return bracket_options(options) if method == "bracket" else dict(options)
