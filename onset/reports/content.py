"""What a safety-factor report says beyond the factor: the moving region of the mechanism, the
closed-form limits, what the walls do, the DVDS pieces and what the unknowns are.

``report_content`` computes it once (it may solve the problem again without its walls: same
method, same mesh); ``onset.reports.report`` writes it into the terminal summary, report.md
and report.json.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from onset.bounds.kinematic import OnsetMechanism
from onset.bounds.sheet_bed import problem_bed_profile
from onset.fem.thickness import sheet_thickness
from onset.methods import SafetyFactor, safety_factor
from onset.model import Problem

from .capped_base import CappedFactor, capped_companion
from .dvds_pieces import PieceSummary, piece_summaries
from .limits import ClosedFormLimits, closed_form_limits
from .mechanism_summary import MovingRegion, at_mesh_scale, describe_region, moving_block, moving_region
from .wall_effects import WallComparison, WallContact, compare_without_walls, mesh_contacts, sheet_contacts

REFINE_OPTIONS = ("refine", "target_gap", "max_cells")  # the comparison solves the final mesh once


@dataclass(frozen=True)
class ReportContent:
    """Everything a report says about one result besides its bounds (see the module docstring)."""

    region: MovingRegion | None
    region_note: str  # why there is no moving region, or ""
    limits: ClosedFormLimits | None
    contacts: tuple[WallContact, ...]
    walls: WallComparison | None
    pieces: tuple[PieceSummary, ...]
    size: str  # cells and unknowns, in words
    map_location: str = ""  # on a site: where the moving region lies on the map, in words
    capped: CappedFactor | None = None  # the capped-base factor where the paper's is not conservative


def report_content(
    result: SafetyFactor,
    problem: Problem,
    *,
    options: dict | None = None,
    compare_walls: bool = True,
    rerun: Callable[[Problem], SafetyFactor] | None = None,
    compare_cap: bool = True,
) -> ReportContent:
    """The report's content. ``options``: the method options the result was computed with (used
    for the solve without walls; refinement options are dropped: that solve uses the final mesh);
    ``rerun(problem)`` replaces that solve altogether; ``compare_walls=False`` skips it. Where a
    plan-view layer reaches beyond the basal strength cap's thickness and the paper's threshold was
    used, the capped factor is computed too, with the same method and options
    (``onset.reports.capped_base``; ``compare_cap=False`` skips it)."""
    region, note = _region(result, problem)
    contacts = _contacts(result, problem, region)
    touching = any(c.touches for c in contacts)
    limits = _limits(result, problem, touching)
    walls = None
    if compare_walls and problem.walls:
        walls = compare_without_walls(
            problem, result, contacts, rerun or same_method_rerun(result, options), _base_method(result)
        )
    pieces = tuple(piece_summaries(result)) if result.method == "dvds" else ()
    capped = capped_companion(result, problem, options) if compare_cap else None
    return ReportContent(
        region, note, limits, contacts, walls, pieces, size_words(result), map_location(problem, region), capped
    )


def map_location(problem: Problem, region: MovingRegion | None) -> str:
    """On a site (a problem with a map frame): the centre of the moving region's extent (of its
    largest patch when it has several) in map coordinates, "centred at E ..., N ... on the map (CRS)"; "" otherwise."""
    frame = problem.site
    if frame is None or region is None or region.x2 is None:
        return ""
    east, north = frame.to_map(np.array(region.centre))
    crs = f" ({frame.crs})" if frame.crs else ""
    which = "the largest patch " if region.patches > 1 else ""
    return f"{which}centred at E {east:.1f} m, N {north:.1f} m on the map{crs}"


def _region(result: SafetyFactor, problem: Problem) -> tuple[MovingRegion | None, str]:
    if result.no_load:
        return None, "no driving load: nothing moves"
    det = result.details or {}
    if result.method == "sheet" and det.get("interval") is not None:
        a, b = det["interval"]
        dom = problem.domain
        ends = (dom.origin[0], dom.origin[0] + dom.length)
        block = moving_block(sheet_thickness(problem), a, b, int(det.get("sign", 1)), ends, _bed_stretch(problem))
        return block, ""
    if isinstance(result.mechanism, OnsetMechanism) and result.discretisation is not None:
        region = moving_region(result.discretisation, result.mechanism)
        return region, "" if region is not None else "the mechanism does not move any material"
    if result.method == "static":
        return None, "a lower bound has no mechanism (use --method bracket or p1 to see one)"
    if result.method.startswith("section"):
        return None, "the vertical section's mechanism is drawn in section.png"
    return None, "no mechanism was computed"


def _contacts(result, problem, region) -> tuple[WallContact, ...]:
    if not problem.walls:
        return ()
    disc = result.discretisation
    if disc is not None:
        return mesh_contacts(disc, problem.walls, None if region is None else region.cell_fraction, problem.site)
    if problem.domain.dim == 1:
        block = region.x1 if region is not None and region.exact else None
        return sheet_contacts(sheet_thickness(problem), problem.walls, block, problem.domain.length)
    return ()


def _limits(result, problem, touching: bool) -> ClosedFormLimits | None:
    if result.discretisation is None and problem.domain.dim != 1:
        return None
    return closed_form_limits(problem, result.discretisation, held_by_walls=touching)


def _base_method(result: SafetyFactor) -> str:
    return "section" if result.method.startswith("section") else result.method


def same_method_rerun(result: SafetyFactor, options: dict | None = None) -> Callable[[Problem], SafetyFactor]:
    """A solve of a variant of the problem (the same problem without walls) by the result's method
    on the result's mesh (its final mesh, when it was refined)."""
    method = _base_method(result)
    opts = {k: v for k, v in (options or {}).items() if k not in REFINE_OPTIONS}
    det = result.details or {}
    if method == "section":
        opts = {
            "bound": result.method.split("-", 1)[1],
            "base": det.get("base", "friction"),
            "pattern": det.get("pattern", "unstructured"),
            "mesh_size": det.get("mesh_size"),
            **opts,
        }
    elif method in ("static", "bracket"):
        static = det.get("static") or {}
        opts.setdefault("static_degree", static.get("degree"))
        if method == "bracket":
            opts.setdefault("upper_method", det.get("upper_method", "p1"))
    elif method == "dvds":
        opts.update(progress=False, compare_p1=False)
        if opts.get("families") is not None:  # as labels: the options dataclass is copied with asdict
            opts["families"] = [f.label() if hasattr(f, "label") else f for f in opts["families"]]
    disc = result.discretisation

    def rerun(variant: Problem) -> SafetyFactor:
        if disc is None:
            return safety_factor(variant, method, **opts)
        return safety_factor(variant, method, discretisation=dataclasses.replace(disc, problem=variant), **opts)

    if method == "bracket" and disc is not None:
        return _upper_first(rerun, disc, opts)
    return rerun


