"""Certified brackets lower <= lambda_c <= upper, and their adaptive refinement.

``bracket_factor`` solves the static (lower-bound) problem of ``onset.bounds.static``
and a kinematic (upper-bound) problem of ``onset.bounds.kinematic`` on the same
discretisation. With ``refine="adaptive"`` it then refines the cells that carry
the largest share of the gap and repeats until the relative gap
(upper - lower) / upper is below ``target_gap`` or the next mesh would exceed
``max_cells``; ``refine="uniform"`` refines every cell (the reference to beat).

The share of the gap (``gap_indicator``). For the p1 mechanism v (L(v) = 1) and the
static field (S, lambda_s), tau = div S + lambda_s f(h), N' = S + lambda_s pbar I:

    eta_T = 2 K_T ||d_T||_s + sum_i F_{T,i} |v_i|  -  [ d_T : int_T N' + int_T tau . v ]
          = 2 K_T ||d_T||_s + sum_i F_{T,i} |v_i|  -  [ d_T : (|T| mean_a C_a + lambda_s P_T I)
                                                        + |T| sum_ij M_ij div S(x_j) . v_i
                                                        + lambda_s sum_i G_{T,i} v_{i,1} ]

(C_a the control points of S: the vertex values for linear S, all Bernstein basis functions
having the same integral; M_ij = (1 + delta_ij) / (nv (nv + 1)) the P1 mass matrix over |T|.)

The traction conditions make the facet terms of int S : d(v) cancel, so
sum_T eta_T = j(v) - lambda_s L(v) = upper - lower exactly (tested). Cells are
marked by Doerfler's rule (the fewest cells holding a fraction ``bulk`` of
sum max(eta_T, 0), normalised, plus the normalised ``resistance_share`` of the static
field: the dual multipliers of the static cones times their right-hand sides, i.e. where
the lower bound spends its resistance) and refined with skfem's conforming ``refined(marked)``
(new nodes are edge midpoints, so walls and the polygonal boundary stay resolved;
on intervals the marked cells are bisected). For the p1-discontinuous upper
bound the indicator is the plastic dissipation of its mechanism per cell,
weighted by the yield utilisation of the static field (1/2 + utilisation/2).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from onset.conic import SolverError
from onset.fem import discretise
from onset.fem.bed_operators import bed_continuous_blocks, facet_strain_components, local_block_map
from onset.fem.p1 import gradient_matrices
from onset.mesh import Mesh
from onset.model import MeshThickness, Problem, ProblemError
from onset.model.constitutive import shallow_strain_norm

from .kinematic import OPERATORS, KinematicResult, solve_kinematic
from .rim_cells import limiting_rim_cells, rim_stall_note
from .static import StaticResult, solve_static_with_fallback
from .static.stress_free import stress_free_bound
from .static.transfer import transfer_static

REFINE_MODES = (None, "adaptive", "uniform")


@dataclass(frozen=True)
class BracketStep:
    """One mesh of a refinement history."""

    n_cells: int
    lower: float | None  # None: the static solve of this step failed
    upper: float | None  # None: the kinematic solve of this step failed
    gap: float | None
    seconds: float
    static_solved: bool = True  # False: the static field of the previous step, carried over
    static_degree: int | None = None  # the static element's degree at this step
    static_failure: str | None = None  # why the static solve of this step gave no certified field

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def relative_gap(lower: float, upper: float) -> float:
    """(upper - lower) / upper (0 when both are infinite: no load)."""
    if math.isinf(upper) and math.isinf(lower):
        return 0.0
    if not upper > 0 or math.isinf(upper):
        return math.inf
    return (upper - lower) / upper


def gap_indicator(disc, static: StaticResult, kin: KinematicResult) -> np.ndarray:
    """Share eta_T (W, for L(v) = 1) of the gap upper - lower carried by each cell (module docstring)."""
    mesh, layer = disc.mesh, disc.layer
    m, dim = mesh.t.shape[1], mesh.p.shape[0]
    if static.stress is None or kin.mechanism is None:
        return np.zeros(m)
    mech = kin.mechanism
    lam = static.factor
    if mech.discontinuous:
        eta = np.array(mech.dissipation, dtype=float)
        util = 1.0 - np.clip(static.stress.slack, 0.0, 1.0)
        return eta * (0.5 + 0.5 * util) if eta.sum() > 0 else util
    if layer.bed is not None:
        return bed_gap_indicator(disc, static, kin)
    v = mech.velocity  # (n_nodes, dim)
    vT = v[mesh.t]  # (nv, m, dim)
    d = mech.strain_rate  # (m, 3) or (m, 1)
    if dim == 1:
        dn = np.abs(d[:, 0])
    else:
        dn = shallow_strain_norm(d)
    speed = np.linalg.norm(vT, axis=2).T  # (m, nv)
    j_T = 2 * layer.K * dn + np.sum(layer.F * speed, axis=1)
    st = static.stress
    Sbar = st.integral  # (m, ncomp): int_T S
    if dim == 1:
        power_N = d[:, 0] * (Sbar[:, 0] + lam * layer.P)
    else:
        # N' : d with (N11, N22, N12) and d = (d11, d22, d12): N11 d11 + N22 d22 + 2 N12 d12
        N11 = Sbar[:, 0] + lam * layer.P
        N22 = Sbar[:, 1] + lam * layer.P
        N12 = Sbar[:, 2]
        power_N = N11 * d[:, 0] + N22 * d[:, 1] + 2 * N12 * d[:, 2]
    # int_T div S . v = sum_i v_i . int_T div S phi_i
    power_div = np.einsum("mid,imd->m", st.divergence_moment, vT)
    power_tau = power_div + lam * np.sum(layer.G * vT[:, :, 0].T, axis=1)
    return j_T - power_N - power_tau


def bed_gap_indicator(disc, static: StaticResult, kin: KinematicResult) -> np.ndarray:
    """``gap_indicator`` on a bed, the cells' share: with the p1 field's facet vertex velocities
    v_Ti = A_Ti v_i (node i's velocity turned into facet T, ``bed_continuous_blocks``; A = I on a
    plane), w = Q_T v_Ti and the facet strain D_T of the v_Ti,

        eta_T = 2 K_T ||D_T||_s + sum_i F_{T,i} |Q_T v_i|  -  [ D_T : (int_T S dA + lambda_s P_T I)
                + sum_i Q_T v_i . int_T div_eta S phi_i dA + lambda_s sum_i (G_{T,i}, G2_{T,i}) . v_i ]

    (the field's integrals are over the facet, dA = J dx). The jumps between facets (their
    dissipation and the static field's work on them) are the edges' share, left out: sum_T eta_T is
    the gap less the edges' (exactly the gap on a bed without kinks; a refinement indicator, not a
    bound)."""
    mesh, layer, st = disc.mesh, disc.layer, static.stress
    bed, lam = layer.bed, static.factor
    (nv, m), dim = mesh.t.shape, mesh.p.shape[0]
    v = kin.mechanism.velocity  # (n_nodes, dim), projected
    local = local_block_map(mesh, bed_continuous_blocks(mesh, bed)) @ v.T.ravel()  # component-major, T nv + i
    vT = np.moveaxis(local.reshape(dim, m, nv), 0, -1).transpose(1, 0, 2)  # (nv, m, dim)
    w = np.einsum("mab,imb->ima", bed.frame, vT) if dim == 2 else vT * bed.area_factor[None, :, None]
    comps = facet_strain_components(bed, gradient_matrices(mesh, discontinuous=True))
    d = np.stack([M @ local for M in comps], axis=1)  # (m, 3) or (m, 1)
    j_T = 2 * layer.K * (np.abs(d[:, 0]) if d.shape[1] == 1 else shallow_strain_norm(d))
    j_T = j_T + np.sum(layer.F * np.linalg.norm(w, axis=2).T, axis=1)
    N = st.integral.copy()
    N[:, 0] += lam * layer.P
    if d.shape[1] == 3:
        N[:, 1] += lam * layer.P
        power_N = N[:, 0] * d[:, 0] + N[:, 1] * d[:, 1] + 2 * N[:, 2] * d[:, 2]
    else:
        power_N = N[:, 0] * d[:, 0]
    power_div = np.einsum("mid,imd->m", st.divergence_moment, w)
    load = sum(Gc * vT[:, :, k].T for k, Gc in enumerate(layer.load_components))
    return j_T - power_N - power_div - lam * np.sum(load, axis=1)


def refinement_indicator(disc, static: StaticResult, kin: KinematicResult, static_side: bool = True) -> np.ndarray:
    """Normalised gap share (kinematic side) plus, with ``static_side``, the normalised resistance
    share of the static field (where the lower bound is limited): both halves of the gap get refined.
    Without it (the static bound has stalled) only the kinematic side is refined."""
    e = np.maximum(gap_indicator(disc, static, kin), 0.0)
    out = e / e.sum() if e.sum() > 0 else np.zeros_like(e)
    if static_side and static.stress is not None:
        w = np.maximum(static.stress.resistance_share, 0.0)
        if w.sum() > 0:
            out = out + w / w.sum()
    return out


def doerfler_marking(
    eta: np.ndarray, bulk: float = 0.5, max_marked: int | None = None, min_marked: int = 1
) -> np.ndarray:
    """Indices of the fewest cells whose positive indicators add up to ``bulk`` of the total
    (at least ``min_marked``, at most ``max_marked``, largest indicators first)."""
    e = np.maximum(np.asarray(eta, dtype=float), 0.0)
    if not e.sum() > 0:
        return np.arange(len(e))
    order = np.argsort(-e, kind="stable")
    csum = np.cumsum(e[order])
    k = max(int(np.searchsorted(csum, bulk * csum[-1]) + 1), min_marked)
    if max_marked is not None:
        k = max(1, min(k, max_marked))
    return np.sort(order[:k])


def refine_cells(mesh: Mesh, marked: np.ndarray) -> Mesh:
    """Conforming refinement of the marked cells (skfem: red-green-blue on triangles, bisection on lines)."""
    return mesh.refined(np.asarray(marked, dtype=np.int64))


def solve_pair(disc, walls, upper_method: str, solver_settings=None, static_degree: int = 1, static_weight="auto"):
    """The static lower bound and the kinematic upper bound on one discretisation, and the time.

    Both are rigorous whatever the solvers' accuracy (their statuses say how close to the discrete
    optima they are). A side whose solver gave no usable answer at all comes back as its
    SolverError, so that the other side's bound is not lost."""
    t0 = time.perf_counter()
    try:
        st = solve_static_with_fallback(
            disc.mesh,
            disc.thickness,
            disc.law,
            walls,
            solver_settings,
            degree=static_degree,
            weight=static_weight,
            bed=disc.layer.bed,
        )
    except SolverError as exc:
        st = exc
    try:
        kin = solve_kinematic(OPERATORS[upper_method](disc.mesh, disc.layer, walls), solver_settings)
    except SolverError as exc:
        kin = exc
    return st, kin, time.perf_counter() - t0


