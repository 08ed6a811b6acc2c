"""Force of the layer on its walls: during the flow (every step) and at rest.

Reaction of a wall (docs/flow_outputs.md, "Force on a wall"). The velocity step of a time step
on the thickness h^n is, on every free node i (not on a wall), the discrete momentum balance

    M_i (u_i^{n+1} - u*_i) / dt = l_i - (S^T s)_i - b_i,
    s_T = |T| n_T                                                 (depth-integrated stress x area)
    l = [G, 0] + div^T P                                          (gravity + pressure, N)

(n_T the membrane stress and b_i the basal shear of the solver's result, ``dynamics.velocity``;
S the strain map in norm coordinates). On a wall node the
velocity is held at 0, the equation is not imposed, and its residual is the force the layer
exerts on the wall there:

    R_i = l_i - (S^T s)_i                                          (N)

(a wall node has no inertia in the scheme: u = u* = 0 there; the friction under it is taken by
the wall). The force on wall k is F_k = sum_i w_ki R_i over its nodes, w_ki = 1 / (number of
walls through node i) (a corner node shared by two walls counts half on each). It is computed
with the shared P1 operators and the step's load (``onset.fem.velocity_step``) and the
physical result of the velocity step (``wall_reaction``), independent of the solver, and reported in the wall's frame
(``wall_frames``): normal component F . n (N; > 0 pushes the wall along n) and tangential F . t,
with t = (end - start) / |end - start| and n a unit normal: the outward normal of the domain for
a wall on the boundary, otherwise the one pointing downslope (n1 > 0; n2 > 0 if n1 = 0). In 1D
the wall is a point, n = +-e1 (outward at an end, downslope inside), and there is no t.

Summing the balance over all nodes (S and div vanish on translations):

    sum_k F_k = sum_i G_i e1 - sum_i b_i - sum_i M_i (u_i^{n+1} - u*_i) / dt,

the momentum balance of the whole layer. ``momentum_balance`` evaluates its right side
independently of the wall nodes with the momentum P^n = rho sum_i V_i(h^n) u_i^n of the states (V = lumping @ hw)
(and the momentum carried out through open edges): at rest it is the weight along the slope
minus the basal friction the layer carries; during the flow it differs from sum_k F_k by the
momentum the transport step loses or gains (P^n against sum_i M_i u*_i), which is what the check
measures (docs/flow_outputs.md gives the figures).

At rest (``wall_forces``) one extra solve from rest (u* = 0, tolerance 1e-7, with the run's
solver warm-started from the state) gives an accurate stress, and two estimates: the nodal
reaction above (``WallForce.nodal``) and the facet tractions of the cells beside the wall,
-(N'_T - pbar_T I) n_T |e| with (N'_11, N'_22, 2 N'_12)_T = E^T n_T, pbar_T = P_T / |T|
(``WallForce.traction``; 1D: nodal = traction + G_wall). The two agree as the mesh is refined;
the nodal one converges smoothly and is the figure reported. A layer at rest is statically
indeterminate: the stress is the equilibrium field the flow (and the solver) selected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from onset.fem.velocity_step import P1Operators, VelocityStep, velocity_step, wet_thickness
from onset.mesh import Mesh, mesh_facets
from onset.mesh.walls import facets_on_node_sets, wall_node_lists
from onset.model import Wall
from onset.model.constitutive import shallow_norm_map

from .solvers import velocity_solver
from .velocity import VelocityResult


@dataclass(frozen=True)
class WallFrame:
    """Unit normal and tangent of every wall (see the module docstring) and the node shares."""

    normal: np.ndarray  # (n_walls, dim)
    tangent: np.ndarray  # (n_walls, dim); zero in 1D
    share: sp.csr_matrix  # (n_walls, n_nodes): w_ki = 1 / (walls through node i) on wall k's nodes
    length: np.ndarray  # (n_walls,) m (1 in 1D)


@dataclass(frozen=True)
class ReactionOperators:
    """What the reaction needs besides the shared P1 operators, built once per mesh and walls."""

    area: np.ndarray  # (m,) cell measures
    frame: WallFrame
    dim: int
    wall: np.ndarray  # (n_w,) indices of the nodes on a wall
    dofs: np.ndarray  # (dim n_w,) their dofs (component-major)
    strain_T_wall: sp.csr_matrix  # (dim n_w, n_strain m): rows of S^T at the wall dofs
    share_wall: sp.csr_matrix  # (n_walls, n_w)
    lumping: sp.csr_matrix  # (n, m) the shared lumping


def wall_frames(mesh: Mesh, walls: tuple[Wall, ...]) -> WallFrame:
    """Normals, tangents and node shares of the walls (orientation: module docstring)."""
    dim, n = mesh.p.shape[0], mesh.p.shape[1]
    lists = wall_node_lists(mesh, walls)  # (sparse: walls x nodes dense was quadratic in memory)
    rows = np.repeat(np.arange(len(walls)), [len(x) for x in lists])
    cols = np.concatenate(lists) if lists else np.zeros(0, dtype=int)
    on = sp.csr_matrix((np.ones(len(cols)), (rows, cols)), shape=(len(walls), n))
    count = np.asarray(on.sum(axis=0)).ravel()
    share = sp.csr_matrix(on.multiply(1.0 / np.maximum(count, 1)[None, :]))
    normal, tangent = np.zeros((len(walls), dim)), np.zeros((len(walls), dim))
    length = np.ones(len(walls))
    fac = mesh_facets(mesh)
    boundary = np.flatnonzero(fac.boundary)
    x_lo, x_hi = mesh.p[0].min(), mesh.p[0].max()
    for k, w in enumerate(walls):
        if dim == 1:
            normal[k, 0] = -1.0 if math.isclose(w.start[0], x_lo, abs_tol=1e-9 * (x_hi - x_lo)) else 1.0
            continue
        d = np.subtract(w.end, w.start)
        length[k] = float(np.hypot(*d))
        tangent[k] = d / length[k]
        nk = np.array([tangent[k, 1], -tangent[k, 0]])
        mine = boundary[np.all(np.isin(fac.nodes[boundary], lists[k]), axis=1)]  # boundary facets on wall k
        outward = fac.normal[mine].sum(axis=0)
        ref = outward if np.any(mine) else np.array([1.0, 0.0]) if abs(nk[0]) > 1e-12 else np.array([0.0, 1.0])
        normal[k] = nk if nk @ ref >= 0 else -nk
    return WallFrame(normal=normal, tangent=tangent, share=share, length=length)


def reaction_operators(ops: P1Operators, mesh: Mesh, walls: tuple[Wall, ...]) -> ReactionOperators:
    """The wall rows of the shared operators ``ops`` and the walls' frames."""
    frame = wall_frames(mesh, walls)
    wall = np.flatnonzero(np.asarray(frame.share.sum(axis=0)).ravel() > 0)
    dofs = np.concatenate([wall + k * ops.n_nodes for k in range(ops.dim)])
    return ReactionOperators(
        area=ops.area,
        frame=frame,
        dim=ops.dim,
        wall=wall,
        dofs=dofs,
        strain_T_wall=ops.strain.T.tocsr()[dofs],
        share_wall=frame.share[:, wall].tocsr(),
        lumping=ops.lumping,
    )


