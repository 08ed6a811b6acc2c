"""The time loop of the shallow flow: conservative transport of mass and momentum, then the
ALG2 velocity step on the new thickness (docs/model.md, section 5; docs/dynamics_scheme.md).

Step n -> n+1:

1. dt = min(cfl * min_T l_T / (|u^n| + sqrt(g cos(theta) h_T)), dt_max, time to the next
   output, time to t_end) (``dynamics.fv.cfl_time_step``).
2. Transport (``dynamics.transport``): the volume rates F_e = h_up (u^n_e . n) |e| give h^{n+1};
   the dual-cell rates derived from them cell by cell carry the momentum, giving (V u)* at the
   nodes, and u* = (V u)* / V^{n+1} with V^{n+1} = lumping @ h^{n+1} (``transport = "none"``:
   u* = u^n). If h^{n+1} would be negative somewhere or u* not a convex combination of upwind
   velocities, the step is redone with dt / 2 (nothing has been solved yet: this is cheap).
3. u^{n+1} by the velocity solver (``dynamics.velocity``: ``[dynamics.velocity] solver``, ALG2 by
   default) on the step ``onset.fem.velocity_step.velocity_step`` of h^{n+1} with the lumped
   masses of h^{n+1}, warm-started from the solver's state of the previous step (opaque here).
   A non-converged step raises ``VelocityNotConverged`` (with the partial run as ``.result``).
   ``order = 2``: two such stages (transport + velocity step) and their mean (Heun's method), with
   the limited reconstruction of ``dynamics.reconstruction`` in the transport.

From rest (u^n = 0) nothing moves in step 2, so h^{n+1} = h^n and u* = 0: the layer stays
exactly at rest iff the P1 safety factor of h^n is >= 1, and otherwise starts along the onset
mechanism (exact blocking). Mass is conserved to round-off (inflow - outflow).

Inflow edges ([[inflow]]): on a step [t, t + dt] an inflow is active on the facets where its
entering volume ``fv.inflow_volumes`` (exact integral of the piecewise-linear series) is > 0.
Then (a) that volume enters the adjacent cell (mass_inflow counts it) and is shared by the
facet's nodes, carrying the momentum of the entering fluid (volume times u_D); (b) the nodes of
those facets carry the prescribed velocity u_D = ``fv.inflow_velocity`` at mid-step t + dt/2 as
a Dirichlet condition of the velocity step. The CFL step counts the fed cells as wet with the
wave speed of the entering fluid (``fv.inflow_wave_speed``). When the series reaches zero the
inflow is off: its nodes are free unknowns again and its facets are open edges.

Walls with a height (``dynamics.overtopping``): in each stage a wall node is held (v = 0) while the
cells around it are at most its crest H thick and free otherwise, and across the wall's facets
only the excess (h_up - H)_+ is transported; the volume over each crest is recorded per step
(``FlowState.wall_crossing``) and a free wall node takes no wall force.

Dry cells (h <= dry_threshold) are left out of the velocity problem (their mass is transported,
at the velocity of their nodes); the run is *arrested* when the largest speed of the active
nodes is below 10 * tolerance * g dt and no inflow is still to enter; the velocity of an
arrested step is then set to exactly 0. With ``stop_at_arrest`` the run ends there. The stop
reason is one of STOP_REASONS; ``reaches_boundary`` says whether wet cells touched an open
boundary facet (then a runout at the domain edge is the edge, not a runout). At the end the P1
safety factor of the final wet thickness is computed with ``onset.safety_factor`` on the mesh.

A run is deterministic: restarting from a saved ``FlowState`` (taken at an output time)
repeats the same steps and gives the same result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from onset.conic import SolverError
from onset.fem import Discretisation, discretise
from onset.fem.velocity_step import (
    P1Operators,
    active_nodes,
    held_nodes,
    mesh_operators,
    velocity_step,
    wet_thickness,
)
from onset.mesh import Mesh, mesh_facets
from onset.model import DynamicsSettings, MeshThickness, Problem, ProblemError, ShallowLaw

from .fv import (
    FVGeometry,
    cfl_time_step,
    fv_geometry,
    inflow_pending,
    inflow_velocity,
    inflow_volumes,
    inflow_wave_speed,
    open_facets,
)
from .overtopping import Crests, crossing_volumes, released_nodes, wall_crests
from .reconstruction import Reconstruction, reconstruction
from .solvers import velocity_solver
from .transport import DualCells, dual_cells, nodal_metric, transport, transported_velocity
from .velocity import VelocityNotConverged, VelocityResult, VelocitySolver
from .wall_force import ReactionOperators, reaction_operators, step_wall_terms

ARREST_FACTOR = 10.0  # arrested when max speed <= ARREST_FACTOR * tolerance * g dt
MAX_HALVINGS = 30
STOP_REASONS = ("arrested", "drained", "left the domain", "t_end reached", "failed", "step limit")


@dataclass(frozen=True)
class FlowState:
    """Everything the next step needs (saved with every snapshot for restarts)."""

    t: float
    step: int
    h: np.ndarray  # (m,) thickness per cell (m)
    u: np.ndarray  # (n, dim) nodal velocity (m/s)
    warm: object = None  # the velocity solver's warm state (opaque; restarts: ``warm.arrays()``)
    mass_inflow: float = 0.0  # kg
    mass_outflow: float = 0.0  # kg
    velocity_iterations_total: int = 0
    factorisations: int = 0
    runout: float = -math.inf  # furthest x1 reached by a wet cell (m)
    arrest_time: float | None = None
    output_index: int = 0  # outputs written so far
    last_velocity_iterations: int = 0
    last_dt: float = 0.0
    wall_seconds: float = 0.0
    history: tuple = ()  # records (dicts) at the output times
    active: np.ndarray | None = None  # (n,) nodes whose u is a result (active in the last step)
    boundary_outflow: np.ndarray | None = None  # (nf,) mass (kg) out through each facet in the last step
    reached_boundary: bool = False  # wet cells have touched an open boundary facet
    # the last step's force on the wall nodes (dim, n_wall) (N): loads and stress of the velocity
    # step plus the momentum the transport brought to the wall nodes, which the walls stop (the mean
    # of Heun's two stages for order 2); and its weight along the slope minus basal friction (dim,)
    wall_reaction: np.ndarray | None = None
    external_force: np.ndarray | None = None
    # the last step's volume over the crest of every wall with a height (2, k) (m3): along each wall's
    # normal, against it (``dynamics.overtopping.crossing_volumes``; None without such walls)
    wall_crossing: np.ndarray | None = None


@dataclass(frozen=True)
class FlowSetup:
    """The problem on its mesh: what the time loop needs besides the state."""

    problem: Problem
    settings: DynamicsSettings
    mesh: Mesh
    law: ShallowLaw
    ops: P1Operators
    geom: FVGeometry
    solver: VelocitySolver
    output_times: np.ndarray
    dual: DualCells | None = None
    discretisation: Discretisation | None = None
    reconstruction: Reconstruction | None = None  # order 2 only
    reactions: ReactionOperators | None = None  # the wall reactions' operators (problems with walls)
    crests: Crests | None = None  # the walls with a height (``dynamics.overtopping``)


@dataclass(frozen=True)
class SimulationResult:
    setup: FlowSetup
    state: FlowState
    mass_initial: float
    final_safety_factor: float | None
    summary: dict = field(default_factory=dict)
    stop_reason: str = "t_end reached"
    reaches_boundary: bool = False


def setup_flow(problem: Problem, mesh: Mesh | None = None) -> FlowSetup:
    """The shared discretisation (``onset.fem.discretise``: mesh, law, layer integrals of h0), the
    P1 operators, the velocity solver, the finite-volume geometry and the dual cells of the transport."""
    settings = problem.dynamics or DynamicsSettings()
    solver = velocity_solver(settings.velocity)
    if hasattr(solver, "check_problem"):
        solver.check_problem(problem)
    disc = discretise(problem, mesh)
    mesh = disc.mesh
    ops = mesh_operators(mesh, problem.walls, bed=disc.layer.bed)
    for k, f in enumerate(problem.inflow):
        if ops.dim == 2 and f.segment[0] == f.segment[1]:
            raise ProblemError(f"inflow[{k}].segment: the two end points coincide")
    geom = fv_geometry(mesh, problem.walls, problem.inflow)
    for k, _f in enumerate(problem.inflow):
        if not np.any(geom.inflow == k):
            raise ProblemError(f"inflow[{k}].segment: covers no boundary edge of the mesh")
    dual = dual_cells(mesh, geom)
    reactions = reaction_operators(ops, mesh, problem.walls) if problem.walls else None
    crests = None
    if reactions is not None:
        crests = wall_crests(mesh, problem.walls, mesh_facets(mesh), reactions.frame.normal)
    return FlowSetup(
        problem=problem,
        settings=settings,
        mesh=mesh,
        law=disc.law,
        ops=ops,
        geom=geom,
        solver=solver,
        output_times=_output_times(settings),
        dual=dual,
        discretisation=disc,
        reconstruction=reconstruction(mesh, geom, dual) if settings.order == 2 else None,
        reactions=reactions,
        crests=crests,
    )


def step_on(setup: FlowSetup, h, dt: float, u_star=None, viscosity=None, prescribed=None, prescribed_velocity=None):
    """The velocity step of the run on thickness h over dt, with inertia target u* (default 0) and
    the problem's viscosity law (or ``viscosity``): ``onset.fem.velocity_step.velocity_step``."""
    visc = viscosity or setup.problem.material.viscosity_law
    s = setup.settings
    step = velocity_step(
        setup.ops, setup.mesh, setup.law, visc, h, dt, s.dry_threshold, prescribed, prescribed_velocity
    )
    return step if u_star is None else step.with_target(u_star)