# refinement stops after this many levels in a row whose static solve gave no certified field:
# the carried field cannot rise, so more cells would only tighten the upper side at full cost
MAX_STATIC_FAILURES = 2


def _stress_free_result(floor: float, disc) -> StaticResult:
    """The stress-free field as a static result (no stress coefficients: S = 0 everywhere)."""
    m = disc.mesh.t.shape[1]
    return StaticResult(floor, False, None, None, 0, math.nan, 0.0, (np.zeros(m), np.zeros(m)))


def _static_fallback(err: SolverError, last, disc, floor, level: int, notes: list) -> StaticResult | SolverError:
    """The certified field to keep when the static solve of ``level`` failed: the previous level's
    field carried to this mesh, else the stress-free field (``floor``); ``err`` if neither exists."""
    n = int(disc.mesh.t.shape[1])
    carried = _carried(last[0], last[1], disc) if last is not None else None
    if carried is not None:
        notes.append(
            f"the static solve failed at level {level} ({n} cells): {err}; the field of the previous mesh was kept"
        )
        return carried
    if floor is not None:
        notes.append(
            f"the static solve failed at level {level} ({n} cells): {err}; "
            f"the lower bound is the stress-free field's {floor:.6g}"
        )
        return _stress_free_result(floor, disc)
    return err


