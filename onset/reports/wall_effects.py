"""What each wall does: whether the material touches it, whether the mechanism reaches it, and the
factor with and without it (a second solve, same method and mesh).

A wall on dry ground changes nothing: the velocity of dry ground costs nothing and does no work,
so removing a wall that no material touches leaves the factor as it is, and no second solve is
made. Otherwise the problem is solved again without its walls (and, when several walls touch the
material and the method is cheap, once without each of them). For a bracket that solve is its
upper bound alone where that proves flow (``onset.reports.content.same_method_rerun``): the printed
number and verdict are those of the whole bracket.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from onset.mesh.walls import wall_facet_lists

CHEAP_METHODS = ("p1", "p1-discontinuous", "static", "bracket", "sheet")
MAX_LEAVE_ONE_OUT = 4  # at most this many extra solves, one per touching wall

SAME_FACTOR = 1e-6  # relative: two solves of the same problem agree to this; a smaller change is no change


@dataclass(frozen=True)
class WallContact:
    """Wall ``index`` (1-based, in the order of the problem file) and the material beside it."""

    index: int
    start: tuple[float, ...]
    end: tuple[float, ...]
    touches: bool  # material (h > 0) in a cell beside the wall
    max_thickness: float  # largest mean thickness of a cell beside the wall (m)
    wetted_length: float | None  # length of the wall with material beside it (m; None in 1D)
    length: float | None  # the wall's length (m; None in 1D)
    reached: bool | None  # the moving region reaches a cell beside the wall (None: not known)
    factor_without: float | None = None  # this wall removed, the others kept (when computed)
    map_ends: tuple | None = None  # on a site: the wall's ends (E, N) on the map (m)
    skipped: bool = False  # on dry ground on the mesh: left out of the mesh and the discrete problems

    def describe(self) -> str:
        where = (
            f"x1 = {self.start[0]:.4g} m"
            if self.length is None
            else f"({self.start[0]:.4g}, {self.start[1]:.4g})-({self.end[0]:.4g}, {self.end[1]:.4g}) m"
        )
        if self.map_ends is not None:
            (e0, n0), (e1, n1) = self.map_ends
            where += f" (E, N ({e0:.1f}, {n0:.1f})-({e1:.1f}, {n1:.1f}) m on the map)"
        if not self.touches:
            left_out = "; left out of the mesh and of the discrete problems (it cannot change the factor)"
            return f"wall {self.index} at {where}: on dry ground, no material touches it" + (
                left_out if self.skipped else ""
            )
        text = f"wall {self.index} at {where}: the material touches it (h up to {self.max_thickness:.3g} m beside it"
        if self.wetted_length is not None:
            text += f", along {self.wetted_length:.3g} m of its {self.length:.3g} m"
        text += ")"
        if self.reached is not None:
            text += "; the mechanism reaches it" if self.reached else "; the mechanism does not reach it"
        if self.factor_without is not None:
            text += f"; without this wall alone: {self.factor_without:.6g}"
        return text


@dataclass(frozen=True)
class WallComparison:
    """The factor with the walls and without them (same method and mesh)."""

    contacts: tuple[WallContact, ...]
    factor_with: float
    factor_without: float | None
    verdict_without: str | None
    solved: bool  # a second solve was made (False: no wall touches the material, or it failed)
    note: str = ""
    method_with: str = ""  # the result's method
    method_without: str = ""  # the method of the solve without walls ("" = the same)

    def lines(self) -> list[str]:
        out = [c.describe() for c in self.contacts]
        if self.factor_without is None:
            out.append(f"without the walls: not computed ({self.note})")
            return out
        w, wo = self.factor_with, self.factor_without
        if not self.solved:
            out.append(f"without the walls: {wo:.6g}, the same ({self.note})")
        elif math.isfinite(w) and math.isfinite(wo) and wo > 0 and abs(w - wo) <= SAME_FACTOR * wo:
            out.append(
                f"without the walls (same method and mesh): {wo:.6g}, {self.verdict_without}; the walls do not "
                f"change the factor (the two solves agree to {SAME_FACTOR:.0e}, the solvers' accuracy)"
            )
        elif math.isfinite(w) and math.isfinite(wo) and wo > 0:
            change = 100 * (w - wo) / wo
            out.append(
                f"without the walls ({self.basis()}): {wo:.6g}, {self.verdict_without}; "
                f"the walls change the factor by {change:+.3g} %"
            )
        else:
            out.append(f"without the walls ({self.basis()}): {wo:.6g}, {self.verdict_without}")
        return out

    def basis(self) -> str:
        """How the factor without the walls was computed, in words."""
        if not self.method_without or self.method_without == self.method_with:
            return "same method and mesh"
        return f"same mesh; its {self.method_without} upper bound, the {self.method_with}'s number"

    def to_dict(self) -> dict:
        return {
            "factor_with": _finite(self.factor_with),
            "factor_without": _finite(self.factor_without),
            "verdict_without": self.verdict_without,
            "solved": self.solved,
            "note": self.note,
            "method_without": self.method_without or self.method_with,
            "walls": [
                {**dataclasses.asdict(c), "factor_without": _finite(c.factor_without), "description": c.describe()}
                for c in self.contacts
            ],
        }


def _finite(x):
    return None if x is None or not math.isfinite(x) else float(x)


def mesh_contacts(disc, walls, cell_fraction: np.ndarray | None, frame=None) -> tuple[WallContact, ...]:
    """Contacts of every wall on a discretisation; ``cell_fraction``: the moving fraction per cell;
    ``frame``: the site's map frame (the walls' ends are then given on the map too)."""
    mesh, layer = disc.mesh, disc.layer
    fac = layer.facets
    out = []
    on_walls = wall_facet_lists(mesh, walls)  # all walls at once (one k-d tree, one incidence)
    for k, w in enumerate(walls):
        on = np.zeros(mesh.facets.shape[1], dtype=bool)
        on[on_walls[k]] = True
        cells = fac.cells[on].ravel()
        cells = cells[cells >= 0]
        beside = np.zeros(mesh.t.shape[1], dtype=bool)
        beside[cells] = True
        wet_f = on & (
            (layer.h_mean[fac.cells[:, 0]] > 0) | ((fac.cells[:, 1] >= 0) & (layer.h_mean[fac.cells[:, 1]] > 0))
        )
        two_d = mesh.p.shape[0] == 2
        out.append(
            WallContact(
                index=k + 1,
                start=tuple(w.start),
                end=tuple(w.end),
                touches=bool(np.any(layer.h_mean[beside] > 0)),
                max_thickness=float(layer.h_mean[beside].max()) if beside.any() else 0.0,
                wetted_length=float(fac.measure[wet_f].sum()) if two_d else None,
                length=float(math.dist(w.start, w.end)) if two_d else None,
                reached=None if cell_fraction is None else bool(np.any(cell_fraction[beside] > 0)),
                map_ends=_map_ends(frame, w) if two_d else None,
                skipped=w in getattr(disc, "skipped_walls", ()),
            )
        )
    return tuple(out)


def _map_ends(frame, wall):
    """The wall's ends on the map ((E, N), (E, N)) on a site, else None."""
    if frame is None:
        return None
    ends = frame.to_map(np.array([wall.start, wall.end], dtype=float))
    return tuple(tuple(float(c) for c in p) for p in ends)


