"""Closed-form limits beside a computed factor (docs/model.md, section 4; docs/onset.md).

Three numbers bound lambda_c of any layer without a solve:

    sliding       int tf(h) / int f(h)                    the whole layer slides rigidly: an upper
                  (= mu_f / tan(theta) uncapped)          bound when no wall holds the layer
    edge collapse min over wet free edges e of            a strip of vanishing width along a free
                  2 int_e kbar(h) / int_e pbar(h)          edge moving outwards: an upper bound
                  (= 4 kbar(h) / (rho g h^2 cos(theta))    (1D and 2D; ShallowLaw.edge_collapse_factor)
                   for h constant along e)
    stress-free   min(tf / f, sqrt(3) kbar / pbar)         S = N' - lambda pbar I = 0, tau = -lambda f:
                  at h_max                                 a lower bound for every layer, walls or not

(kbar / pbar = 2 kappa0 / (rho g cos(theta) h) + mu and tf / f decrease with h, so the minimum
over the layer is at its thickest point h_max; tf / f = mu_f / tan(theta) everywhere unless the
basal strength cap of ShallowLaw is on.) Without walls, when the sliding factor is at most
sqrt(3) kbar / pbar the two bounds meet: lambda_c = mu_f / tan(theta) exactly.

On a bed (``[bed]``; every cell a facet inclined at theta_T, g_n = g cos(theta_T), |g_t| = g
sin(theta_T)) the plane's closed forms in theta are replaced by (docs/sheet_factor.md, section 9):

    sliding       int tf(h) J / |int rho h a1|            the whole layer sliding rigidly along the
                                                          bed in x1 (u = 1 along the bed): exact for
                                                          that mechanism where it exists (1D; a bed
                                                          b(x1) in 2D) and an upper bound without walls
                  int tf(h) J / (|g_t| int rho h J)        one plane bed (any fall line): the same
                  int tf(h) J / int rho h J |g_t|          any other bed: every facet pulled along its
                                                          own fall line, an indicator (no rigid motion
                                                          follows a curved bed), not a bound
    edge collapse 2 int_e kbar / int_e pbar, g_n of the edge's facet (an upper bound)
    stress-free   min over facets of min(tf / (rho |g_t| h), sqrt(3) kbar / pbar) at each facet's
                  thickest point (S = 0, tau = -lambda f on every facet: a lower bound)
    steepest      the wet facet of largest theta_T and tf / (rho g sin(theta_T) h) there: the
                  factor of a long uniform sheet on that slope, a local indicator, not a bound
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from onset.bounds.sheet_bed import bed_pieces, problem_bed_profile
from onset.fem import discretise
from onset.fem.thickness import cell_thickness_range, sheet_thickness
from onset.mesh import wall_facets
from onset.model import ProblemError, ShallowLaw

from .limits_bed import FacetTable, facet_table

SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class ClosedFormLimits:
    """The closed-form bounds of one layer (dimensionless factors; positions in m)."""

    sliding: float  # int tf / int f: the whole layer translating (mu_f / tan(theta) uncapped; inf on level ground)
    sliding_is_upper: bool  # no walls: the rigid translation is an admissible mechanism
    edge_collapse: float  # inf when no free edge carries material
    edge_at: tuple[float, ...] | None  # midpoint of the weakest free edge (facet)
    edge_thickness: float | None  # thickness there (m)
    h_max: float  # thickest point of the layer (m)
    yield_lower: float  # sqrt(3) kbar(h_max) / pbar(h_max)
    edge_ties: int = 1  # free edges (facets) as weak as that one (to 1e-9)
    free_edges: int = 0  # free edges (facets) that carry material
    basal_lower: float | None = None  # min over the layer of tf / f (default: = sliding)
    coulomb_sliding: float | None = None  # mu_f / tan(theta), never capped (default: = sliding)
    capped: bool = False  # the basal strength cap lowers tf somewhere
    bed: bool = False  # on a [bed]: the facets' own slopes (module docstring)
    sliding_kind: str = "plane"  # "plane", "along-bed" (a rigid mechanism), "indicator" (not a bound)
    weakest_facet_at: tuple[float, ...] | None = None  # the facet where the stress-free bound binds
    weakest_facet_angle: float | None = None  # its inclination (deg)
    steepest_angle: float | None = None  # the steepest wet facet's inclination (deg)
    steepest_at: tuple[float, ...] | None = None  # its centre (m)
    steepest_factor: float | None = None  # tf / f of a uniform sheet on it at its thickest point

    @property
    def stress_free_lower(self) -> float:
        """min(tf / f at h_max, sqrt(3) kbar(h_max) / pbar(h_max)): a lower bound of lambda_c."""
        basal = self.sliding if self.basal_lower is None else self.basal_lower
        return min(basal, self.yield_lower)

    @property
    def upper(self) -> float:
        """The best closed-form upper bound (inf when there is none)."""
        return min(self.edge_collapse, self.sliding if self.sliding_is_upper else math.inf)

    @property
    def sliding_is_exact(self) -> bool:
        """lambda_c = sliding factor exactly: no walls, and the stress-free bound reaches it."""
        return self.sliding_is_upper and self.stress_free_lower >= self.sliding * (1 - 1e-9)

    @property
    def coulomb(self) -> float:
        """mu_f / tan(theta): with a cap the resistances only drop, so < 1 still means no yield
        stress can hold the layer."""
        return self.sliding if self.coulomb_sliding is None else self.coulomb_sliding

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(stress_free_lower=self.stress_free_lower, upper=self.upper, sliding_is_exact=self.sliding_is_exact)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def closed_form_limits(problem, disc=None, held_by_walls: bool | None = None) -> ClosedFormLimits:
    """The limits of the problem's layer, on ``disc`` (the free edges and h_max from its mesh and
    layer integrals) or, for an interval domain without one, from h(x1) itself. ``held_by_walls``:
    whether a wall touches the material (default: whether there are walls); a wall on dry ground
    does not stop the whole layer from sliding."""
    if problem.bed is not None:
        return bed_limits(problem, disc, held_by_walls)
    law = ShallowLaw.from_problem(problem)
    if disc is not None:
        edge, at, h_edge, ties, n_free = _mesh_edge_collapse(disc, problem.walls)
        h_max = float(cell_thickness_range(disc.mesh, disc.thickness)[1].max())
    elif problem.domain.dim == 1:
        edge, at, h_edge, ties, n_free, h_max = _sheet_edge_collapse(problem, law)
    else:
        raise ValueError("closed_form_limits: a plan-view domain needs its discretisation")
    yield_lower = SQRT3 * float(law.shallow_yield_limit(h_max) / law.depth_integrated_pressure(h_max))
    coulomb = law.with_strength_cap(False).sliding_factor()  # mu_f / tan(theta), never capped
    capped = bool(getattr(law, "basal_strength_cap", False))
    return ClosedFormLimits(
        sliding=_whole_layer_sliding(law, problem, disc) if capped else coulomb,
        basal_lower=_ratio(law.basal_friction_threshold(h_max), law.driving_force(h_max)) if capped else coulomb,
        coulomb_sliding=coulomb,
        capped=capped,
        sliding_is_upper=not (bool(problem.walls) if held_by_walls is None else held_by_walls),
        edge_collapse=edge,
        edge_at=at,
        edge_thickness=h_edge,
        edge_ties=ties,
        free_edges=n_free,
        h_max=h_max,
        yield_lower=yield_lower if h_max > 0 else math.inf,
    )


def bed_limits(problem, disc=None, held_by_walls: bool | None = None) -> ClosedFormLimits:
    """The limits of a layer on a ``[bed]``, facet by facet (module docstring); a 1D layer without a
    discretisation is read on its bed profile, or on its mesh when the bed is not piecewise linear."""
    law = ShallowLaw.from_problem(problem)
    if disc is None and problem.domain.dim == 1:
        try:
            problem_bed_profile(problem)
        except ProblemError:
            disc = discretise(problem)
    tab = facet_table(problem, law, disc)
    if disc is not None:
        edge, at, h_edge, ties, n_free = _mesh_edge_collapse(disc, problem.walls)
    else:
        ends = [p.law for p in bed_pieces(law, problem_bed_profile(problem))]
        edge, at, h_edge, ties, n_free, _ = _sheet_edge_collapse(problem, law, (ends[0], ends[-1]))
    kind, drive = _bed_drive(tab)
    held = bool(problem.walls) if held_by_walls is None else held_by_walls
    wet = tab.h_max > 0
    hm = np.where(wet, tab.h_max, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        basal = np.where(
            wet & (tab.g_t > 0), law.basal_friction_threshold(hm, tab.g_n) / (law.density * tab.g_t * hm), np.inf
        )
        yld = np.where(
            wet, SQRT3 * law.shallow_yield_limit(hm, tab.g_n) / law.depth_integrated_pressure(hm, tab.g_n), np.inf
        )
    weakest = int(np.argmin(np.minimum(basal, yld)))
    angles = np.where(wet, tab.angles(), -np.inf)
    steep = int(np.argmax(angles))
    capped = bool(law.basal_strength_cap)
    return ClosedFormLimits(
        sliding=_ratio(tab.friction, drive) if tab.translation is None else tab.translation,
        sliding_is_upper=kind == "along-bed" and not held,
        edge_collapse=edge,
        edge_at=at,
        edge_thickness=h_edge,
        h_max=float(tab.h_max.max(initial=0.0)),
        yield_lower=float(yld.min(initial=math.inf)),
        edge_ties=ties,
        free_edges=n_free,
        basal_lower=float(basal.min(initial=math.inf)),
        coulomb_sliding=_ratio(tab.coulomb, drive),
        capped=capped,
        bed=True,
        sliding_kind=kind,
        weakest_facet_at=tuple(float(c) for c in tab.centre[weakest]) if wet.any() else None,
        weakest_facet_angle=float(tab.angles()[weakest]) if wet.any() else None,
        steepest_angle=float(angles[steep]) if wet.any() else None,
        steepest_at=tuple(float(c) for c in tab.centre[steep]) if wet.any() else None,
        steepest_factor=float(basal[steep]) if wet.any() else None,
    )


def _bed_drive(tab: FacetTable) -> tuple[str, np.ndarray]:
    """(kind, per-facet pull) of the sliding limit on a bed: along the bed in x1 where that is a
    rigid motion (|sum| taken by _ratio's caller sign), along the one plane's fall line, or each
    facet along its own fall line (an indicator)."""
    if tab.cylindrical:
        return "along-bed", np.array([abs(float(np.sum(tab.drive)))])
    if tab.one_plane:
        return "along-bed", tab.mass * tab.g_t
    return "indicator", tab.mass * tab.g_t


def _ratio(a, b) -> float:
    a, b = float(np.sum(a)), float(np.sum(b))
    return a / b if b > 0 else math.inf


def _whole_layer_sliding(law, problem, disc) -> float:
    """int tf(h) / int f(h): the layer translating downslope (rigid, D = 0)."""
    if disc is not None:
        return _ratio(disc.layer.F, disc.layer.G)
    dom = problem.domain
    x = np.linspace(dom.origin[0], dom.origin[0] + dom.length, 20001)
    h = sheet_thickness(problem)(x)
    return _ratio(law.basal_friction_threshold(h), law.driving_force(h))


def _mesh_edge_collapse(disc, walls):
    """min over the free boundary facets carrying material of 2 int_e kbar / int_e pbar."""
    fac, layer, mesh = disc.layer.facets, disc.layer, disc.mesh
    free = fac.boundary & ~(wall_facets(mesh, walls) if walls else np.zeros(len(fac.nodes), dtype=bool))
    K, P = layer.Ke.sum(axis=1), layer.Pe.sum(axis=1)
    ok = free & (P > 0)
    if not np.any(ok):
        return math.inf, None, None, 0, 0
    ratio = np.full(len(P), np.inf)
    ratio[ok] = 2.0 * K[ok] / P[ok]
    e = int(np.argmin(ratio))
    at = tuple(float(c) for c in mesh.p[:, fac.nodes[e]].mean(axis=1))
    ties = int(np.sum(ratio <= ratio[e] * (1 + 1e-9)))
    return float(ratio[e]), at, float(layer.h_nodes[fac.nodes[e]].mean()), ties, int(ok.sum())


def _sheet_edge_collapse(problem, law, end_laws=None):
    """The 1D edge collapse at the free ends of an interval (no mesh) and h_max from samples;
    ``end_laws``: the laws of the facets at the two ends (on a bed)."""
    dom = problem.domain
    h = sheet_thickness(problem)
    c, d = dom.origin[0], dom.origin[0] + dom.length
    h_max = float(np.max(h(np.linspace(c, d, 20001))))
    walls = [w.start[0] for w in problem.walls]
    ends = []
    for end, lw in zip((c, d), end_laws or (law, law)):
        he = float(h(np.array([end]))[0])
        if he > 0 and not any(abs(end - xw) <= 1e-9 * dom.length for xw in walls):
            ends.append((lw.edge_collapse_factor(he), (end,), he))
    if not ends:
        return math.inf, None, None, 0, 0, h_max
    best = min(ends, key=lambda e: e[0])
    ties = sum(e[0] <= best[0] * (1 + 1e-9) for e in ends)
    return (*best, ties, len(ends), h_max)


def bounds_this_model(result) -> bool:
    """The closed forms bound the shallow model's factor: not the vertical section's."""
    return not result.method.startswith("section")


def limit_lines(limits: ClosedFormLimits, result) -> list[str]:
    """The limits in words, with what they prove beside the computed bounds."""
    L = limits
    lines = []
    if not bounds_this_model(result):
        lines.append(
            "closed forms of the shallow model, for comparison: they bound the shallow factor, not the section's"
        )
    lines += _bed_sliding_lines(L) if L.bed else _sliding_lines(L)
    if L.sliding_is_exact:
        lines.append(
            f"  binding: lambda_c = {L.sliding:.6g} exactly (the stress-free field meets it from "
            "below): the onset mechanism is whole-layer sliding"
        )
    if L.sliding_is_upper and L.coulomb < 1:
        lines.append(
            "  no yield stress can stabilise this layer: it slides on its base whatever kappa0 and mu "
            "(only more basal friction, a gentler slope or a wall can hold it)"
        )
    elif L.sliding_is_exact and not L.capped:
        lines.append("  basal friction alone holds this layer: its yield stress does not change the factor")
    lines += _edge_lines(L, result)
    lines += _bed_lower_lines(L) if L.bed else _lower_lines(L)
    if L.stress_free_lower >= 1 and not result.at_rest and bounds_this_model(result):
        lines.append("  this bound alone proves that the layer stays at rest")
    return lines


def _sliding_lines(L: ClosedFormLimits) -> list[str]:
    name = "sliding limit int tf / int f (basal strength capped)" if L.capped else "sliding limit mu_f / tan(theta)"
    if math.isinf(L.sliding):
        return [f"{name}: inf (level ground)"]
    if L.sliding_is_upper:
        return [f"{name} = {L.sliding:.6g} (upper bound: the whole layer translating)"]
    return [f"{name} = {L.sliding:.6g} (walls hold the layer: not an upper bound here)"]


def _lower_lines(L: ClosedFormLimits) -> list[str]:
    basal = "tf / f" if L.capped else "mu_f / tan(theta)"
    return [
        f"stress-free lower bound min({basal}, sqrt(3) kbar / pbar at h_max = {L.h_max:.4g} m) "
        f"= {L.stress_free_lower:.6g}"
    ]


def _at(at) -> str:
    return f"x1 = {at[0]:.4g} m" if len(at) == 1 else f"({at[0]:.4g}, {at[1]:.4g}) m"


def _bed_sliding_lines(L: ClosedFormLimits) -> list[str]:
    """The sliding limit on a bed: a rigid motion along it, or an indicator (module docstring)."""
    capped = " (basal strength capped)" if L.capped else ""
    if L.sliding_kind == "indicator":
        return [
            f"basal resistance / downslope pull of the whole layer, each facet along its own fall line{capped} "
            f"= {L.sliding:.6g} (an indicator: on this bed no rigid motion follows every facet's fall line; "
            "not a bound)"
        ]
    name = f"sliding limit along the bed int tf J / int rho h g_t J{capped}"
    if math.isinf(L.sliding):
        return [f"{name}: inf (the bed's pull along it vanishes)"]
    if L.sliding_is_upper:
        return [f"{name} = {L.sliding:.6g} (upper bound: the whole layer sliding rigidly along the bed)"]
    return [f"{name} = {L.sliding:.6g} (walls hold the layer: not an upper bound here)"]


def _bed_lower_lines(L: ClosedFormLimits) -> list[str]:
    """The stress-free bound and the steepest facet on a bed."""
    if L.weakest_facet_at is None:
        return ["stress-free lower bound: no facet carries material (inf)"]
    lines = [
        "stress-free lower bound min over the facets of min(tf / f, sqrt(3) kbar / pbar) at each facet's "
        f"thickest point = {L.stress_free_lower:.6g} (binding on the facet at {_at(L.weakest_facet_at)}, "
        f"inclined {L.weakest_facet_angle:.3g} deg)"
    ]
    if L.steepest_angle is not None:
        basal = "tf / (rho g sin(theta) h)" if L.capped else "mu_f / tan(theta)"
        value = "inf" if not math.isfinite(L.steepest_factor) else f"{L.steepest_factor:.6g}"
        lines.append(
            f"steepest wet facet: theta = {L.steepest_angle:.3g} deg at {_at(L.steepest_at)}; a long uniform sheet "
            f"on that slope slides at {basal} = {value} (a local indicator, not a bound of this layer)"
        )
    return lines


def _edge_where(L: ClosedFormLimits) -> str:
    if len(L.edge_at) == 1:
        at = f"x1 = {L.edge_at[0]:.4g} m"
    else:
        at = f"({L.edge_at[0]:.4g}, {L.edge_at[1]:.4g}) m"
    if L.edge_ties == L.free_edges and L.free_edges > 1:
        return "every free edge alike" if len(L.edge_at) > 1 else "both free ends alike"
    if L.edge_ties > 1:
        return f"weakest free edge at {at} and {L.edge_ties - 1} more as weak"
    return f"weakest free edge at {at}"


def _edge_lines(L: ClosedFormLimits, result) -> list[str]:
    if math.isinf(L.edge_collapse):
        return ["edge collapse: no free edge carries material (it ends on dry ground or at walls): no cap"]
    formula = "4 kbar(h) / (rho g_n h^2) with the edge's facet's g_n" if L.bed else "4 kbar(h) / (rho g h^2 cos(theta))"
    lines = [
        f"edge collapse of a free edge {formula} = {L.edge_collapse:.6g} "
        f"({_edge_where(L)}, h = {L.edge_thickness:.4g} m; an upper bound)"
    ]
    up = result.upper if bounds_this_model(result) else None
    if up is not None and L.edge_collapse < up * (1 - 1e-9):
        lines.append(
            f"  below the computed upper bound {up:.6g}: lambda_c <= {L.edge_collapse:.6g}; the mesh does not "
            "resolve this collapse (its width is below a cell)"
        )
    if L.edge_collapse < 1 and not result.flows and bounds_this_model(result):
        lines.append("  this cap alone proves that the layer flows")
    return lines


def closed_form_verdict(limits: ClosedFormLimits, result) -> str | None:
    """What the closed forms prove when the computed bounds do not: flow from an upper cap < 1,
    rest from the stress-free lower bound >= 1 (None when they add nothing)."""
    if result.flows or result.at_rest or not bounds_this_model(result):
        return None
    up = limits.upper
    if up < 1:
        which = "edge collapse" if up == limits.edge_collapse else "whole-layer sliding"
        return f"FLOWS (proved by the closed form: {which} gives lambda_c <= {up:.6g} < 1)"
    if limits.stress_free_lower >= 1:
        lo = limits.stress_free_lower
        return f"at rest (proved by the closed form: the stress-free field gives lambda_c >= {lo:.6g})"
    return None
