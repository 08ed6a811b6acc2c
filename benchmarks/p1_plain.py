"""The P1 upper bound against a plain cvxpy + Clarabel formulation of the same discrete problem.

    OMP_NUM_THREADS=1 python benchmarks/p1_plain.py [--cells 6000] [--large] [--structured] [--repeat 1]

On one mesh of the uniform layer (examples/uniform_layer.toml, 10 m x 5 m, its own unstructured mesh
refined to about --cells cells, or a structured one; --large: 50 850 cells) both programs are built and solved in the same run, in turn:

  ours   onset.bounds.kinematic.KinematicProgram: cones scaled by their weights and the total
         load, unknowns scaled by dof_scaling (x = D y);
  plain  min sum_T 2 K_T ||S_T x|| + sum_i F_i ||x_i||  s.t.  l . x = 1, written as a user
         would (cp.norm over the stacked maps), the same operators (onset.bounds.kinematic.p1_operators).

Prints for each (CPU seconds): total, cvxpy compile, Clarabel, iterations, factor, and the ratio ours / plain of the
total (compile + solve), with the conic sizes (rows, nnz of A) that the solver factorises.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [q for q in sys.path if os.path.abspath(q or ".") != HERE]

import cvxpy as cp  # noqa: E402
import numpy as np  # noqa: E402

from onset import load_problem  # noqa: E402
from onset.bounds.kinematic import KinematicProgram, dissipation_parts, p1_operators  # noqa: E402
from onset.conic import CLARABEL_DEFAULTS  # noqa: E402
from onset.fem import discretise  # noqa: E402
from onset.mesh import structured_rectangle  # noqa: E402

LARGE = 50850


def layer(n_cells: int, structured: bool = False):
    """The uniform layer on a mesh of about n_cells cells (the problem's own unstructured mesh with
    its mesh_size scaled, or structured: 2 nx ny cells, nx = 2 ny), and the CPU seconds of its
    layer integrals."""
    p = load_problem(os.path.join(HERE, "..", "examples", "uniform_layer.toml"))
    mesh = None
    if structured:
        ny = max(1, int(round(np.sqrt(n_cells / 4))))
        mesh = structured_rectangle(10.0, 5.0, 5.0 / ny)
    else:  # 1600 cells at 0.25 m
        p = dataclasses.replace(p, domain=dataclasses.replace(p.domain, mesh_size=0.25 * np.sqrt(1600 / n_cells)))
    t0 = time.process_time()
    return p, discretise(p, mesh), time.process_time() - t0


def plain_problem(ops):
    """The plain formulation: one variable per free dof, the dissipation written with cp.norm."""
    x = cp.Variable(ops.expand.shape[1])
    terms = [ops.strain_weight @ cp.norm(cp.vstack([M @ x for M in ops.strain]), 2, axis=0)]
    if ops.friction:
        terms.append(ops.friction_weight @ cp.norm(cp.vstack([M @ x for M in ops.friction]), 2, axis=0))
    return cp.Problem(cp.Minimize(sum(terms)), [ops.load @ x == 1.0]), x


def timed(problem, x_of):
    """(compile CPU s, solve CPU s, iterations, x, conic size): compiled and solved apart."""
    t0 = time.process_time()  # CPU seconds: the machine may be shared
    opts = dict(CLARABEL_DEFAULTS)
    data, chain, inverse = problem.get_problem_data(cp.CLARABEL, solver_opts=opts)
    t1 = time.process_time()
    raw = chain.solve_via_data(problem, data, solver_opts=opts)
    t2 = time.process_time()
    problem.unpack_results(raw, chain, inverse)
    A = data["A"]
    size = f"{A.shape[0]} rows x {A.shape[1]} cols, nnz(A) {A.nnz}"
    return t1 - t0, t2 - t1, problem.solver_stats.num_iters, x_of(), size


def measure(ops):
    ours = KinematicProgram(ops)
    plain, x = plain_problem(ops)
    rows = {}
    for name, prob, x_of in (("ours", ours.problem, lambda: ours.x), ("plain", plain, lambda: x.value)):
        comp, solve, iters, xv, size = timed(prob, x_of)
        factor = dissipation_parts(ops, xv)[0] / float(ops.load @ xv)
        rows[name] = (comp + solve, solve, iters, factor)
        print(
            f"{name:6s} total {comp + solve:8.2f} s  compile {comp:7.2f} s  Clarabel {solve:7.2f} s  "
            f"{iters:3d} iterations  factor {factor:.10f}   {size}"
        )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=6000)
    ap.add_argument("--large", action="store_true", help=f"{LARGE} cells")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--structured", action="store_true", help="a structured mesh instead of the problem's own")
    a = ap.parse_args(argv)
    p, disc, t_layer = layer(LARGE if a.large else a.cells, a.structured)
    t0 = time.process_time()
    ops = p1_operators(disc.mesh, disc.layer, p.walls)
    t_ops = time.process_time() - t0
    print(
        f"uniform layer, {disc.mesh.t.shape[1]} cells, {ops.expand.shape[1]} dofs; "
        f"layer integrals {t_layer:.2f} s, operators {t_ops:.2f} s (CPU)"
    )
    for _ in range(a.repeat):
        r = measure(ops)
        print(
            f"ours / plain: total {r['ours'][0] / r['plain'][0]:.2f}, Clarabel {r['ours'][1] / r['plain'][1]:.2f}; "
            f"factors agree to {abs(r['ours'][3] / r['plain'][3] - 1):.1e}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
