"""Force of the layer on its walls: during the flow (every step) and at rest.

Reaction of a wall (docs/flow_outputs.md, "Force on a wall"). The velocity step of a time step
on the thickness h^n is, on every free node i (not on a wall), the discrete momentum balance

    M_i (u_i^{n+1} - u*_i) / dt = l_i - (S^T s)_i - b_i tau_i,
    s_T = a_T sigma_T + 4 etabar(h_T) |T| e_T(u^{n+1})          (depth-integrated stress x area)
    l = [G, 0] + div^T P                                          (gravity + pressure, N)

(a_T = h_T |T|, b_i = M_i / rho; S the strain map in norm coordinates, e = S u; the viscous
part is there for a constant viscosity, a power-law one is inside sigma). On a wall node the
velocity is held at 0, the equation is not imposed, and its residual is the force the layer
exerts on the wall there:

    R_i = l_i - (S^T s)_i                                          (N)

(a wall node has no inertia in the scheme: u = u* = 0 there; the friction under it is taken by
the wall). The force on wall k is F_k = sum_i w_ki R_i over its nodes, w_ki = 1 / (number of
walls through node i) (a corner node shared by two walls counts half on each). It is computed
with the shared P1 operators (``onset.fem.p1``) and layer integrals from h^n and the state's
multipliers after the step (``wall_reaction``), and reported in the wall's frame
(``wall_frames``): normal component F . n (N; > 0 pushes the wall along n) and tangential F . t,
with t = (end - start) / |end - start| and n a unit normal: the outward normal of the domain for
a wall on the boundary, otherwise the one pointing downslope (n1 > 0; n2 > 0 if n1 = 0). In 1D
the wall is a point, n = +-e1 (outward at an end, downslope inside), and there is no t.

Summing the balance over all nodes (S and div vanish on translations):

    sum_k F_k = sum_i G_i e1 - sum_i b_i tau_i - sum_i M_i (u_i^{n+1} - u*_i) / dt,

the momentum balance of the whole layer. ``momentum_balance`` evaluates its right side
independently of the wall nodes with the momentum P^n = rho sum_i b_i(h^n) u_i^n of the states
(and the momentum carried out through open edges): at rest it is the weight along the slope
minus the basal friction the layer carries; during the flow it differs from sum_k F_k by the
momentum the transport step loses or gains (P^n against sum_i M_i u*_i), which is what the check
measures (docs/flow_outputs.md gives the figures).

At rest (``wall_forces``) one extra ALG2 solve from rest (u* = 0, tolerance 1e-7, warm-started
from the state's multipliers) gives accurate multipliers, and two estimates: the nodal reaction
above (``WallForce.nodal``) and the facet tractions of the cells beside the wall,
-(N'_T - pbar_T I) n_T |e| with (N'_11, N'_22, 2 N'_12)_T = h_T E^T sigma_T, pbar_T = P_T / |T|
(``WallForce.traction``; 1D: nodal = traction + G_wall). The two agree as the mesh is refined;
the nodal one converges smoothly and is the figure reported. A layer at rest is statically
indeterminate: the multipliers are the equilibrium field the flow selected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from onset.fem import layer_integrals
from onset.fem.p1 import divergence_matrix, lumping_matrix, nodal_sum, strain_blocks
from onset.mesh import Mesh, cell_measures, mesh_facets
from onset.mesh.walls import facets_on_node_sets, wall_node_lists
from onset.model import MeshThickness, Wall
from onset.model.constitutive import shallow_norm_map


@dataclass(frozen=True)
class WallFrame:
    """Unit normal and tangent of every wall (see the module docstring) and the node shares."""

    normal: np.ndarray  # (n_walls, dim)
    tangent: np.ndarray  # (n_walls, dim); zero in 1D
    share: sp.csr_matrix  # (n_walls, n_nodes): w_ki = 1 / (walls through node i) on wall k's nodes
    length: np.ndarray  # (n_walls,) m (1 in 1D)


@dataclass(frozen=True)
class ReactionOperators:
    """The P1 maps the reaction needs, built once per mesh; ``*_wall`` rows: the wall nodes only."""

    strain: sp.csr_matrix  # (n_strain m, dim n)
    lumping: sp.csr_matrix  # (n, m)
    area: np.ndarray  # (m,)
    frame: WallFrame
    dim: int
    wall: np.ndarray  # (n_w,) indices of the nodes on a wall
    strain_T_wall: sp.csr_matrix  # (dim n_w, n_strain m): rows of S^T at the wall dofs
    divergence_T_wall: sp.csr_matrix  # (dim n_w, m)
    lumping_wall: sp.csr_matrix  # (n_w, m)
    share_wall: sp.csr_matrix  # (n_walls, n_w)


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


def reaction_operators(mesh: Mesh, walls: tuple[Wall, ...]) -> ReactionOperators:
    strain = sp.vstack(strain_blocks(mesh)).tocsr()
    div = divergence_matrix(mesh)
    lump = lumping_matrix(mesh)
    frame = wall_frames(mesh, walls)
    dim, n = mesh.p.shape
    wall = np.flatnonzero(np.asarray(frame.share.sum(axis=0)).ravel() > 0)
    dofs = np.concatenate([wall + k * n for k in range(dim)])
    return ReactionOperators(
        strain=strain,
        lumping=lump,
        area=cell_measures(mesh),
        frame=frame,
        dim=dim,
        wall=wall,
        strain_T_wall=strain.T.tocsr()[dofs],
        divergence_T_wall=div.T.tocsr()[dofs],
        lumping_wall=lump[wall],
        share_wall=frame.share[:, wall].tocsr(),
    )


def wet_thickness(h: np.ndarray, dry_threshold: float) -> np.ndarray:
    """h on the cells of the velocity problem (h > dry threshold), 0 elsewhere (m)."""
    return np.where(h > dry_threshold, h, 0.0)


def wall_load(law, rops: ReactionOperators, hw: np.ndarray) -> np.ndarray:
    """l at the wall nodes, (dim, n_w) (N), for a thickness constant in every cell (P0):
    G_i = rho g sin(theta) sum_T h_T |T| / nv,  P_T = pbar(h_T) |T|,  l = [G, 0] + div^T P
    (what ``onset.fem.layer_integrals`` gives for a P0 thickness, in closed form: the quadrature
    of a constant is exact)."""
    P = law.depth_integrated_pressure(hw) * rops.area
    load = (rops.divergence_T_wall @ P).reshape(rops.dim, -1)
    load[0] += law.downslope_weight * (rops.lumping_wall @ hw)
    return load


def wall_nodal_reaction(
    setup, rops: ReactionOperators, h: np.ndarray, sigma: np.ndarray, u: np.ndarray, wall_momentum=None, dt=None
) -> np.ndarray:
    """R_i = l_i(h) - (S^T s)_i + P*_i / dt on the wall nodes ``rops.wall``, (dim, n_w) (N) (module
    docstring).

    h: the thickness the velocity step was solved on (m, per cell: h^{n+1} of the step), sigma
    (n_strain, m) its multipliers, u (n, dim) its velocity; wall_momentum (n, dim) (kg m/s): the
    momentum the transport brought to the wall nodes in the step, which the wall stops (their
    velocity is held at 0), over the step dt (s)."""
    law = setup.law
    hw = wet_thickness(h, setup.settings.dry_threshold)
    m = len(h)
    stress = (hw * rops.area)[None, :] * sigma
    if setup.problem.material.viscosity_law.kind == "constant":
        e = (rops.strain @ u.T.ravel()).reshape(-1, m)
        stress = stress + (4.0 * law.shallow_viscosity(hw) * rops.area)[None, :] * e
    internal = (rops.strain_T_wall @ stress.ravel()).reshape(rops.dim, -1)
    R = wall_load(law, rops, hw) - internal
    if wall_momentum is not None and dt:
        R = R + np.asarray(wall_momentum)[rops.wall].T / dt
    return R


def wall_reaction(
    setup, rops: ReactionOperators, h: np.ndarray, sigma: np.ndarray, u: np.ndarray, wall_momentum=None, dt=None
) -> np.ndarray:
    """F_k (n_walls, dim) (N): the force of the layer on every wall (module docstring)."""
    return np.asarray(rops.share_wall @ wall_nodal_reaction(setup, rops, h, sigma, u, wall_momentum, dt).T)


def step_wall_terms(setup, rops: ReactionOperators, h, sigma, tau, u, wall_momentum, dt: float):
    """(R, E) of one velocity stage: the force on the wall nodes R (dim, n_w) (N), with the momentum
    the walls stopped, and the external force E = G(h) e1 - sum_i b_i(h) tau_i (dim,) (N) of the stage."""
    law = setup.law
    hw = wet_thickness(h, setup.settings.dry_threshold)
    E = -(np.asarray(tau) * (rops.lumping @ hw)[None, :]).sum(axis=1)
    E[0] += law.downslope_weight * float(hw @ rops.area)
    return wall_nodal_reaction(setup, rops, h, sigma, u, wall_momentum, dt), E


def frame_components(frame: WallFrame, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F . n, F . t) per wall (N)."""
    return np.einsum("kd,kd->k", F, frame.normal), np.einsum("kd,kd->k", F, frame.tangent)


