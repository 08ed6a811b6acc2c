"""The two velocity solvers against each other in one run: ALG2 (the reference) and the interior
point, on the same problems at the same tolerance, every case in a child process (same
conditions for both): wall seconds and their ratio, steps, iterations per step, and how far apart
the final thicknesses are (relative L1).

    OMP_NUM_THREADS=1 python benchmarks/velocity_solvers.py [--mesh-size 0.12] [--steps 40] [--tolerance 1e-4]

Cases: the Drucker-Prager dome of benchmarks/dynamics.py (10^4 triangles at 0.12 m), its first
``--steps`` steps; the dome example (examples/dome_spreading.toml at 0.5 m, order 2) to t = 4 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import dataclasses as dc, json, sys, time
import numpy as np
from onset.model import load_problem, parse_problem
from dynamics.simulate import simulate
spec = json.loads(sys.argv[1])
pb = load_problem(spec["file"]) if "file" in spec else parse_problem(spec["problem"])
d = pb.dynamics
v = dc.replace(d.velocity, solver=spec["solver"], tolerance=spec["tolerance"], max_iterations=20000, options=())
d = dc.replace(d, velocity=v, **spec.get("dynamics", {}))
if "mesh_size" in spec:
    pb = dc.replace(pb, domain=dc.replace(pb.domain, mesh_size=spec["mesh_size"]))
pb = dc.replace(pb, dynamics=d)
its = []
t0 = time.perf_counter()
r = simulate(pb, final_factor=False, max_steps=spec.get("steps"), on_step=lambda st, s: its.append(s.iterations))
np.save(spec["h_out"], r.state.h)
print(json.dumps({"seconds": time.perf_counter() - t0, "steps": r.summary["steps"], "t": r.state.t,
    "iterations_per_step": float(np.mean(its)), "n_cells": r.summary["n_cells"]}))
"""


def run_child(spec: dict) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(spec)], cwd=ROOT, env=env, capture_output=True, text=True
    )
    if out.returncode != 0:
        return {"error": out.stderr[-1500:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def dome_problem(mesh_size: float) -> dict:
    """The Drucker-Prager dome of benchmarks/dynamics.py (read from that file: its name would
    shadow the dynamics package as a module)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_dynamics", ROOT / "benchmarks" / "dynamics.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.dome_problem(mesh_size)


def main(argv=None) -> int:
    import tempfile

    import numpy as np

    ap = argparse.ArgumentParser()
    ap.add_argument("--mesh-size", type=float, default=0.12)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--tolerance", type=float, default=1e-4)
    args = ap.parse_args(argv)
    cases = {
        f"dome {args.mesh_size} m, first {args.steps} steps": {
            "problem": dome_problem(args.mesh_size),
            "steps": args.steps,
        },
        "dome example 0.5 m, order 2, to 4 s": {
            "file": str(ROOT / "examples" / "dome_spreading.toml"),
            "mesh_size": 0.5,
            "dynamics": {"t_end": 4.0},
        },
    }
    report = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, spec in cases.items():
            rows = {}
            for solver in ("alg2", "interior-point"):
                h_out = str(Path(tmp) / f"{solver}.npy")
                rows[solver] = run_child({**spec, "solver": solver, "tolerance": args.tolerance, "h_out": h_out})
            if all("error" not in r for r in rows.values()):
                ha, hb = np.load(Path(tmp) / "alg2.npy"), np.load(Path(tmp) / "interior-point.npy")
                rows["seconds ratio interior-point / alg2"] = (
                    rows["interior-point"]["seconds"] / rows["alg2"]["seconds"]
                )
                rows["final h, relative L1 difference"] = float(np.abs(ha - hb).sum() / np.abs(ha).sum())
            report[name] = rows
            print(name, json.dumps(rows, indent=1), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
