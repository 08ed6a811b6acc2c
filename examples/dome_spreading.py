"""Example 3: a Drucker-Prager dome released from rest on a plane slope, followed to arrest.

    python examples/dome_spreading.py --out out/dome_spreading          # ~20 s (mesh 0.25 m)
    python examples/dome_spreading.py --quick --out out/dome_quick       # ~5 s (mesh 0.5 m)

The problem is examples/dome_spreading.toml (20-degree slope, kappa0 = 150 Pa, mu = 0.2,
mu_f = 0.45 > tan 20 deg): the P1 safety factor of the initial dome is < 1, so it flows
(printed); the flow stops when the factor of the current layer is back at 1 or above
(docs/model.md, section 5, "Arrest"). Prints and writes into --out:

- snapshots.png   the thickness at a few times (log scale, front and initial deposit outlined);
- front.png       front position x1 (furthest point of the contour h = 1 cm) against time;
- final_shape.png the arrested layer, and its centre-line profile against the initial one;
- envelopes.png   maximum thickness, speed, dynamic pressure and the arrival time of the front;
- summary.md, summary.json: initial and final P1 factors, arrest time, runout, envelopes, mass.
"""

from __future__ import annotations

import dataclasses as dc
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import flow_common  # noqa: E402
from flow_common import cell_centroids, plot_fronts, plot_panels, run_flow, write_markdown  # noqa: E402

from onset.model import load_problem  # noqa: E402
from onset.reports.flow_figures import plot_envelopes, thickness_colorbar, thickness_map, thickness_norm  # noqa: E402

PROBLEM = Path(__file__).resolve().parent / "dome_spreading.toml"
QUICK_MESH = 0.5  # m
DEFAULT_MESH = 0.25  # m (the toml's)


def build_problem(quick: bool, mesh_size: float | None = None):
    pb = load_problem(PROBLEM)
    ms = mesh_size or (QUICK_MESH if quick else DEFAULT_MESH)
    return dc.replace(pb, domain=dc.replace(pb.domain, mesh_size=ms))


def run(
    quick: bool = False, out: str | Path = "out/dome_spreading", mesh_size: float | None = None, progress: bool = True
) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pb = build_problem(quick, mesh_size)
    print(f"dome on a {pb.slope.angle_degrees:.0f}-degree slope, mesh size {pb.domain.mesh_size} m")
    fr = run_flow(pb, "dome", progress=progress)
    s = fr.summary
    setup = fr.setup
    print(f"initial P1 safety factor: {fr.initial_factor:.4f}  (< 1: the dome flows)")
    figs = [out / "snapshots.png", out / "front.png", out / "final_shape.png", out / "envelopes.png"]
    snaps = list(fr.snapshots)
    pick = np.unique(np.linspace(0, len(snaps) - 1, min(6, len(snaps))).round().astype(int))
    h0 = snaps[0][1]
    plot_panels(
        figs[0],
        [(setup, snaps[i][1], f"t = {snaps[i][0]:.2f} s", None, h0) for i in pick],
        "Drucker-Prager dome spreading: thickness h at six times",
        ncol=3,
    )
    plot_fronts(figs[1], [fr], "Dome front (contour h = 1 cm) against time")
    _final_shape(figs[2], fr)
    plot_envelopes(figs[3], setup, fr.recorder.envelopes, h0)
    env = fr.report["envelopes"]
    res = {
        "mesh_size": pb.domain.mesh_size,
        "n_cells": s["n_cells"],
        "initial_safety_factor": fr.initial_factor,
        "final_safety_factor": s["final_safety_factor"],
        "arrest_time": s["arrest_time"],
        "runout": fr.runout,
        "front_reaches_boundary": fr.report["front"]["reaches_boundary"],
        "initial_front": float(fr.front[0]),
        "envelopes": env,
        "mass_initial": s["mass_initial"],
        "mass_final": s["mass_final"],
        "mass_outflow": s["mass_outflow"],
        "mass_balance_error": s["mass_balance_error"],
        "steps": s["steps"],
        "velocity_iterations_per_step": s["velocity_iterations_per_step"],
        "wall_seconds": s["wall_seconds"],
    }
    lines = [
        f"initial P1 safety factor {fr.initial_factor:.4f} (< 1: flows)",
        f"arrest at t = {s['arrest_time']:.2f} s after {s['steps']} steps",
        f"final P1 safety factor {s['final_safety_factor']:.4f} (>= 1 at arrest)",
        f"front (contour h = {100 * env['front_thickness_m']:g} cm) from x1 = {fr.front[0]:.2f} m to {fr.runout:.2f} m",
        f"largest thickness {env['max_thickness_m']:.3f} m, speed {env['max_speed_m_s']:.2f} m/s, dynamic "
        f"pressure {env['max_dynamic_pressure_Pa'] / 1e3:.2f} kPa over the run",
        f"mass {s['mass_initial']:.1f} kg -> {s['mass_final']:.1f} kg, outflow "
        f"{s['mass_outflow']:.3g} kg, balance error {s['mass_balance_error']:.2e} kg",
    ]
    for x in lines:
        print(x)
    (out / "summary.json").write_text(json.dumps(res, indent=2))
    cmd = "python examples/dome_spreading.py" + (" --quick" if quick else "") + f" --out {out}"
    write_markdown(out / "summary.md", "Example 3: Drucker-Prager dome spreading to arrest", cmd, lines, figs)
    res["run"] = fr
    return res


def _final_shape(path: Path, fr) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    setup = fr.setup
    h0, hf = fr.snapshots[0][1], fr.result.state.h
    xc = cell_centroids(setup)
    yc = float(np.median(setup.problem.thickness.center[1]))
    ell = setup.ops.cell_size
    band = np.abs(xc[:, 1] - yc) <= 0.75 * ell
    order = np.argsort(xc[band, 0])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.0, 6.4), layout="constrained")
    c = thickness_map(a1, setup, hf, thickness_norm(setup.settings.dry_threshold, float(h0.max())), h0)
    thickness_colorbar(fig, c, a1)
    a1.axhline(yc, color="gray", ls="--", lw=1)
    a1.set_title(
        f"Arrested layer (t = {fr.summary['arrest_time']:.2f} s), final P1 safety factor "
        f"{fr.summary['final_safety_factor']:.3f}",
        fontsize=10,
    )
    a2.plot(xc[band, 0][order], h0[band][order], label="initial dome (t = 0)")
    a2.axhline(fr.recorder.level, color="red", lw=0.8, ls=":", label="front level h_f")
    a2.plot(xc[band, 0][order], hf[band][order], label="arrested layer")
    a2.set_xlabel("x1, downslope (m)")
    a2.set_ylabel("thickness h (m)")
    a2.set_title(f"Profile along the centre line x2 = {yc:g} m (dashed above)", fontsize=10)
    a2.annotate(
        "downslope",
        xy=(0.25, 0.9),
        xytext=(0.03, 0.9),
        xycoords="axes fraction",
        arrowprops=dict(arrowstyle="-|>", color="tab:blue"),
        color="tab:blue",
        va="center",
    )
    a2.legend()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv=None) -> int:
    ap = flow_common.example_parser(__doc__, "out/dome_spreading", QUICK_MESH)
    a = ap.parse_args(argv)
    run(a.quick, a.out, a.mesh_size, not a.no_progress)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
