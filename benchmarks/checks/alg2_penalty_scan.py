"""ALG2 iterations of the first step from rest against the penalty, r = factor * rho l^2 / dt
(notes/issue-4.md, "ALG2 weights and penalties"; the default factor is 10). The 1D sheet of
benchmarks/dynamics_accuracy.py (100 cells), its resistances scaled so that the P1 factor is 0.97
(flows) and 1.03 (blocked); dt is the step the solver chooses (CFL), read from a first run.
Run from the repository root: python benchmarks/checks/alg2_penalty_scan.py"""

import dataclasses as dc
import importlib.util
import sys

spec = importlib.util.spec_from_file_location("acc", "benchmarks/dynamics_accuracy.py")
acc = importlib.util.module_from_spec(spec)
spec.loader.exec_module(acc)
from dynamics.alg2 import Alg2NotConverged  # noqa: E402
from dynamics.simulate import initial_state, setup_flow, simulate  # noqa: E402
from onset.methods import safety_factor  # noqa: E402
from onset.model.thickness import MeshThickness  # noqa: E402

factors = [float(f) for f in sys.argv[1:]] or [1.0, 3.0, 10.0, 30.0, 100.0]
pb = acc.layer(dt_max=0.01, t_end=0.01, stop_at_arrest=False)
setup = setup_flow(pb)
th = MeshThickness(initial_state(setup).h, "cell")
lam0 = safety_factor(pb, "p1", mesh=setup.mesh, thickness=th).safety_factor
ell = setup.ops.cell_size
for target in (0.97, 1.03):
    p = acc.scaled(pb, target / lam0)
    steps = []
    simulate(p, mesh=setup.mesh, final_factor=False, max_steps=1, on_step=lambda st, s: steps.append(st.last_dt))
    dt = steps[0]
    for f in factors:
        r = f * p.material.density * ell * ell / dt
        v = dc.replace(p.dynamics.velocity, options=(("penalty", r),))
        q = dc.replace(p, dynamics=dc.replace(p.dynamics, velocity=v))
        log = []
        try:
            simulate(
                q, mesh=setup.mesh, final_factor=False, max_steps=1, on_step=lambda st, s: log.append(s.iterations)
            )
            its = log[0]
        except Alg2NotConverged:
            its = "not converged"
        print(f"lambda {target}: penalty factor {f:6g} -> {its} ALG2 iterations")
