"""One-off check quoted in notes/issue-4.md (inflow edges). Run from the repository root: python benchmarks/checks/inflow_gate.py"""

import dataclasses as dc

import numpy as np

from dynamics.fv import critical_thickness
from dynamics.simulate import setup_flow, simulate
from onset.model import load_problem

pb = load_problem("examples/inflow_channel.toml")
pb = dc.replace(pb, dynamics=dc.replace(pb.dynamics, t_end=1.0, stop_at_arrest=False))
setup = setup_flow(pb)
gate = (np.abs(setup.mesh.p[0]) < 1e-9) & (setup.mesh.p[1] > 0.5 + 1e-9) & (setup.mesh.p[1] < 1.5 - 1e-9)
rows = []
res = simulate(pb, setup=setup, final_factor=False, on_step=lambda st, s: rows.append((st.t, st.u[gate].copy())))
t, u = rows[-1]
print("gate nodes", gate.sum(), "u at t=%.3f" % t, u)
print("max |u2| at gate over all steps", max(np.abs(r[1][:, 1]).max() for r in rows))
print(
    "h_c(q=0.25) =",
    critical_thickness(0.25, 9.81 * np.cos(np.radians(20))),
    "sqrt(g' h_c) =",
    np.sqrt(9.81 * np.cos(np.radians(20)) * critical_thickness(0.25, 9.81 * np.cos(np.radians(20)))),
)
print(res.summary["mass_inflow"], "expected", 1500 * 0.25 * 0.5, res.summary["mass_balance_error"])
