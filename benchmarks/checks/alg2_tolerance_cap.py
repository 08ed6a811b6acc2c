"""ALG2 stopping test against the spreading-cap instability of issue 13: a cap (no yield stress)
sliding on a 40-degree plane with Coulomb friction mu_f = 0.5, 0.15 m mesh, to t = 2.5 s, for
several ALG2 tolerances; max thickness and the largest cross-slope speed at the end, relative to
the run at the tightest tolerance.

    OMP_NUM_THREADS=1 python benchmarks/checks/alg2_tolerance_cap.py [--mesh-size 0.15] [--tolerances 1e-3 1e-4 1e-5 1e-7]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from dynamics.simulate import simulate
from onset.model import parse_problem


def cap_problem(mesh_size: float, tolerance: float, t_end: float = 2.5, order: int = 1):
    return parse_problem(
        {
            "slope": {"angle": 40.0},
            "material": {"law": "bingham", "density": 1500.0, "yield_stress": 0.0, "viscosity": 1.0},
            "base": {"friction": 0.5},
            "domain": {"shape": "rectangle", "length": 14.0, "width": 5.0, "mesh_size": mesh_size},
            "thickness": {"kind": "dome", "center": [2.0, 2.5], "radius": 1.2, "height": 0.6},
            "dynamics": {
                "t_end": t_end,
                "cfl": 0.45,
                "output_interval": 0.5,
                "dry_threshold": 1e-4,
                "order": order,
                "stop_at_arrest": False,
                "alg2": {"tolerance": tolerance, "max_iterations": 20000},
            },
        }
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mesh-size", type=float, default=0.15)
    ap.add_argument("--t-end", type=float, default=2.5)
    ap.add_argument("--tolerances", type=float, nargs="+", default=[1e-3, 1e-4, 1e-5, 1e-7])
    args = ap.parse_args(argv)
    runs = {}
    for tol in sorted(args.tolerances, reverse=True):
        its = []
        t0 = time.perf_counter()
        r = simulate(
            cap_problem(args.mesh_size, tol, args.t_end),
            final_factor=False,
            on_step=lambda st, s: its.append(s.iterations),
        )
        runs[tol] = (r, its, time.perf_counter() - t0)
    ref = runs[min(runs)][0].state
    out = []
    for tol, (r, its, sec) in runs.items():
        st = r.state
        out.append(
            {
                "tolerance": tol,
                "cells": r.setup.ops.n_cells,
                "steps": r.summary["steps"],
                "median_velocity_iterations": float(np.median(its)),
                "max_h": float(st.h.max()),
                "max_h_over_reference": float(st.h.max() / ref.h.max()),
                "max_abs_h_difference_over_reference_max": float(np.abs(st.h - ref.h).max() / ref.h.max()),
                "max_cross_slope_speed": float(np.abs(st.u[:, 1]).max()),
                "seconds": sec,
            }
        )
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
