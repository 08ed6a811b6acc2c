"""The cost of a bed: onset p1 on a smooth terrain-like bed against the plane problem on the same mesh.

    OMP_NUM_THREADS=1 python benchmarks/bed.py [--cells 6000] [--repeat 2] [--method p1]

One mesh of a 40 m x 20 m rectangle (about --cells cells), a dome of 1.5 m. The plane problem is
the [slope] of 30 deg; the bed problem has a horizontal reference plane and a bed that falls at
35 deg at the top, flattens to 15 deg at the bottom, with a channel across and gentle waves
(about what a DEM of a release slope gives once smoothed by its P1 interpolation). Both are solved
in turn, --repeat times each, on the same mesh; printed are the CPU seconds of the best run of each
(the discretisation and the layer integrals, the operators, the conic solve), both factors and the
ratio bed / plane of the totals (the target is at most 1.3).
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

from onset import Base, Domain, Material, Problem, Slope, Thickness  # noqa: E402
from onset.bounds.kinematic import OPERATORS, solve_kinematic  # noqa: E402
from onset.fem import discretise  # noqa: E402
from onset.mesh import build_mesh  # noqa: E402
from onset.model.bed import Bed  # noqa: E402

T35, T15 = math.tan(math.radians(35.0)), math.tan(math.radians(15.0))
BED = f"{-T35!r} * x + {(T35 - T15) / 80!r} * x**2 + 0.01 * (y - 10)**2 + 0.3 * sin(x / 3.0) * cos(y / 4.0)"


def problems(n_cells: int):
    """(plane problem, bed problem, mesh) with about n_cells cells."""
    size = math.sqrt(2 * 40.0 * 20.0 / n_cells)
    plane = Problem(
        slope=Slope(30.0, 9.81),
        material=Material("drucker-prager", 1800.0, 800.0, 0.2, 10.0),
        base=Base(0.45),
        domain=Domain("rectangle", size, length=40.0, width=20.0),
        thickness=Thickness("dome", center=(20.0, 10.0), radius=8.0, height=1.5),
    )
    bed = dataclasses.replace(plane, slope=Slope(0.0, 9.81), bed=Bed(expression=BED))
    return plane, bed, build_mesh(plane.domain, ())


def run(problem, mesh, method: str) -> tuple[float, float, float, float]:
    """(factor, CPU s of the discretisation, of the operators, of the solve)."""
    t0 = time.process_time()
    disc = discretise(problem, mesh)
    t1 = time.process_time()
    ops = OPERATORS[method](disc.mesh, disc.layer, disc.walls)
    t2 = time.process_time()
    res = solve_kinematic(ops)
    return res.factor, t1 - t0, t2 - t1, time.process_time() - t2


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=int, default=6000)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--method", default="p1", choices=sorted(OPERATORS))
    a = ap.parse_args(argv)
    plane, bed, mesh = problems(a.cells)
    best = {}
    for _ in range(a.repeat):
        for name, p in (("plane", plane), ("bed", bed)):
            r = run(p, mesh, a.method)
            if name not in best or sum(r[1:]) < sum(best[name][1:]):
                best[name] = r
    print(f"{a.method} on {mesh.t.shape[1]} cells, best of {a.repeat} (CPU s)")
    for name, (f, d, o, s) in best.items():
        print(
            f"  {name:5s} factor {f:.6f}  discretise {d:.2f}  operators {o:.2f}  solve {s:.2f}  total {d + o + s:.2f}"
        )
    ratio = sum(best["bed"][1:]) / sum(best["plane"][1:])
    print(f"  ratio bed / plane (total): {ratio:.2f}")


if __name__ == "__main__":
    main()
