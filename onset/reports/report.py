"""Safety-factor reports: report.md, report.json and mechanism.png in an output folder.

What the report says (``onset.reports.content``): the verdict as proved, the factor and the
bracket; the mechanism's moving region (kind, extent, area, volume); the closed-form limits
beside the factor; what each wall does (with and without it); the DVDS pieces; the warnings.

``write_report`` stages the files in a hidden folder inside the target and commits them at the
end (``onset.outdir``), so that a failure or a kill leaves no half-written report and
nothing but onset's own earlier output is ever replaced.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from onset.methods import SafetyFactor
from onset.model import Problem
from onset.model.jsonable import jsonable
from onset.outdir import write_output

from .capped_base import capped_dict
from .content import ReportContent, mechanism_words, report_content
from .dvds_pieces import split_lines
from .limits import closed_form_verdict, limit_lines
from .map_outputs import map_centre
from .markdown import markdown_sections
from .mechanism import plot_mechanism
from .mechanism_summary import MOVING_THRESHOLD

LABEL = 14  # width of the labels of the terminal summary
PAPER_NOTE = " (the paper's basal friction, not capped: it may over-estimate the factor here)"


def report_dict(result: SafetyFactor, problem: Problem, content: ReportContent | None = None) -> dict:
    """The JSON report: factor, verdict, bounds, method, status, sizes, time, mechanism, limits,
    walls, problem (and the method's details: split outlines, refinement history, ...)."""
    f = result.safety_factor
    finite = math.isfinite(f)
    d = {
        "safety_factor": float(f) if finite else None,
        "no_load": bool(result.no_load),
        "flows": bool(result.flows),
        "at_rest": bool(result.at_rest),
        "verdict": result.verdict,
        "verdict_line": verdict_line(result),
        "warnings": list(result.warnings),
        "method": result.method,
        "status": result.status.to_dict()
        if result.status
        else {"solver": None, "outcome": "exact", "certified": True, "converged": True},
        "n_cells": int(result.n_cells),
        "n_dofs": int(result.n_dofs),
        "solve_seconds": float(result.solve_seconds),
        "bounds": {"upper": _num(result.upper), "lower": _num(result.lower)},
        "problem": problem.to_dict(),
    }
    if result.lower is not None and result.upper is not None and result.upper > 0:
        d["bounds"]["relative_gap"] = float((result.upper - result.lower) / result.upper)
    if content is not None:
        d.update(_content_dict(content, result, problem))
    if result.details:
        d["details"] = jsonable(result.details)
    return d


def _limits_dict(limits, problem: Problem) -> dict:
    """The closed-form limits, with the weakest free edge's midpoint on the map on a site."""
    d = limits.to_dict()
    at = limits.edge_at
    if problem.site is not None and at is not None and len(at) == 2:
        import numpy as np

        e, n = problem.site.to_map(np.asarray(at, dtype=float))
        d["edge_at_map"] = {"east_m": float(e), "north_m": float(n), "crs": problem.site.crs}
    return d


def _content_dict(c: ReportContent, result: SafetyFactor, problem: Problem) -> dict:
    return {
        "size": c.size,
        "mechanism": None
        if c.region is None
        else {**c.region.to_dict(), "map_location": map_centre(problem, c.region)},
        "mechanism_note": c.region_note,
        "limits": None if c.limits is None else _limits_dict(c.limits, problem),
        "closed_form_verdict": None if c.limits is None else closed_form_verdict(c.limits, result),
        "walls": None
        if not c.contacts
        else (c.walls.to_dict() if c.walls is not None else {"walls": [x.describe() for x in c.contacts]}),
        "dvds_pieces": [dict(p.to_dict(), description=p.describe(_dim(c))) for p in c.pieces],
        "capped_base": None if c.capped is None else capped_dict(c.capped, *_verdicts(c.capped.result)),
    }


def _verdicts(r: SafetyFactor | None) -> tuple[str | None, str | None]:
    return (None, None) if r is None else (r.verdict, verdict_line(r))


def _dim(c: ReportContent) -> int:
    return c.region.dim if c.region is not None else 2


def _num(v):
    if v is None or not math.isfinite(v):
        return None
    return float(v)


def verdict_line(result: SafetyFactor) -> str:
    """What the bounds prove, and nothing more."""
    if result.no_load:
        return "at rest: no driving load (factor = inf)"
    if result.flows:
        return f"FLOWS (proved: an admissible mechanism has factor {result.upper:.6g} < 1)"
    if result.at_rest:
        return f"at rest (proved: a certified lower bound {result.lower:.6g} >= 1)"
    lo = "0" if result.lower is None else f"{result.lower:.6g}"
    up = "inf" if result.upper is None else f"{result.upper:.6g}"
    return f"not decided: {lo} <= lambda <= {up} (a certified bracket on one side of 1 decides it)"


def undecided_hint(result: SafetyFactor) -> str | None:
    """For a bracket left undecided on the file's mesh (``--refine none``): what may decide it."""
    det = result.details or {}
    if result.method != "bracket" or "refine" not in det or det["refine"] is not None:
        return None
    if result.no_load or result.flows or result.at_rest:
        return None
    text = (
        "the bracket is of the file's mesh: --refine adaptive refines where the bounds differ (with a "
        "quadratic stress per cell) and may decide it"
    )
    if (det.get("static") or {}).get("degree") == 1:
        text += "; --static-degree 2 keeps the mesh and may raise the lower bound"
    return text


def _item(label: str, lines: list[str]) -> list[str]:
    """'label         : first line' and the others indented under it."""
    pad = " " * (LABEL + 2)
    return [f"{label:<{LABEL}}: {lines[0]}", *(pad + x for x in lines[1:])] if lines else []


def summary_lines(result: SafetyFactor, content: ReportContent | None = None) -> list[str]:
    """The human summary (printed by the CLI and at the top of report.md)."""
    f = result.safety_factor
    st = result.status
    status = "exact (closed form)" if st is None else st.describe()
    capped = None if content is None else content.capped
    paper = PAPER_NOTE if capped is not None else ""
    lines = _item("capped base", capped.lines(_verdicts(capped.result)[1])) if capped is not None else []
    lines += [
        (f"safety factor : {f:.6g}" if math.isfinite(f) else "safety factor : inf") + paper,
        f"verdict       : {verdict_line(result)}",
        f"method        : {result.method}",
        f"mesh          : {content.size}"
        if content is not None
        else f"mesh          : {result.n_cells} cells, {result.n_dofs} unknowns",
        f"solver        : {status}",
        f"time          : {result.solve_seconds:.3g} s",
    ]
    if result.lower is not None or result.upper is not None:
        lo = "-" if result.lower is None else f"{result.lower:.6g}"
        up = "-" if result.upper is None else f"{result.upper:.6g}"
        lines.append(f"bounds        : {lo} <= lambda <= {up}")
    hint = undecided_hint(result)
    if hint:
        lines.append(f"next step     : {hint}")
    if content is not None:
        lines += _content_lines(content, result)
    lines += [f"warning       : {w}" for w in result.warnings]
    return lines


def _content_lines(c: ReportContent, result: SafetyFactor) -> list[str]:
    decided = closed_form_verdict(c.limits, result) if c.limits is not None else None
    out = [f"{'closed form':<{LABEL}}: {decided}"] if decided else []
    out += _item("mechanism", [mechanism_words(c)])
    if c.pieces:
        out += _item("dvds", split_lines(result, list(c.pieces)))
    if c.limits is not None:
        out += _item("limits", limit_lines(c.limits, result))
    if c.walls is not None:
        out += _item("walls", c.walls.lines())
    elif c.contacts:
        out += _item("walls", [x.describe() for x in c.contacts])
    return out


def write_report(
    result: SafetyFactor, problem: Problem, out_dir: str | Path, figures=None, content: ReportContent | None = None
) -> Path:
    """Write report.md, report.json and mechanism.png (plus extra ``figures``: name -> callable(path)).
    ``content``: from ``report_content`` (computed here when not given).

    The files replace onset's previous output in ``out_dir`` as one commit, and nothing else
    there is touched: a folder holding files onset did not write is refused (ProblemError;
    ``onset.outdir``).
    """
    if content is None:
        content = report_content(result, problem)

    def write(tmp: Path) -> None:
        data = report_dict(result, problem, content)
        (tmp / "report.json").write_text(json.dumps(data, indent=2))
        plot_mechanism(result, problem, tmp / "mechanism.png", content.region)
        for name, fn in (figures or {}).items():
            fn(tmp / name)
        (tmp / "report.md").write_text(markdown(result, problem, content, figures))

    return write_output(out_dir, "report", write)


def markdown(result: SafetyFactor, problem: Problem, content: ReportContent, figures=None) -> str:
    """report.md: the summary, then one section per question an engineer asks."""
    lines = ["# Safety factor report", "", "```", *summary_lines(result, content), "```", ""]
    lines += markdown_sections(result, problem, content, list(figures or {}))
    return "\n".join(lines)


__all__ = [
    "MOVING_THRESHOLD",
    "markdown",
    "report_content",
    "report_dict",
    "summary_lines",
    "verdict_line",
    "write_report",
]
