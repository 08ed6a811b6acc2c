"""The thin front of a Coulomb dam break: where the 1 cm level lags, and how that depends on the mesh.

    OMP_NUM_THREADS=1 python benchmarks/checks/thin_front.py --case block --sizes 0.6,0.3,0.15
    OMP_NUM_THREADS=1 python benchmarks/checks/thin_front.py --case line --sizes 0.6,0.3,0.15,0.075,0.0375
    OMP_NUM_THREADS=1 python benchmarks/checks/thin_front.py --case restart --sizes 1.5 --t-end 5
    python benchmarks/checks/thin_front.py --case hll --sizes 3,1.5,0.75 --t-end 5 --angle 0 --friction 0

Cases (30-degree plane, mu_f = 0.55, h0 = 1 m, order 2, unless told):
- ``block``: the 2D block of ``dynamics.exact.block_dam_break_problem`` (free lateral edges), the
  levels on its centre line (``centre_line_fronts``);
- ``line``: the 1D dam break of ``dam_break_problem``, the same measure;
- ``restart``: the 1D dam break started at t0 = t_end / 5 from the exact fan (cell means of h,
  nodal u) instead of the dam, run to t_end: whether the lag is made at the start or on the way;
- ``hll``: an independent scheme on the same 1D problem (collocated h, hu; HLL fluxes with the
  dry-bed wave speeds u + 2c; MUSCL-minmod on h and u; Heun): whether the lag is our scheme's.
Prints one line per mesh size: the positions of the 1 mm, 1 cm and 10 cm levels minus the exact
ones (m) and the 1 cm lag in cells.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from dynamics.exact import (
    block_dam_break_problem,
    centre_line_fronts,
    dam_break,
    dam_break_problem,
    dam_position,
    level_position,
)
from dynamics.simulate import initial_state, setup_flow, simulate

LEVELS = (1e-3, 1e-2, 1e-1)


def _print(case: str, dx: float, fronts: dict) -> None:
    row = " ".join(f"{lv:g} m: {fronts[f'front_{lv:g}']:+.3f}" for lv in LEVELS)
    print(f"{case} dx {dx:g} m | {row} | 1 cm lag {fronts['front_0.01'] / dx:+.2f} cells", flush=True)


def block(dx, args):
    problem, dam = block_dam_break_problem(dx, args.angle, args.friction, args.t_end, 2)
    return centre_line_fronts(simulate(problem, final_factor=False), dam, LEVELS)


def line(dx, args):
    res = simulate(dam_break_problem(dx, args.angle, args.friction, args.t_end, 2), final_factor=False)
    return centre_line_fronts(res, dam_position(args.t_end), LEVELS)


def restart(dx, args):
    """The 1D run from the exact fan at t0 = t_end / 5 over the remaining 4 t_end / 5."""
    t0 = args.t_end / 5.0
    problem = dam_break_problem(dx, args.angle, args.friction, args.t_end, 2)
    problem = dataclasses.replace(problem, dynamics=dataclasses.replace(problem.dynamics, t_end=args.t_end - t0))
    setup = setup_flow(problem)
    law, mesh = setup.law, setup.mesh
    g = law.normal_gravity
    acc = g * (math.tan(law.angle_radians) - args.friction)
    dam = dam_position(args.t_end)
    ends = mesh.p[0][mesh.t]
    s = np.linspace(0.0, 1.0, 41)[:, None]
    hq, _ = dam_break(ends.min(0) + (ends.max(0) - ends.min(0)) * s, t0, 1.0, dam, g, acc)
    st = initial_state(setup, np.trapezoid(hq, s[:, 0], axis=0))
    u = np.zeros_like(st.u)
    u[st.active, 0] = dam_break(mesh.p[0], t0, 1.0, dam, g, acc)[1][st.active]
    # the exact fan at t_end is the one at t0 + (t_end - t0), shifted by nothing: compare at t_end
    res = simulate(problem, state=dataclasses.replace(st, u=u), setup=setup, fresh=True, final_factor=False)
    res = dataclasses.replace(res, state=dataclasses.replace(res.state, t=args.t_end))
    return centre_line_fronts(res, dam, LEVELS)


def hll(dx, args):
    """The independent first-order-in-the-tip HLL scheme of the module docstring, 1D."""
    g = 9.81 * math.cos(math.radians(args.angle))
    acc = g * (math.tan(math.radians(args.angle)) - args.friction)
    dam = dam_position(args.t_end)
    n = int(round((dam + 14.0 * max(1.0, args.t_end)) / dx))
    x = (np.arange(n) + 0.5) * dx
    h, q = np.where(x < dam, 1.0, 0.0), np.zeros(n)
    t = 0.0
    while t < args.t_end - 1e-12:
        d, speed = _hll_rates(h, q, dx, g, acc)
        dt = min(0.45 * dx / speed, args.t_end - t)
        h1, q1 = np.maximum(h + dt * d[0], 0.0), q + dt * d[1]
        d1, _ = _hll_rates(h1, q1, dx, g, acc)
        h, q = np.maximum(0.5 * (h + h1 + dt * d1[0]), 0.0), 0.5 * (q + q1 + dt * d1[1])
        t += dt
    fine = np.linspace(x[0], x[-1], 200 * n)
    he, _ = dam_break(fine, t, 1.0, dam, g, acc)
    return {f"front_{lv:g}": level_position(x, h, lv, "front") - level_position(fine, he, lv, "front") for lv in LEVELS}


def _minmod(a, b):
    return np.where(a * b > 0, np.sign(a) * np.minimum(np.abs(a), np.abs(b)), 0.0)


def _hll_rates(h, q, dx, g, acc):
    """d(h, q)/dt of the HLL scheme (friction: acc where h > 0, the fan's uniform acceleration)."""
    u = np.where(h > 1e-12, q / np.maximum(h, 1e-12), 0.0)
    hp, up = np.pad(h, 1, mode="edge"), np.pad(u, 1, mode="edge")
    sh, su = _minmod(hp[1:-1] - hp[:-2], hp[2:] - hp[1:-1]), _minmod(up[1:-1] - up[:-2], up[2:] - up[1:-1])
    hl, hr = (h + 0.5 * sh)[:-1], (h - 0.5 * sh)[1:]
    ul, ur = (u + 0.5 * su)[:-1], (u - 0.5 * su)[1:]
    cl, cr = np.sqrt(g * hl), np.sqrt(g * hr)
    sl = np.where(hl <= 1e-12, ur - 2 * cr, np.minimum(ul - cl, ur - cr))
    sr = np.where(hr <= 1e-12, ul + 2 * cl, np.maximum(ul + cl, ur + cr))
    fl = np.stack([hl * ul, hl * ul * ul + 0.5 * g * hl * hl])
    fr = np.stack([hr * ur, hr * ur * ur + 0.5 * g * hr * hr])
    jump = np.stack([hr - hl, hr * ur - hl * ul])
    mid = (sr * fl - sl * fr + sl * sr * jump) / np.maximum(sr - sl, 1e-12)
    F = np.zeros((2, len(h) + 1))
    F[:, 1:-1] = np.where(sl >= 0, fl, np.where(sr <= 0, fr, mid))
    d = -(F[:, 1:] - F[:, :-1]) / dx
    d[1] += acc * h  # gravity minus Coulomb friction of a layer sliding downslope
    return d, float(max(np.abs(sl).max(), np.abs(sr).max(), 1e-12))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--case", choices=("block", "line", "restart", "hll"), default="line")
    p.add_argument("--sizes", default="0.6,0.3,0.15")
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--angle", type=float, default=30.0)
    p.add_argument("--friction", type=float, default=0.55)
    args = p.parse_args()
    run = {"block": block, "line": line, "restart": restart, "hll": hll}[args.case]
    for dx in (float(s) for s in args.sizes.split(",")):
        _print(args.case, dx, run(dx, args))


if __name__ == "__main__":
    main()
