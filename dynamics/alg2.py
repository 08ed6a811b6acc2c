"""The ALG2 velocity solver (``solver = "alg2"``): the step of ``onset.fem.velocity_step`` by
decomposition-coordination (augmented Lagrangian), behind the protocol of ``dynamics.velocity``.

With q_T = e_T(v), z_i = v_i, multipliers sigma_T, tau_i and penalty weights a_T = hw_T |T|
(r, Pa s) and b_i = (lumping @ hw)_i (r_f, kg/(m3 s)):

    v-step:  [M/dt + S^T diag(4 etabar |T| + r a) S + r_f diag(b)] v
                = M u*/dt + l - S^T (a sigma) + r S^T (a q) - b tau + r_f b z
             (S: the strain map e = S v on the active dofs; LDL^T by QDLDL, ``factorise``)
    q-step:  y = e(v) + sigma / r,   q = y max(0, 1 - 2 K_T / (a_T r |y|))   (or the power-law solve)
    z-step:  w = v + tau / r_f,      z = w max(0, 1 - F_i / (b_i r_f |w|))
    update:  sigma += r (e(v) - q),  tau += r_f (v - z)

The physical result: the membrane stress n_T = hw_T sigma_T + 4 etabar e_T(v) (the viscous part
for a constant viscosity; a power-law one is inside sigma) and the basal shear b_i tau_i.

Stopping test: an estimate of the velocity error the step lets into the flow, in m/s,

    err = 4 (l |e(v) - q| + |v - z| + |dt R_q / M| + |dt R_z / M|),
    R_q = r S^T a (q - q_old),  R_z = r_f b (z - z_old)   (N)

(|.| mass-weighted RMS over the wet cells / active nodes; l the mean cell size). The last two
terms are the velocity change the residual force R = R_q + R_z of the v-step optimality causes
through the inertia (v solves Phi's optimality system up to R, with sigma, tau admissible
multipliers after the shrinks); the first two are the primal infeasibilities in velocity units;
the factor 4 (ERROR_SAFETY) covers the ratio of the true error to the sum measured in flowing
states (docs/dynamics_scheme.md, section 6, with the one case it does not cover and why the
rigorous bound is not the test). The step is converged when err <= tolerance * U with U = g dt:
the error is then a fixed fraction of what one step does, so over a run of duration T it adds up
to at most tolerance * g * T whatever the time step. A step that does not converge in
max_iterations raises ``Alg2NotConverged``; it is never returned as a result.

Acceleration (option ``accelerate``, default on): the v-step uses Nesterov extrapolations of
(q, z, sigma, tau) with restart (``_Acceleration``; Goldstein et al. 2014); the residual force of
the estimate is measured against the extrapolated q, z the v-step used, and the returned iterate
is the plain one.

Penalties (unless the option ``penalty`` fixes r, Pa s, and r_f = r / l^2): r = f_q rho l^2 / dt,
r_f = f_f rho / dt, the factors carried from step to step in the warm state and adapted by
residual balancing within a step (strain and friction separately, at iterations 8, 16, 32, ...,
at most MAX_REFACTORISATIONS changes a step): the minimiser does not depend on r, only the number
of iterations does. The factorisation is kept in the warm state and reused while h, dt, the
prescribed nodes and the penalties do not change (a layer at rest); a new matrix of the same
pattern is refactorised numerically only (the symbolic analysis kept). The pattern is laid out on
the wet cells and a ring of dry ones (``_layout``: zero weights on the dry cells, identity rows on
their inactive nodes, whose velocity is then exactly 0), so it survives a front that moves within
the ring.

Warm start: the last step's (sigma, tau, q, z), with the option ``extrapolate`` moved on in time
along their rate of change over the last step (``Alg2Warm.predicted``).

Prescribed velocities (inflow edges): on the prescribed nodes D, v = v_D is an inhomogeneous
Dirichlet condition. The v-step matrix H over the active dofs is split into free (F) and
prescribed (D) blocks and only H_FF is factorised (SPD); every iteration solves
H_FF v_F = rhs_F - H_FD v_D and sets v_D. The q-step and z-step act on the whole field: the strain
of a cell touching D contains v_D, and the z-step on D converges in two iterations to z_D = v_D
(b tau_D = the friction the prescribed nodes carry).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import qdldl
import scipy.sparse as sp

from onset.fem.velocity_step import P1Operators, VelocityStep
from onset.model import ProblemError, VelocitySettings

from .velocity import VelocityNotConverged, VelocityResult, VelocityStatus
from .viscosity import plastic_shrink, power_law_shrink

# initial penalties r = f_q rho l^2 / dt (Pa s), r_f = f_f rho / dt (kg/(m3 s)): the augmented terms
# are then f times the inertia term M/dt of the matrix; residual balancing adapts f_q, f_f
DEFAULT_PENALTY_FACTOR = 10.0
BALANCE_RATIO = 10.0  # a penalty changes when its primal and dual residuals differ by more
PENALTY_STEP = 4.0  # ... by this factor
PENALTY_FACTOR_RANGE = (1e-3, 1e5)
MAX_REFACTORISATIONS = 4  # penalty changes (refactorisations) within one step
FIRST_BALANCE_CHECK = 8  # balancing at iterations 8, 16, 32, ...
ERROR_SAFETY = 4.0  # err = ERROR_SAFETY * (sum of the four parts)
HALO_RINGS = 1  # rings of dry cells around the wet ones in the system's layout (plane)
HALO_SHRINK = 1.5  # a layout more than this times the fresh halo's cells is laid out anew
OPTIONS = ("penalty", "accelerate", "extrapolate")
FIELDS = ("sigma", "tau", "q", "z")  # what the warm state carries per cell / node  # [dynamics.velocity.alg2]


class Alg2NotConverged(VelocityNotConverged):
    """ALG2 reached max_iterations with the error estimate above tolerance."""


def penalties(factors, density: float, cell_size: float, dt: float) -> tuple[float, float]:
    """(r, r_f) = (f_q rho l^2 / dt, f_f rho / dt) of the penalty factors (f_q, f_f)."""
    return factors[0] * density * cell_size * cell_size / dt, factors[1] * density / dt


class _Factor:
    """A QDLDL factorisation and the matrix whose values it holds (updated in place: a system
    whose matrix is not ``matrix`` must refactorise before it solves)."""

    def __init__(self, lu, matrix):
        self.lu, self.matrix = lu, matrix


@dataclass(frozen=True)
class _Pattern:
    """The v-step matrix's sparsity pattern for one set of wet cells, active and prescribed nodes:
    the upper triangle of H_FF in CSC (``indptr``, ``indices``), the positions of the wet cells'
    Gram entries and of the diagonal in its values, and the same for the coupling H_FD (CSR).
    Built once per set (``_pattern``); a new penalty or thickness only changes the values."""

    n_free: int
    indptr: np.ndarray
    indices: np.ndarray
    entries: np.ndarray  # (K,) flat indices into (m_wet, ld, ld) of the upper free-free entries
    positions: np.ndarray  # (K,) their places in the values
    diagonal: np.ndarray  # (n_free,) places of the diagonal in the values
    free_dofs: np.ndarray | None = None  # indices into dofs of the unknowns (None: all)
    fixed_dofs: np.ndarray | None = None  # indices into dofs of the prescribed values
    coupling_shape: tuple = (0, 0)
    coupling_indptr: np.ndarray | None = None
    coupling_indices: np.ndarray | None = None
    coupling_entries: np.ndarray | None = None
    coupling_positions: np.ndarray | None = None

    def cell_sum(self, weight: np.ndarray, gram: np.ndarray, coupling: bool = False) -> np.ndarray:
        """The values of sum_T weight_T G_T on the pattern (H_FF's upper triangle, or H_FD)."""
        entries, positions = (
            (self.coupling_entries, self.coupling_positions) if coupling else (self.entries, self.positions)
        )
        size = len(self.coupling_indices) if coupling else len(self.indices)
        vals = (weight[:, None, None] * gram).ravel()[entries]
        return np.bincount(positions, weights=vals, minlength=size)


def _compressed(major: np.ndarray, minor: np.ndarray, n_major: int, n_minor: int):
    """(indptr, indices, positions) of the entries (major, minor) summed into a compressed
    pattern with sorted indices (CSC: major = column)."""
    keys, positions = np.unique(major.astype(np.int64) * n_minor + minor, return_inverse=True)
    indptr = np.zeros(n_major + 1, dtype=np.int64)
    np.cumsum(np.bincount(keys // n_minor, minlength=n_major), out=indptr[1:])
    return indptr, (keys % n_minor).astype(np.int64), positions.ravel()


def _pattern(element_index: np.ndarray, fixed: np.ndarray) -> _Pattern:
    """The pattern of H_FF (upper triangle, with its whole diagonal) and of H_FD from the wet
    cells' dofs ``element_index`` (m_wet, ld; -1 on walls) and the prescribed dofs ``fixed``."""
    n_dofs = len(fixed)
    new = -np.ones(n_dofs, dtype=np.int64)  # active dof -> free (>= 0) or fixed (-2 - k) number
    free_dofs, fixed_dofs = np.flatnonzero(~fixed), np.flatnonzero(fixed)
    new[free_dofs] = np.arange(len(free_dofs))
    new[fixed_dofs] = -2 - np.arange(len(fixed_dofs))
    mw, ld = element_index.shape
    idx = np.where(element_index >= 0, new[np.maximum(element_index, 0)], -1)
    rows = np.broadcast_to(idx[:, :, None], (mw, ld, ld)).ravel()
    cols = np.broadcast_to(idx[:, None, :], (mw, ld, ld)).ravel()
    nf = len(free_dofs)
    upper = np.flatnonzero((rows >= 0) & (cols >= rows))
    k = np.arange(nf)
    indptr, indices, pos = _compressed(np.concatenate([cols[upper], k]), np.concatenate([rows[upper], k]), nf, nf)
    extra = {}
    if len(fixed_dofs):
        coupled = np.flatnonzero((rows >= 0) & (cols <= -2))
        cp, ci, cpos = _compressed(rows[coupled], -2 - cols[coupled], nf, len(fixed_dofs))
        extra = {
            "free_dofs": free_dofs,
            "fixed_dofs": fixed_dofs,
            "coupling_shape": (nf, len(fixed_dofs)),
            "coupling_indptr": cp,
            "coupling_indices": ci,
            "coupling_entries": coupled,
            "coupling_positions": cpos,
        }
    return _Pattern(nf, indptr, indices, upper, pos[: len(upper)], pos[len(upper) :], **extra)


class _Factor:
    """A QDLDL factorisation and the matrix whose values it holds (updated in place: a system
    whose matrix is not ``matrix`` must refactorise before it solves)."""

    def __init__(self, lu, matrix):
        self.lu, self.matrix = lu, matrix


@dataclass(frozen=True)
class StepSystem:
    """ALG2's v-step of one velocity step (h, dt, penalties fixed), restricted to the active dofs."""

    h: np.ndarray  # (m,) thickness used (m)
    dt: float
    wet: np.ndarray  # (m,) bool
    active: np.ndarray  # (n,) bool
    prescribed: np.ndarray  # (n,) bool
    cells: np.ndarray  # (m,) bool: the cells the system is laid out on (wet ones and a halo)
    nodes: np.ndarray  # (n,) bool: its nodes (active ones and the halo's, off the walls)
    dofs: np.ndarray  # the nodes' dof indices into the component-major full vector
    strain_cells: sp.csr_matrix  # (ns * m_cells, n_dofs) strain map on the system's cells and dofs
    S: sp.csr_matrix  # (ns * m_wet, n_dofs) its rows of the wet cells (the iterations')
    ST: sp.csr_matrix  # the transpose of S
    mass: np.ndarray  # (n_nodes,) M_i (kg), 0 off the active nodes
    b: np.ndarray  # (n_nodes,) lumped wet volume (m3): the friction penalty weights
    a: np.ndarray  # (m_wet,) hw_T |T| (m3)
    plastic: np.ndarray  # (m_wet,) 2 K_T (N m)
    friction: np.ndarray  # (n_nodes,) F_i (N), 0 off the active nodes
    load: np.ndarray  # (n_dofs,) l (N), 0 off the active nodes
    viscous: np.ndarray  # (m_wet,) 4 etabar |T|
    pattern: _Pattern  # of the wet cells, active and prescribed nodes
    gram: tuple  # values of sum_T 4 etabar |T| G_T and sum_T a_T G_T on H_FF (and H_FD) of the pattern
    adaptive: bool  # False when the user fixed the penalty
    cell_size: float
    density: float
    r: float = 0.0
    r_f: float = 0.0
    matrix: sp.csc_matrix | None = None  # the v-step matrix (SPD), free block, upper triangle
    factor: _Factor | None = None  # its factorisation (None without unknowns)
    factor_seconds: float = 0.0
    coupling: sp.csr_matrix | None = None  # H_FD (n_free, n_fixed)
    bed: _BedSystem | None = None  # the bed's friction rows and nodal blocks (None: the plane)

    @property
    def free_dofs(self) -> np.ndarray | None:
        return self.pattern.free_dofs

    @property
    def fixed_dofs(self) -> np.ndarray | None:
        return self.pattern.fixed_dofs

    @property
    def lu(self):
        """The factorisation, holding this system's matrix."""
        if self.factor is None:
            return None
        if self.factor.matrix is not self.matrix:
            self.factor.lu.update(self.matrix, upper=True)
            self.factor.matrix = self.matrix
        return self.factor.lu

    def full_matrix(self) -> sp.csc_matrix:
        """H_FF with both triangles."""
        return (self.matrix + sp.triu(self.matrix, 1).T).tocsc()


@dataclass(frozen=True)
class _BedSystem:
    """ALG2 on a bed (the field along the bed, ``onset.fem.bed_field``): the friction variable is
    z_i = W_i v_i (V_i's components in the node's tangent frame, |z_i| = |V_i|) on the active
    nodes of wet cells (``pairs``), through the block-diagonal map B (z = B v on the active dofs),
    with the nodal cone's weight F_i + B_i as the shrink's threshold; the inertia and the penalty
    put the nodal blocks (M_i / dt + r_f b_i) (I + c_i c_i^T) on the diagonal."""

    pairs: np.ndarray  # (p,) the nodes with a friction row
    B: sp.csr_matrix  # (dim p, n_dofs) component-major
    BT: sp.csr_matrix
    mass_blocks: np.ndarray  # (n_active, dim, dim) M_i (I + c_i c_i^T) (kg)
    friction_blocks: np.ndarray  # (n_active, dim, dim) b_i (I + c_i c_i^T) (m3)
    positions: np.ndarray  # (K,) places of the free nodes' block entries in the values
    entries: tuple  # (node, a, b) index arrays (K,) of those entries
    pair_weights: np.ndarray  # (p,) mass weights of the rows (summing to one)
    row_mass: np.ndarray  # (p,) the rows' masses (kg)


def _bed_system(step: VelocityStep, dofs: np.ndarray, pattern: _Pattern, previous) -> _BedSystem:
    """The bed's part of the system (``_BedSystem``); B and the positions kept from ``previous``
    when its sets are the step's."""
    ops, bed = step.ops, step.bed
    act = np.flatnonzero(step.active)
    pairs = bed.rows(step.active, ops)
    if previous is not None and previous.bed is not None and np.array_equal(previous.bed.pairs, pairs):
        B, BT, positions, entries = previous.bed.B, previous.bed.BT, previous.bed.positions, previous.bed.entries
    else:
        rows = np.concatenate([pairs + k * ops.n_nodes for k in range(ops.dim)])
        B = ops.bed_rows[rows][:, dofs].tocsr()
        BT = B.T.tocsr()
        positions, entries = _block_positions(pattern, len(act), ops.dim)
    b = np.zeros(ops.n_nodes)
    b[pairs] = bed.volume[pairs]
    pm = bed.weight[pairs]
    return _BedSystem(
        pairs=pairs,
        B=B,
        BT=BT,
        mass_blocks=bed.mass_blocks[act],
        friction_blocks=ops.metric(b)[act],
        positions=positions,
        entries=entries,
        pair_weights=pm / max(float(pm.sum()), 1e-300),
        row_mass=pm,
    )


def _block_positions(pattern: _Pattern, na: int, dim: int):
    """Places in the values of H_FF's upper triangle of the entries (node j, component a <= b)
    of every free active node, and those (j, a, b)."""
    j, a, b = (x.ravel() for x in np.meshgrid(np.arange(na), np.arange(dim), np.arange(dim), indexing="ij"))
    keep = a <= b
    j, a, b = j[keep], a[keep], b[keep]
    new = np.arange(dim * na)
    if pattern.free_dofs is not None:
        new = -np.ones(dim * na, dtype=np.int64)
        new[pattern.free_dofs] = np.arange(len(pattern.free_dofs))
    row, col = new[a * na + j], new[b * na + j]
    free = (row >= 0) & (col >= 0)
    j, a, b, row, col = j[free], a[free], b[free], row[free], col[free]
    nf = pattern.n_free
    keys = np.repeat(np.arange(nf, dtype=np.int64), np.diff(pattern.indptr)) * nf + pattern.indices
    pos = np.searchsorted(keys, col.astype(np.int64) * nf + row)
    if np.any(keys[np.minimum(pos, len(keys) - 1)] != col.astype(np.int64) * nf + row):
        raise AssertionError("ALG2 on a bed: a free node outside the wet cells' pattern")
    return pos, (j, a, b)


def _layout(step: VelocityStep, previous: StepSystem | None, hint=None) -> tuple[np.ndarray, np.ndarray, bool]:
    """(cells, nodes, kept): the sets the system is laid out on. On the plane the wet cells with
    HALO_RINGS rings of neighbouring cells (``halo_cells``) and the nodes of those cells off the
    walls (with the prescribed ones); ``previous``'s sets are kept (kept = True: its pattern too)
    while they hold the step's wet cells and active nodes, its prescribed nodes are the step's,
    and they are not more than HALO_SHRINK times the fresh halo. ``hint``: the (cells, nodes) of
    a restart's warm state, taken on the same conditions (a restart lays the system out as the
    run it continues did). On a bed the wet cells and active nodes themselves."""
    if step.bed is not None:
        kept = (
            previous is not None
            and np.array_equal(previous.cells, step.wet)
            and np.array_equal(previous.nodes, step.active)
            and np.array_equal(previous.prescribed, step.prescribed)
        )
        return step.wet, step.active, kept
    fresh = halo_cells(step.ops, step.wet, HALO_RINGS)
    if previous is not None and previous.bed is None and np.array_equal(previous.prescribed, step.prescribed):
        hint, kept = (previous.cells, previous.nodes), True
    else:
        kept = False
    if hint is not None and _covers(hint[0], hint[1], step, fresh):
        return hint[0], hint[1], kept
    nodes = ((step.ops.lumping @ fresh.astype(float)) > 0) & ~step.ops.wall | step.active
    return fresh, nodes, False


def _covers(cells: np.ndarray, nodes: np.ndarray, step: VelocityStep, fresh: np.ndarray) -> bool:
    """Whether a layout holds the step's wet cells and active nodes and is not more than
    HALO_SHRINK times the ``fresh`` halo."""
    return (
        len(cells) == len(step.wet)
        and not np.any(step.wet & ~cells)
        and not np.any(step.active & ~nodes)
        and np.count_nonzero(cells) <= HALO_SHRINK * np.count_nonzero(fresh)
    )


def halo_cells(ops: P1Operators, wet: np.ndarray, rings: int) -> np.ndarray:
    """(m,) bool: the wet cells and ``rings`` rings of cells around them (a ring: the cells
    sharing a node with the set)."""
    cells = np.asarray(wet, dtype=bool)
    for _ in range(rings):
        touched = (ops.lumping @ cells.astype(float)) > 0
        cells = cells | ((ops.lumping.T @ touched.astype(float)) > 0)
    return cells


def step_system(step: VelocityStep, r: float, r_f: float, adaptive: bool, previous=None, layout=None) -> StepSystem:
    """ALG2's system of a velocity step with penalties (r, r_f), factorised (``with_penalty``),
    laid out on the sets of ``_layout``: the dry cells of the halo carry zero weights and its
    inactive nodes identity rows (``with_penalty``), so their velocity is exactly 0 and the
    solution on the active nodes is the one of the wet set alone. The dofs, strain map and
    pattern of ``previous`` are kept when its sets are kept (only the values change); ``layout``:
    a restart's (cells, nodes) (``_layout``)."""
    t0 = time.perf_counter()
    ops = step.ops
    cells, nodes, kept = _layout(step, previous, layout)
    ccells, nact = np.flatnonzero(cells), np.flatnonzero(nodes)
    edofs, _, egram = ops.element_blocks
    if kept:
        dofs, strain_cells, pattern = previous.dofs, previous.strain_cells, previous.pattern
    else:
        dofs = np.concatenate([nact + k * ops.n_nodes for k in range(ops.dim)])
        strain_cells = _active_strain(ops, ccells, dofs)
        pattern = _pattern(_active_index(ops, dofs)[edofs[ccells]], np.tile(step.prescribed[nact], ops.dim))
    wet, active = step.wet[ccells], step.active[nact]
    wc = np.flatnonzero(step.wet)
    if kept and np.array_equal(previous.wet, step.wet):
        S, ST = previous.S, previous.ST
    else:  # the iterations run on the wet cells' rows only
        S = strain_cells if np.all(wet) else strain_cells[_cell_rows(np.flatnonzero(wet), len(ccells), ops.n_strain)]
        ST = S.T.tocsr()
    a = step.h_wet[wc] * ops.area[wc]
    viscous = step.viscous[wc]
    a_cells, viscous_cells = np.zeros(len(ccells)), np.zeros(len(ccells))  # zero on the halo's dry cells
    a_cells[wet], viscous_cells[wet] = a, viscous
    gram = egram[ccells]
    coupled = pattern.fixed_dofs is not None
    bed = None if step.bed is None else _bed_system(step, dofs, pattern, previous if kept else None)
    system = StepSystem(
        h=step.h,
        dt=step.dt,
        wet=step.wet,
        active=step.active,
        prescribed=step.prescribed,
        cells=cells,
        nodes=nodes,
        dofs=dofs,
        strain_cells=strain_cells,
        S=S,
        ST=ST,
        mass=np.where(active, step.mass[nact], 0.0),
        b=np.where(active, step.volume[nact], 0.0) if bed is None else step.bed.volume[bed.pairs],
        a=a,
        plastic=step.plastic[wc],
        friction=np.where(active, step.friction[nact], 0.0) if bed is None else step.bed.threshold[bed.pairs],
        load=np.where(np.tile(active, ops.dim), step.load[dofs], 0.0),
        viscous=viscous,
        pattern=pattern,
        gram=(
            pattern.cell_sum(viscous_cells, gram),
            pattern.cell_sum(a_cells, gram),
            pattern.cell_sum(viscous_cells, gram, True) if coupled else None,
            pattern.cell_sum(a_cells, gram, True) if coupled else None,
        ),
        adaptive=adaptive,
        cell_size=ops.cell_size,
        density=step.density,
        bed=bed,
    )
    return with_penalty(system, r, r_f, t0, previous)


def with_penalty(
    system: StepSystem, r: float, r_f: float, t0: float | None = None, previous: StepSystem | None = None
) -> StepSystem:
    """The system with penalties r, r_f: H = S^T diag(4 etabar |T| + r a) S + diag(M/dt + r_f b)
    over the free dofs (the prescribed ones lifted: H_FD), factorised. The values are those of
    the pattern (sum_T (4 etabar |T| + r a_T) G_T over the cells' Gram matrices G_T); when
    ``previous`` has the same pattern its factorisation is updated in place (QDLDL's numeric
    refactorisation: the ordering and the symbolic analysis are kept)."""
    t0 = time.perf_counter() if t0 is None else t0
    pat = system.pattern
    data = system.gram[0] + r * system.gram[1]
    coupling = None
    if system.bed is not None:
        bs = system.bed
        blocks = bs.mass_blocks / system.dt + r_f * bs.friction_blocks
        data[bs.positions] += blocks[bs.entries]  # distinct places: one per (node, a <= b)
    else:
        dim = len(system.dofs) // max(len(system.b), 1) if len(system.b) else 1
        diag = system.mass / system.dt + r_f * system.b
        idle = ~system.active[system.nodes]  # the halo's inactive nodes: identity rows (v = 0)
        if np.any(idle):
            diag = np.where(idle, np.max(diag, initial=1.0), diag)
        diag = np.tile(diag, dim)
        data[pat.diagonal] += diag if pat.free_dofs is None else diag[pat.free_dofs]
    if pat.free_dofs is not None:
        coupling = sp.csr_matrix(
            (system.gram[2] + r * system.gram[3], pat.coupling_indices, pat.coupling_indptr), shape=pat.coupling_shape
        )
    H = sp.csc_matrix((data, pat.indices, pat.indptr), shape=(pat.n_free, pat.n_free))
    if H.shape[0] == 0:
        factor = None
    elif previous is not None and previous.factor is not None and previous.pattern is pat:
        factor = previous.factor
        factor.lu.update(H, upper=True)
        factor.matrix = H
    else:
        factor = _Factor(factorise(H), H)
    return replace(
        system,
        r=float(r),
        r_f=float(r_f),
        matrix=H,
        factor=factor,
        coupling=coupling,
        factor_seconds=time.perf_counter() - t0,
    )


def _cell_rows(cells: np.ndarray, n_cells: int, n_strain: int) -> np.ndarray:
    """Rows c * n_cells + k of the strain map for the cells k (ordered c * len(cells) + k')."""
    return (np.arange(n_strain)[:, None] * n_cells + cells[None, :]).ravel()


def _active_index(ops: P1Operators, dofs: np.ndarray) -> np.ndarray:
    """Full dof index -> position among the active dofs (-1 for the others)."""
    index = -np.ones(ops.dim * ops.n_nodes, dtype=int)
    index[dofs] = np.arange(len(dofs))
    return index


def _active_strain(ops: P1Operators, wcells: np.ndarray, dofs: np.ndarray) -> sp.csr_matrix:
    """Rows c * m_wet + k (wet cell k) of the strain map on the active dofs (walls dropped)."""
    mw, ns = len(wcells), ops.n_strain
    edofs, estrain, _ = ops.element_blocks
    cols = _active_index(ops, dofs)[edofs[wcells]]  # (mw, ld)
    rows = np.arange(mw)[:, None, None] + mw * np.arange(ns)[None, :, None]  # (mw, ns, 1)
    rows = np.broadcast_to(rows, (mw, ns, cols.shape[1]))
    cc = np.broadcast_to(cols[:, None, :], rows.shape)
    keep = cc >= 0
    vals = estrain[wcells][keep]
    return sp.csr_matrix((vals, (rows[keep], cc[keep])), shape=(ns * mw, len(dofs)))


def factorise(H: sp.csc_matrix):
    """LDL^T of the SPD v-step matrix, given by its upper triangle, with QDLDL (AMD ordering;
    ``qdldl``, the OSQP group's factorisation, already a dependency of cvxpy): 1.5 times
    SuperLU's factorisation time but a faster solve, and the solve is what every ALG2 iteration
    pays (benchmarks/dynamics.py)."""
    return qdldl.Solver(sp.csc_matrix(H), upper=True)


@dataclass
class _Iterate:
    """The ALG2 unknowns on the active set (mutable within one solve)."""

    v: np.ndarray  # (n_dofs,) component-major
    sig: np.ndarray  # (ns, m_wet)
    tau: np.ndarray  # (dim, n_active)
    q: np.ndarray  # (ns, m_wet)
    z: np.ndarray  # (dim, n_active)


@dataclass(frozen=True)
class _Residuals:
    """The four parts of the error estimate (m/s): primal strain l |e - q|, primal slip |v - z|,
    and the velocity changes dt R / M that the last changes of q and z cause through the
    multipliers (R = r S^T a dq, r_f b dz): all mass-weighted RMS over the active set."""

    strain: float
    slip: float
    strain_dual: float
    slip_dual: float

    @property
    def primal(self) -> float:
        return self.strain + self.slip

    @property
    def dual(self) -> float:
        return self.strain_dual + self.slip_dual


@dataclass(frozen=True)
class Alg2Warm:
    """What ALG2 carries from step to step (full-size arrays, zero off the wet cells / active
    nodes): the multipliers and auxiliary fields, the penalty factors, and the last system with its
    factorisation (not saved: a restart factorises again)."""

    sigma: np.ndarray  # (ns, m)
    tau: np.ndarray  # (dim, n)
    q: np.ndarray  # (ns, m)
    z: np.ndarray  # (dim, n)
    penalty_factors: np.ndarray  # (2,) (r dt / (rho l^2), r_f dt / rho)
    system: StepSystem | None = None
    layout_cells: np.ndarray | None = None  # (m,) bool: the last system's cells and nodes (``_layout``)
    layout_nodes: np.ndarray | None = None  # (n,) bool
    time: float | None = None  # the time of the step these fields solve (s)
    trend: tuple | None = None  # d/dt of (sigma, tau, q, z) over the last step (per s): the warm start's slope

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: getattr(self, k) for k in ("sigma", "tau", "q", "z", "penalty_factors")}
        if self.layout_cells is not None:
            out.update(layout_cells=self.layout_cells, layout_nodes=self.layout_nodes)
        if self.trend is not None:
            out.update({f"trend_{k}": t for k, t in zip(FIELDS, self.trend)})
            out["time"] = np.array(np.nan if self.time is None else self.time)
        return out

    def predicted(self, time: float | None) -> tuple:
        """(sigma, tau, q, z) linearly extrapolated to ``time`` (s) along ``trend``; the fields
        themselves without a trend, a time, or for a time that is not later."""
        fields_ = (self.sigma, self.tau, self.q, self.z)
        if self.trend is None or self.time is None or time is None or not time > self.time:
            return fields_
        s = time - self.time
        return tuple(f + s * t for f, t in zip(fields_, self.trend))


@dataclass(frozen=True)
class Alg2Solver:
    """ALG2 with the tolerance (on the error estimate over g dt), the iteration limit and its
    options: ``penalty`` (a fixed r, Pa s; default: adaptive) and ``accelerate`` (Nesterov)."""

    tolerance: float = 1e-6
    max_iterations: int = 5000
    penalty: float | None = None
    accelerate: bool = True
    name: str = "alg2"
    extrapolate: bool = False  # warm start extrapolated in time along the last step's trend (option)

    @classmethod
    def from_settings(cls, settings: VelocitySettings) -> Alg2Solver:
        opts = dict(settings.options)
        for k in opts:
            if k not in OPTIONS:
                raise ProblemError(f"dynamics.velocity.alg2.{k}: unknown key (allowed: {', '.join(OPTIONS)})")
        penalty = opts.get("penalty")
        if penalty is not None and (isinstance(penalty, bool) or not isinstance(penalty, (int, float)) or penalty <= 0):
            raise ProblemError(f"dynamics.velocity.alg2.penalty: must be a number > 0 (Pa s), got {penalty!r}")
        accelerate = opts.get("accelerate", True)
        if not isinstance(accelerate, bool):
            raise ProblemError(f"dynamics.velocity.alg2.accelerate: must be true or false, got {accelerate!r}")
        extrapolate = opts.get("extrapolate", False)
        if not isinstance(extrapolate, bool):
            raise ProblemError(f"dynamics.velocity.alg2.extrapolate: must be true or false, got {extrapolate!r}")
        return cls(
            settings.tolerance,
            settings.max_iterations,
            None if penalty is None else float(penalty),
            accelerate,
            extrapolate=extrapolate,
        )

    def initial_warm(self, ops: P1Operators, velocity: np.ndarray) -> Alg2Warm:
        z = np.asarray(velocity, dtype=float).T.copy()
        if ops.field is not None:  # on a bed: z = W_i v_i, V's components in the node's frame
            z = ops.row_values(velocity)
        return Alg2Warm(
            sigma=np.zeros((ops.n_strain, ops.n_cells)),
            tau=np.zeros_like(z),
            q=np.zeros((ops.n_strain, ops.n_cells)),
            z=z,
            penalty_factors=np.full(2, DEFAULT_PENALTY_FACTOR),
            layout_cells=np.zeros(ops.n_cells, dtype=bool),  # no layout yet (a state file's arrays from the start)
            layout_nodes=np.zeros(ops.n_nodes, dtype=bool),
            trend=None
            if not self.extrapolate
            else (
                np.zeros((ops.n_strain, ops.n_cells)),
                np.zeros_like(z),
                np.zeros((ops.n_strain, ops.n_cells)),
                np.zeros_like(z),
            ),
        )

    def at_rest(self, warm: Alg2Warm | None) -> Alg2Warm | None:
        """The multipliers of ``warm``, z = 0, the default penalties and no system."""
        if warm is None:
            return None
        return replace(
            warm,
            z=np.zeros_like(warm.z),
            penalty_factors=np.full(2, DEFAULT_PENALTY_FACTOR),
            system=None,
            time=None,
            trend=None,
        )

    def warm_from_arrays(self, arrays: dict) -> Alg2Warm:
        extra = {k: np.asarray(arrays[k], dtype=bool) for k in ("layout_cells", "layout_nodes") if k in arrays}
        if all(f"trend_{k}" in arrays for k in FIELDS):
            extra["trend"] = tuple(np.asarray(arrays[f"trend_{k}"], dtype=float) for k in FIELDS)
            t = float(arrays["time"]) if "time" in arrays else math.nan
            extra["time"] = None if math.isnan(t) else t
        return Alg2Warm(**{k: np.asarray(arrays[k], dtype=float) for k in (*FIELDS, "penalty_factors")}, **extra)

    def system(self, step: VelocityStep, warm: Alg2Warm | None) -> tuple[StepSystem, bool]:
        """(system, reused): the warm state's system when h, dt, the prescribed nodes and the
        penalties are those of the step (a layer at rest), else a new one (refactorising the old
        factorisation in place when the pattern is the same)."""
        factors = tuple(float(f) for f in (warm.penalty_factors if warm is not None else (DEFAULT_PENALTY_FACTOR,) * 2))
        rho, ell = step.density, step.ops.cell_size
        if self.penalty is not None:
            r, r_f = self.penalty, self.penalty / (ell * ell)
        else:
            r, r_f = penalties(factors, rho, ell, step.dt)
        old = warm.system if warm is not None else None
        if (
            old is not None
            and old.dt == step.dt
            and np.array_equal(old.h, step.h)
            and np.array_equal(old.prescribed, step.prescribed)
            and (self.penalty is not None or (old.r, old.r_f) == (r, r_f))
        ):
            return old, True
        layout = None if warm is None or warm.layout_cells is None else (warm.layout_cells, warm.layout_nodes)
        return step_system(step, r, r_f, self.penalty is None, previous=old, layout=layout), False

    def solve(self, step: VelocityStep, warm: Alg2Warm | None = None) -> VelocityResult:
        """ALG2 iterations for one step (module docstring). Raises Alg2NotConverged."""
        t0 = time.perf_counter()
        system, reused = self.system(step, warm)
        act, wc = np.flatnonzero(system.nodes), np.flatnonzero(step.wet)
        us = step.u_star[act].T.copy()
        v_fixed = None
        if system.fixed_dofs is not None:
            v_fixed = us.reshape(-1)[system.fixed_dofs].copy()
        x = _warm_start(system, step.ops, us, act, wc, warm, step.time if self.extrapolate else None)
        U = step.velocity_scale
        tol_abs = self.tolerance * U / ERROR_SAFETY
        inertia = None if step.bed is None else step.inertia_force()[system.dofs]  # the metric M u* / dt
        system, it, res, refac = _iterate(
            system, us, v_fixed, x, step.viscosity, tol_abs, self.max_iterations, self.accelerate, inertia
        )
        status = self._status(step, system, x, it, res, refac, reused, time.perf_counter() - t0)
        if not status.converged:
            raise Alg2NotConverged(
                f"ALG2 did not converge in {it} iterations (velocity error estimate {status.error_estimate:.3g} g dt, "
                f"tolerance {self.tolerance:g})",
                status,
            )
        return _result(step, system, x, status, warm if self.extrapolate else None)

    def _status(self, step, system, x, it, res, refac, reused, seconds) -> VelocityStatus:
        U = step.velocity_scale
        error = ERROR_SAFETY * (res.primal + res.dual) / U
        na = int(system.nodes.sum())
        V = x.v.reshape(step.ops.dim, na)
        n_factor = (0 if reused else 1) + refac
        return VelocityStatus(
            converged=bool(error <= self.tolerance),
            iterations=it,
            error_estimate=float(error),
            tolerance=float(self.tolerance),
            velocity_scale=U,
            max_speed=float(np.sqrt(np.max(np.einsum("ij,ij->j", V, V)))) if na else 0.0,
            factorisations=n_factor,
            factor_seconds=system.factor_seconds if n_factor else 0.0,
            solve_seconds=seconds,
            details={
                "primal_residual": float(res.primal / U),
                "dual_residual": float(res.dual / U),
                "penalty": system.r,
                "friction_penalty": system.r_f,
                "refactorisations": refac,
                "penalty_factors": penalty_factors(system),
            },
        )


def _result(step: VelocityStep, system: StepSystem, x: _Iterate, status: VelocityStatus, start=None) -> VelocityResult:
    """The physical result (membrane stress, basal shear) and the warm state of the last iterate,
    with the trend of its fields since the warm state ``start`` (``_trend``)."""
    ops = step.ops
    act, wc = np.flatnonzero(system.nodes), np.flatnonzero(step.wet)
    n, m, dim, ns = ops.n_nodes, ops.n_cells, ops.dim, ops.n_strain
    vel = np.zeros((n, dim))
    vel[act] = x.v.reshape(dim, len(act)).T
    zi = act if system.bed is None else system.bed.pairs
    wet, active = step.wet[None, :], step.active[None, :] if system.bed is None else True
    warm = Alg2Warm(  # zero off the wet cells and active nodes (the halo's values are not carried)
        sigma=np.where(wet, _scatter(x.sig, ns, wc, m), 0.0),
        tau=np.where(active, _scatter(x.tau, dim, zi, n), 0.0),
        q=np.where(wet, _scatter(x.q, ns, wc, m), 0.0),
        z=np.where(active, _scatter(x.z, dim, zi, n), 0.0),
        penalty_factors=np.array(penalty_factors(system), dtype=float),
        system=system,
        layout_cells=system.cells,
        layout_nodes=system.nodes,
    )
    warm = _trend(warm, start, step.time)
    membrane = step.h_wet[None, :] * warm.sigma
    if np.any(step.viscous):
        e = (ops.strain @ vel.T.ravel()).reshape(ns, m)
        membrane = membrane + (step.viscous / ops.area)[None, :] * e
    if system.bed is None:
        basal = warm.tau * step.volume[None, :]
    else:  # the nodal cones' forces b_i tau_i (tangent frame) on the dofs: W_i^T (b tau)_i
        basal = step.bed.friction_force(ops, _scatter(system.b * x.tau, dim, zi, n))
    return VelocityResult(velocity=vel, membrane=membrane, basal=basal, status=status, warm=warm)


def _trend(warm: Alg2Warm, start: Alg2Warm | None, time: float | None) -> Alg2Warm:
    """``warm`` at ``time`` with the slope (warm - start) / (time - start.time) of its fields; a
    step that is not later than start (Heun's first stage after the second, at its time) or
    without times keeps start's slope (a rate: zeros from rest). None without a start."""
    if start is None:
        return replace(warm, time=time, trend=None)
    if start.time is None or time is None or not time > start.time:
        return replace(warm, time=time, trend=start.trend)
    s = 1.0 / (time - start.time)
    now, before = (warm.sigma, warm.tau, warm.q, warm.z), (start.sigma, start.tau, start.q, start.z)
    return replace(warm, time=time, trend=tuple((a - b) * s for a, b in zip(now, before)))


def penalty_factors(system: StepSystem) -> tuple:
    """(r dt / (rho l^2), r_f dt / rho): the penalties relative to the inertia term M/dt."""
    rho, ell, dt = system.density, system.cell_size, system.dt
    return (system.r * dt / (rho * ell * ell), system.r_f * dt / rho)


def _warm_start(system: StepSystem, ops: P1Operators, us, act, wc, warm: Alg2Warm | None, time=None) -> _Iterate:
    """The first iterate: the warm state's fields (extrapolated to ``time`` along its trend) on
    the system's cells and nodes; from scratch z = u*."""
    ns, dim = ops.n_strain, ops.dim
    mw, na = len(wc), len(act)
    v = np.zeros(dim * na)
    if system.fixed_dofs is not None:
        v[system.fixed_dofs] = us.reshape(-1)[system.fixed_dofs]
    zi = act if system.bed is None else system.bed.pairs  # the friction rows: nodes, or cell-vertex pairs
    if warm is None:
        z = us.copy() if system.bed is None else (system.bed.B @ us.ravel()).reshape(dim, -1)
        return _Iterate(v=v, sig=np.zeros((ns, mw)), tau=np.zeros_like(z), q=np.zeros((ns, mw)), z=z)
    sig, tau, q, z = warm.predicted(time)
    return _Iterate(v=v, sig=sig[:, wc].copy(), tau=tau[:, zi].copy(), q=q[:, wc].copy(), z=z[:, zi].copy())


def _iterate(
    system, us, v_fixed, x: _Iterate, viscosity, tol_abs: float, max_iterations: int, accelerate: bool, inertia=None
):
    """The ALG2 loop with residual balancing of the penalties; returns (system, iterations,
    last residuals, refactorisations). x is updated in place. ``inertia``: M u* / dt on the
    active dofs (a bed's nodal metric; None: diag(M) u* / dt)."""
    dim, na = us.shape
    mw = len(system.a)
    ns = system.S.shape[0] // max(mw, 1) if mw else 1
    bed = system.bed
    inertia = (system.mass / system.dt * us).ravel() if inertia is None else inertia
    rhs0 = inertia + system.load
    wa = system.a / max(float(system.a.sum()), 1e-300)
    wb = system.mass / max(float(system.mass.sum()), 1e-300)  # mass weights of the velocity norms
    ST = system.ST
    lift = system.coupling @ v_fixed if v_fixed is not None else None
    thresholds = _thresholds(system)
    res, refac, it = _Residuals(np.inf, np.inf, np.inf, np.inf), 0, 0
    acc = _Acceleration((x.q, x.z, x.sig, x.tau)) if accelerate else None
    pending = None  # S^T (a (r q - sigma)) of the iterate the next v-step uses
    for it in range(1, max_iterations + 1):  # noqa: B007 (it is the count after the loop)
        if pending is None:
            pending = ST @ (system.a * (system.r * x.q - x.sig)).ravel()
        basal = (system.b * (system.r_f * x.z - x.tau)).ravel()
        rhs = rhs0 + pending + (basal if bed is None else bed.BT @ basal)
        if system.lu is not None:
            if system.free_dofs is None:
                x.v = system.lu.solve(rhs)
            else:
                x.v[system.free_dofs] = system.lu.solve(rhs[system.free_dofs] - lift)
        e = (system.S @ x.v).reshape(ns, mw)
        V = x.v.reshape(dim, na) if bed is None else (bed.B @ x.v).reshape(dim, -1)
        q_new, z_new = _shrinks(system, thresholds, e, V, x, viscosity)
        de, dV = e - q_new, V - z_new
        new = (q_new, z_new, x.sig + system.r * de, x.tau + system.r_f * dV)
        nxt = acc.next(new, (x.q, x.z, x.sig, x.tau), system) if acc else new
        # one pass over S^T for the residual force r S^T a (q - q_used) and the next v-step's term
        both = ST @ np.stack([(system.a * (q_new - x.q)).ravel(), (system.a * (system.r * nxt[0] - nxt[2])).ravel()], 1)
        pending = both[:, 1]
        res = _residuals(system, both[:, 0] * system.r, de, dV, z_new, x, wa, wb)
        if res.primal + res.dual <= tol_abs or system.lu is None or it == max_iterations:
            x.q, x.z, x.sig, x.tau = new
            break
        x.q, x.z, x.sig, x.tau = nxt
        if system.adaptive and refac < MAX_REFACTORISATIONS and _is_check(it):
            changed = _balanced_penalties(system, res, 0.1 * tol_abs)
            if changed is not None:
                system = with_penalty(system, *changed, previous=system)
                lift = system.coupling @ v_fixed if v_fixed is not None else None
                thresholds = _thresholds(system)
                refac += 1
                pending = None
                if acc:
                    x.q, x.z, x.sig, x.tau = new
                    acc = _Acceleration(new)
    return system, it, res, refac


class _Acceleration:
    """Nesterov extrapolation of ALG2's (q, z, sigma, tau) with restart (Goldstein, O'Donoghue,
    Setzer and Baraniuk 2014, fast ADMM for weakly convex problems, algorithm 8): the next v-step
    uses  hat_k+1 = x_k + (alpha_k - 1) / alpha_k+1 (x_k - x_k-1)  while the combined residual
    c_k = |sigma_k - hat sigma_k|^2 / r + r |q_k - hat q_k|^2 (weighted, plus the friction pair)
    falls by the factor ETA, and restarts from x_k-1 (alpha = 1) when it does not."""

    ETA = 0.999

    def __init__(self, start):
        self.prev, self.alpha, self.c = start, 1.0, np.inf

    def next(self, new, hat, system):
        q, z, sig, tau = new
        c = _combined(system.a, sig - hat[2], q - hat[0], system.r) + _combined(
            system.b, tau - hat[3], z - hat[1], system.r_f
        )
        if c < self.ETA * self.c:
            alpha = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * self.alpha**2))
            beta = (self.alpha - 1.0) / alpha
            out = tuple(_extrapolated(n, p, beta) for n, p in zip(new, self.prev))
            self.alpha, self.c = alpha, c
        else:
            out, self.alpha, self.c = self.prev, 1.0, self.c / self.ETA
        self.prev = new
        return out


