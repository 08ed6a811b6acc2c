"""Example 4: barriers stopping an avalanche. The dome of example 3 (examples/dome_spreading.toml)
released with no barrier, with a wall across its path, and with a wall with a gap.

    python examples/barriers.py --out out/barriers            # ~30 s (mesh 0.25 m)
    python examples/barriers.py --quick --out out/barriers_q   # ~15 s (mesh 0.5 m)

The wall is the segment x1 = 7 m, 1 m <= x2 <= 5 m (the dome, 4 m wide, starts on
1 <= x1 <= 5); the gap is its middle metre (2.5 m < x2 < 3.5 m). For each case: runout (the
furthest x1 of the front, the contour h = 1 cm), arrest time, final P1 safety factor, mass held
behind the wall (x1 < 7 m at arrest) against the no-barrier case, and the force on the wall.

Wall force (``dynamics.wall_force``): during the flow, every step, the residual of the discrete
momentum balance at the wall nodes (the reaction of the wall: normal and tangential components;
its peak is the design value of the barrier), checked against the momentum balance of the whole
layer; at arrest, from one extra rest solve, the same nodal reaction ("nodal", the weight of the
layer along the slope minus the basal friction it carries) and the integral of the
depth-integrated stress (N' - pbar I) n of the cells beside the wall ("traction"); pbar alone
along the wall (the hydrostatic thrust int pbar ds) is printed for comparison.
Figures: thickness at arrest for the three cases, front against time, the force on the wall
against time, the envelopes of the walled case.
"""

from __future__ import annotations

import dataclasses as dc
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import flow_common  # noqa: E402
from flow_common import (
    cell_centroids,
    mass_where,
    plot_fronts,
    plot_panels,
    run_flow,  # noqa: E402
    write_markdown,
)

from dynamics.wall_force import wall_forces  # noqa: E402
from onset.model import Wall, load_problem  # noqa: E402
from onset.reports.flow_figures import plot_envelopes  # noqa: E402

PROBLEM = Path(__file__).resolve().parent / "dome_spreading.toml"
QUICK_MESH, DEFAULT_MESH = 0.5, 0.25  # m
WALL_X = 7.0  # m
WALL_Y = (1.0, 5.0)  # m
GAP = (2.5, 3.5)  # m


def cases():
    """(name, walls) for the three releases."""
    full = (Wall((WALL_X, WALL_Y[0]), (WALL_X, WALL_Y[1])),)
    gap = (Wall((WALL_X, WALL_Y[0]), (WALL_X, GAP[0])), Wall((WALL_X, GAP[1]), (WALL_X, WALL_Y[1])))
    return (("no barrier", ()), ("wall", full), ("wall with gap", gap))


def build_problem(walls, quick: bool, mesh_size: float | None = None):
    pb = load_problem(PROBLEM)
    ms = mesh_size or (QUICK_MESH if quick else DEFAULT_MESH)
    return dc.replace(pb, walls=tuple(walls), domain=dc.replace(pb.domain, mesh_size=ms))


def run(
    quick: bool = False, out: str | Path = "out/barriers", mesh_size: float | None = None, progress: bool = True
) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs, rows = [], []
    for name, walls in cases():
        pb = build_problem(walls, quick, mesh_size)
        fr = run_flow(pb, name, progress=progress)
        s = fr.summary
        setup, h = fr.setup, fr.result.state.h
        behind = cell_centroids(setup)[:, 0] < WALL_X
        row = {
            "case": name,
            "initial_safety_factor": fr.initial_factor,
            "runout": fr.runout,
            "arrest_time": s["arrest_time"],
            "final_safety_factor": s["final_safety_factor"],
            "mass_initial": s["mass_initial"],
            "mass_behind_wall": mass_where(setup, h, behind),
            "mass_balance_error": s["mass_balance_error"],
            "mass_outflow": s["mass_outflow"],
            "steps": s["steps"],
            "wall_seconds": s["wall_seconds"],
        }
        if walls and s["arrest_time"] is not None:
            wf = wall_forces(setup, fr.result.state)
            row["wall_force_nodal_N"] = wf.nodal.sum(axis=0).tolist()
            row["wall_force_traction_N"] = wf.traction.sum(axis=0).tolist()
            row["wall_length_m"] = float(wf.wall_length.sum())
            row["hydrostatic_thrust_N"] = _hydrostatic(setup, h, walls)
            row["driving_N"] = wf.driving.tolist()
            row["basal_N"] = wf.basal.tolist()
            row["rest_solve_max_speed"] = wf.max_speed
        if walls:
            wr = fr.report["walls"]
            row["peak_normal_force_N"] = [w.get("peak_normal_N") for w in wr["per_wall"]]  # None: not reached
            row["peak_normal_time_s"] = [w.get("peak_normal_time_s") for w in wr["per_wall"]]
            row["peak_total_x1_N"] = wr["momentum_check"]["peak_walls_x1_N"]
            row["peak_balance_x1_N"] = wr["momentum_check"]["peak_balance_x1_N"]
        runs.append(fr)
        rows.append(row)
        _print_row(row)
    free = rows[0]["mass_behind_wall"]
    for r in rows:
        r["held_by_barrier_kg"] = r["mass_behind_wall"] - free
    figs = [out / "arrest_thickness.png", out / "front.png", out / "wall_force.png", out / "envelopes.png"]
    plot_panels(
        figs[0],
        [
            (
                fr.setup,
                fr.result.state.h,
                f"{fr.label}: arrest at t = {_fmt(fr.summary['arrest_time'])} s, runout {_fmt(fr.runout)} m",
                None,
                fr.snapshots[0][1],
            )
            for fr in runs
        ],
        "Dome released above a barrier: thickness h at arrest",
        ncol=3,
    )
    plot_fronts(
        figs[1],
        runs,
        "Front (contour h = 1 cm) against time, with and without a barrier",
        marks=[(WALL_X, "wall at x1 = 7 m")],
    )
    _plot_force(figs[2], runs[1:], rows[1:])
    plot_envelopes(figs[3], runs[1].setup, runs[1].recorder.envelopes, runs[1].snapshots[0][1])
    (out / "summary.json").write_text(json.dumps(rows, indent=2))
    lines = []
    for r in rows:
        t = (
            f"**{r['case']}**: runout {_fmt(r['runout'])} m, arrest at {_fmt(r['arrest_time'])} s, final "
            f"P1 factor {r['final_safety_factor']:.3f}, mass behind x1 = {WALL_X:g} m "
            f"{r['mass_behind_wall']:.0f} kg ({r['held_by_barrier_kg']:+.0f} kg against no barrier)"
        )
        if "wall_force_nodal_N" in r:
            t += (
                f"; peak force on the wall during the flow {r['peak_total_x1_N']:.0f} N downslope (momentum "
                f"balance of the layer {r['peak_balance_x1_N']:.0f} N); at rest {r['wall_force_nodal_N'][0]:.0f} N "
                f"(facet tractions {r['wall_force_traction_N'][0]:.0f} N, hydrostatic thrust alone "
                f"{r['hydrostatic_thrust_N']:.0f} N)"
            )
        lines.append(t)
    cmd = "python examples/barriers.py" + (" --quick" if quick else "") + f" --out {out}"
    write_markdown(out / "summary.md", "Example 4: barriers stopping an avalanche", cmd, lines, figs)
    return {"rows": rows, "runs": runs}