# A full static solve that moves the best lower bound by less than STALL x the gap means the
# static side has stalled: the next levels solve the linear element (degree 1, a fraction of the
# cost: a rigorous bound that keeps the refinement indicator fresh) until the gap has shrunk by
# the factor ``wait`` since the last full solve (RESOLVE, squared after each full solve that finds
# the static side still stalled).
STALL = 0.05
RESOLVE = 0.5


@dataclass
class _StaticPlan:
    """Which static element to solve at the next level of a refinement (see STALL, RESOLVE)."""

    degree: int
    best: float | None = None  # best lower bound so far
    full_gap: float | None = None  # the gap at the last full solve
    stalled: bool = False
    wait: float = RESOLVE

    def next_degree(self, gap: float) -> int:
        if self.degree == 1 or not self.stalled or gap <= self.wait * self.full_gap:
            return self.degree
        return 1

    def solved(self, degree: int, lower: float, gap: float) -> None:
        gain = math.inf if self.best is None else lower - self.best
        self.best = lower if self.best is None else max(self.best, lower)
        if degree == self.degree:
            was = self.stalled
            self.stalled = gain <= STALL * max(gap, 0.0)
            self.wait = self.wait**2 if (was and self.stalled) else RESOLVE
            self.full_gap = gap
        elif gain > STALL * max(gap, 0.0):  # the cheap element found more: the full one is worth it again
            self.stalled = False


