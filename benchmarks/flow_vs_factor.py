"""A flow to arrest against one P1 safety factor on the same mesh (target: the flow within 20
times the factor's wall time at 10^5 cells).

The Drucker-Prager dome of benchmarks/dynamics.py (12 m x 6 m, its mesh at --mesh-size: about
10^4 cells at 0.12 m, 10^5 at 0.038 m) at velocity tolerance --tolerance: the wall seconds of
``safety_factor(problem, "p1")`` on the flow's mesh, then of ``simulate`` to arrest (or
--t-end), the factor's the faster of two calls, the flow's once, in this process, and their ratio.

    OMP_NUM_THREADS=1 python benchmarks/flow_vs_factor.py [--mesh-size 0.038] [--tolerance 1e-3] [--t-end 20]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [q for q in sys.path if os.path.abspath(q or ".") != HERE]
sys.path.insert(0, os.path.dirname(HERE))

import numpy as np  # noqa: E402

from dynamics.simulate import setup_flow, simulate  # noqa: E402
from onset.methods import safety_factor  # noqa: E402
from onset.model import parse_problem  # noqa: E402


def _dome(mesh_size: float, t_end: float, tolerance: float) -> dict:
    """benchmarks/dynamics.py's dome (loaded by path: the package ``dynamics`` has its name)."""
    spec = importlib.util.spec_from_file_location("bench_dynamics", os.path.join(HERE, "dynamics.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.dome_problem(mesh_size, t_end, tolerance, 20000)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mesh-size", type=float, default=0.038)
    ap.add_argument("--tolerance", type=float, default=1e-3)
    ap.add_argument("--t-end", type=float, default=20.0)
    args = ap.parse_args(argv)
    pb = parse_problem(_dome(args.mesh_size, args.t_end, args.tolerance))
    setup = setup_flow(pb)
    t_factor = []
    for _ in range(2):  # the first call also pays the solver's imports and first compilations
        t0 = time.perf_counter()
        factor = safety_factor(pb, "p1", mesh=setup.mesh)
        t_factor.append(time.perf_counter() - t0)
    t_factor = min(t_factor)
    its = []
    t0 = time.perf_counter()
    run = simulate(pb, setup=setup, final_factor=False, on_step=lambda st, s: its.append(s.iterations))
    t_flow = time.perf_counter() - t0
    s = run.summary
    out = {
        "n_cells": int(setup.ops.n_cells),
        "p1_factor": float(factor.safety_factor),
        "p1_seconds": t_factor,
        "flow_seconds": t_flow,
        "flow_over_p1": t_flow / t_factor,
        "stop_reason": s.get("stop_reason"),
        "arrest_time": s["arrest_time"],
        "t_final": s["t_final"],
        "steps": s["steps"],
        "velocity_iterations_mean": float(np.mean(its)) if its else 0.0,
        "tolerance": args.tolerance,
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
