"""The sections of report.md after the summary: mechanism, limits, walls, DVDS split, problem,
solver, method details. Long data (split outlines, parameter vectors, refinement history in full)
stay in report.json; report.md says where."""

from __future__ import annotations

import math

from .content import ReportContent, mechanism_words
from .dvds_pieces import family_words, split_lines
from .limits import limit_lines


def markdown_sections(result, problem, content: ReportContent, figures: list[str]) -> list[str]:
    lines = _mechanism_section(content, result)
    if content.pieces:
        lines += _dvds_section(result, content)
    if content.limits is not None:
        lines += ["## Closed-form limits", "", *(f"- {x.strip()}" for x in limit_lines(content.limits, result)), ""]
        lines += ["(docs/model.md, section 4, and docs/onset.md: how each is derived and what it bounds.)", ""]
    if content.contacts:
        walls = content.walls.lines() if content.walls is not None else [c.describe() for c in content.contacts]
        lines += ["## Walls", "", *(f"- {x}" for x in walls), ""]
    if result.warnings:
        lines += ["## Warnings", "", *(f"- {w}" for w in result.warnings), ""]
    lines += _problem_section(problem)
    lines += _solver_section(result)
    lines += _details_section(result)
    maps = (".tif", ".gpkg")
    other = [f for f in figures if f != "dvds_split.png" and not f.endswith(maps)]
    if other:
        lines += ["## Figures", ""]
        for name in other:
            lines += [f"![{name}]({name})", ""]
    rasters = [f for f in figures if f.endswith(".tif")]
    vectors = [f for f in figures if f.endswith(".gpkg")]
    if rasters or vectors:
        crs = problem.site.crs if problem.site is not None else None
        lines += ["## Map outputs", "", f"In map coordinates (CRS {crs or 'not given'}):", ""]
        lines += [f"- `{name}` (GeoTIFF raster)" for name in rasters]
        lines += [f"- `{name}` (GeoPackage: layers moving_region, centre)" for name in vectors] + [""]
    return lines


def _mechanism_section(c: ReportContent, result) -> list[str]:
    lines = ["## Onset mechanism", ""]
    r = c.region
    if r is None:
        return lines + [c.region_note, "", "![mechanism](mechanism.png)", ""]
    unit_a, unit_v = ("m", "m^3 per m of width") if r.dim == 1 else ("m^2", "m^3")
    lines += [f"**{mechanism_words(c)}.**", ""]
    lines += [
        f"- moving area: {r.area:.4g} {unit_a}; moving volume: {r.volume:.4g} {unit_v} "
        f"({100 * r.fraction:.3g} % of the layer's {r.layer_volume:.4g} {unit_v})",
        f"- extent: x1 = {r.x1[0]:.4g} to {r.x1[1]:.4g} m"
        + (f", x2 = {r.x2[0]:.4g} to {r.x2[1]:.4g} m" if r.x2 is not None else ""),
    ]
    if r.exact:
        lines.append("- the exact critical block of the interval formula (v = +-1 on it, 0 elsewhere)")
    else:
        lines.append(
            f"- 'moving' means a speed of at least {100 * r.threshold:.3g} % of the fastest point of the material "
            f"(the mechanism is normalised, L(v) = 1: only relative speeds mean something); "
            f"{r.n_cells} cells move over some part of their area"
        )
    lines += ["", "![mechanism](mechanism.png)", ""]
    return lines


def _dvds_section(result, c: ReportContent) -> list[str]:
    det = result.details
    lines = ["## DVDS split", "", *(f"- {x}" for x in split_lines(result, list(c.pieces))), ""]
    fams = det.get("families", [])
    if fams:
        lines += ["| family | split | best factor | evaluations | time (s) |", "|---|---|---:|---:|---:|"]
        for f in fams:
            lines.append(
                f"| {f['family']} | {family_words(f['family'])} | {_fmt(f['factor'])} | {f['evaluations']} "
                f"| {f['seconds']:.3g} |"
            )
        lines.append("")
    if det.get("p1_factor") is not None:
        lines += [f"P1 finite-element factor on the same mesh: {det['p1_factor']:.6g}.", ""]
    lines += [
        "The outlines of the pieces (coordinate rings), their rigid motions and the split parameters "
        "are in report.json (`details.pieces`, `details.params`).",
        "",
        "![DVDS split](dvds_split.png)",
        "",
    ]
    return lines


def _fmt(x) -> str:
    return "inf" if x is None or not math.isfinite(x) else f"{x:.6g}"


def _problem_section(p) -> list[str]:
    return [
        "## Problem",
        "",
        f"- slope: {p.slope.angle_degrees:g} deg, g = {p.slope.gravity:g} m/s2",
        f"- material: {p.material.law}, rho = {p.material.density:g} kg/m3, "
        f"kappa0 = {p.material.yield_stress:g} Pa, mu = {p.material.friction_coefficient:g}",
        f"- base: Coulomb friction mu_f = {p.base.friction:g}",
        f"- domain: {p.domain.shape}, mesh size {p.domain.mesh_size:g} m",
        f"- thickness: {p.thickness.kind}",
        f"- walls: {len(p.walls)}",
        "",
    ]


def _solver_section(result) -> list[str]:
    st = result.status
    if st is None:
        return []
    d = st.to_dict()
    return [
        "## Solver",
        "",
        f"- {st.describe()}",
        f"- {d.get('solver')}: {d.get('solver_status')}, {d.get('iterations')} iterations, "
        f"primal objective {d.get('primal_objective')}, dual objective {d.get('dual_objective')}",
        f"- compile {d.get('compile_seconds', 0):.3g} s, solve {d.get('solve_seconds', 0):.3g} s, "
        f"total {d.get('total_seconds', 0):.3g} s",
        "",
    ]


def _details_section(result) -> list[str]:
    """The method's scalar details, a refinement history as a table; everything else: report.json."""
    det = result.details or {}
    if not det:
        return []
    lines = ["## Method details", ""]
    skipped = []
    for key, value in det.items():
        if isinstance(value, (int, float, str, bool)) or value is None:
            lines.append(f"- {key}: {value}")
        elif key != "history":
            skipped.append(key)
    hist = det.get("history") or []
    if hist:
        lines += ["", "| level | cells | lower | upper | relative gap |", "|---:|---:|---:|---:|---:|"]
        for k, h in enumerate(hist):
            lines.append(
                f"| {k} | {h.get('n_cells')} | {_fmt(h.get('lower'))} | {_fmt(h.get('upper'))} | {_fmt(h.get('gap'))} |"
            )
    if skipped:
        lines += ["", f"In report.json (`details`): {', '.join(skipped)}."]
    return lines + [""]
