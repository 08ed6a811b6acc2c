"""Where the shallow model is unconservative: basal friction above the material's own shear strength.

The paper's basal threshold tf(h) = mu_f rho g cos(theta) h grows without bound with h, while a
band of the material just above the bed carries at most its shear strength
kappa0 + mu rho g cos(theta) h. Where tf exceeds it (h > h*, ``ShallowLaw.strength_cap_thickness``)
the real layer shears above the base and the shallow factor over-estimates the real one
(docs/sheet_factor.md, section 5). ``[base] strength_cap = true`` caps tf by that strength.

``basal_cap_note`` adds a warning (and ``details["basal_cap"]``) to a result wherever the cap is
active or would be, with the paper's and the capped factor side by side for an interval domain
(the exact sheet formula, milliseconds); ``onset.methods.registry.paper_and_capped`` computes any
method both ways, for a report that shows both. Every method certifies the capped threshold too
(the static bound's friction rows read ``law.basal_friction_threshold`` and stay rigorous for its
concave, capped form).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from onset.bounds.sheet_bed import bed_pieces, problem_bed_profile, problem_sheet_factor
from onset.fem.bed import problem_facets
from onset.fem.thickness import cell_thickness_range, sheet_thickness
from onset.mesh import build_mesh
from onset.model import Problem, ProblemError, ShallowLaw, problem_thickness

from .result import SafetyFactor


def with_strength_cap(problem: Problem, cap: bool = True) -> Problem:
    """The same problem with [base] strength_cap set to ``cap``."""
    return dataclasses.replace(problem, base=dataclasses.replace(problem.base, strength_cap=bool(cap)))


def layer_max_thickness(problem: Problem, result: SafetyFactor | None = None, thickness=None) -> float:
    """The largest thickness of the layer (m): on the result's discretisation if it has one, on
    4001 samples of a sheet, else on the problem's mesh."""
    disc = None if result is None else result.discretisation
    if disc is not None:
        return float(np.max(cell_thickness_range(disc.mesh, disc.thickness)[1], initial=0.0))
    dom = problem.domain
    if dom.shape == "interval":
        h = sheet_thickness(problem, thickness)
        return float(np.max(h(dom.origin[0] + np.linspace(0.0, dom.length, 4001))))
    mesh = build_mesh(dom, problem.walls, resolve=problem.resolve)
    th = thickness or problem_thickness(problem)
    return float(np.max(cell_thickness_range(mesh, th)[1], initial=0.0))


def sheet_factors(problem: Problem, thickness=None) -> tuple[float, float]:
    """(paper, capped): the exact 1D factors of an interval-domain problem without and with the cap
    (remembered for the last problems given without a thickness: the methods call this on every
    result)."""
    if thickness is None:
        try:
            return _cached_sheet_factors(problem)
        except TypeError:  # a problem that cannot be hashed
            pass
    return _sheet_factors(problem, thickness)


@functools.lru_cache(maxsize=32)
def _cached_sheet_factors(problem: Problem) -> tuple[float, float]:
    return _sheet_factors(problem, None)


def _sheet_factors(problem: Problem, thickness) -> tuple[float, float]:
    law = ShallowLaw.from_problem(problem)
    h = sheet_thickness(problem, thickness)
    walls = tuple(w.start[0] for w in problem.walls)
    out = [problem_sheet_factor(problem, law.with_strength_cap(cap), h, walls).factor for cap in (0, 1)]
    return out[0], out[1]