def _combined(w: np.ndarray, dy: np.ndarray, dx: np.ndarray, r: float) -> float:
    """sum_k w_k (|dy_k|^2 / r + r |dx_k|^2) over the columns k."""
    return float(w @ (np.einsum("ij,ij->j", dy, dy) / r + r * np.einsum("ij,ij->j", dx, dx)))


def _extrapolated(n: np.ndarray, p: np.ndarray, beta: float) -> np.ndarray:
    """n + beta (n - p), in one new array."""
    out = np.subtract(n, p)
    out *= beta
    out += n
    return out


def _thresholds(system: StepSystem) -> tuple[np.ndarray, np.ndarray]:
    """The shrinks' thresholds 2 K / (a r) (1/s) and F / (b r_f) (m/s) of the system's penalties."""
    return (
        system.plastic / np.maximum(system.a * system.r, 1e-300),
        system.friction / np.maximum(system.b * system.r_f, 1e-300),
    )


def _shrinks(system, thresholds, e, V, x: _Iterate, viscosity):
    """q-step (plastic shrink, or the power-law pointwise solve) and z-step (friction shrink)."""
    r, r_f = system.r, system.r_f
    thr_q, thr_z = thresholds
    y = e + x.sig / r
    if viscosity.kind == "power-law":
        q_new, _ = power_law_shrink(y, thr_q, r, viscosity.consistency, viscosity.exponent)
    else:
        q_new, _ = plastic_shrink(y, thr_q)
    z_new, _ = plastic_shrink(V + x.tau / r_f, thr_z)
    return q_new, z_new


