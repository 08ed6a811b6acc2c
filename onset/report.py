"""Safety-factor reports: report.md, report.json and mechanism.png in an output folder.

``write_report`` writes into a temporary folder beside the target and renames
it at the end, so that a failure leaves no half-written report.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .problem import Problem
from .safety import SafetyFactor
from .jsonable import jsonable
from .plotting import plan_view_axes


def report_dict(result: SafetyFactor, problem: Problem) -> dict:
    """The JSON report: factor, flows, method, status, sizes, time, bounds, problem."""
    f = result.safety_factor
    finite = math.isfinite(f)
    d = {
        "safety_factor": float(f) if finite else None,
        "no_load": bool(result.no_load),
        "flows": bool(result.flows),
        "method": result.method,
        "status": result.status.to_dict() if result.status else {"solver": None, "status": "exact",
                                                                   "converged": True},
        "n_cells": int(result.n_cells),
        "n_dofs": int(result.n_dofs),
        "solve_seconds": float(result.solve_seconds),
        "bounds": {"upper": _num(result.upper), "lower": _num(result.lower)},
        "problem": problem.to_dict(),
    }
    if result.lower is not None and result.upper is not None and result.upper > 0:
        d["bounds"]["relative_gap"] = float((result.upper - result.lower) / result.upper)
    if result.details:
        d["details"] = jsonable(result.details)
    return d


def _num(v):
    if v is None or not math.isfinite(v):
        return None
    return float(v)


def summary_lines(result: SafetyFactor) -> list[str]:
    """A short human summary (printed by the CLI and at the top of report.md)."""
    f = result.safety_factor
    if result.no_load:
        verdict = "no driving load: the layer cannot move (factor = inf)"
    elif result.flows:
        verdict = "the layer FLOWS (factor < 1)"
    else:
        verdict = "the layer stays at rest (factor >= 1)"
    st = result.status
    status = "exact (closed form)" if st is None else \
        f"{st.solver} {st.status}, {st.iterations} iterations"
    lines = [f"safety factor : {f:.6g}" if math.isfinite(f) else "safety factor : inf",
             f"verdict       : {verdict}",
             f"method        : {result.method}",
             f"mesh          : {result.n_cells} cells, {result.n_dofs} unknowns",
             f"solver        : {status}",
             f"time          : {result.solve_seconds:.3g} s"]
    if result.lower is not None or result.upper is not None:
        lo = "-" if result.lower is None else f"{result.lower:.6g}"
        up = "-" if result.upper is None else f"{result.upper:.6g}"
        lines.append(f"bounds        : {lo} <= lambda <= {up}")
    return lines


def write_report(result: SafetyFactor, problem: Problem, out_dir: str | Path, figures=None) -> Path:
    """Write report.md, report.json and mechanism.png (plus extra ``figures``: name -> callable(path))."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".report-", dir=out_dir.parent))
    try:
        data = report_dict(result, problem)
        (tmp / "report.json").write_text(json.dumps(data, indent=2))
        plot_mechanism(result, problem, tmp / "mechanism.png")
        for name, fn in (figures or {}).items():
            fn(tmp / name)
        (tmp / "report.md").write_text(_markdown(result, problem, data, figures))
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir


def _markdown(result, problem, data, figures) -> str:
    p = problem
    lines = ["# Safety factor report", "", "```", *summary_lines(result), "```", "",
             "## Problem", "",
             f"- slope: {math.degrees(p.slope.angle):g} deg, g = {p.slope.gravity:g} m/s2",
             f"- material: {p.material.law}, rho = {p.material.density:g} kg/m3, "
             f"kappa0 = {p.material.yield_stress:g} Pa, mu = {p.material.friction_coefficient:g}",
             f"- base: Coulomb friction mu_f = {p.base.friction:g}",
             f"- domain: {p.domain.shape}, mesh size {p.domain.mesh_size:g} m",
             f"- thickness: {p.thickness.kind}",
             f"- walls: {len(p.walls)}", ""]
    if result.discretisation is not None and p.domain.dim == 1 and p.thickness.kind == "uniform":
        from .sheet import uniform_sheet_factor
        if not p.walls:
            cf = uniform_sheet_factor(result.discretisation.law, p.thickness.value)
            lines += [f"Closed form for a uniform sheet (MODEL.md section 4): {cf.factor:.6g} "
                      f"({cf.mechanism}).", ""]
    st = data["status"]
    if result.status is not None:
        lines += ["## Solver", "",
                  f"- {st['solver']}: {st['status']}, {st['iterations']} iterations, "
                  f"primal objective {st['primal_objective']}, dual objective {st['dual_objective']}",
                  f"- compile {st['compile_seconds']:.3g} s, solve {st['solve_seconds']:.3g} s, "
                  f"total {st['total_seconds']:.3g} s", ""]
    if result.details:
        lines += ["## Details", "", "```", json.dumps(data.get("details", {}), indent=2), "```", ""]
    lines += ["## Onset mechanism", "", "![mechanism](mechanism.png)", ""]
    for name in (figures or {}):
        lines += [f"![{name}]({name})", ""]
    return "\n".join(lines)


