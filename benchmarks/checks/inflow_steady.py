"""One-off check quoted in notes/issue-4.md (inflow edges). Run from the repository root: python benchmarks/checks/inflow_steady.py"""

import math
import time

import numpy as np

from dynamics.simulate import setup_flow, simulate
from onset.model import parse_problem

th = 20.0
hin = 0.2
uin = 1.0


def data(feed, **dyn):
    return {
        "slope": {"angle": th},
        "material": {"law": "bingham", "density": 1000.0, "yield_stress": 2000.0, "viscosity": 10.0},
        "base": {"friction": math.tan(math.radians(th))},
        "domain": {"shape": "interval", "length": 5.0, "mesh_size": 0.1},
        "thickness": {"kind": "uniform", "value": hin},
        "dynamics": {
            "t_end": 2.0,
            "output_interval": 0.5,
            "initial_velocity": [uin, 0.0],
            "alg2": {"tolerance": 1e-8, "max_iterations": 20000},
            **dyn,
        },
        "inflow": [{"segment": [[0.0, 0.0], [0.0, 0.0]], **feed}],
    }


for feed in ({"thickness": hin, "velocity": [uin, 0.0]}, {"discharge": hin * uin}):
    pb = parse_problem(data(feed))
    setup = setup_flow(pb)
    rec = []
    t0 = time.perf_counter()
    res = simulate(
        pb,
        setup=setup,
        final_factor=False,
        on_step=lambda st, s: rec.append((st.u[:, 0].copy(), st.h.copy(), s.iterations, st.last_dt)),
    )
    s = res.summary
    U = np.array([r[0] for r in rec])
    H = np.array([r[1] for r in rec])
    print(feed, time.perf_counter() - t0, "steps", s["steps"], "its", s["velocity_iterations_total"])
    print(" max|u-uin|", np.abs(U - uin).max(), "max|h-hin|", np.abs(H - hin).max())
    print(
        " inflow",
        s["mass_inflow"],
        "outflow",
        s["mass_outflow"],
        "bal",
        s["mass_balance_error"],
        "expected",
        1000 * hin * uin * 2,
    )