def wall_nodal_reaction(
    rops: ReactionOperators, load: np.ndarray, membrane: np.ndarray, wall_momentum=None, dt=None
) -> np.ndarray:
    """R_i = l_i - (S^T (|T| n))_i + P*_i / dt on the wall nodes ``rops.wall``, (dim, n_w) (N)
    (module docstring).

    load (dim n,): the step's l (N); membrane (n_strain, m): the membrane stress n_T of its
    result (N/m); wall_momentum (n, dim) (kg m/s): the momentum the transport brought to the
    wall nodes in the step, which the wall stops (their velocity is held at 0), over the step dt (s)."""
    internal = (rops.strain_T_wall @ (membrane * rops.area[None, :]).ravel()).reshape(rops.dim, -1)
    R = np.asarray(load)[rops.dofs].reshape(rops.dim, -1) - internal
    if wall_momentum is not None and dt:
        R = R + np.asarray(wall_momentum)[rops.wall].T / dt
    return R


def wall_reaction(
    rops: ReactionOperators, load: np.ndarray, membrane: np.ndarray, wall_momentum=None, dt=None
) -> np.ndarray:
    """F_k (n_walls, dim) (N): the force of the layer on every wall (module docstring)."""
    return np.asarray(rops.share_wall @ wall_nodal_reaction(rops, load, membrane, wall_momentum, dt).T)


def external_force(step: VelocityStep, result: VelocityResult) -> np.ndarray:
    """E = sum_i G_i - sum_i b_i (dim,) (N): the weight along the slope minus the basal shear (on a
    bed the load's x2 component too), plus the net force of the lake balance taken off the load
    (``VelocityStep.lake_force``; onset.fem.lake)."""
    E = -result.basal.sum(axis=1) + step.lake_force()
    E[0] += float(step.gravity_load.sum())
    if step.bed is not None and len(E) > 1:
        E[1] += float(step.bed.gravity_load_x2.sum())
    return E