def plot_mechanism(result: SafetyFactor, problem: Problem, path) -> None:
    """Thickness map, onset mechanism (arrows) and dissipation density, side by side."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    disc = result.discretisation
    title = (f"{result.method}: safety factor {result.safety_factor:.4g}"
             if math.isfinite(result.safety_factor) else f"{result.method}: no load")
    if disc is None:  # analytical sheet factor: draw the thickness and the critical block
        fig, ax = plt.subplots(figsize=(8, 3.5))
        from .thickness import thickness_from_spec
        th = thickness_from_spec(problem.thickness, 1, resolve=problem.resolve)
        dom = problem.domain
        x = np.linspace(dom.origin[0], dom.origin[0] + dom.length, 400)
        try:
            hx = th(x[:, None])
            ax.fill_between(x, 0, hx, color="tan", alpha=0.6, label="thickness h (m)")
        except TypeError:
            pass
        if result.details.get("interval"):
            a, b = result.details["interval"]
            ax.axvspan(a, b if b > a else a + 1e-3 * dom.length, color="tab:red", alpha=0.25,
                       label=f"moving block (v = {result.details['sign']:+d})")
        ax.set_xlabel("x1, downslope (m)  →")
        ax.set_ylabel("h (m)")
        ax.set_title(title + f" ({result.details.get('mechanism', '')})")
        ax.legend(loc="best")
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return

    mesh, layer, mech = disc.mesh, disc.layer, result.mechanism
    if mesh.p.shape[0] == 1:
        fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        x = mesh.p[0]
        xc = x[mesh.t].mean(axis=0)
        axs[0].plot(x, layer.h_nodes, color="saddlebrown")
        axs[0].set_ylabel("thickness h (m)")
        if mech is not None:
            vmax = float(np.max(np.abs(mech.velocity))) or 1.0
            if mech.discontinuous:  # one segment per cell, NaN between them
                xs = np.c_[x[mesh.t].T, np.full(mesh.t.shape[1], np.nan)].ravel()
                vs = np.c_[mech.velocity[:, :, 0], np.full(mesh.t.shape[1], np.nan)].ravel()
                axs[1].plot(xs, vs / vmax, color="tab:blue")
            else:
                axs[1].plot(x, mech.velocity[:, 0] / vmax, color="tab:blue")
            axs[2].bar(xc, mech.dissipation / layer.area, width=layer.area, color="tab:red")
        axs[1].set_ylabel("mechanism v / max|v|")
        axs[2].set_ylabel("dissipation density (W/m)")
        axs[2].set_xlabel("x1, downslope (m)  →")
        axs[0].set_title(title)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return

    tri = Triangulation(mesh.p[0], mesh.p[1], mesh.t.T)
    fig, axs = plt.subplots(1, 3, figsize=(16, 5))
    c0 = axs[0].tripcolor(tri, facecolors=layer.h_mean, cmap="YlOrBr")
    fig.colorbar(c0, ax=axs[0], label="thickness h (m)")
    axs[0].set_title("thickness")
    if mech is not None:
        v = mech.nodal_velocity(mesh)
        speed = np.linalg.norm(v, axis=1)
        vmax = float(speed.max()) or 1.0
        v, speed = v / vmax, speed / vmax
        c1 = axs[1].tripcolor(tri, speed, shading="gouraud", cmap="viridis")
        fig.colorbar(c1, ax=axs[1], label="mechanism speed |v| / max|v|")
        step = max(1, mesh.p.shape[1] // 600)
        idx = np.arange(0, mesh.p.shape[1], step)
        idx = idx[layer.h_nodes[idx] > 0]  # the velocity of dry ground is not a result
        axs[1].quiver(mesh.p[0, idx], mesh.p[1, idx], v[idx, 0], v[idx, 1], color="white",
                      scale=None, width=0.003)
        dens = mech.dissipation / layer.area
        c2 = axs[2].tripcolor(tri, facecolors=dens, cmap="magma")
        fig.colorbar(c2, ax=axs[2], label="plastic dissipation density (W/m2)")
    axs[1].set_title(title)
    axs[2].set_title("dissipation density")
    for ax in axs:
        plan_view_axes(ax, problem.walls)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
