"""The volume over a wall's crest against the mesh (docs/flow_outputs.md, "Walls with a height").

A 1 m Bingham sheet (200 Pa, mu_f 0.1, 20 degrees) released on 1 < x1 < 5 m of a 12 m slope, closed
upslope, strikes a wall of height H at x1 = 6 m (the case of tests/test_overtopping.py). For each
mesh size: the volume over the crest reported by the run (summed from the fluxes across the wall),
the volume downstream of the wall at the end plus the outflow (from the final cells: the same to
round-off), the time of the first overtopping and the run's wall time.

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/overtopping_convergence.py --sizes 0.2 0.1 0.05
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent  # holds a dynamics.py of its own: not the package
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(HERE.parent / "tests"))

from test_overtopping import _downstream_volume, _run, _strip  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.2, 0.1, 0.05, 0.025], help="mesh sizes (m)")
    ap.add_argument("--height", type=float, default=0.3, help="the wall's height H (m)")
    ap.add_argument("--t-end", type=float, default=2.0, help="the run's end (s)")
    ap.add_argument("--order", type=int, default=1, choices=(1, 2))
    a = ap.parse_args(argv)
    print("mesh (m) | over the crest (m2) | downstream + outflow (m2) | first overtopping (s) | run (s)")
    for size in a.sizes:
        t0 = time.perf_counter()
        fr, o = _run(_strip(a.height, mesh_size=size, t_end=a.t_end, order=a.order))
        down = _downstream_volume(fr.setup, fr.result.state.h)[0] + fr.summary["mass_outflow"] / 1000.0
        first = o.get("first_time_s")
        when = "-" if first is None else f"{first:.4g}"
        print(f"{size:g} | {o['volume_m3']:.6g} | {down:.6g} | {when} | {time.perf_counter() - t0:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
