"""The report of a sweep: sweep_report.md, sweep_report.json and sweep_chart.png.

Written next to the results table in the sweep's folder (``onset.sweeps.folder``, whose rules
are those of every onset command: ``onset.outdir``): the three files are staged and committed
together, so a failure or a kill leaves the previous report (or none), never a half-written one.
"""

from __future__ import annotations

import json
from pathlib import Path

from onset.model.jsonable import jsonable
from onset.sweeps.folder import close_sweep_folder, open_sweep_folder
from onset.sweeps.summary import summarise
from onset.sweeps.table import COLUMN_DOCS, CSV, PARQUET

from .sweep_chart import plot_sweep_chart

MARKDOWN, JSON_FILE, CHART = "sweep_report.md", "sweep_report.json", "sweep_chart.png"


def _range(r) -> str:
    return "-" if r is None else f"{r[0]:.6g} .. {r[1]:.6g}"


def _design_line(summary: dict) -> str:
    d = summary["design"]
    if d["kind"] == "grid":
        sizes = " x ".join(str(len(v)) for v in d["axes"].values())
        return f"grid {sizes} over {', '.join(d['axes'])}"
    dists = ", ".join(f"{k} ~ {v['name']}" for k, v in d["distributions"].items())
    return f"sample of {d['n']} ({d['design']}, seed {d['seed']}): {dists}"


def probability_line(fp: dict) -> str:
    """P(lambda < 1) in words: the interval and where it comes from."""
    pf, pu = fp["proved_flow"], fp["not_proved_rest"]
    c = round(100 * fp["confidence"])
    return (
        f"P(lambda < 1) in [{fp['interval'][0]:.3g}, {fp['interval'][1]:.3g}] ({c} %, Clopper-Pearson): "
        f"proved to flow {pf['count']}/{pf['n']} = {pf['estimate']:.3g} [{pf['low']:.3g}, {pf['high']:.3g}], "
        f"not proved at rest {pu['count']}/{pu['n']} = {pu['estimate']:.3g} [{pu['low']:.3g}, {pu['high']:.3g}]"
    )


def summary_lines(summary: dict, run: dict | None = None) -> list[str]:
    """A short human summary (printed by the CLI and at the top of sweep_report.md)."""
    v = summary["verdicts"]
    lines = [
        f"sweep         : {summary['name']}, {summary['points']} points, {_design_line(summary)}",
        f"method        : {summary['method']}",
        f"verdicts      : {v['flows']} flow, {v['at rest']} at rest, {v['not decided']} not decided"
        + ("" if summary["complete"] else f" ({summary['rows']} of {summary['points']} points computed)"),
        f"factor        : {_range(summary['factor_range'])}",
    ]
    if "flow_probability" in summary:
        lines.append(f"probability   : {probability_line(summary['flow_probability'])}")
    ranked = [s for s in summary["sensitivity"] if s["rank_correlation"] is not None]
    if ranked:
        lines.append("inputs        : " + ", ".join(f"{s['key']} (rho {s['rank_correlation']:+.2f})" for s in ranked))
    lines.append(
        f"solver        : {summary['failed']} failed, {summary['unconverged']} not converged; "
        f"{summary['compiled']} compilations for {summary['rows']} points"
    )
    if run:
        rate = run["computed"] / run["seconds"] if run["seconds"] > 0 else float("nan")
        lines.append(
            f"time          : {run['computed']} points computed in {run['seconds']:.3g} s ({rate:.3g} points/s) "
            f"on {run['where']}; {run['stored']} already in the folder"
        )
    lines += [f"warning       : {w}" for w in _warnings(summary)]
    return lines


def _warnings(summary: dict) -> list[str]:
    out = []
    if summary["failed"]:
        out.append(f"{summary['failed']} points have no factor (solver failure; see the error column)")
    if summary["unconverged"]:
        out.append(
            f"{summary['unconverged']} bounds are rigorous but short of the discrete optimum (converged = false)"
        )
    ref = summary.get("refinement") or {}
    if ref.get("target not reached"):
        out.append(
            f"{ref['target not reached']} brackets stopped above their target gap (the cell budget or a failed "
            "level; see the refinement and warnings columns)"
        )
    if ref.get("off"):
        out.append(f'{ref["off"]} brackets were not refined (refine = "none"): their gaps are those of the mesh')
    fp = summary.get("flow_probability")
    if fp and fp["not_decided"]:
        out.append(
            f"{fp['not_decided']} points are not decided: they widen the interval of P(lambda < 1); "
            "a bracket or a finer mesh decides more of them"
        )
    return out


def report_dict(sweep, df, run: dict | None, table_name: str) -> dict:
    return jsonable({"summary": summarise(sweep, df), "run": run, "table": table_name, "columns": COLUMN_DOCS})


def _markdown(data: dict, lines: list[str]) -> str:
    s = data["summary"]
    out = ["# Sweep report", "", "```", *lines, "```", "", "## Chart", "", f"![chart]({CHART})", ""]
    out += ["## Which inputs matter", "", f"{s['sensitivity_measure']} (Spearman's rho, -1..1):", ""]
    out += [
        f"- {x['key']}: {'-' if x['rank_correlation'] is None else format(x['rank_correlation'], '+.3f')}"
        for x in s["sensitivity"]
    ]
    if "flow_probability" in s:
        out += ["", "## Probability of flow", "", probability_line(s["flow_probability"]) + ".", ""]
        out += [
            "A point counts as flowing only when an upper bound below 1 proves it, as at rest only when a "
            "certified lower bound of at least 1 proves it; the interval covers both fractions.",
        ]
    out += ["", "## Table", "", f"`{data['table']}`, one row per point:", ""]
    out += [f"- `{k}`: {v}" for k, v in data["columns"].items()]
    out += ["", "## Problem and method", "", "```", json.dumps(s["design"], indent=2), "```", ""]
    return "\n".join(out)


def write_sweep_report(sweep, df, out_dir, run: dict | None = None) -> list[str]:
    """Write the report files into the sweep's folder ``out_dir``; returns the summary lines."""
    table_name = CSV if sweep.table_format == "csv" else PARQUET
    data = report_dict(sweep, df, run, table_name)
    lines = summary_lines(data["summary"], run)

    def write(staging: Path) -> None:
        (staging / JSON_FILE).write_text(json.dumps(data, indent=2), encoding="utf-8")
        plot_sweep_chart(sweep, df, data["summary"], staging / CHART)
        (staging / MARKDOWN).write_text(_markdown(data, lines), encoding="utf-8")

    folder = open_sweep_folder(out_dir, sweep)
    try:
        folder.write_files(write)
    finally:
        close_sweep_folder(folder)
    return lines