def _output_times(settings: DynamicsSettings) -> np.ndarray:
    interval = settings.output_interval or settings.t_end / 20.0
    n_out = int(math.floor(settings.t_end / interval * (1 + 1e-12)))
    times = interval * np.arange(1, n_out + 1)
    if len(times) == 0 or times[-1] < settings.t_end * (1 - 1e-12):
        times = np.append(times, settings.t_end)
    return times


def initial_state(setup: FlowSetup, h: np.ndarray | None = None) -> FlowState:
    """h0 = cell means of the problem's thickness (or given cell values); u0 uniform on the wet layer."""
    ops = setup.ops
    if h is None:
        disc = setup.discretisation or discretise(setup.problem, setup.mesh)
        h = disc.layer.h_mean
    h = np.asarray(h, dtype=float).copy()
    active = active_nodes(ops, h > setup.settings.dry_threshold)
    u = np.zeros((ops.n_nodes, ops.dim))
    u[active] = np.asarray(setup.settings.initial_velocity[: ops.dim], dtype=float)
    st = FlowState(
        t=0.0,
        step=0,
        h=h,
        u=u,
        warm=setup.solver.initial_warm(ops, u),
        runout=_front(setup, h),
        active=active,
        boundary_outflow=np.zeros(len(setup.geom.c0)),
        wall_reaction=None if setup.reactions is None else np.zeros((ops.dim, len(setup.reactions.wall))),
        external_force=None if setup.reactions is None else np.zeros(ops.dim),
        reached_boundary=_touches_open_boundary(setup, h),
    )
    return replace(st, history=(_record(setup, st, 0.0),))