def momentum(setup, rops: ReactionOperators, h: np.ndarray, u: np.ndarray) -> np.ndarray:
    """P = rho sum_i b_i(h) u_i (dim,) (kg m/s): the lumped momentum of the wet layer."""
    b = rops.lumping @ wet_thickness(h, setup.settings.dry_threshold)
    return setup.law.density * (b @ u)


def momentum_balance(
    setup, rops, h_old, u_old, state, dt: float, boundary_open=None, mass: str = "after"
) -> np.ndarray:
    """G(h^{n+1}) e1 - sum_i b_i(h^{n+1}) tau_i - (P^{n+1} - P^n) / dt - (momentum out through open
    edges) (dim,) (N): what the walls must take for the layer's momentum to balance over a step
    (module docstring); ``state`` is the state after the step, (h_old, u_old) the one before. The
    velocity step is solved on h^{n+1} (state.h), so its loads and basal friction are those of h^{n+1}.

    P^n = rho sum_i b_i(h^n) u_i^n and P^{n+1} = rho sum_i b_i(h^{n+1}) u_i^{n+1} (mass = "after":
    the transport carries the momentum conservatively, so P^{n+1} - P^n is the impulse of the
    forces and of the outflow); mass = "solve": rho sum_i b_i(h^{n+1}) (u_i^{n+1} - u_i^n), the
    inertia term of the velocity step itself when it starts from u^n (transport = "none")."""
    law = setup.law
    hw = wet_thickness(state.h, setup.settings.dry_threshold)
    external = getattr(state, "external_force", None)  # the step's own (the mean of Heun's stages)
    if external is None:
        external = -(np.asarray(state.tau) * (rops.lumping @ hw)[None, :]).sum(axis=1)
        external[0] += law.downslope_weight * float(hw @ rops.area)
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
    basal: np.ndarray  # (dim,) sum_i b_i tau_i (N): basal friction carried by the layer
    max_speed: float  # of the rest solve (m/s)
    iterations: int
    yield_ratio: float  # max_T |sigma_T| a_T / (2 K_T): the yield condition (<= 1: admissible)
    friction_ratio: float  # max_i |b_i tau_i| / F_i         (<= 1)
    normal: np.ndarray  # (n_walls,) nodal . n (N)
    tangential: np.ndarray  # (n_walls,) nodal . t (N)


