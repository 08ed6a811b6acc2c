"""Speed of the flow solver against a baseline checkout (targets as ratios in one run):

- the 10^4-triangle Drucker-Prager dome (mesh 0.12 m) run to arrest, with
  this tree and with the baseline tree (default: main, unpacked with ``git archive`` into a
  temporary folder): wall seconds, steps, median ALG2 iterations per step, arrest time;
- the median ALG2 iterations per step of the dome example (examples/dome_spreading.toml) and of
  a flow without yield stress (the 40-degree cap of benchmarks/checks/alg2_tolerance_cap.py);
- the v-step factorisation: QDLDL (used) against SuperLU's symmetric mode on the same matrix.

Every case runs in a child process (same conditions for both trees); it reports wall and CPU
seconds (on a loaded machine the CPU seconds are the steadier ratio).

    OMP_NUM_THREADS=1 python benchmarks/dynamics.py [--mesh-size 0.12] [--baseline-ref main] [--skip-baseline]
    OMP_NUM_THREADS=1 python benchmarks/dynamics.py --acceleration    # ALG2's acceleration on / off
    OMP_NUM_THREADS=1 python benchmarks/dynamics.py --window 0.2 --baseline-ref c8981b8   # to t = 0.2 s,
        # both trees at tolerances 1e-4 and 1e-3 (alternating, twice), the thickness against a 1e-6 run
    OMP_NUM_THREADS=1 python benchmarks/dynamics.py --window 20 --reference none --tree main=<folder>
        # to arrest (t_end 20 s), with a further tree, without the 1e-6 reference
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import numpy as np
from onset.model import parse_problem, load_problem
from dynamics.simulate import simulate
spec = json.loads(sys.argv[1])
import dataclasses as dc
pb = load_problem(spec["file"]) if "file" in spec else parse_problem(spec["problem"])
d = pb.dynamics
if hasattr(d, "velocity"):  # the solver's settings as data ([dynamics.velocity])
    v = d.velocity
    if "accelerate" in spec:
        v = dc.replace(v, options=tuple(sorted({**dict(v.options), "accelerate": spec["accelerate"]}.items())))
    v = dc.replace(v, tolerance=spec.get("tolerance", v.tolerance))
    pb = dc.replace(pb, dynamics=dc.replace(d, velocity=v))
else:  # a tree from before it: ALG2's settings and its module switch
    import dynamics.alg2
    dynamics.alg2.ACCELERATE = spec.get("accelerate", True)
    if "tolerance" in spec:
        pb = dc.replace(pb, dynamics=dc.replace(d, alg2=dc.replace(d.alg2, tolerance=spec["tolerance"])))
its = []
t0, c0 = time.perf_counter(), time.process_time()
r = simulate(pb, final_factor=False, on_step=lambda st, s: its.append(s.iterations))
print(json.dumps({"seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0, "steps": r.summary["steps"],
    "median_velocity_iterations": float(np.median(its)), "mean_velocity_iterations": float(np.mean(its)),
    "arrest_time": r.summary["arrest_time"], "runout": r.summary["runout"],
    "n_cells": r.summary["n_cells"], "stop_reason": r.summary.get("stop_reason")}))
if "save" in spec:  # the final thickness, for the accuracy against a reference run
    np.save(spec["save"], r.state.h)
"""


def dome_problem(mesh_size: float, t_end: float = 20.0, tolerance: float = 1e-4, max_iterations: int = 5000) -> dict:
    return {
        "slope": {"angle": 20.0},
        "material": {
            "law": "drucker-prager",
            "density": 1800.0,
            "yield_stress": 150.0,
            "friction_coefficient": 0.2,
            "viscosity": 20.0,
        },
        "base": {"friction": 0.45},
        "domain": {"shape": "rectangle", "length": 12.0, "width": 6.0, "mesh_size": mesh_size},
        "thickness": {"kind": "dome", "center": [3.0, 3.0], "radius": 2.0, "height": 1.0},
        "dynamics": {
            "t_end": t_end,
            "cfl": 0.5,
            "output_interval": 0.5,
            "dry_threshold": 1e-3,
            "alg2": {"tolerance": tolerance, "max_iterations": max_iterations},
        },
    }