def total_mass(setup: FlowSetup, h: np.ndarray) -> float:
    """rho sum_T J_T h_T |T| (kg; kg per metre of width in 1D; J = 1 on the plane)."""
    return float(setup.law.density * np.sum(h * _area_factor(setup) * setup.ops.area))


def _front(setup: FlowSetup, h: np.ndarray) -> float:
    wet = h > setup.settings.dry_threshold
    if not np.any(wet):
        return -math.inf
    x1 = setup.mesh.p[0][setup.mesh.t[:, wet]]
    return float(x1.max())


def _touches_open_boundary(setup: FlowSetup, h: np.ndarray) -> bool:
    """Whether a wet cell has a facet on an open boundary (not a wall, not an inflow edge)."""
    geom = setup.geom
    return bool(np.any(h[geom.c0[geom.open]] > setup.settings.dry_threshold))


def _record(setup: FlowSetup, st: FlowState, dt: float) -> dict:
    ops = setup.ops
    hw = wet_thickness(st.h, setup.settings.dry_threshold)
    mass_nodes = setup.law.density * (ops.lumping @ (hw * _area_factor(setup)))
    speed = np.linalg.norm(st.u, axis=1) if ops.bed is None else ops.bed_speed(st.u)  # along the bed
    M = float(mass_nodes.sum())
    mean = (mass_nodes @ st.u) / M if M > 0 else np.zeros(ops.dim)
    # kinetic energy sum_i u_i . M_i u_i / 2: diag(M) on the plane, the facet metric on a bed (|V|^2)
    if ops.bed is None:
        kinetic = float(0.5 * mass_nodes @ (speed * speed))
    else:
        kinetic = 0.5 * setup.law.density * float(np.sum(st.u * _metric(setup)(hw, st.u)))
    return {
        "t": float(st.t),
        "dt": float(dt),
        "step": int(st.step),
        "mass": total_mass(setup, st.h),
        "kinetic_energy": kinetic,
        "max_speed": float(speed[mass_nodes > 0].max(initial=0.0)),
        "mean_velocity": [float(c) for c in mean],
        "front": float(_front(setup, st.h)),
        "velocity_iterations": int(st.last_velocity_iterations),
        "velocity_iterations_total": int(st.velocity_iterations_total),
    }


