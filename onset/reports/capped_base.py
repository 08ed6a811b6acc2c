"""The capped-base factor beside the paper's, where the paper's is not conservative.

The paper's basal threshold mu_f rho g cos(theta) h exceeds the shear strength of the material at
the base, kappa0 + mu rho g cos(theta) h, wherever h > h* = kappa0 / ((mu_f - mu) rho g cos(theta))
(``ShallowLaw.strength_cap_thickness``). Where the layer reaches h > h*, the real layer can shear
just above the bed instead, and the factor with tf(h) = min(mu_f n h, kappa0 + mu n h) (``[base]
strength_cap = true``) is the one a design may use: it is never above the paper's (a cap only
lowers a resistance). ``capped_companion`` computes it by the result's own method and options (the
same refinement to the same target gap, from the same starting mesh) for a report on a plan-view
layer; an interval layer's warning already gives both (the exact sheet formula).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from onset.conic import SolverError
from onset.methods import SafetyFactor, safety_factor
from onset.methods.basal_cap import with_strength_cap
from onset.model import Problem

# methods solved again on the result's mesh (or refined like it) without being told their options
FINITE_ELEMENT_METHODS = ("p1", "p1-discontinuous", "static", "bracket")


@dataclass(frozen=True)
class CappedFactor:
    """The factor of the same layer with the capped basal threshold (dimensionless; h in m)."""

    result: SafetyFactor | None  # the capped solve (its own bounds, verdict, mesh, history); None: failed
    cap_thickness_m: float  # h*: the cap is active where h > h*
    max_thickness_m: float  # the layer's largest thickness
    failure: str = ""  # why the capped solve gave no factor

    def lines(self, verdict: str) -> list[str]:
        """The report's lines (``verdict`` the capped result's verdict line)."""
        r = self.result
        if r is None:
            return [
                f"not computed: {self.failure} (the basal friction exceeds the material's strength at the base "
                f"where h > {self.cap_thickness_m:.3g} m; set [base] strength_cap = true to compute it alone)"
            ]
        head = f"{r.safety_factor:.6g}" if math.isfinite(r.safety_factor) else "inf"
        out = [
            f"{head}, with the basal resistance capped by the material's strength at the base where "
            f"h > {self.cap_thickness_m:.3g} m (the layer reaches {self.max_thickness_m:.3g} m): the factor a "
            "design may use",
            f"verdict: {verdict}",
        ]
        if r.lower is not None or r.upper is not None:
            lo = "-" if r.lower is None else f"{r.lower:.6g}"
            up = "-" if r.upper is None else f"{r.upper:.6g}"
            out.append(f"bounds: {lo} <= lambda <= {up}; {r.n_cells} cells, {r.solve_seconds:.3g} s")
        return out


def needs_capped_factor(result: SafetyFactor, problem: Problem) -> bool:
    """A plan-view layer computed with the paper's threshold that reaches h > h* (the basal-cap
    warning's condition, ``details["basal_cap"]``)."""
    info = (result.details or {}).get("basal_cap")
    return bool(info) and not info.get("strength_cap") and problem.domain.dim == 2 and not result.no_load


def capped_companion(
    result: SafetyFactor,
    problem: Problem,
    options: dict | None = None,
    solve: Callable[[Problem], SafetyFactor] | None = None,
) -> CappedFactor | None:
    """The capped factor of ``result``'s layer (None where the paper's threshold is conservative:
    ``needs_capped_factor``). ``solve(capped_problem)`` replaces the default solve: the result's
    method with ``options`` (refinement included) from the problem's own mesh, or on the
    result's mesh when it was not refined. A DVDS result is searched again only when its
    ``options`` are given (None otherwise)."""
    if not needs_capped_factor(result, problem):
        return None
    if solve is None and options is None and result.method not in FINITE_ELEMENT_METHODS:
        return None  # a search (dvds) is repeated only with the options it was run with
    info = result.details["basal_cap"]
    capped = with_strength_cap(problem, True)
    run = solve or _same_method(result, options)
    where = float(info["cap_thickness_m"]), float(info["max_thickness_m"])
    try:
        return CappedFactor(run(capped), *where)
    except SolverError as exc:  # the paper's report is not lost for it
        return CappedFactor(None, *where, failure=f"the solver failed ({exc})")


def _same_method(result: SafetyFactor, options: dict | None) -> Callable[[Problem], SafetyFactor]:
    opts = dict(options or {})
    if result.method == "dvds":
        opts.update(progress=False, compare_p1=False)
    disc = result.discretisation
    refined = opts.get("refine") is not None

    def run(variant: Problem) -> SafetyFactor:
        if refined or disc is None:
            return safety_factor(variant, result.method, **opts)
        # the same mesh and thickness; the layer integrals again (the basal threshold changed)
        return safety_factor(variant, result.method, mesh=disc.mesh, thickness=disc.thickness, **opts)

    return run


def capped_dict(c: CappedFactor, verdict: str | None, verdict_line: str | None) -> dict:
    """report.json's "capped_base": the capped factor, its bounds and verdict, where the cap acts."""
    r = c.result
    if r is None:
        return {"safety_factor": None, "failure": c.failure, "cap_thickness_m": c.cap_thickness_m}
    d = {
        "safety_factor": _num(r.safety_factor),
        "verdict": verdict,
        "verdict_line": verdict_line,
        "bounds": {"upper": _num(r.upper), "lower": _num(r.lower), "relative_gap": _num(r.relative_gap)},
        "method": r.method,
        "n_cells": int(r.n_cells),
        "solve_seconds": float(r.solve_seconds),
        "cap_thickness_m": c.cap_thickness_m,
        "max_thickness_m": c.max_thickness_m,
        "warnings": list(r.warnings),
    }
    hist = (r.details or {}).get("history")
    if hist is not None:
        d["history"] = hist
        d["reached_target"] = (r.details or {}).get("reached_target")
    return d


def _num(v):
    return None if v is None or not math.isfinite(v) else float(v)


__all__ = ["CappedFactor", "capped_companion", "capped_dict", "needs_capped_factor"]
