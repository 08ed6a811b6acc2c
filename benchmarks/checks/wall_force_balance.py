"""The force on a wall during the flow against the momentum balance of the whole layer
(docs/flow_outputs.md, "Force on a wall"): peak and impulse of the sum of the wall forces against
those of G - basal - dP/dt, for the barrier of example 4 and a 1D dome against a wall.

    python benchmarks/checks/wall_force_balance.py barrier 0.5 upwind 1e-4
    python benchmarks/checks/wall_force_balance.py 1d 0.1 upwind 1e-6
    python benchmarks/checks/wall_force_balance.py 1d 0.2 none 1e-6      # the exact identity
"""

import dataclasses as dc
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

from dynamics.recorder import FlowRecorder
from dynamics.simulate import initial_state, setup_flow, simulate
from dynamics.wall_force import momentum_balance


def problem(case, mesh, transport, tol):
    if case == "barrier":
        import barriers

        pb = barriers.build_problem(barriers.cases()[1][1], quick=False, mesh_size=mesh)
    else:
        from conftest import make_problem

        from onset import Thickness, Wall

        pb = make_problem(
            length=6.0,
            mesh_size=mesh,
            basal=0.3,
            yield_stress=200.0,
            viscosity=20.0,
            thickness=Thickness("dome", center=(2.0, 0.0), radius=1.0, height=0.8),
            walls=(Wall((4.0, 0.0), (4.0, 0.0)),),
        )
        from onset.model import DynamicsSettings

        pb = dc.replace(pb, dynamics=DynamicsSettings(t_end=1.5, output_interval=0.4))
    velocity = dc.replace(pb.dynamics.velocity, tolerance=tol, max_iterations=200000)
    return dc.replace(pb, dynamics=dc.replace(pb.dynamics, transport=transport, velocity=velocity))


def main(case="barrier", mesh="0.5", transport="upwind", tol="1e-4"):
    pb = problem(case, float(mesh), transport, float(tol))
    setup = setup_flow(pb)
    states = [initial_state(setup)]
    rec = FlowRecorder(setup, states[0])

    def on_step(st, status):
        rec.on_step(st, status)
        states.append(st)

    simulate(pb, setup=setup, state=states[0], on_step=on_step, final_factor=False)
    rows = rec.take_pending()
    F = np.array([np.sum(r["wall_force_N"], axis=0)[0] for r in rows])
    bal = np.array([r["balance_N"][0] for r in rows])
    dt = np.array([r["dt"] for r in rows])
    rops = rec.walls
    before = np.array(
        [momentum_balance(setup, rops, a.h, a.u, b, b.t - a.t, mass="before")[0] for a, b in zip(states, states[1:])]
    )
    vol = float(states[0].h @ rops.area)
    G = setup.law.downslope_weight * vol
    print(f"{case} mesh {mesh} transport {transport} tol {tol}: {len(rows)} steps, G = {G:.0f} N")
    print(f"  peak: walls {F.max():.1f} N, balance {bal.max():.1f} N ({F.max() / bal.max() - 1:+.2%})")
    print(f"  impulse: walls {F @ dt:.1f} N s, balance {bal @ dt:.1f} N s ({(F @ dt) / (bal @ dt) - 1:+.2%})")
    print(f"  inertia with M(h^n): max |walls - balance| = {np.abs(F - before).max() / G:.2e} G")


if __name__ == "__main__":
    main(*sys.argv[1:])
