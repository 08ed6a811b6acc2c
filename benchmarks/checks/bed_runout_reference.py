"""The run-out of tests/test_bed_runout.py on the 1D thalweg reference (dynamics.thalweg_reference)
at several cell counts: centre of mass, front and rear at rest (profile x, m), arrest time (s), the
differences to the finest run, and the energy-line comparison (travel, H / mu_f, the energy line
less the centripetal work, the point mass with the centripetal term). With --project, the
project's 1D flow on the same [bed] at 0.4 / 0.2 / 0.1 m, orders 1 and 2 (needs a flow solver that
takes a bed).

    OMP_NUM_THREADS=1 python benchmarks/checks/bed_runout_reference.py [--cells 50,100,200,400,800] [--project]
"""

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from test_bed_runout import MU, PROFILE, G, _travel, project_runout, reference  # noqa: E402

from dynamics.exact import point_mass_runout  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", default="50,100,200,400,800")
    ap.add_argument("--project", action="store_true")
    args = ap.parse_args()
    rows = {}
    for n in [int(c) for c in args.cells.split(",")]:
        t0 = time.time()
        r, s0 = reference(n)
        L, H = _travel(r, s0)
        m = float(s0.m.sum())
        rows[n] = (r.state.centre_of_mass(PROFILE)[0], r.state.x[-1], r.state.x[0], r.state.t, r.steps, L, H, m, r)
        print(f"{n} cells: {time.time() - t0:.1f} s, {r.steps} steps, arrested {r.arrested}", flush=True)
    fine = rows[max(rows)]
    print(
        "| cells | centre (m) | front (m) | rear (m) | arrest (s) | centre - finest | front - finest | rear - finest |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n, (c, f, b, t, *_rest) in rows.items():
        print(
            f"| {n} | {c:.4f} | {f:.4f} | {b:.4f} | {t:.3f} | {c - fine[0]:+.4f} | {f - fine[1]:+.4f} | {b - fine[2]:+.4f} |"
        )
    c, f, b, t, steps, L, H, m, r = fine
    x0 = c - L
    point = point_mass_runout(PROFILE, x0, MU, G) - x0
    print(
        f"finest: travel L_c = {L:.4f} m, drop H_c = {H:.4f} m, energy line H_c/mu_f = {H / MU:.4f} m, "
        f"less W_c/(mu_f g m) = {H / MU - r.centripetal_work / (MU * G * m):.4f} m, point mass with the "
        f"centripetal term {point:.4f} m, friction work without it / (mu_f g m) = "
        f"{(r.friction_work - r.centripetal_work) / (MU * G * m):.4f} m"
    )
    if args.project:
        for order in (1, 2):
            for dx in (0.4, 0.2, 0.1):
                t0 = time.time()
                p = project_runout(dx, order)
                print(
                    f"project order {order}, {dx} m: centre {p['centre']:.4f} ({p['centre'] - c:+.4f}), front "
                    f"{p['front']:.4f} ({p['front'] - f:+.4f}), arrest {p['arrest']}, mass error "
                    f"{p['mass_error']:.2e} kg, {time.time() - t0:.1f} s",
                    flush=True,
                )


if __name__ == "__main__":
    main()
