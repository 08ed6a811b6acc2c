"""One-off check quoted in notes/issue-4.md (inflow edges). Run from the repository root: python benchmarks/checks/inflow_series.py"""

import sys

sys.path.insert(0, "tests")
from test_dynamics_inflow import RHO, SERIES, _channel, _run

for feed, volume, t_stop in SERIES:
    setup, res, steps = _run(_channel(feed, 0.2, t_end=2.0, output_interval=0.4))
    s = res.summary
    print(
        list(feed)[0],
        "inflow/exact - 1 = %.1e" % (s["mass_inflow"] / (RHO * volume) - 1),
        "balance error %.1e kg of %.0f" % (s["mass_balance_error"], s["mass_initial"] + s["mass_inflow"]),
        "steps",
        s["steps"],
    )