def cap_problem(mesh_size: float) -> dict:
    return {
        "slope": {"angle": 40.0},
        "material": {"law": "bingham", "density": 1500.0, "yield_stress": 0.0, "viscosity": 1.0},
        "base": {"friction": 0.5},
        "domain": {"shape": "rectangle", "length": 14.0, "width": 5.0, "mesh_size": mesh_size},
        "thickness": {"kind": "dome", "center": [2.0, 2.5], "radius": 1.2, "height": 0.6},
        "dynamics": {
            "t_end": 2.5,
            "cfl": 0.45,
            "output_interval": 0.5,
            "dry_threshold": 1e-4,
            "stop_at_arrest": False,
            "alg2": {"tolerance": 1e-4, "max_iterations": 20000},
        },
    }


def run_child(tree: Path, spec: dict) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(spec)], cwd=tree, env=env, capture_output=True, text=True, check=False
    )
    if out.returncode != 0:
        return {"error": out.stderr[-2000:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def baseline_tree(ref: str) -> Path:
    """The tree of git ref ``ref`` unpacked into a temporary folder (a folder given as ref: itself)."""
    if Path(ref).is_dir():
        return Path(ref)
    folder = Path(tempfile.mkdtemp(prefix="onset-baseline-"))
    archive = subprocess.run(["git", "archive", ref], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def compare_factorisations(mesh_size: float, reps: int = 20) -> dict:
    """QDLDL (used) against SuperLU (symmetric mode, MMD on A^T + A) on the full-layer v-step."""
    import numpy as np
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    import dynamics.alg2 as alg2
    from dynamics.simulate import setup_flow, step_on
    from onset.model import parse_problem

    pb = parse_problem(dome_problem(mesh_size))
    setup = setup_flow(pb)
    system, _ = alg2.Alg2Solver().system(step_on(setup, np.full(setup.ops.n_cells, 0.5), 0.01), None)
    H = system.full_matrix()
    rhs = np.random.default_rng(0).standard_normal(H.shape[0])
    options = {
        "qdldl (used)": lambda A: alg2.factorise(sp.triu(A, format="csc")),
        "superlu symmetric MMD_AT_PLUS_A": lambda A: spla.splu(
            A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
        ),
    }
    out = {"n_dofs": int(H.shape[0]), "nnz": int(H.nnz)}
    for name, fn in options.items():
        t0 = time.perf_counter()
        for _ in range(5):
            lu = fn(H)
        tf = (time.perf_counter() - t0) / 5
        t0 = time.perf_counter()
        for _ in range(reps):
            x = lu.solve(rhs)
        out[name] = {
            "factor_seconds": tf,
            "solve_seconds": (time.perf_counter() - t0) / reps,
            "residual": float(np.linalg.norm(H @ x - rhs) / np.linalg.norm(rhs)),
        }
    return out


def acceleration_table(mesh_size: float) -> dict:
    """The 10^4 dome and the dome example at tolerances 1e-3 and 1e-4, ALG2 accelerated or not."""
    example = str(ROOT / "examples" / "dome_spreading.toml")
    out = {}
    for tol in (1e-3, 1e-4):
        for on in (False, True):
            key = f"tol {tol:g}, acceleration {'on' if on else 'off'}"
            out[f"dome_10k, {key}"] = run_child(
                ROOT, {"problem": dome_problem(mesh_size, tolerance=tol), "accelerate": on}
            )
            out[f"dome_example, {key}"] = run_child(ROOT, {"file": example, "tolerance": tol, "accelerate": on})
    return out


def window_table(mesh_size: float, t_end: float, trees: dict, tolerances, reference: Path | None, repeats: int) -> dict:
    """The dome to ``t_end`` with every tree at every tolerance (the trees alternating, ``repeats``
    times); the final thickness against the reference run (this tree at 1e-6, or a saved one, read
    when the runs are done): relative L1."""
    import numpy as np

    folder = Path(tempfile.mkdtemp(prefix="onset-window-"))
    out = {"folder": str(folder)}
    if reference == Path("none"):  # no accuracy column (e.g. runs to arrest)
        reference = folder / "no-reference.npy"
    elif reference is None:
        reference = folder / "reference.npy"
        spec = {"problem": dome_problem(mesh_size, t_end, 1e-6, 100000), "save": str(reference)}
        out["reference_1e-6"] = run_child(ROOT, spec)
    saved = {}
    for _ in range(repeats):
        for tol in tolerances:
            for name, tree in trees.items():
                key, save = f"{name} tol {tol:g}", folder / f"{name}_{tol:g}.npy"
                out.setdefault(key, []).append(
                    run_child(tree, {"problem": dome_problem(mesh_size, t_end, tol), "save": str(save)})
                )
                saved[key] = save
    if reference.exists():
        ref = np.load(reference)
        for key, save in saved.items():
            if save.exists():
                out[f"{key}: final h, relative L1 to the 1e-6 run"] = float(
                    np.abs(np.load(save) - ref).sum() / np.abs(ref).sum()
                )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mesh-size", type=float, default=0.12)
    ap.add_argument("--baseline-ref", default="main")
    ap.add_argument("--skip-baseline", action="store_true")
    ap.add_argument("--acceleration", action="store_true", help="only: this tree with ALG2's acceleration on and off")
    ap.add_argument("--window", type=float, help="only: the dome to this time, this tree and the baseline's")
    ap.add_argument("--tolerances", default="1e-4,1e-3")
    ap.add_argument(
        "--reference",
        type=Path,
        help="saved final thickness of the 1e-6 run (.npy) for --window ('none': no reference)",
    )
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--tree", action="append", default=[], help="name=folder: a further tree for --window")
    args = ap.parse_args(argv)
    if args.window:
        trees = {"this": ROOT, "baseline": baseline_tree(args.baseline_ref)}
        trees.update(dict(t.split("=", 1) for t in args.tree))
        tols = [float(t) for t in args.tolerances.split(",")]
        table = window_table(
            args.mesh_size, args.window, {k: Path(v) for k, v in trees.items()}, tols, args.reference, args.repeats
        )
        print(json.dumps(table, indent=2))
        return 0
    if args.acceleration:
        print(json.dumps(acceleration_table(args.mesh_size), indent=2))
        return 0
    report = {}
    dome = {"problem": dome_problem(args.mesh_size)}
    report["dome_10k_this_tree"] = run_child(ROOT, dome)
    # the same dome at tolerance 1e-3: the stopping test of this tree bounds the velocity error by
    # tolerance * g dt per step; at 1e-3 the 40-degree cap is within 0.13 % of the converged run
    # (benchmarks/checks/alg2_tolerance_cap.py), where the baseline's 1e-5 bred a +131 % bump
    report["dome_10k_this_tree_tol1e-3"] = run_child(ROOT, {"problem": dome_problem(args.mesh_size, tolerance=1e-3)})
    if not args.skip_baseline:
        base = baseline_tree(args.baseline_ref)
        report["dome_10k_baseline"] = run_child(base, dome)
        old = report["dome_10k_baseline"]
        for key in ("dome_10k_this_tree", "dome_10k_this_tree_tol1e-3"):
            new = report[key]
            if "seconds" in new and "seconds" in old:
                report[f"speed_ratio_baseline_over_{key}"] = old["seconds"] / new["seconds"]
    example = str(ROOT / "examples" / "dome_spreading.toml")
    report["dome_example"] = run_child(ROOT, {"file": example})
    report["dome_example_tol1e-3"] = run_child(ROOT, {"file": example, "tolerance": 1e-3})
    report["no_yield_stress_cap_0.3m"] = run_child(ROOT, {"problem": cap_problem(0.3)})
    report["factorisation"] = compare_factorisations(args.mesh_size)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != str(Path(__file__).parent)]
    raise SystemExit(main())
