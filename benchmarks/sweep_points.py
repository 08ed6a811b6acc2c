"""Time to build a sweep's point list (ids included), against the full conversion of every point's
problem, in one run: ``python benchmarks/sweep_points.py [N]`` (N x 100 grid points, default 50)."""

import sys
import time
from pathlib import Path

# the checkout's own packages first, whatever is installed
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from onset.sweeps import points as P  # noqa: E402
from onset.sweeps.spec import parse_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
n = int(sys.argv[1]) if len(sys.argv) > 1 else 50
data = {
    "problem": str(ROOT / "examples" / "uniform_sheet.toml"),
    "method": "sheet",
    "grid": {
        "material.yield_stress": {"start": 1000.0, "stop": 4000.0, "num": 100},
        "base.friction": {"start": 0.3, "stop": 0.6, "num": n},
    },
}
parse_sweep(data, ROOT)  # imports warmed
t = time.perf_counter()
sw = parse_sweep(data, ROOT)
pts = sw.points
fast = time.perf_counter() - t
t = time.perf_counter()
for p in pts:
    P.point_id(sw.point_problem(p), sw.method, sw.options)
full = time.perf_counter() - t
print(
    f"{len(pts)} points: point list {fast:.2f} s ({1e3 * fast / len(pts):.3f} ms a point); "
    f"every point converted whole {full:.2f} s; ratio {full / fast:.2f}"
)
