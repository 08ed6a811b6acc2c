"""The cost of one DVDS split evaluation on a bed against the plane problem on the same mesh.

    OMP_NUM_THREADS=1 python benchmarks/dvds_bed.py [--mesh-size 0.8] [--splits 12] [--family star-2]

A dome (radius 4 m, 1.2 m) on a 12 m x 8 m rectangle. Three problems on one mesh: the 25-degree
plane (with the search's coarse friction grid, and with one row per vertex as in the final
evaluation), and a channel bed over the horizontal that flattens from 35 to 15 degrees. The same
random splits of --family are evaluated on each in turn; printed are the seconds per evaluation
(the best of two passes) and the ratios to the plane in this run.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [q for q in sys.path if os.path.abspath(q or ".") != HERE]

import numpy as np  # noqa: E402

from dvds.evaluator import SplitEvaluator  # noqa: E402
from dvds.geometry import parse_family  # noqa: E402
from onset import Base, Domain, Material, Problem, Slope, Thickness  # noqa: E402
from onset.fem import discretise  # noqa: E402
from onset.model.bed import Bed  # noqa: E402

T35, T15 = math.tan(math.radians(35.0)), math.tan(math.radians(15.0))
CHANNEL = f"{-T35!r} * x + {(T35 - T15) / 24!r} * x**2 + 0.04 * (y - 4)**2"


def _seconds(ev, splits) -> float:
    ev(splits[0])  # warm (the plane's cvxpy compilation)
    best = math.inf
    for _ in range(2):
        t = time.perf_counter()
        for p in splits:
            ev(p)
        best = min(best, (time.perf_counter() - t) / len(splits))
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh-size", type=float, default=0.8)
    ap.add_argument("--splits", type=int, default=12)
    ap.add_argument("--family", default="star-2")
    a = ap.parse_args(argv)
    plane = Problem(
        slope=Slope(25.0, 9.81),
        material=Material("bingham", 1000.0, 1500.0, 0.0, 10.0),
        base=Base(0.6),
        domain=Domain("rectangle", a.mesh_size, length=12.0, width=8.0),
        thickness=Thickness("dome", center=(6.0, 4.0), radius=4.0, height=1.2),
    )
    bed = dataclasses.replace(plane, slope=Slope(0.0, 9.81), bed=Bed(expression=CHANNEL))
    d_plane = discretise(plane)
    d_bed = discretise(bed, d_plane.mesh)
    fam = parse_family(a.family)
    splits = np.random.default_rng(0).random((a.splits, fam.n_params))
    t_grid = _seconds(SplitEvaluator(d_plane, fam, friction_cells=12), splits)
    t_rows = _seconds(SplitEvaluator(d_plane, fam, friction_cells=None), splits)
    t_bed = _seconds(SplitEvaluator(d_bed, fam), splits)
    print(f"{d_plane.mesh.t.shape[1]} cells, {a.splits} {fam.label()} splits, seconds per evaluation:")
    print(f"  plane, coarse friction grid   {t_grid:.4f}")
    print(f"  plane, one row per vertex     {t_rows:.4f}   ({t_rows / t_grid:.2f} x the grid)")
    print(
        f"  channel bed                   {t_bed:.4f}   ({t_bed / t_grid:.2f} x the grid, {t_bed / t_rows:.2f} x per vertex)"
    )


if __name__ == "__main__":
    main()