def _carried(previous_disc, previous: StaticResult, disc) -> StaticResult | None:
    """The previous static result on the refined mesh (None if it cannot be carried over). Never on
    a bed: the refined mesh interpolates the bed anew, so its facets (and lambda_c) are not the
    previous level's, and a field admissible there proves nothing here."""
    if disc.layer.bed is not None:
        return None
    if previous.stress is None:  # the stress-free field: the same on every mesh
        return previous
    try:
        return transfer_static(previous, previous_disc.mesh, disc.mesh, disc.thickness, disc.law)
    except (ValueError, IndexError, np.linalg.LinAlgError):
        return None


@dataclass(frozen=True)
class BracketRun:
    """What ``bracket_factor`` computed: the last mesh where both bounds were solved, with its two
    bounds, every step (a failed side is None in its step), and why the refinement stopped early
    if a level failed (``failure``)."""

    discretisation: object
    static: StaticResult
    kinematic: KinematicResult
    history: tuple[BracketStep, ...]
    failure: str | None = None
    floor: float | None = None  # the stress-free lower bound (``static.stress_free``), None if not proved

    @property
    def on_bed(self) -> bool:
        """The problem has a bed: every level is the layer on its own mesh's piecewise-flat bed."""
        return self.discretisation.layer.bed is not None

    @property
    def best_bounds(self) -> tuple[float, float]:
        """(largest lower, smallest upper) over all the steps and the stress-free bound: every one
        is rigorous for the same thickness function, so together they bracket lambda_c too.

        On a bed each level interpolates the bed anew (its own piecewise-flat bed, its own
        lambda_c), so bounds of different levels are not combined: the bracket is the last
        level's pair (the finest bed), with that level's stress-free bound (``floor``)."""
        if self.on_bed:
            return max(self.static.factor, self.floor or 0.0), self.kinematic.factor
        lowers = [s.lower for s in self.history if s.lower is not None] + [self.floor or 0.0]
        uppers = [s.upper for s in self.history if s.upper is not None]
        return max(lowers), min(uppers)


def _check_bracket_arguments(disc, upper_method, refine, target_gap, max_steps):
    if refine not in REFINE_MODES:
        raise ValueError(f"unknown refine {refine!r} (expected one of {REFINE_MODES})")
    if upper_method not in OPERATORS:
        raise ValueError(f"unknown upper_method {upper_method!r} (expected one of {tuple(OPERATORS)})")
    if refine is not None and isinstance(disc.thickness, MeshThickness):
        raise ProblemError(
            "refine: needs a thickness given as a function (uniform, dome, expression); "
            "values attached to a mesh cannot follow a refinement"
        )
    if not target_gap >= 0:
        raise ValueError(f"target_gap must be >= 0, got {target_gap}")
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")


