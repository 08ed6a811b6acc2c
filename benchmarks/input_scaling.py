"""Time of large-but-legal inputs against their size: walls, inflow series, polygon vertices.

    PYTHONPATH=. python benchmarks/input_scaling.py [--walls 250 500 1000] [--breakpoints 2000 8000]
        [--vertices 50000 100000]

Each line is one size; the figure to read is how the time grows from one size to the next (linear:
it doubles with the size). Walls: N segments 0.5 m long across a 100 m square (mesh_size 5 m for
the mesh, 2 m for the wall search): build_mesh, then wall_nodes + wall_facets on the mesh. Inflow:
a discharge series of N breakpoints on examples/inflow_channel.toml, 20 steps of wave speed, step
volume and pending test. Polygon: a circle of N vertices, the Domain check and the cell estimate.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT))


def walls(n: int) -> None:
    import tomllib

    from onset.mesh import build_mesh, wall_facets, wall_nodes
    from onset.model import parse_problem

    base = tomllib.loads((ROOT / "examples" / "uniform_sheet.toml").read_text())
    base["walls"] = [{"segment": [[10.0, 1 + 98 * i / n], [10.5, 1 + 98 * i / n]]} for i in range(n)]
    for size, what in ((5.0, "build_mesh"), (2.0, "wall_nodes + wall_facets")):
        base["domain"] = {"shape": "rectangle", "length": 100.0, "width": 100.0, "mesh_size": size, "max_cells": 10**9}
        p = parse_problem(base, source=str(ROOT))
        t = time.perf_counter()
        mesh = build_mesh(p.domain, p.walls)
        if what != "build_mesh":
            t = time.perf_counter()
            wall_nodes(mesh, p.walls), wall_facets(mesh, p.walls)
        print(f"walls {n:7d}: {what:26s} {time.perf_counter() - t:8.3f} s ({mesh.t.shape[1]} cells)")


def inflow(n: int) -> None:
    from dynamics.fv import inflow_pending, inflow_volumes, inflow_wave_speed
    from dynamics.simulate import setup_flow
    from onset.model import load_problem

    text = (ROOT / "examples" / "inflow_channel.toml").read_text()
    text = re.sub(r"discharge = \[.*\]", "discharge = [" + ", ".join("0.25" for _ in range(n)) + "]", text)
    text = re.sub(r"times = \[.*\]", "times = [" + ", ".join(f"{5.0 * i / n:.9g}" for i in range(n)) + "]", text)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.toml"
        path.write_text(text)
        p = load_problem(path)
    s = setup_flow(p)
    t = time.perf_counter()
    for k in range(20):
        inflow_wave_speed(s.geom, p.inflow, 0.1 * k, 9.0, s.ops.n_cells)
        inflow_volumes(s.geom, p.inflow, 0.1 * k, 0.1 * k + 0.01)
        inflow_pending(s.geom, p.inflow, 0.1 * k)
    print(f"breakpoints {n:7d}: 20 inflow steps {time.perf_counter() - t:8.3f} s")


def polygon(n: int) -> None:
    import numpy as np

    from onset.mesh.generate import estimate_cells
    from onset.model import Domain

    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = tuple((float(50 * np.cos(x)), float(50 * np.sin(x))) for x in a)
    t = time.perf_counter()
    est = estimate_cells(Domain(shape="polygon", vertices=ring, mesh_size=20.0))
    print(f"vertices {n:7d}: Domain + estimate {time.perf_counter() - t:8.3f} s (estimate {est:.3g} cells)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--walls", type=int, nargs="*", default=[250, 500, 1000])
    ap.add_argument("--breakpoints", type=int, nargs="*", default=[2000, 8000])
    ap.add_argument("--vertices", type=int, nargs="*", default=[50000, 100000])
    args = ap.parse_args()
    for n in args.walls:
        walls(n)
    for n in args.breakpoints:
        inflow(n)
    for n in args.vertices:
        polygon(n)


if __name__ == "__main__":
    main()
