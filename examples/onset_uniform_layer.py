"""Example 1 of the paper: onset of a Bingham layer of uniform thickness (docs/model.md, section 8).

The safety factor of a uniform 1 m layer (10 m x 5 m, free on every side) as a map over the slope angle and
the yield stress, for two basal frictions: the certified bracket lower <= lambda_c <= upper (equilibrium
elements and P1 velocities on the same mesh), the line lambda = 1 of each bound, and the closed forms of a
sheet (docs/model.md, section 4: sliding mu_f / tan(theta), edge collapse 4 kappa0 / (rho g h cos(theta))).
Where mu_f / tan(theta) <= sqrt(3) kbar / pbar the whole layer slides at exactly lambda = mu_f / tan(theta)
(docs/onset.md), so there the lambda = 1 line is tan(theta) = mu_f. Then the onset mechanisms on either side
of the line (edge/corner collapse, sliding, mixed), with the DVDS factor beside the finite elements.

    python examples/onset_uniform_layer.py [--quick] [--out out/onset_uniform_layer]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import onset
from onset import Base, Domain, Material, Problem, ShallowLaw, Slope, Thickness


def layer(angle_deg: float, yield_stress: float, basal: float, mesh_size: float) -> Problem:
    """The uniform layer of example 1 (SI units; angle in degrees here, radians inside)."""
    return Problem(
        slope=Slope(angle_deg),
        material=Material("bingham", 1000.0, yield_stress, 0.0, 10.0),
        base=Base(basal),
        domain=Domain("rectangle", mesh_size, length=10.0, width=5.0),
        thickness=Thickness("uniform", value=1.0),
    )


def bracket(problem: Problem, target_gap: float | None, max_cells: int = 2000):
    """lower <= lambda_c <= upper: on the problem's mesh, or refined adaptively to ``target_gap``."""
    if target_gap is None:
        return onset.safety_factor(problem, "bracket")
    return onset.safety_factor(problem, "bracket", refine="adaptive", target_gap=target_gap, max_cells=max_cells)


def onset_map(angles, yields, basal, mesh_size, target_gap=None, progress=None):
    """lower and upper bounds of lambda_c on the (angle, yield stress) grid."""
    lo = np.zeros((len(yields), len(angles)))
    up = np.zeros_like(lo)
    for i, k0 in enumerate(yields):
        for j, a in enumerate(angles):
            r = bracket(layer(a, k0, basal, mesh_size), target_gap)
            lo[i, j], up[i, j] = r.lower, r.upper
            if progress:
                progress.update(1)
    return lo, up