def _residuals(system, force, de, dV, z_new, x: _Iterate, wa, wb) -> _Residuals:
    """The parts of the velocity error estimate (m/s), see ``_Residuals``, from the primal
    residuals de = e(v) - q and dV = v - z and the residual force r S^T a (q_new - q) (N)."""
    dt = system.dt
    if system.fixed_dofs is not None:
        force[system.fixed_dofs] = 0.0  # the prescribed velocities are exact
    dv = (dt * force).reshape(dV.shape[0], len(system.mass)) / np.maximum(system.mass, 1e-300)
    if system.bed is None:
        slip = _rms(dV, wb)
        slip_dual = _rms(dt * system.r_f * system.b * (z_new - x.z) / np.maximum(system.mass, 1e-300), wb)
    else:  # per row (mass weights): the slip, and the velocity change of the row's residual force on its mass
        bs = system.bed
        slip = _rms(dV, bs.pair_weights)
        slip_dual = _rms(dt * system.r_f * system.b * (z_new - x.z) / np.maximum(bs.row_mass, 1e-300), bs.pair_weights)
    return _Residuals(
        strain=system.cell_size * _rms(de, wa),
        slip=slip,
        strain_dual=_rms(dv, wb),
        slip_dual=slip_dual,
    )


def _is_check(it: int) -> bool:
    """Balance the penalties at iterations 8, 16, 32, ..."""
    return it >= FIRST_BALANCE_CHECK and (it & (it - 1)) == 0


