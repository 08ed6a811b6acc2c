"""Example 3 dome at a given mesh size (notes/issue-7-dynamics.md). Run from the repository root:
python benchmarks/checks/dome_at_mesh_size.py 0.25"""

import dataclasses as dc
import sys
import time

from dynamics.simulate import final_safety_factor, initial_state, setup_flow, simulate
from onset.model import load_problem

ms = float(sys.argv[1])
pb = load_problem("examples/dome_spreading.toml")
pb = dc.replace(pb, domain=dc.replace(pb.domain, mesh_size=ms))
t0 = time.time()
setup = setup_flow(pb)
st = initial_state(setup)
print("cells", setup.ops.n_cells, "initial factor", final_safety_factor(setup, st.h), time.time() - t0, flush=True)
res = simulate(pb, setup=setup)
s = res.summary
print(
    ms,
    "arrest",
    s["arrest_time"],
    "runout",
    s["runout"],
    "factor",
    s["final_safety_factor"],
    "steps",
    s["steps"],
    "it/step",
    s["velocity_iterations_per_step"],
    "wall",
    time.time() - t0,
    flush=True,
)