@dataclass(frozen=True)
class _StepInflow:
    """What the inflow edges do on one step (all None without inflow)."""

    prescribed: np.ndarray | None = None  # (n,) bool nodes with a prescribed velocity
    velocity: np.ndarray | None = None  # (n, dim) u_D (m/s)
    rates: np.ndarray | None = None  # (nf,) mean entering volume rate (m3/s)
    feeding: np.ndarray | None = None  # (nf,) bool facets whose inflow is on


@dataclass(frozen=True)
class _Stage:
    """One transport + velocity stage from (h, u)."""

    transport: object  # TransportStep
    result: VelocityResult
    velocity: np.ndarray  # (n, dim) u^{n+1}, zero if arrested
    arrested: bool
    active: np.ndarray  # (n,) bool: the nodes of the velocity step
    wall_reaction: np.ndarray | None = None  # (dim, n_wall) force on the wall nodes (N)
    external_force: np.ndarray | None = None  # (dim,) weight along the slope minus basal friction (N)


class _Run:
    """Mutable bookkeeping of one simulate() call (not part of the state)."""

    def __init__(self, setup: FlowSetup, st: FlowState, mass_initial: float):
        self.t_wall = time.perf_counter()
        self.wall0 = st.wall_seconds
        self.mass_initial = mass_initial
        bed = setup.ops.bed
        # the wave speed's g_n: per cell on a bed (the inflow's critical depth takes the largest)
        self.g_normal = setup.law.normal_gravity if bed is None else bed.normal_gravity
        self.g_inflow = setup.law.normal_gravity if bed is None else float(np.max(bed.normal_gravity))
        self.state = st


