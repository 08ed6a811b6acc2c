"""Resource guards of a flow run, checked before anything is written.

- Snapshots: a run writes one VTU snapshot and one restart state at t = 0 and at every output
  time, ceil(t_end / output_interval) + 1 of them. More than ``MAX_SNAPSHOTS`` (1000) is refused
  (``ProblemError`` naming ``dynamics.output_interval``); ``onset simulate --max-snapshots N``
  raises the limit.
- Steps: the number of steps is at least (t_end - t) / dt_0 with dt_0 = min(dt_max, the CFL step
  of the initial state) (the flow accelerates from there, so the real steps are shorter):

      dt_cfl = cfl min_T l_T / (max |u| at the nodes of T + sqrt(g cos(theta) h_T))   (wet cells)

  (l_T = |T| / perimeter, the length the scheme's CFL condition uses; a cell fed by an inflow
  counts with the inflow's wave speed bound, ``inflow_speed_bound``). More than ``MAX_STEPS``
  (100 000) is refused (``ProblemError`` naming ``dynamics.dt_max`` when dt_max sets the step,
  else ``dynamics.t_end``); ``onset simulate --max-steps N`` raises the limit, and the run stops
  (labelled "step limit", restartable) if it reaches N steps anyway.
"""

from __future__ import annotations

import math

import numpy as np

from onset.mesh import cell_measures, mesh_facets
from onset.model import ProblemError

MAX_SNAPSHOTS = 1000
MAX_STEPS = 100_000


def planned_snapshots(setup) -> int:
    """Snapshots a run from t = 0 writes: the initial one and one per output time."""
    return len(setup.output_times) + 1


def check_snapshots(setup, limit: int = MAX_SNAPSHOTS) -> None:
    n = planned_snapshots(setup)
    if n > limit:
        s = setup.settings
        interval = s.output_interval or s.t_end / 20.0
        raise ProblemError(
            f"dynamics.output_interval: {interval:g} s writes {n} snapshots to t_end = {s.t_end:g} s "
            f"(limit {limit}, each a VTU file and a restart state); choose a larger interval "
            f"or raise the limit with --max-snapshots"
        )


def cfl_length(mesh) -> np.ndarray:
    """l_T = |T| / (sum of the lengths of its facets) (m; 1D: |T| / 2)."""
    fac = mesh_facets(mesh)
    area = cell_measures(mesh)
    perim = np.bincount(fac.cells[:, 0], weights=fac.measure, minlength=len(area))
    inner = fac.cells[:, 1] >= 0
    perim += np.bincount(fac.cells[inner, 1], weights=fac.measure[inner], minlength=len(area))
    return area / perim


def inflow_speed_bound(inflow, gravity_normal: float) -> float:
    """An upper bound of the wave speed of the fluid an inflow brings (m/s): 2 (g' q)^(1/3) for a
    discharge q, |u_in| + sqrt(g' h_in) for a thickness and a velocity (largest series values)."""
    c = 0.0
    for f in inflow:
        if f.discharge is not None:
            c = max(c, 2.0 * (gravity_normal * max(f.discharge)) ** (1.0 / 3.0))
        else:
            u = max(math.hypot(*v) for v in f.velocity)
            c = max(c, u + math.sqrt(gravity_normal * max(f.thickness)))
    return c


def initial_time_step(setup, state) -> float:
    """min(dt_max, dt_cfl) of the state (module docstring) (s; inf if nothing can move)."""
    s, law, mesh = setup.settings, setup.law, setup.mesh
    g_n = law.normal_gravity
    ell = cfl_length(mesh)
    wet = state.h > s.dry_threshold
    speed = np.linalg.norm(state.u, axis=1)[mesh.t].max(axis=0)
    c = speed + np.sqrt(g_n * np.maximum(state.h, 0.0))
    dt = float(np.min(ell[wet] / np.maximum(c[wet], 1e-300), initial=np.inf))
    c_in = inflow_speed_bound(setup.problem.inflow, g_n)
    if c_in > 0:
        dt = min(dt, float(ell.min()) / c_in)
    dt *= s.cfl
    return min(dt, s.dt_max) if s.dt_max is not None else dt


def check_steps(setup, state, limit: int = MAX_STEPS) -> int:
    """Refuse a run that needs more than ``limit`` steps by the estimate; returns the estimate."""
    s = setup.settings
    dt = initial_time_step(setup, state)
    remaining = max(s.t_end - float(state.t), 0.0)
    ratio = 0.0 if not math.isfinite(dt) or remaining == 0.0 else remaining / dt
    n = int(math.ceil(ratio)) if ratio <= 10.0 * limit else 10 * limit + 1  # (ratio may be inf)
    if n > limit:
        by_dt_max = s.dt_max is not None and s.dt_max <= dt * (1 + 1e-12)
        if by_dt_max:
            what = f"dynamics.dt_max: {s.dt_max:g} s"
        else:
            what = f"dynamics.t_end: {s.t_end:g} s with the CFL step of the initial layer, {dt:.3g} s,"
        raise ProblemError(
            f"{what} needs at least {max(ratio, n):.3g} time steps (limit {limit}); "
            "raise the limit with --max-steps if you mean it"
        )
    return n