def _upper_first(bracket: Callable[[Problem], SafetyFactor], disc, opts: dict) -> Callable[[Problem], SafetyFactor]:
    """The solve without walls for a bracket: what the comparison prints is the factor (the
    bracket's number is its upper bound) and the verdict. The upper bound alone (the bracket's
    kinematic method on the same mesh: the very same discrete problem, about a third of the cost)
    gives both when it proves flow (upper < 1) or there is no load; otherwise the whole bracket is
    solved, so that a verdict "at rest" without the walls is still proved by a certified lower bound."""
    upper = opts.get("upper_method") or "p1"
    settings = {"solver_settings": opts["solver_settings"]} if opts.get("solver_settings") else {}

    def rerun(variant: Problem) -> SafetyFactor:
        kin = safety_factor(variant, upper, discretisation=dataclasses.replace(disc, problem=variant), **settings)
        return kin if (kin.flows or kin.no_load) else bracket(variant)

    return rerun


def size_words(result: SafetyFactor) -> str:
    """The cells and the unknowns of the result, saying what the unknowns are."""
    m, det = result.method, result.details or {}
    cells = f"{result.n_cells} cells"
    if m == "sheet":
        return f"no mesh: the exact interval formula, a search over the blocks [a, b] ({det.get('n_samples')} samples)"
    if m == "dvds":
        pieces = det.get("pieces", [])
        n_params = len(det.get("params", []))
        return (
            f"{cells} (quadrature of the pieces only); {result.n_dofs} unknowns: the rigid motions of the "
            f"{len(pieces)} pieces of the best split, {n_params} split parameters searched over "
            f"{det.get('evaluations')} splits"
        )
    if m == "bracket":
        st = (det.get("static") or {}).get("n_dofs") or 0
        return (
            f"{cells}; unknowns: {result.n_dofs - st} velocity components ({det.get('upper_method')}) "
            f"+ {st} stress coefficients (static, degree {(det.get('static') or {}).get('degree')})"
        )
    if m == "static":
        return f"{cells}; {result.n_dofs} unknowns: stress coefficients (degree {det.get('degree')}) and lambda"
    if m == "p1":
        return f"{cells}; {result.n_dofs} unknowns: velocity components at the nodes off the walls"
    if m == "p1-discontinuous":
        return f"{cells}; {result.n_dofs} unknowns: velocity components at the vertices of every cell"
    if m.startswith("section"):
        return f"{result.n_cells} triangles of the vertical section; {result.n_dofs} unknowns (velocities, stresses)"
    return f"{cells}, {result.n_dofs} unknowns"


