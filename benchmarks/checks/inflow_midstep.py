"""One-off check quoted in notes/issue-4.md (inflow edges). Run from the repository root: python benchmarks/checks/inflow_midstep.py"""

import sys

sys.path.insert(0, "tests")
from test_dynamics_inflow import SERIES, _channel, _run

from dynamics.fv import inflow_rates

for feed, volume, t_stop in SERIES:
    pb = _channel(feed, 0.2, t_end=2.0, output_interval=0.4)
    setup, res, steps = _run(pb)
    mid = sum(inflow_rates(setup.geom, pb.inflow, t - 0.5 * dt).sum() * dt for t, dt, _, _ in steps)
    print(list(feed)[0], "old mid-step rule on the same steps: %.3e relative error" % (mid / volume - 1))
