"""Method "sheet": the exact 1D factor of an interval-domain layer (onset.bounds.sheet), on the
plane or on a ``[bed]`` of piecewise-constant slope (onset.bounds.sheet_bed)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from onset.bounds.sheet_bed import problem_bed_profile, problem_sheet_factor
from onset.fem.thickness import sheet_thickness
from onset.model import ProblemError, ShallowLaw

from .registry import Method, register
from .result import SafetyFactor


@dataclass(frozen=True)
class SheetOptions:
    """n_samples: sample points of the interval formula's search (then polished in the continuum)."""

    n_samples: int = 4001


def sheet_safety_factor(
    problem, options: SheetOptions, *, mesh=None, thickness=None, discretisation=None
) -> SafetyFactor:
    t0 = time.perf_counter()
    dom = problem.domain
    if dom.shape != "interval":
        raise ProblemError("method 'sheet': needs domain.shape = 'interval'")
    if discretisation is not None and thickness is None:
        thickness = discretisation.thickness
    h = sheet_thickness(problem, thickness)
    walls = tuple(w.start[0] for w in problem.walls)
    res = problem_sheet_factor(problem, ShallowLaw.from_problem(problem), h, walls, options.n_samples)
    details = {"interval": [res.a, res.b], "sign": res.sign, "mechanism": res.mechanism, "n_samples": res.n_samples}
    profile = problem_bed_profile(problem)
    if profile is not None:
        angles = np.degrees(profile.facet_angles(problem.slope.angle_radians))
        details["bed"] = {"kinks_m": list(profile.kinks), "facet_angles_deg": [float(a) for a in angles]}
    f = res.factor
    return SafetyFactor(
        safety_factor=f,
        method="sheet",
        status=None,
        n_cells=0,
        n_dofs=2,
        solve_seconds=time.perf_counter() - t0,
        upper=None if res.no_load else f,
        lower=None if res.no_load else f,
        no_load=res.no_load,
        details=details,
    )


register(Method("sheet", sheet_safety_factor, SheetOptions, "exact interval formula (interval domains)", "exact"))
