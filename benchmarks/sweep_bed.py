"""Benchmark of a sweep on a bed: one compiled program reused (the bed's basis) against a program
compiled for every point, serial, in one run.

    python benchmarks/sweep_bed.py [--cells 4000] [--points 16] [--chunks 4] [--method p1]

A grid of ``--points`` points (yield stress x basal friction) over a 1 m Bingham dome on a bed
that flattens from 31 to 22 degrees with a trough across it (b = -0.6 x + 0.02 x^2 + 0.05 (y - 2.5)^2
over a horizontal 10 m x 5 m rectangle, about ``--cells`` triangles). The two ways alternate chunk
by chunk (the machine's load drifts); printed: points per second of each, their ratio, the
programs compiled, and the largest relative difference of the factors.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(Path(__file__).resolve().parent))  # sweep.py's Way, by file

import numpy as np
from sweep import Way

from onset import Base, Domain, Material, Problem, Slope, Thickness
from onset.model.bed import Bed
from onset.sweeps import Sweep

BED = "-0.6 * x + 0.02 * x**2 + 0.05 * (y - 2.5)**2"


def bed_sweep(n_cells: int, n_points: int, method: str) -> Sweep:
    h = math.sqrt(2 * 10.0 * 5.0 / n_cells)
    problem = Problem(
        slope=Slope(0.0),
        material=Material("bingham", 1800.0, 800.0, 0.0, 10.0),
        base=Base(0.4),
        domain=Domain("rectangle", h, length=10.0, width=5.0),
        thickness=Thickness("dome", center=(5.0, 2.5), radius=3.0, height=1.0),
        bed=Bed(expression=BED),
    )
    na = max(1, int(round(math.sqrt(n_points))))
    grid = (
        ("material.yield_stress", tuple(np.linspace(400.0, 2000.0, na))),
        ("base.friction", tuple(np.linspace(0.3, 0.6, max(1, n_points // na)))),
    )
    return Sweep(problem=problem, method=method, grid=grid)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=4000)
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--chunks", type=int, default=4)
    ap.add_argument("--method", default="p1", choices=("p1", "p1-discontinuous"))
    args = ap.parse_args(argv)
    from onset.sweeps.runner import serial_rows, tasks_for

    sweep = bed_sweep(args.cells, args.points, args.method)
    rebuild, param = Way("rebuild"), Way("param")
    for c in np.array_split(np.arange(len(sweep.points)), args.chunks):
        pts = [sweep.points[i] for i in c]
        rebuild.run(serial_rows(tasks_for(sweep, pts, parametric=False)))
        param.run(serial_rows(tasks_for(sweep, pts)))
    print(f"{len(sweep.points)} points, method {args.method}, {rebuild.rows[0]['n_cells']} cells on the bed:")
    print(" ", rebuild.line(), "\n ", param.line())
    ref = {r["point_id"]: r["factor"] for r in rebuild.rows}
    print(f"  max relative difference: {max(abs(r['factor'] / ref[r['point_id']] - 1) for r in param.rows):.2e}")
    print(f"  param / rebuild (points per second): {param.rate / rebuild.rate:.2f}")


if __name__ == "__main__":
    main()