def sheet_contacts(h, walls, block: tuple[float, float] | None, length: float) -> tuple[WallContact, ...]:
    """Contacts of the walls x1 = x_w of an interval layer h(x1) (no mesh); ``block``: the exact
    moving interval [a, b] (an end at the wall reaches it)."""
    out = []
    eps = 1e-6 * length
    for k, w in enumerate(walls):
        xw = w.start[0]
        hw = float(np.max(h(np.array([xw - eps, xw + eps]))))
        reached = None if block is None else bool(min(abs(block[0] - xw), abs(block[1] - xw)) <= 1e-9 * length)
        out.append(WallContact(k + 1, tuple(w.start), tuple(w.end), hw > 0, hw, None, None, reached))
    return tuple(out)


def compare_without_walls(
    problem, result, contacts: tuple[WallContact, ...], rerun: Callable, method: str
) -> WallComparison | None:
    """Solve again without the walls (``rerun(problem_without_walls)`` -> SafetyFactor) when one
    touches the material; with several touching walls and a cheap method, also without each."""
    if not problem.walls:
        return None
    f = result.safety_factor
    if not any(c.touches for c in contacts):
        return WallComparison(contacts, f, f, result.verdict, False, "no wall touches the material")
    try:
        free = rerun(dataclasses.replace(problem, walls=()))
    except Exception as exc:  # the comparison is an addition: its failure must not lose the report
        return WallComparison(
            contacts, f, None, None, False, f"the solve without walls failed: {type(exc).__name__}: {exc}"
        )
    touching = [c for c in contacts if c.touches]
    if len(touching) >= 2 and len(touching) <= MAX_LEAVE_ONE_OUT and method in CHEAP_METHODS:
        contacts = tuple(_without_one(problem, c, rerun) if c.touches else c for c in contacts)
    return WallComparison(
        contacts, f, free.safety_factor, free.verdict, True, method_with=result.method, method_without=free.method
    )


def _without_one(problem, contact: WallContact, rerun) -> WallContact:
    walls = tuple(w for j, w in enumerate(problem.walls) if j != contact.index - 1)
    try:
        r = rerun(dataclasses.replace(problem, walls=walls))
    except Exception:  # as above: keep the contact without this number
        return contact
    return dataclasses.replace(contact, factor_without=r.safety_factor)
