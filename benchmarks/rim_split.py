"""The adaptive bracket with and without the rim-cell split, in one run, on the walls benchmark's survey.

    OMP_NUM_THREADS=1 python benchmarks/rim_split.py [--cases plain,toe] [--mesh-size 2.0]
        [--target-gap 0.05] [--max-cells 6000] [--rules split,norim] [--capped]

The survey and problem files are those of benchmarks/walls.py (a rough 1 m raster of a mud lobe,
Bingham kappa0 = 2 kPa). ``split``: the bracket as it is (onset.bounds.rim_cells: the wet cells whose
zero static field caps the lower bound below the upper are refined); ``norim``: the same without that
rule. ``--capped``: the same sites with [base] strength_cap = true. Prints every level (cells, lower, upper, gap, static element degree) and each run's best
bracket and seconds (ratios of seconds between rows are the figures to read on a shared machine).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [q for q in sys.path if os.path.abspath(q or ".") != HERE]
sys.path.append(HERE)

import numpy as np  # noqa: E402
import walls  # noqa: E402


def run(problem, rule: str, target: float, max_cells: int):
    import onset.bounds.bracket as bracket
    from onset import safety_factor

    limiting = bracket.limiting_rim_cells
    if rule == "norim":
        bracket.limiting_rim_cells = lambda *a: np.zeros(0, dtype=int)
    try:
        t0 = time.perf_counter()
        r = safety_factor(problem, "bracket", refine="adaptive", target_gap=target, max_cells=max_cells)
        return r, time.perf_counter() - t0
    finally:
        bracket.limiting_rim_cells = limiting


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="plain,toe")
    ap.add_argument("--mesh-size", type=float, default=2.0)
    ap.add_argument("--target-gap", type=float, default=0.05)
    ap.add_argument("--max-cells", type=int, default=6000)
    ap.add_argument("--rules", default="split,norim")
    ap.add_argument("--capped", action="store_true", help="[base] strength_cap = true")
    a = ap.parse_args(argv)
    from onset import load_problem

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        walls.write_survey(folder / "lobe.asc")
        for case in a.cases.split(","):
            problem = load_problem(walls.write_problem(folder, case, a.mesh_size))
            if a.capped:
                problem = dataclasses.replace(problem, base=dataclasses.replace(problem.base, strength_cap=True))
            for rule in a.rules.split(","):
                r, secs = run(problem, rule, a.target_gap, a.max_cells)
                for s in r.details["history"]:
                    print(
                        f"  {case} {rule}: {s['n_cells']} cells, lower {s['lower']:.5f}, upper {s['upper']:.5f}, "
                        f"gap {100 * s['gap']:.2f} %, degree {s['static_degree']}",
                        flush=True,
                    )
                gap = (r.upper - r.lower) / r.upper
                print(f"{case} {rule}: {r.lower:.5f} <= lambda <= {r.upper:.5f} ({100 * gap:.2f} %), {secs:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