def _hydrostatic(setup, h, walls) -> float:
    """sum over wall facets and wet cells beside them of pbar_T |e| (N): the thrust of the
    lithostatic pressure alone (no yield stress)."""
    from onset.mesh import wall_nodes

    geom = setup.geom
    pbar = 0.5 * setup.law.density * setup.law.gravity * np.cos(setup.law.angle_radians) * h**2
    wet = h > setup.settings.dry_threshold
    tot = 0.0
    for w in walls:
        on = wall_nodes(setup.mesh, (w,))
        fac = np.all(on[geom.nodes], axis=1)
        for cells in (geom.c0, geom.c1):
            sel = fac & (cells >= 0)
            c = cells[sel]
            tot += float(np.sum((pbar[c] * wet[c]) * geom.measure[sel]))
    return tot


def _fmt(t):
    return "-" if t is None else f"{t:.2f}"


def _print_row(r) -> None:
    print(
        f"{r['case']:>14}: initial factor {r['initial_safety_factor']:.3f}, runout {_fmt(r['runout'])} m, "
        f"arrest {_fmt(r['arrest_time'])} s, final factor {r['final_safety_factor']:.3f}, "
        f"mass behind x1 = {WALL_X:g} m: {r['mass_behind_wall']:.0f} kg"
    )
    if "wall_force_nodal_N" in r:
        fn, ft = r["wall_force_nodal_N"], r["wall_force_traction_N"]
        print(
            f"{'':>16}force on the wall: ({fn[0]:.0f}, {fn[1]:.0f}) N from the nodal balance, "
            f"({ft[0]:.0f}, {ft[1]:.0f}) N from the facet tractions; hydrostatic thrust "
            f"{r['hydrostatic_thrust_N']:.0f} N over {r['wall_length_m']:.1f} m; peak during the flow "
            f"{r['peak_total_x1_N']:.0f} N"
        )


def _plot_force(path: Path, runs, rows) -> None:
    """Normal force on the wall(s) against time per walled case (sum over the wall pieces), the
    momentum balance of the layer (dotted), the force at rest (dashed) and the peak."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.8, 3.8), layout="constrained")
    for k, (fr, r) in enumerate(zip(runs, rows)):
        col = f"C{k + 1}"
        s = fr.report["walls"]["series"]
        t = np.array(s["t"])
        fn = np.sum(s["normal_N"], axis=0) / 1e3
        # the balance of the arrest step counts the residual velocity the scheme zeroes: not drawn
        bal = np.array(
            [np.nan if row.get("arrest_step") else row["balance_N"][0] for row in fr.rows if "balance_N" in row]
        )
        ax.plot(t, fn, color=col, label=f"{fr.label}: force on the wall")
        ax.plot(t, bal / 1e3, color=col, ls=":", lw=1, label=f"{fr.label}: momentum balance of the layer")
        i = int(np.argmax(fn))
        ax.plot([t[i]], [fn[i]], "v", color=col)
        ax.annotate(
            f"peak {fn[i]:.2f} kN", (t[i], fn[i]), textcoords="offset points", xytext=(5, 3), fontsize=8, color=col
        )
        if "wall_force_nodal_N" in r:
            ax.axhline(r["wall_force_nodal_N"][0] / 1e3, color=col, ls="--", lw=0.8)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("downslope force on the wall (kN)")
    ax.set_title("Force of the flow on the barrier (dashed: at rest after arrest)", fontsize=10)
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv=None) -> int:
    ap = flow_common.example_parser(__doc__, "out/barriers", QUICK_MESH)
    a = ap.parse_args(argv)
    run(a.quick, a.out, a.mesh_size, not a.no_progress)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