def next_mesh(disc, st, kin, refine: str, max_cells: int, bulk: float, min_fraction: float, static_side: bool = True):
    """The refined mesh of the next step, or None when it would exceed ``max_cells``: the cells that
    Doerfler's rule marks and the rim cells whose zero field caps the lower bound below the upper
    (``rim_cells``; as many as the room left allows, smallest cap first)."""
    m = disc.mesh.t.shape[1]
    growth = 4 if disc.mesh.p.shape[0] == 2 else 2  # children per refined cell (at most, red)
    room = (max_cells - m) // (growth - 1)
    if room < 1:
        return None
    if refine == "uniform":
        return disc.mesh.refined(1) if m * growth <= max_cells else None
    eta = refinement_indicator(disc, st, kin, static_side)
    # green closure may refine neighbours too: keep a margin for it
    marked = doerfler_marking(eta, bulk, max_marked=max(1, room // 2), min_marked=int(math.ceil(min_fraction * m)))
    rim = limiting_rim_cells(disc, st, kin.factor)[: max(0, room // 2 - len(marked))]
    mesh = refine_cells(disc.mesh, np.union1d(marked, rim))
    return mesh if mesh.t.shape[1] <= max_cells else None


def bracket_factor(
    problem: Problem,
    disc,
    *,
    upper_method: str = "p1",
    refine: str | None = None,
    target_gap: float = 0.02,
    max_cells: int = 20000,
    max_steps: int = 30,
    bulk: float = 0.5,
    min_fraction: float = 0.05,
    solver_settings: dict | None = None,
    static_degree: int = 1,
    static_weight: str = "auto",
    on_step=None,
) -> BracketRun:
    """Lower and upper bounds on ``disc``, refined as asked until the relative gap <= target_gap.

    Every step of the history is a rigorous bracket; the run's bounds are the best over the steps.
    The static element is ``static_degree`` (with ``static_weight``: "none", "pressure" or "auto",
    ``onset.bounds.static``) while it improves the lower bound, the linear one once it has stalled
    (see STALL). A static solve that gives no usable answer on a refined mesh is replaced by the
    previous mesh's field (the same function: the same bound) and the refinement goes on; a
    kinematic one ends it, keeping every bound reached; on the first mesh the stress-free field
    (``static.stress_free``) stands in. After MAX_STATIC_FAILURES failed static levels in a row the
    refinement stops. ``failure`` says what failed, where and why. On the first mesh a SolverError is
    raised when there is nothing to keep. ``on_step(step)`` is called with every BracketStep as it
    is recorded (progress)."""
    _check_bracket_arguments(disc, upper_method, refine, target_gap, max_steps)
    history: list[BracketStep] = []
    last, notes, plan = None, [], _StaticPlan(static_degree)
    degree, floor, failed_levels = static_degree, _floor(disc), 0

    def record(step: BracketStep) -> None:
        history.append(step)
        if on_step is not None:
            on_step(step)

    for level in range(max_steps):
        st, kin, secs = solve_pair(disc, disc.walls, upper_method, solver_settings, degree, static_weight)
        n = int(disc.mesh.t.shape[1])
        solved = not isinstance(st, SolverError)
        why = None if solved else str(st)
        if not solved:  # keep the best certified field there is: the same bound on this mesh
            st = _static_fallback(st, last, disc, floor, level, notes)
            if last is None and isinstance(st, SolverError):
                raise st
        failed_levels = 0 if solved else failed_levels + 1
        if isinstance(kin, SolverError):
            if last is None:
                raise kin
            lower = None if isinstance(st, SolverError) else st.factor
            record(BracketStep(n, lower, None, None, secs, static_solved=False))
            notes.append(f"refinement stopped at {n} cells: the kinematic solve failed ({kin})")
            break
        if isinstance(st, SolverError):
            record(BracketStep(n, None, kin.factor, None, secs, static_solved=False))
            notes.append(f"refinement stopped at {n} cells: the static field could not be carried over")
            break
        gap = relative_gap(st.factor, kin.factor)
        used = st.stress.degree if (solved and st.stress is not None) else degree
        record(BracketStep(n, st.factor, kin.factor, gap, secs, solved, used, why))
        if solved:
            plan.solved(degree, st.factor, kin.factor - st.factor)
        last = (disc, st, kin)
        if refine is None or gap <= target_gap or kin.no_load:
            break
        if failed_levels >= MAX_STATIC_FAILURES:
            notes.append(
                f"refinement stopped at level {level} ({n} cells): the static solve failed at {failed_levels} levels "
                "in a row, so refining further cannot raise the certified lower bound"
            )
            break
        stall = rim_stall_note(disc, st, kin.factor, n) if solved else None
        if stall is not None:
            notes.append(stall)
            break
        mesh = next_mesh(disc, st, kin, refine, max_cells, bulk, min_fraction)
        if mesh is None:
            break
        degree = plan.next_degree(kin.factor - st.factor)
        disc = discretise(problem, mesh, disc.thickness, skip_dry_walls=True)
        if disc.layer.bed is not None:  # a new piecewise-flat bed: its own stress-free bound
            floor = _floor(disc)
    if last is not None and last[0].layer.bed is not None and last[0] is not disc:
        floor = _floor(last[0])  # the floor of the level whose pair is reported
    return BracketRun(*last, history=tuple(history), failure="; ".join(notes) or None, floor=floor)


def _floor(disc) -> float | None:
    """The stress-free bound of a discretisation (on a bed: of its own piecewise-flat bed)."""
    return stress_free_bound(disc.mesh, disc.thickness, disc.law, disc.layer.bed)