def step_wall_terms(rops: ReactionOperators, step: VelocityStep, result: VelocityResult, wall_momentum, dt: float):
    """(R, E) of one velocity stage: the force on the wall nodes R (dim, n_w) (N), with the momentum
    the walls stopped, and the external force E (dim,) (N) of the stage."""
    return wall_nodal_reaction(rops, step.load, result.membrane, wall_momentum, dt), external_force(step, result)


def frame_components(frame: WallFrame, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F . n, F . t) per wall (N)."""
    return np.einsum("kd,kd->k", F, frame.normal), np.einsum("kd,kd->k", F, frame.tangent)


def momentum(setup, rops: ReactionOperators, h: np.ndarray, u: np.ndarray) -> np.ndarray:
    """P = rho sum_i V_i(h) u_i (dim,) (kg m/s): the lumped momentum of the wet layer (V = lumping @ hw)."""
    b = rops.lumping @ wet_thickness(h, setup.settings.dry_threshold)
    return setup.law.density * (b @ u)


def momentum_balance(
    setup, rops, h_old, u_old, state, dt: float, boundary_open=None, mass: str = "after"
) -> np.ndarray:
    """E - (P^{n+1} - P^n) / dt - (momentum out through open
    edges) (dim,) (N): what the walls must take for the layer's momentum to balance over a step
    (module docstring); ``state`` is the state after the step, (h_old, u_old) the one before, E its
    ``external_force`` (the weight along the slope minus the basal shear of the velocity step, solved
    on h^{n+1}: the mean of Heun's stages for order 2).

    P^n = rho sum_i V_i(h^n) u_i^n and P^{n+1} = rho sum_i V_i(h^{n+1}) u_i^{n+1} (mass = "after":
    the transport carries the momentum conservatively, so P^{n+1} - P^n is the impulse of the
    forces and of the outflow); mass = "solve": rho sum_i V_i(h^{n+1}) (u_i^{n+1} - u_i^n), the
    inertia term of the velocity step itself when it starts from u^n (transport = "none")."""
    law = setup.law
    hw = wet_thickness(state.h, setup.settings.dry_threshold)
    external = state.external_force
    if mass == "solve":
        dP = law.density * ((rops.lumping @ hw) @ (state.u - u_old))
    else:
        dP = momentum(setup, rops, state.h, state.u) - momentum(setup, rops, h_old, u_old)
    out = np.zeros(rops.dim)
    if boundary_open is not None:  # (facets, open mask): upwind momentum flux rho h (u.n)+ |e| u
        fac, is_open = boundary_open
        ho = wet_thickness(h_old, setup.settings.dry_threshold)
        ue = u_old[fac.nodes[is_open]].mean(axis=1)
        un = np.maximum(np.einsum("fd,fd->f", ue, fac.normal[is_open]), 0.0)
        out = law.density * ((ho[fac.cells[is_open, 0]] * un * fac.measure[is_open]) @ ue)
    return external - dP / dt - out


# ----------------------------------------------------------------------------- at rest


@dataclass(frozen=True)
class WallForce:
    """Force of the layer on each wall at rest (N), from the nodal residuals and the facet tractions."""

    nodal: np.ndarray  # (n_walls, dim) N
    traction: np.ndarray  # (n_walls, dim) N
    wall_length: np.ndarray  # (n_walls,) m
    driving: np.ndarray  # (dim,) sum_i G_i e1 (N): weight of the layer along the slope
    basal: np.ndarray  # (dim,) sum_i b_i (N): basal shear carried by the layer
    max_speed: float  # of the rest solve (m/s)
    iterations: int
    yield_ratio: float  # max_T |n_T| |T| / (2 K_T): the yield condition (<= 1: admissible)
    friction_ratio: float  # max_i |b_i| / F_i         (<= 1)
    normal: np.ndarray  # (n_walls,) nodal . n (N)
    tangential: np.ndarray  # (n_walls,) nodal . t (N)


def membrane_stress(membrane: np.ndarray) -> np.ndarray:
    """N' (m, dim, dim) (N/m) of the membrane stress n (n_strain, m) in norm coordinates:
    (N'_11, N'_22, 2 N'_12) = E^T n in 2D, N'_11 = n in 1D (module docstring)."""
    if membrane.shape[0] == 1:
        return membrane[0][:, None, None]
    n11, n22, two_n12 = shallow_norm_map().T @ membrane
    return np.stack([np.stack([n11, 0.5 * two_n12], -1), np.stack([0.5 * two_n12, n22], -1)], -2)


def rest_solve(setup, state, dt: float | None = None, tolerance: float = 1e-7, max_iterations: int = 50000):
    """(step, result): the run's velocity solver from rest (u* = 0) on the state's thickness at
    ``tolerance``, warm-started from the state (``solver.at_rest``).

    Raises ValueError if the layer is not at rest (speed above 10 * tolerance * g dt)."""
    s = setup.settings
    dt = dt or getattr(state, "last_dt", 0.0) or 0.01
    solver = velocity_solver(replace(s.velocity, tolerance=tolerance, max_iterations=max_iterations))
    visc = setup.problem.material.viscosity_law
    step = velocity_step(setup.ops, setup.mesh, setup.law, visc, state.h, dt, s.dry_threshold)
    warm = state.warm if not isinstance(state.warm, dict) else solver.warm_from_arrays(state.warm)
    res = solver.solve(step, solver.at_rest(warm))
    if res.status.max_speed > 10.0 * tolerance * res.status.velocity_scale:
        raise ValueError(f"wall force: the layer is not at rest (max speed {res.status.max_speed:.3g} m/s)")
    return step, res


def wall_forces(setup, state, walls: tuple[Wall, ...] | None = None, tolerance: float = 1e-7) -> WallForce:
    """Both estimates of the force on every wall of a layer at rest (default: the problem's walls)."""
    walls = setup.problem.walls if walls is None else walls
    rops = reaction_operators(setup.ops, setup.mesh, walls)
    step, res = rest_solve(setup, state, tolerance=tolerance)
    nodal = wall_reaction(rops, step.load, res.membrane)
    traction = _facet_tractions(setup.mesh, walls, res.membrane, step.pressure, rops.area, step.wet)
    driving = step.lake_force()
    driving[0] += float(step.gravity_load.sum())
    if step.bed is not None and rops.dim > 1:
        driving[1] += float(step.bed.gravity_load_x2.sum())
    wc, act = np.flatnonzero(step.wet), np.flatnonzero(step.active)
    stress = np.linalg.norm(res.membrane[:, wc], axis=0) * rops.area[wc]  # dual of s.e <= 2 K_T |e|
    yield_ratio = float(np.max(stress / np.maximum(step.plastic[wc], 1e-300), initial=0.0))
    basal = res.basal[:, act]
    if step.bed is not None:  # the shear in the nodes' tangent frames: W^-T of the nodal force
        W = setup.ops.field.speed[act]
        basal = np.linalg.solve(np.swapaxes(W, 1, 2), basal.T[:, :, None])[:, :, 0].T
    fr = np.linalg.norm(basal, axis=0)
    friction_ratio = float(np.max(fr / np.maximum(step.friction[act], 1e-300), initial=0.0))
    normal, tangential = frame_components(rops.frame, nodal)
    return WallForce(
        nodal=nodal,
        traction=traction,
        wall_length=rops.frame.length if rops.dim == 2 else np.ones(len(walls)),
        driving=driving,
        basal=res.basal.sum(axis=1),
        max_speed=res.status.max_speed,
        iterations=res.status.iterations,
        yield_ratio=yield_ratio,
        friction_ratio=friction_ratio,
        normal=normal,
        tangential=tangential,
    )


def _facet_tractions(mesh, walls, membrane, P, area, wet) -> np.ndarray:
    """sum over the facets of each wall and the wet cells beside them of -(N'_T - pbar_T I) n_T |e|."""
    dim = mesh.p.shape[0]
    pbar = np.divide(P, area, out=np.zeros(len(P)), where=area > 0)
    N = membrane_stress(membrane) - pbar[:, None, None] * np.eye(dim)
    fac = mesh_facets(mesh)
    out = np.zeros((len(walls), dim))
    on_walls = facets_on_node_sets(fac.nodes, mesh.p.shape[1], wall_node_lists(mesh, walls))
    for k, mine in enumerate(on_walls):
        for side, sign in ((0, 1.0), (1, -1.0)):
            cells = fac.cells[mine, side]
            sel = mine[(cells >= 0) & wet[np.maximum(cells, 0)]]
            cells = fac.cells[:, side]
            nrm = sign * fac.normal[sel]  # out of the cell
            out[k] -= np.einsum("fij,fj,f->i", N[cells[sel]], nrm, fac.measure[sel])
    return out