def simulate(
    problem: Problem,
    mesh: Mesh | None = None,
    state: FlowState | None = None,
    setup: FlowSetup | None = None,
    on_step: Callable | None = None,
    on_output: Callable | None = None,
    final_factor: bool = True,
    max_steps: int | None = None,
    fresh: bool | None = None,
) -> SimulationResult:
    """Run the problem's [dynamics] from t = 0 (or from ``state``) to t_end or arrest.

    on_step(state, status) is called after every step (progress bars); on_output(setup, state)
    at every output time (snapshots). Raises VelocityNotConverged if a velocity step fails; the
    exception's ``result`` is the run up to the last completed step (stop reason "failed").
    fresh: whether the run starts at ``state`` (its output is the first; default: no state given)
    rather than continuing from it (a restart)."""
    setup = setup or setup_flow(problem, mesh)
    fresh = state is None if fresh is None else fresh
    st = state or initial_state(setup)
    if isinstance(st.warm, dict):  # a restart: the solver's state as saved
        st = replace(st, warm=setup.solver.warm_from_arrays(st.warm))
    if fresh:
        mass_initial = total_mass(setup, st.h)
    else:
        mass_initial = float(st.history[0]["mass"]) if st.history else total_mass(setup, st.h)
    if fresh and on_output is not None:
        on_output(setup, st)
    run = _Run(setup, st, mass_initial)
    try:
        reason = _time_loop(setup, run, on_step, on_output, max_steps)
    except VelocityNotConverged as exc:
        exc.result = _finish(setup, run, "failed", False)
        raise
    return _finish(setup, run, reason, final_factor)


def _time_loop(setup: FlowSetup, run: _Run, on_step, on_output, max_steps) -> str:
    """Steps until t_end, arrest (with stop_at_arrest), no wet layer left, or max_steps."""
    s = setup.settings
    steps = 0
    while True:
        st = run.state
        if st.t >= s.t_end * (1 - 1e-12):
            return "arrested" if st.arrest_time is not None else "t_end reached"
        if s.stop_at_arrest and st.arrest_time is not None:
            return "arrested"
        if max_steps is not None and steps >= max_steps:
            return "step limit"
        dt, t_out, hit = _proposed_step(setup, st, run.g_normal)
        if not math.isfinite(dt):  # nothing wet is left and no inflow is to come
            run.state = replace(st, history=st.history + (_record(setup, st, 0.0),))
            if on_output is not None:
                on_output(setup, run.state)
            return _emptied_reason(setup, run)
        st, status, hit = _advance(setup, run, dt, t_out, hit)
        run.state = st
        steps += 1
        if on_step is not None:
            on_step(st, status)
        stop = s.stop_at_arrest and st.arrest_time is not None
        if hit or stop or st.t >= s.t_end * (1 - 1e-12):
            st = replace(
                st, output_index=st.output_index + (1 if hit else 0), history=st.history + (_record(setup, st, dt),)
            )
            run.state = st
            if on_output is not None:
                on_output(setup, st)


def _proposed_step(setup: FlowSetup, st: FlowState, g_normal: float):
    """(dt, next output time, whether the step lands on it): CFL, dt_max, outputs, t_end."""
    s, geom, pb = setup.settings, setup.geom, setup.problem
    times = setup.output_times
    t_out = float(times[st.output_index]) if st.output_index < len(times) else s.t_end
    g_in = g_normal if np.ndim(g_normal) == 0 else float(np.max(g_normal))
    fed = inflow_wave_speed(geom, pb.inflow, st.t, g_in, setup.ops.n_cells) if pb.inflow else None
    dt = cfl_time_step(geom, st.h, st.u, s.cfl, g_normal, s.dry_threshold, setup.ops.cell_nodes, fed)
    if not math.isfinite(dt):
        return dt, t_out, False
    if s.dt_max is not None:
        dt = min(dt, s.dt_max)
    hit = dt >= (t_out - st.t) * (1 - 1e-9)
    return (t_out - st.t if hit else dt), t_out, hit


