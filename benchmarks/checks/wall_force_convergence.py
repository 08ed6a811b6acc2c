"""Wall force of example 4 against mesh size (notes/issue-7-dynamics.md). Run from the repository root:
python benchmarks/checks/wall_force_convergence.py 0.5 0.25 0.125"""

import sys
import time

sys.path.insert(0, "examples")
import barriers
from flow_common import run_flow

from dynamics.wall_force import wall_forces

for ms in [float(x) for x in sys.argv[1:]]:
    t0 = time.time()
    name, walls = barriers.cases()[1]
    pb = barriers.build_problem(walls, False, ms)
    fr = run_flow(pb, name, progress=False)
    wf = wall_forces(fr.setup, fr.result.state)
    print(
        ms,
        "nodal",
        wf.nodal.sum(0),
        "traction",
        wf.traction.sum(0),
        "driving",
        wf.driving,
        "basal",
        wf.basal,
        "arrest",
        fr.summary["arrest_time"],
        "it",
        wf.iterations,
        "maxspeed",
        wf.max_speed,
        time.time() - t0,
        flush=True,
    )