def membrane_stress(h: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """N' (m, dim, dim) (N/m) of the multipliers sigma (n_strain, m) on cells of thickness h:
    (N'_11, N'_22, 2 N'_12) = h E^T sigma in 2D, N'_11 = h sigma in 1D (module docstring)."""
    if sigma.shape[0] == 1:
        return (h * sigma[0])[:, None, None]
    n11, n22, two_n12 = h[None, :] * (shallow_norm_map().T @ sigma)
    return np.stack([np.stack([n11, 0.5 * two_n12], -1), np.stack([0.5 * two_n12, n22], -1)], -2)


def rest_multipliers(setup, state, dt: float | None = None, tolerance: float = 1e-7, max_iterations: int = 50000):
    """ALG2 from rest (u* = 0) on the state's thickness, warm-started from its multipliers.

    Raises ValueError if the layer is not at rest (speed above 10 * tolerance * g dt)."""
    from .alg2 import build_step, solve_velocity

    s = setup.settings
    dt = dt or getattr(state, "last_dt", 0.0) or 0.01
    visc = setup.problem.material.viscosity_law
    system = build_step(setup.ops, setup.mesh, state.h, dt, setup.law, visc, s.dry_threshold, s.alg2.penalty)
    res = solve_velocity(
        system,
        setup.ops,
        np.zeros_like(state.u),
        setup.law,
        visc,
        tolerance,
        max_iterations,
        sigma0=state.sigma,
        tau0=state.tau,
        q0=state.q,
        z0=np.zeros_like(state.z),
    )
    if res.status.max_speed > 10.0 * tolerance * res.status.velocity_scale:
        raise ValueError(f"wall force: the layer is not at rest (max speed {res.status.max_speed:.3g} m/s)")
    return system, res


def wall_forces(setup, state, walls: tuple[Wall, ...] | None = None, tolerance: float = 1e-7) -> WallForce:
    """Both estimates of the force on every wall of a layer at rest (default: the problem's walls)."""
    walls = setup.problem.walls if walls is None else walls
    rops = reaction_operators(setup.mesh, walls)
    system, res = rest_multipliers(setup, state, tolerance=tolerance)
    hw = np.where(system.wet, state.h, 0.0)
    nodal = wall_reaction(setup, rops, hw, res.sigma, np.zeros_like(state.u))
    layer = layer_integrals(setup.mesh, MeshThickness(hw, "cell"), setup.law)
    K, P, G = layer.K, layer.P, nodal_sum(setup.mesh, layer.G)
    F = nodal_sum(setup.mesh, layer.F)
    traction = _facet_tractions(setup.mesh, walls, hw, res.sigma, P, rops.area, system.wet)
    b_full = rops.lumping @ hw
    basal = (res.tau * b_full[None, :]).sum(axis=1)
    driving = np.zeros(rops.dim)
    driving[0] = G.sum()
    wc, act = np.flatnonzero(system.wet), np.flatnonzero(system.active)
    sig_norm = np.linalg.norm(res.sigma[:, wc], axis=0)  # dual of a_T sigma.e <= 2 K_T |e|
    yield_ratio = float(np.max(sig_norm * hw[wc] * rops.area[wc] / np.maximum(2.0 * K[wc], 1e-300), initial=0.0))
    fr = np.linalg.norm(res.tau[:, act], axis=0) * b_full[act]
    friction_ratio = float(np.max(fr / np.maximum(F[act], 1e-300), initial=0.0))
    normal, tangential = frame_components(rops.frame, nodal)
    return WallForce(
        nodal=nodal,
        traction=traction,
        wall_length=rops.frame.length if rops.dim == 2 else np.ones(len(walls)),
        driving=driving,
        basal=basal,
        max_speed=res.status.max_speed,
        iterations=res.status.iterations,
        yield_ratio=yield_ratio,
        friction_ratio=friction_ratio,
        normal=normal,
        tangential=tangential,
    )


def _facet_tractions(mesh, walls, hw, sigma, P, area, wet) -> np.ndarray:
    """sum over the facets of each wall and the wet cells beside them of -(N'_T - pbar_T I) n_T |e|."""
    dim = mesh.p.shape[0]
    pbar = np.divide(P, area, out=np.zeros(len(P)), where=area > 0)
    N = membrane_stress(hw, sigma) - pbar[:, None, None] * np.eye(dim)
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
