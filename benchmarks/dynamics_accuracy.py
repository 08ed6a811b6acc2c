"""Accuracy figures of the flow solver: exact blocking near lambda = 1, rigid sliding / stopping
against the closed forms of docs/model.md section 5, a Bingham release to arrest, a symmetric dome
on level ground, and the dam-break convergence tables of docs/dynamics_scheme.md (Ritter and
Mangeney at t = 2 s, orders 1 and 2; the 2D cylinder collapse against the radial reference of
tests/test_radial_dam_break.py).

    OMP_NUM_THREADS=1 python benchmarks/dynamics_accuracy.py [--only dam-breaks|radial|cases]

(``cases``, the default: blocking, sliding, stopping, the Bingham release and the level dome.)
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
import os
import sys

_here = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _here]

import numpy as np  # noqa: E402

from dynamics.simulate import initial_state, setup_flow, simulate  # noqa: E402
from onset import Base, Domain, Material, Problem, Slope, Thickness, Wall  # noqa: E402
from onset.methods import safety_factor  # noqa: E402
from onset.model import DynamicsSettings, VelocitySettings  # noqa: E402
from onset.model.thickness import MeshThickness  # noqa: E402

SHEET = Thickness("expression", expression="heaviside(x - 2) * heaviside(8 - x)")


def layer(
    shape="interval",
    angle=20.0,
    kappa=2000.0,
    mu=0.0,
    basal=0.3,
    length=10.0,
    width=2.0,
    mesh_size=0.1,
    thickness=SHEET,
    tol=1e-6,
    **dyn,
):
    law = "drucker-prager" if mu > 0 else "bingham"
    return Problem(
        Slope(angle),
        Material(law, 1000.0, kappa, mu, 10.0),
        Base(basal),
        Domain(shape, mesh_size, length=length, width=width),
        thickness,
        dynamics=DynamicsSettings(velocity=VelocitySettings(tolerance=tol, max_iterations=20000), **dyn),
    )


def scaled(pb, c):
    m = pb.material
    return dc.replace(
        pb,
        material=dc.replace(m, yield_stress=m.yield_stress * c, friction_coefficient=m.friction_coefficient * c),
        base=Base(pb.base.friction * c),
    )


def blocking(pb):
    setup = setup_flow(pb)
    h = initial_state(setup).h
    th = MeshThickness(h, "cell")
    lam0 = safety_factor(pb, "p1", mesh=setup.mesh, thickness=th).safety_factor
    out = {"cells": int(setup.ops.n_cells), "lambda_unscaled": lam0}
    for target in (0.97, 1.03):
        p = dc.replace(
            scaled(pb, target / lam0), dynamics=dc.replace(pb.dynamics, t_end=1.0, dt_max=0.01, stop_at_arrest=False)
        )
        sf = safety_factor(p, "p1", mesh=setup.mesh, thickness=th)
        log = []
        simulate(
            p,
            mesh=setup.mesh,
            final_factor=False,
            max_steps=1 if target < 1 else 15,
            on_step=lambda st, s: log.append((st.u.copy(), s)),
        )
        u, s = log[0]
        rec = {
            "lambda": sf.safety_factor,
            "first_step_velocity_iterations": s.iterations,
            "max_speed_over_U": max(x[1].max_speed / x[1].velocity_scale for x in log),
        }
        if target < 1:
            m = sf.mechanism.velocity
            rec["correlation_with_mechanism"] = float(np.sum(u * m) / np.linalg.norm(u) / np.linalg.norm(m))
        else:
            rec["steps"] = len(log)
            rec["velocity_iterations_later_steps"] = [x[1].iterations for x in log[1:5]]
        out[f"target_{target}"] = rec
    return out


def centroid(setup, h):
    xc = setup.mesh.p[0][setup.mesh.t].mean(axis=0)
    return float(np.sum(h * setup.ops.area * xc) / np.sum(h * setup.ops.area))


def dam_break_tables(mesh_sizes=(0.2, 0.1, 0.05, 0.025), t_end: float = 2.0) -> dict:
    """L1 errors of h and u, front (1e-3 level) and rear (0.99 level) errors and observed rates."""
    from dynamics.exact import dam_break_errors, dam_break_problem

    out = {}
    for name, (angle, friction) in {"ritter": (0.0, 0.0), "mangeney_30deg_mu0.3": (30.0, 0.3)}.items():
        for order in (1, 2):
            rows = []
            for dx in mesh_sizes:
                r = simulate(dam_break_problem(dx, angle, friction, t_end, order), final_factor=False)
                rows.append({"mesh_size": dx, "steps": r.summary["steps"], **dam_break_errors(r)})
            for a, b in zip(rows[:-1], rows[1:]):
                b["rates"] = {
                    k: math.log(abs(a[k] / b[k])) / math.log(a["mesh_size"] / b["mesh_size"])
                    for k in ("h_l1", "u_l1", "front", "rear")
                }
            out[f"{name}_order{order}"] = rows
            print(json.dumps({f"{name}_order{order}": rows}), flush=True)
    return out


def radial_table(mesh_sizes=(0.4, 0.2, 0.1)) -> dict:
    sys.path.insert(0, os.path.join(os.path.dirname(_here), "tests"))
    from test_radial_dam_break import _l1_error, _problem, radial_reference

    ref = radial_reference(1400)
    out = {}
    for order in (1, 2):
        rows = []
        for ms in mesh_sizes:
            r = simulate(_problem(ms, order), final_factor=False)
            eh, eu = _l1_error(r, ref)
            rows.append({"mesh_size": ms, "cells": r.setup.ops.n_cells, "h_l1_m3": eh, "u_l1": eu})
        for a, b in zip(rows[:-1], rows[1:]):
            b["rates"] = {k: math.log2(a[k] / b[k]) for k in ("h_l1_m3", "u_l1")}
        out[f"order{order}"] = rows
    return out


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--only", choices=["dam-breaks", "radial", "cases"], default="cases")
    args = ap.parse_args(argv)
    if args.only == "dam-breaks":
        print(json.dumps(dam_break_tables(), indent=2))
        return 0
    if args.only == "radial":
        print(json.dumps(radial_table(), indent=2))
        return 0
    rep = {}
    rep["blocking_interval_with_wall"] = blocking(
        dc.replace(layer(kappa=1500.0, basal=0.5), walls=(Wall((5.0, 0.0), (5.0, 0.0)),))
    )
    rep["blocking_dome_2d"] = blocking(
        layer(
            "rectangle",
            length=4.0,
            mesh_size=0.2,
            kappa=300.0,
            basal=0.5,
            thickness=Thickness("dome", center=(2.0, 1.0), radius=1.0, height=0.6),
        )
    )
    rep["blocking_dome_2d_drucker_prager"] = blocking(
        layer(
            "rectangle",
            length=4.0,
            mesh_size=0.2,
            kappa=100.0,
            mu=0.3,
            basal=0.5,
            thickness=Thickness("dome", center=(2.0, 1.0), radius=1.0, height=0.6),
        )
    )
    th = math.radians(20.0)
    # rigid sliding
    pb = layer(length=20.0, kappa=1e5, basal=0.2, t_end=1.0, output_interval=0.25)
    r = simulate(pb, final_factor=False)
    a = 9.81 * (math.sin(th) - 0.2 * math.cos(th))
    last = r.summary["history"][-1]
    rep["rigid_sliding"] = {
        "u_at_1s": last["mean_velocity"][0],
        "exact": a * last["t"],
        "relative_error": last["mean_velocity"][0] / (a * last["t"]) - 1,
        "spread_max_minus_mean": last["max_speed"] - last["mean_velocity"][0],
        "steps": r.summary["steps"],
        "velocity_iterations_per_step": r.summary["velocity_iterations_per_step"],
    }
    # stopping from U0
    U0 = 3.0
    pb = layer(length=20.0, kappa=1e5, basal=0.6, t_end=3.0, output_interval=0.5, initial_velocity=(U0, 0.0))
    setup = setup_flow(pb)
    dts = []
    r = simulate(pb, setup=setup, final_factor=False, on_step=lambda st, s: dts.append(st.last_dt))
    a = 9.81 * (0.6 * math.cos(th) - math.sin(th))
    d = centroid(setup, r.state.h) - centroid(setup, initial_state(setup).h)
    rep["stopping"] = {
        "arrest_time": r.summary["arrest_time"],
        "exact_time": U0 / a,
        "distance": d,
        "exact_distance": U0**2 / (2 * a),
        "max_dt": max(dts),
    }
    # Bingham release to arrest
    pb = layer(
        length=12.0,
        kappa=400.0,
        basal=0.45,
        t_end=20.0,
        dry_threshold=1e-3,
        thickness=Thickness("dome", center=(3.0, 0.0), radius=1.5, height=1.0),
    )
    setup = setup_flow(pb)
    lam_start = safety_factor(
        pb, "p1", mesh=setup.mesh, thickness=MeshThickness(initial_state(setup).h, "cell")
    ).safety_factor
    r = simulate(pb, setup=setup)
    rep["bingham_release"] = {
        k: r.summary[k]
        for k in (
            "arrest_time",
            "final_safety_factor",
            "runout",
            "steps",
            "velocity_iterations_per_step",
            "mass_balance_error",
        )
    }
    rep["bingham_release"]["initial_safety_factor"] = lam_start
    # symmetric dome on level ground
    pb = layer(
        "rectangle",
        angle=0.0,
        length=4.0,
        width=4.0,
        mesh_size=0.2,
        kappa=300.0,
        basal=0.2,
        tol=1e-7,
        thickness=Thickness("dome", center=(2.0, 2.0), radius=1.2, height=0.8),
        t_end=0.3,
    )
    r = simulate(pb, final_factor=False)
    c = r.setup.mesh.p[:, r.setup.mesh.t].mean(axis=1).T
    key = {tuple(np.round(x, 9)): i for i, x in enumerate(c)}
    img = np.array([key[tuple(np.round(4.0 - x, 9))] for x in c])
    h = r.state.h
    rep["level_dome_symmetry"] = {
        "max_asymmetry_over_hmax": float(np.abs(h - h[img]).max() / h.max()),
        "max_speed": r.summary["history"][-1]["max_speed"],
        "mass_relative_change": r.summary["mass_final"] / r.summary["mass_initial"] - 1,
    }
    print(json.dumps(rep, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