def closed_forms(angle_deg, yield_stress, basal):
    """(sliding, 1D edge collapse, sqrt(3)-lower bound of the edge) for h = 1 m."""
    lw = ShallowLaw.from_problem(layer(angle_deg, yield_stress, basal, 1.0))
    k, p = lw.shallow_yield_limit(1.0), lw.depth_integrated_pressure(1.0)
    return lw.sliding_factor(), lw.edge_collapse_factor(1.0), math.sqrt(3) * k / p


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse grid and mesh (for tests)")
    ap.add_argument("--out", default="out/onset_uniform_layer")
    ap.add_argument("--no-dvds", action="store_true", help="skip the DVDS comparison")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # quick: one coarse mesh per point; default: adaptive refinement to a 10 % gap (start mesh 1 m)
    n = 5 if args.quick else 9
    mesh_size = 1.0
    map_gap = None if args.quick else 0.10
    mech_gap = 0.15 if args.quick else 0.03
    angles = np.linspace(5.0, 40.0, n)
    yields = np.linspace(500.0, 5000.0, n)
    frictions = (0.3, 0.6)
    from tqdm import tqdm

    t0 = time.perf_counter()
    maps = {}
    with tqdm(total=len(frictions) * n * n, desc="onset map (bracket solves)") as bar:
        for mu_f in frictions:
            maps[mu_f] = onset_map(angles, yields, mu_f, mesh_size, map_gap, bar)

    # mechanisms on either side of lambda = 1, DVDS beside the finite elements
    cases = {"corner/edge collapse": (30.0, 1000.0, 0.6), "sliding": (30.0, 5000.0, 0.3), "mixed": (25.0, 1500.0, 0.45)}
    mechanisms = {}
    for name, (a, k0, mu_f) in cases.items():
        p = layer(a, k0, mu_f, mesh_size)
        fe = bracket(p, mech_gap, max_cells=8000)
        row = {"angle_deg": a, "yield_stress": k0, "basal_friction": mu_f, "lower": fe.lower, "upper_p1": fe.upper}
        if not args.no_dvds:
            try:
                dv = onset.safety_factor(p, "dvds")
                row["dvds"] = dv.safety_factor
            except Exception as exc:  # reported, not hidden
                row["dvds_error"] = f"{type(exc).__name__}: {exc}"
        mechanisms[name] = (row, fe)

    _plot_maps(out / "onset_map.png", angles, yields, maps)
    _plot_mechanisms(out / "mechanisms.png", mechanisms)
    summary = {
        "grid": {
            "angles_deg": angles.tolist(),
            "yield_stress_Pa": yields.tolist(),
            "mesh_size_m": mesh_size,
            "target_gap": map_gap,
        },
        "maps": {str(k): {"lower": v[0].tolist(), "upper": v[1].tolist()} for k, v in maps.items()},
        "mechanisms": {k: v[0] for k, v in mechanisms.items()},
        "max_relative_gap": float(max(np.max((u - lo) / u) for lo, u in maps.values())),
        "seconds": time.perf_counter() - t0,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    lines = [
        "# Example 1: onset of a uniform Bingham layer",
        "",
        "Layer 10 m x 5 m x 1 m, rho = 1000 kg/m3, free on every side; bracket lower <= lambda_c <= upper",
        f"from a {mesh_size} m mesh"
        + ("" if map_gap is None else f", refined adaptively to a {map_gap:.0%} gap")
        + f". Largest relative gap on the maps: {summary['max_relative_gap']:.3f}.",
        "",
        "![onset map](onset_map.png)",
        "",
        "| mechanism | angle | kappa0 (Pa) | mu_f | lower | upper (P1) | DVDS |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, (row, _) in mechanisms.items():
        dv = row.get("dvds")
        lines.append(
            f"| {name} | {row['angle_deg']:g} | {row['yield_stress']:g} | {row['basal_friction']:g} | "
            f"{row['lower']:.4f} | {row['upper_p1']:.4f} | "
            f"{'-' if dv is None else f'{dv:.4f}'} |"
        )
    lines += ["", "![mechanisms](mechanisms.png)", ""]
    (out / "summary.md").write_text("\n".join(lines))
    for name, (row, _) in mechanisms.items():
        print(f"{name:22s} lower {row['lower']:.4f}  upper {row['upper_p1']:.4f}  dvds {row.get('dvds', '-')}")
    print(f"largest relative gap on the maps: {summary['max_relative_gap']:.3f}; figures in {out}")
    return summary


def _plot_maps(path, angles, yields, maps):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, len(maps), figsize=(6.5 * len(maps), 6), squeeze=False)
    A, Y = np.meshgrid(angles, yields)
    th = np.radians(np.linspace(angles[0], angles[-1], 200))
    for ax, (mu_f, (lo, up)) in zip(axs[0], maps.items()):
        c = ax.contourf(A, Y, np.minimum(up, 3.0), levels=20, cmap="RdYlGn")
        fig.colorbar(c, ax=ax, label="safety factor (upper bound, capped at 3)")
        ax.contour(A, Y, up, levels=[1.0], colors="black", linewidths=2)
        ax.contour(A, Y, lo, levels=[1.0], colors="black", linewidths=1, linestyles="--")
        ax.axvline(
            math.degrees(math.atan(mu_f)),
            color="tab:blue",
            lw=1.5,
            ls=":",
            label=f"sliding: tan(theta) = mu_f = {mu_f}",
        )
        k_edge = 1000.0 * 9.81 * np.cos(th) / 4.0  # 4 kappa0 / (rho g h cos) = 1
        ax.plot(np.degrees(th), k_edge, color="tab:purple", lw=1.5, ls=":", label="1D edge collapse = 1")
        ax.plot([], [], color="black", lw=2, label="lambda = 1 (upper bound)")
        ax.plot([], [], color="black", lw=1, ls="--", label="lambda = 1 (lower bound)")
        ax.set_ylim(yields[0], yields[-1])
        ax.set_xlabel("slope angle theta (degrees)")
        ax.set_ylabel("yield stress kappa0 (Pa)")
        ax.set_title(f"safety factor of a uniform 1 m layer, mu_f = {mu_f}")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=8)  # below: off the map
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_mechanisms(path, mechanisms):
    """Per case: the mechanism speed (arrows where it moves) over the refined mesh, and where it
    dissipates (log scale: the collapse mechanisms live in thin zones at the free edges and corners)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    from matplotlib.tri import Triangulation

    from onset.reports.plan_view import plan_view_axes

    fig, axs = plt.subplots(2, len(mechanisms), figsize=(6 * len(mechanisms), 7), squeeze=False)
    for k, (name, (row, fe)) in enumerate(mechanisms.items()):
        disc, mech = fe.discretisation, fe.mechanism
        ax, ax2 = axs[0, k], axs[1, k]
        if mech is None:
            continue
        mesh = disc.mesh
        v = mech.nodal_velocity(mesh)
        sp = np.linalg.norm(v, axis=1)
        v, sp = v / sp.max(), sp / sp.max()
        tri = Triangulation(mesh.p[0], mesh.p[1], mesh.t.T)
        c = ax.tripcolor(tri, sp, shading="gouraud", cmap="viridis", vmin=0.0, vmax=1.0)
        ax.triplot(tri, color="white", lw=0.1, alpha=0.4)
        fig.colorbar(c, ax=ax, label="mechanism speed |v| / max|v|")
        moving = np.flatnonzero(sp > 0.05)
        step = max(1, len(moving) // 250)
        idx = moving[::step]
        ax.quiver(mesh.p[0, idx], mesh.p[1, idx], v[idx, 0], v[idx, 1], color="white", width=0.003)
        plan_view_axes(ax)
        ax.set_title(
            f"{name}: theta {row['angle_deg']:g}°, kappa0 {row['yield_stress']:g} Pa, mu_f "
            f"{row['basal_friction']:g}\n{row['lower']:.3f} <= lambda <= {row['upper_p1']:.3f} "
            f"({mesh.t.shape[1]} cells, adaptive)",
            fontsize=9,
        )
        dens = mech.dissipation / disc.layer.area
        pos = dens[dens > 0]
        plastic = float(np.sum(mech.dissipation))  # W for L(v) = 1 W: the plastic part of lambda
        if plastic > 1e-6 * fe.upper:
            c2 = ax2.tripcolor(
                tri,
                facecolors=np.maximum(dens, pos.max() * 1e-4),
                cmap="magma",
                norm=LogNorm(vmin=pos.max() * 1e-4, vmax=pos.max()),
            )
            fig.colorbar(c2, ax=ax2, label="plastic dissipation density (W/m2, L(v) = 1 W)")
        else:
            ax2.text(
                0.5,
                0.5,
                "no plastic dissipation:\nrigid sliding (friction only)",
                ha="center",
                va="center",
                transform=ax2.transAxes,
            )
            ax2.set_xlim(mesh.p[0].min(), mesh.p[0].max())
            ax2.set_ylim(mesh.p[1].min(), mesh.p[1].max())
        plan_view_axes(ax2)
        ax2.set_title(f"where the mechanism dissipates (plastic part {plastic / fe.upper:.0%} of lambda)", fontsize=9)
        # a collapse lives in a corner: zoom onto the moving part when it is small
        x0, x1 = mesh.p[0, moving].min(), mesh.p[0, moving].max()
        y0, y1 = mesh.p[1, moving].min(), mesh.p[1, moving].max()
        span = max(1.5 * max(x1 - x0, y1 - y0), 0.03 * np.ptp(mesh.p[0]))
        if span < 0.5 * np.ptp(mesh.p[0]):
            cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
            (xa, xb), (ya, yb) = (mesh.p[0].min(), mesh.p[0].max()), (mesh.p[1].min(), mesh.p[1].max())
            for a in (ax, ax2):
                a.set_xlim(max(cx - span, xa), min(cx + span, xb))
                a.set_ylim(max(cy - span, ya), min(cy + span, yb))
                a.text(
                    0.98,
                    0.02,
                    "zoom on the moving part",
                    transform=a.transAxes,
                    ha="right",
                    fontsize=8,
                    color="white" if a is ax else "black",
                )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