def _emptied_reason(setup: FlowSetup, run: _Run) -> str:
    """No cell is wet any more: the layer has left through the open edges ("left the domain",
    more than half of all the mass that was ever in the domain went out) or thinned below the
    dry threshold inside it ("drained")."""
    st = run.state
    supplied = run.mass_initial + st.mass_inflow
    return "left the domain" if st.mass_outflow > 0.5 * supplied else "drained"


def _inflow_on_step(setup: FlowSetup, st: FlowState, t_new: float, dt: float, g_normal: float) -> _StepInflow:
    pb, geom = setup.problem, setup.geom
    if not pb.inflow:
        return _StepInflow()
    vols = inflow_volumes(geom, pb.inflow, st.t, t_new)
    feeding = vols > 0
    presc, u_in = inflow_velocity(geom, pb.inflow, st.t + 0.5 * dt, feeding, st.h, setup.ops.n_nodes, g_normal)
    return _StepInflow(prescribed=presc, velocity=u_in, rates=vols / dt, feeding=feeding)


def _advance(setup: FlowSetup, run: _Run, dt: float, t_out: float, hit: bool):
    """One step (order 1: one stage; order 2: Heun's two), halving dt until the transport keeps
    h >= 0 and u* a convex combination. Returns (new state, velocity status, landed on t_out)."""
    st, pb = run.state, setup.problem
    pending = bool(pb.inflow) and inflow_pending(setup.geom, pb.inflow, st.t)
    for _ in range(MAX_HALVINGS):
        t_new = t_out if hit else st.t + dt
        inflow = _inflow_on_step(setup, st, t_new, dt, run.g_inflow)
        stage = _stage(setup, st.h, st.u, st.warm, dt, inflow, pending, t_new)
        if stage is not None and setup.settings.order == 2:
            stage = _heun(setup, st, stage, dt, inflow, pending, t_new)
        if stage is not None:
            break
        dt, hit = 0.5 * dt, False
    else:
        raise SolverError(f"dynamics: no time step keeps h >= 0 ({MAX_HALVINGS} halvings of dt)")
    return _next_state(setup, run, st, stage, t_new, dt), stage.result.status, hit


def _stage(setup: FlowSetup, h, u, warm, dt: float, inflow: _StepInflow, pending: bool, time_level: float):
    """Transport from (h, u) over dt, then the velocity step on the new thickness (its velocity at
    ``time_level``, s); None if the transport needs a shorter step."""
    s = setup.settings
    is_open = open_facets(setup.geom, inflow.feeding)
    bed = setup.ops.field
    tr = transport(
        setup.geom, setup.dual, h, u, dt, is_open, inflow.rates, inflow.velocity, setup.reconstruction, bed=bed
    )
    if tr.cell_ratio > 1.0 or tr.node_ratio > 1.0 + 1e-12:
        return None
    visc = setup.problem.material.viscosity_law
    curvature = None if tr.curvature_force is None else setup.law.density * tr.curvature_force
    released = released_nodes(setup.crests, tr.h, setup.ops.cell_nodes, s.dry_threshold)
    step = velocity_step(
        setup.ops,
        setup.mesh,
        setup.law,
        visc,
        tr.h,
        dt,
        s.dry_threshold,
        inflow.prescribed,
        inflow.velocity,
        curvature,
        released,
    )
    ustar = u if s.transport == "none" else transported_velocity(tr, step.active)
    step = replace(step.with_target(ustar), time=float(time_level))
    res = setup.solver.solve(step, warm)
    status = res.status
    limit = ARREST_FACTOR * status.tolerance * status.velocity_scale
    arrested = not pending and bool(np.any(step.wet)) and status.max_speed <= limit
    velocity = np.zeros_like(res.velocity) if arrested else res.velocity
    walls = None, None
    if setup.reactions is not None:
        walls = step_wall_terms(setup.reactions, step, res, _wall_momentum(setup, tr, released), dt)
        if released is not None:  # a released node is free: the wall takes nothing there
            walls[0][:, released[setup.reactions.wall]] = 0.0
    return _Stage(
        transport=tr,
        result=res,
        velocity=velocity,
        arrested=arrested,
        active=step.active,
        wall_reaction=walls[0],
        external_force=walls[1],
    )