def bed_cap_facet(problem: Problem, law: ShallowLaw, result: SafetyFactor | None = None, thickness=None):
    """On a bed: (h*_T, h_max,T) of the facet where the layer exceeds its own cap thickness
    h*_T = kappa0 / ((mu_f - mu) rho g_n,T) by the largest factor h_max,T / h*_T (each facet's
    normal gravity g_n,T; on the result's mesh, the sheet's bed profile, or the problem's mesh)."""
    disc = None if result is None else result.discretisation
    profile = _profile_or_none(problem) if disc is None and problem.domain.shape == "interval" else None
    if disc is not None and disc.layer.bed is not None:
        g_n, h_max = disc.layer.bed.normal_gravity, cell_thickness_range(disc.mesh, disc.thickness)[1]
    elif profile is not None:
        h = sheet_thickness(problem, thickness)
        pieces = bed_pieces(law, profile)
        g_n = np.array([p.law.normal_gravity for p in pieces])
        h_max = np.array([float(np.max(h(np.linspace(p.start, p.end, 2001)))) for p in pieces])
    else:
        mesh = build_mesh(problem.domain, problem.walls, resolve=problem.resolve)
        th = thickness or problem_thickness(problem)
        g_n, h_max = problem_facets(problem, mesh).normal_gravity, cell_thickness_range(mesh, th)[1]
    hstar = law.strength_cap_thickness() * law.normal_gravity / g_n
    with np.errstate(divide="ignore", invalid="ignore"):
        k = int(np.argmax(np.where(h_max > 0, h_max / hstar, 0.0)))
    return float(hstar[k]), float(h_max[k])


def _profile_or_none(problem: Problem):
    """The bed profile of an interval problem, or None when its bed is not piecewise linear."""
    try:
        return problem_bed_profile(problem)
    except ProblemError:
        return None


def cap_warning(
    law: ShallowLaw, hstar: float, hmax: float, factors: tuple[float, float] | None, bed: bool = False
) -> str:
    """The sentence of a result where tf exceeds the basal shear strength (h > hstar); on a bed
    ``hstar`` and ``hmax`` are those of the facet where the layer exceeds its own h* most."""
    if bed:
        where = (
            "the basal friction mu_f rho g_n h exceeds the material's shear strength at the base "
            "kappa0 + mu rho g_n h (g_n each facet's normal gravity) where h > kappa0 / ((mu_f - mu) rho g_n) "
            f"({hstar:.3g} m on the facet where the layer exceeds it most, {hmax:.3g} m thick there)"
        )
    else:
        where = (
            f"the basal friction mu_f rho g cos(theta) h exceeds the material's shear strength at the base "
            f"kappa0 + mu rho g cos(theta) h where h > {hstar:.3g} m (the layer reaches {hmax:.3g} m)"
        )
    if law.basal_strength_cap:
        head = f"{where}: the basal resistance is capped there ([base] strength_cap = true)"
        if factors is None:
            return head + "; the paper's uncapped factor is higher (compute it with strength_cap = false)"
        return (
            head + f"; capped factor {factors[1]:.4g}, the paper's uncapped one {factors[0]:.4g} (exact sheet formula)"
        )
    head = f"{where}: the real layer shears just above the base and the shallow factor over-estimates the real one"
    if factors is None:
        return head + "; set [base] strength_cap = true for the capped factor"
    paper, capped = factors
    if capped >= paper * (1 - 1e-9):
        return head + f" where that governs (here the cap does not change the factor: {paper:.4g}, exact sheet formula)"
    return head + f": capped factor {capped:.4g} against {paper:.4g} (exact sheet formula; [base] strength_cap = true)"


def basal_cap_note(problem: Problem, result: SafetyFactor, thickness=None) -> SafetyFactor:
    """The result with the basal-cap warning and ``details["basal_cap"]`` where tf exceeds the
    basal shear strength somewhere on the layer (unchanged elsewhere)."""
    law = ShallowLaw.from_problem(problem)
    hstar = law.strength_cap_thickness()
    if not math.isfinite(hstar) or result.method.startswith("section"):
        return result
    if problem.bed is not None:
        hstar, hmax = bed_cap_facet(problem, law, result, thickness)
    else:
        hmax = layer_max_thickness(problem, result, thickness)
    if not hmax > hstar:
        return result
    factors = None
    if problem.domain.shape == "interval" and (problem.bed is None or _profile_or_none(problem) is not None):
        factors = sheet_factors(problem, thickness)  # the exact sheet formula (a bed of piecewise-constant slope)
    info = {"strength_cap": law.basal_strength_cap, "cap_thickness_m": hstar, "max_thickness_m": hmax}
    if factors is not None:
        info.update(paper_sheet_factor=factors[0], capped_sheet_factor=factors[1])
    return dataclasses.replace(
        result,
        warnings=result.warnings + (cap_warning(law, hstar, hmax, factors, bed=problem.bed is not None),),
        details={**result.details, "basal_cap": info},
    )