def _balanced_penalties(system: StepSystem, res: _Residuals, floor: float):
    """Residual balancing (Boyd et al. 2011, section 3.4.1; He, Yang and Wang 2000), separately
    for the strain penalty r and the friction penalty r_f: a primal residual more than
    BALANCE_RATIO times its dual one raises the penalty by PENALTY_STEP, the converse lowers it;
    residuals below ``floor`` (m/s) are left alone. Returns (r, r_f) or None when unchanged."""
    lo, hi = PENALTY_FACTOR_RANGE
    fq0, ff0 = penalty_factors(system)
    factors = []
    for f0, p, d in ((fq0, res.strain, res.strain_dual), (ff0, res.slip, res.slip_dual)):
        f = f0
        if max(p, d) > floor:
            if p > BALANCE_RATIO * d:
                f = min(hi, f0 * PENALTY_STEP)
            elif d > BALANCE_RATIO * p:
                f = max(lo, f0 / PENALTY_STEP)
        factors.append(f)
    if factors[0] == fq0 and factors[1] == ff0:
        return None
    return system.r * factors[0] / fq0, system.r_f * factors[1] / ff0


def _scatter(x, k, idx, size):
    out = np.zeros((k, size))
    out[:, idx] = x
    return out


def _rms(x: np.ndarray, w: np.ndarray) -> float:
    """sqrt(sum_k w_k |x_k|^2) for columns x_k (weights summing to one)."""
    if x.size == 0:
        return 0.0
    return float(np.sqrt(w @ np.einsum("ij,ij->j", x, x)))
