"""The cost of a bed against the plane problem of the same mesh, for the flow (ratios in one run;
benchmarks/bed.py measures onset).

Dynamics part: a Drucker-Prager dome flowing on a 25-degree plane (ALG2 at tolerance 1e-4), the
first ``--steps`` steps with dt_max fixed so that every run takes the same steps, three ways on
the same triangles:

- plane: the plane model (slope coordinates);
- plane as a bed: the same plane given as a bed over the horizontal, its fall line at 30 deg to
  the mesh axes, on the plane's mesh mapped affinely (the same physics: the same iterations, so
  the ratio is the bed path's own cost);
- curved bed: that plane with bumps of 0.3 m over 4 m wavelengths added (facet slopes vary, every
  edge a kink; the iterations differ, so the time per ALG2 iteration is printed too).

Runs alternate (plane, plane as a bed, curved bed, twice) and the faster of each pair counts.
``--part lake``: the share of each run's wall time spent in the lake balance of the velocity step
(``onset.fem.lake.lake_load``, timed inside the same runs).

    OMP_NUM_THREADS=1 python benchmarks/bed_dynamics.py [--part lake] [--mesh-size 0.15] [--steps 30]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import math
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
# this folder off the path: benchmarks/dynamics.py would shadow the package
sys.path[:] = [q for q in sys.path if os.path.abspath(q or ".") != HERE]

import numpy as np  # noqa: E402
import skfem  # noqa: E402

from dynamics.simulate import initial_state, setup_flow, simulate  # noqa: E402
from onset.mesh import build_mesh  # noqa: E402
from onset.model import Slope, parse_problem  # noqa: E402
from onset.model.bed import Bed  # noqa: E402

THETA, PHI = 25.0, 30.0


def _dome(mesh_size: float, steps: int):
    return parse_problem(
        {
            "slope": {"angle": THETA},
            "material": {
                "law": "drucker-prager",
                "density": 1800.0,
                "yield_stress": 100.0,
                "friction_coefficient": 0.3,
                "viscosity": 0.0,
            },
            "base": {"friction": 0.45},
            "domain": {"shape": "rectangle", "length": 12.0, "width": 6.0, "mesh_size": mesh_size},
            "thickness": {"kind": "dome", "center": [3.0, 3.0], "radius": 2.0, "height": 0.8},
            "dynamics": {
                "t_end": 10.0,
                "dt_max": 2e-3,
                "stop_at_arrest": False,
                "dry_threshold": 1e-4,
                "velocity": {"tolerance": 1e-4},
            },
        }
    )


def _cases(mesh_size: float):
    """(name, problem, mesh) of the three runs on the same triangles."""
    plane = _dome(mesh_size, 0)
    mesh = build_mesh(plane.domain, (), resolve=plane.resolve)
    c, s = math.cos(math.radians(PHI)), math.sin(math.radians(PHI))
    A = np.array([[c, -s], [s, c]]) @ np.diag([math.cos(math.radians(THETA)), 1.0])
    bed_mesh = skfem.MeshTri(A @ mesh.p, mesh.t)
    t = math.tan(math.radians(THETA))
    b = f"{-t * c!r} * x + {-t * s!r} * y"
    horizontal = dc.replace(plane, slope=Slope(0.0, plane.slope.gravity))
    return [
        ("plane", plane, mesh),
        ("plane as a bed", dc.replace(horizontal, bed=Bed(expression=b)), bed_mesh),
        (
            "curved bed",
            dc.replace(horizontal, bed=Bed(expression=f"{b} + 0.3 * sin(x * 1.5708) * cos(y * 1.5708)")),
            bed_mesh,
        ),
    ]


def _run(problem, mesh, h0, steps: int) -> dict:
    setup = setup_flow(problem, mesh)
    its = []
    t0 = time.perf_counter()
    res = simulate(
        problem,
        setup=setup,
        state=initial_state(setup, h0),
        final_factor=False,
        max_steps=steps,
        on_step=lambda st, status: its.append(status.iterations),
    )
    return {"seconds": time.perf_counter() - t0, "steps": res.state.step, "iterations": int(np.sum(its))}


def dynamics_part(mesh_size: float, steps: int) -> None:
    cases = _cases(mesh_size)
    h0 = setup_flow(cases[0][1], cases[0][2]).discretisation.layer.h_mean
    best: dict[str, dict] = {}
    for _ in range(2):
        for name, pb, mesh in cases:
            r = _run(pb, mesh, h0, steps)
            if name not in best or r["seconds"] < best[name]["seconds"]:
                best[name] = r
    base = best["plane"]
    print(f"dynamics: {mesh.t.shape[1]} triangles, {steps} steps (dt_max = 2 ms), ALG2 tolerance 1e-4")
    print("| case | wall s | ALG2 iterations | s per iteration (ms) | ratio to the plane | per iteration |")
    print("|---|---|---|---|---|---|")
    for name, _, _ in cases:
        r = best[name]
        per = 1e3 * r["seconds"] / max(r["iterations"], 1)
        base_per = 1e3 * base["seconds"] / max(base["iterations"], 1)
        print(
            f"| {name} | {r['seconds']:.2f} | {r['iterations']} | {per:.2f} | {r['seconds'] / base['seconds']:.2f} "
            f"| {per / base_per:.2f} |"
        )


def lake_part(mesh_size: float, steps: int) -> None:
    import onset.fem.velocity_step as vs

    spent = [0.0]
    balance = vs.lake_load

    def timed(*args):
        t0 = time.perf_counter()
        out = balance(*args)
        spent[0] += time.perf_counter() - t0
        return out

    vs.lake_load = timed
    cases = _cases(mesh_size)
    h0 = setup_flow(cases[0][1], cases[0][2]).discretisation.layer.h_mean
    print(f"lake balance: {cases[0][2].t.shape[1]} triangles, {steps} steps")
    print("| case | wall s | in the lake balance (s) | share |")
    print("|---|---|---|---|")
    for name, pb, mesh in cases:
        spent[0] = 0.0
        r = _run(pb, mesh, h0, steps)
        print(f"| {name} | {r['seconds']:.2f} | {spent[0]:.3f} | {spent[0] / r['seconds']:.3f} |")
    vs.lake_load = balance


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("dynamics", "lake"), default="dynamics")
    ap.add_argument("--mesh-size", type=float, default=0.15)
    ap.add_argument("--steps", type=int, default=30)
    args = ap.parse_args()
    if args.part == "dynamics":
        dynamics_part(args.mesh_size, args.steps)
    else:
        lake_part(args.mesh_size, args.steps)


if __name__ == "__main__":
    main()