def _heun(setup: FlowSetup, st: FlowState, first: _Stage, dt: float, inflow, pending, t_new: float):
    """Order 2 in time: a second stage from the first one's (h1, u1), then the mean of
    (h^n, V^n u^n) and (h2, V2 u2) (Heun's method, strong-stability preserving: h stays >= 0 and
    the mass is conserved). A second stage that is arrested makes the step arrested."""
    res1 = first.result
    second = _stage(setup, first.transport.h, first.velocity, res1.warm, dt, inflow, pending, t_new + dt)
    if second is None:
        return None
    tr1, tr2 = first.transport, second.transport
    h = 0.5 * (st.h + tr2.h)
    metric = _metric(setup)
    V = setup.dual.lumping @ (h * _area_factor(setup))
    momentum = 0.5 * (metric(st.h, st.u) + metric(tr2.h, second.velocity))
    ok = second.active & (V > 0)
    u = np.zeros_like(st.u)
    if not second.arrested and tr2.metric is None:
        u[ok] = momentum[ok] / V[ok, None]
    elif not second.arrested:  # on a bed: u = (metric of the mean h)^-1 (mean covariant momentum)
        A = nodal_metric(setup.ops.field, h * _area_factor(setup), setup.dual.lumping)
        u[ok] = np.linalg.solve(A[ok], momentum[ok][:, :, None])[:, :, 0]
    tr = replace(
        tr2,
        h=h,
        volume=V,
        metric=None,
        fluxes=0.5 * (tr1.fluxes + tr2.fluxes),
        outflow=0.5 * (tr1.outflow + tr2.outflow),
        inflow=0.5 * (tr1.inflow + tr2.inflow),
        boundary_outflow=0.5 * (tr1.boundary_outflow + tr2.boundary_outflow),
    )
    s1, s2 = res1.status, second.result.status
    status = replace(s2, iterations=s1.iterations + s2.iterations, factorisations=s1.factorisations + s2.factorisations)
    result = replace(second.result, status=status)
    # the step's momentum is the mean of the stages': so are its wall reactions and external forces
    walls = [
        None if a is None else 0.5 * (a + b)
        for a, b in ((first.wall_reaction, second.wall_reaction), (first.external_force, second.external_force))
    ]
    return _Stage(
        transport=tr,
        result=result,
        velocity=u,
        arrested=second.arrested,
        active=second.active,
        wall_reaction=walls[0],
        external_force=walls[1],
    )


def _next_state(setup: FlowSetup, run: _Run, st: FlowState, stage: _Stage, t_new: float, dt: float) -> FlowState:
    tr, res = stage.transport, stage.result
    rho = setup.law.density
    status = res.status
    arrest = t_new if stage.arrested and st.arrest_time is None else (st.arrest_time if stage.arrested else None)
    touched = st.reached_boundary or _touches_open_boundary(setup, tr.h) or tr.outflow > 0
    return replace(
        st,
        t=t_new,
        step=st.step + 1,
        h=tr.h,
        u=stage.velocity,
        warm=res.warm,
        mass_inflow=st.mass_inflow + rho * tr.inflow,
        mass_outflow=st.mass_outflow + rho * tr.outflow,
        velocity_iterations_total=st.velocity_iterations_total + status.iterations,
        factorisations=st.factorisations + status.factorisations,
        runout=max(st.runout, _front(setup, tr.h)),
        arrest_time=arrest,
        last_velocity_iterations=status.iterations,
        last_dt=dt,
        active=stage.active,
        wall_seconds=run.wall0 + time.perf_counter() - run.t_wall,
        boundary_outflow=rho * tr.boundary_outflow,
        wall_reaction=stage.wall_reaction,
        external_force=stage.external_force,
        reached_boundary=bool(touched),
        wall_crossing=crossing_volumes(setup.crests, tr.fluxes, dt),
    )