def mechanism_words(c: ReportContent) -> str:
    """The moving region in one line, with the walls it reaches."""
    if c.region is None:
        return c.region_note
    reached = [str(x.index) for x in c.contacts if x.reached]
    edge = _edge_collapse_words(c)
    text = describe_region(c.region, scale_note=not edge) + edge
    if c.map_location:
        text += f"; {c.map_location}"
    if reached:
        text += f"; it reaches wall{'s' if len(reached) > 1 else ''} {', '.join(reached)}"
    return text


def _edge_collapse_words(c: ReportContent) -> str:
    """When a region at the mesh's scale sits on the weakest free edge: it is that edge's collapse."""
    L, r = c.limits, c.region
    if L is None or L.edge_at is None or not math.isfinite(L.edge_collapse) or not at_mesh_scale(r):
        return ""
    box = [r.x1] if r.x2 is None else [r.x1, r.x2]
    pad = [max(hi - lo, 1e-9 * (1.0 + abs(hi))) for lo, hi in box]
    if not all(lo - d <= x <= hi + d for (lo, hi), d, x in zip(box, pad, L.edge_at)):
        return ""
    where = ", ".join(f"{x:.4g}" for x in L.edge_at)
    name = "x1" if r.x2 is None else "(x1, x2)"
    return (
        f"; the mesh's form of the collapse of the free edge at {name} = {where} m (h = {L.edge_thickness:.4g} m): "
        f"a block of zero width in the continuum, releasing no volume at onset; closed form {L.edge_collapse:.6g} "
        "(limits)"
    )


def _bed_stretch(problem: Problem):
    """J(x) = sqrt(1 + b'(x)^2) of an interval problem's bed of piecewise-constant slope (None on
    the plane): lengths and volumes of a block are along the bed."""
    profile = problem_bed_profile(problem)
    if profile is None:
        return None
    breaks = np.asarray(profile.breaks)
    J = np.sqrt(1.0 + np.asarray(profile.slopes) ** 2)

    def stretch(x):
        k = np.clip(np.searchsorted(breaks, np.asarray(x, dtype=float), side="right") - 1, 0, len(J) - 1)
        return J[k]

    return stretch
