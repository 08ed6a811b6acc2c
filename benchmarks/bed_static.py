"""The certified static lower bound on a bed: its cost against the plane on the same mesh, the
bracket's gap under refinement, and a plane given as a bed against the plane.

    OMP_NUM_THREADS=1 python benchmarks/bed_static.py [--sizes 1.2,0.6,0.3] [--repeat 2]

Case: a dome (radius 3.5 m, 1 m, Bingham kappa0 = 1 kPa, mu_f = 0.45) on a 12 m x 8 m rectangle over a
bed that flattens from 30 deg into a shallow channel, b = -tan30 x + tan30 x^2 / 24 + 0.03 (y - 4)^2
(reference plane horizontal); the plane is the 30 deg slope with the same mesh and thickness. Times are
ratios measured in the same run (the machine is shared): the best of ``--repeat`` solves.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import math
import time

from onset import Base, Domain, Material, Problem, Slope, Thickness
from onset.bounds.kinematic import OPERATORS, solve_kinematic
from onset.bounds.static import solve_static
from onset.fem import discretise
from onset.model.bed import Bed

TAN30 = math.tan(math.radians(30.0))
CURVED = f"-{TAN30!r} * x + {TAN30 / 24!r} * x * x + 0.03 * (y - 4) ** 2"


def problem(mesh_size: float, bed: bool) -> Problem:
    p = Problem(
        slope=Slope(0.0 if bed else 30.0),
        material=Material("bingham", 1000.0, 1000.0, 0.0, 10.0),
        base=Base(0.45),
        domain=Domain("rectangle", mesh_size, length=12.0, width=8.0),
        thickness=Thickness("dome", center=(5.0, 4.0), radius=3.5, height=1.0),
    )
    return dc.replace(p, bed=Bed(expression=CURVED)) if bed else p


def best_time(fn, repeat: int):
    out, best = None, math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1.2,0.6,0.3")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    print("| cells | field | plane s | bed s | ratio | bed lower | p1 upper | gap |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    for hs in (float(s) for s in args.sizes.split(",")):
        bed = discretise(problem(hs, True))
        plane = discretise(problem(hs, False), bed.mesh)
        up = solve_kinematic(OPERATORS["p1"](bed.mesh, bed.layer, bed.walls)).factor
        for degree, weight in ((1, "none"), (2, "pressure")):
            _, tp = best_time(
                lambda: solve_static(plane.mesh, plane.thickness, plane.law, degree=degree, weight=weight), args.repeat
            )
            st, tb = best_time(
                lambda: solve_static(bed.mesh, bed.thickness, bed.law, degree=degree, weight=weight, bed=bed.layer.bed),
                args.repeat,
            )
            gap = (up - st.factor) / up
            print(
                f"| {bed.mesh.t.shape[1]} | {degree}, {weight} | {tp:.2f} | {tb:.2f} | {tb / tp:.2f} | "
                f"{st.factor:.5f} | {up:.5f} | {100 * gap:.2f} % |",
                flush=True,
            )


if __name__ == "__main__":
    main()