def _area_factor(setup: FlowSetup):
    """J per cell on a bed, 1 on the plane (the mass per projected area is J h)."""
    return 1.0 if setup.ops.bed is None else setup.ops.bed.area_factor


def _metric(setup: FlowSetup):
    """(h, u) -> the momentum per unit density at the nodes: V u on the plane, the covariant
    nodal metric of J h times u on a bed (``dynamics.transport.nodal_metric``)."""
    if setup.ops.bed is None:
        return lambda h, u: (setup.dual.lumping @ h)[:, None] * u
    field, J, lumping = setup.ops.field, setup.ops.bed.area_factor, setup.dual.lumping
    return lambda h, u: np.einsum("nij,nj->ni", nodal_metric(field, h * J, lumping), u)


def _wall_momentum(setup: FlowSetup, tr, released=None) -> np.ndarray:
    """rho (V u)* on the held wall nodes (kg m/s; 0 elsewhere, and with transport = "none", where
    the velocity step starts from u^n and the walls' u^n is 0): the momentum the walls stop."""
    if setup.settings.transport == "none":
        return np.zeros_like(tr.momentum)
    return setup.law.density * np.where(held_nodes(setup.ops, released)[:, None], tr.momentum, 0.0)


def _finish(setup: FlowSetup, run: _Run, reason: str, final_factor: bool) -> SimulationResult:
    st = run.state
    factor = final_safety_factor(setup, st.h) if final_factor else None
    st = replace(st, wall_seconds=run.wall0 + time.perf_counter() - run.t_wall)
    result = SimulationResult(
        setup=setup,
        state=st,
        mass_initial=run.mass_initial,
        final_safety_factor=factor,
        stop_reason=reason,
        reaches_boundary=bool(st.reached_boundary),
    )
    return replace(result, summary=summary_dict(result))


def final_safety_factor(setup: FlowSetup, h: np.ndarray) -> float:
    """P1 safety factor (onset.safety_factor, same mesh) of the wet layer h (dry cells set to 0)."""
    from onset.methods import safety_factor

    hw = wet_thickness(h, setup.settings.dry_threshold)
    if not np.any(hw > 0):
        return math.inf
    res = safety_factor(setup.problem, "p1", mesh=setup.mesh, thickness=MeshThickness(hw, "cell"))
    return float(res.safety_factor)


def summary_dict(result: SimulationResult) -> dict:
    st, setup = result.state, result.setup
    f = result.final_safety_factor
    return {
        "stop_reason": result.stop_reason,
        "reaches_boundary": bool(result.reaches_boundary),
        "arrest_time": st.arrest_time,
        "runout": float(st.runout) if math.isfinite(st.runout) else None,
        "mass_initial": result.mass_initial,
        "mass_final": total_mass(setup, st.h),
        "mass_outflow": st.mass_outflow,
        "mass_inflow": st.mass_inflow,
        "mass_balance_error": total_mass(setup, st.h) - (result.mass_initial + st.mass_inflow - st.mass_outflow),
        "steps": st.step,
        "t_final": st.t,
        "velocity_solver": setup.solver.name,
        "velocity_iterations_total": st.velocity_iterations_total,
        "velocity_iterations_per_step": st.velocity_iterations_total / max(st.step, 1),
        "factorisations": st.factorisations,
        "wall_seconds": st.wall_seconds,
        "final_safety_factor": (None if f is None else (f if math.isfinite(f) else "inf")),
        "min_thickness": float(st.h.min()),
        "dim": int(setup.mesh.p.shape[0]),
        "n_cells": int(setup.ops.n_cells),
        "n_nodes": int(setup.ops.n_nodes),
        "order": int(setup.settings.order),
        "history": list(st.history),
    }
