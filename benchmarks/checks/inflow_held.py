"""One-off check quoted in notes/issue-4.md (inflow edges). Run from the repository root: python benchmarks/checks/inflow_held.py"""

import sys

sys.path.insert(0, "tests")
import numpy as np
from test_dynamics_inflow import _channel, _run

pb = _channel({"thickness": 0.25, "velocity": [0.8, 0.0]}, 0.8, initial_velocity=[1.0, 0.0])
setup, res, steps = _run(pb)
o = np.argsort(setup.mesh.p[0])
print(np.round(steps[-1][2][o][:35], 3))
print(np.round(steps[-1][3][:35], 3))
print(res.summary["steps"])
