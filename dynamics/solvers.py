"""The velocity solvers by name (``[dynamics.velocity] solver = "..."``): ``velocity_solver(settings)``
builds the one the settings name, with its options checked (a ProblemError naming the key)."""

from __future__ import annotations

from onset.model import ProblemError, VelocitySettings

from .alg2 import Alg2Solver
from .interior_point import InteriorPointSolver
from .velocity import VelocitySolver

SOLVERS = {"alg2": Alg2Solver, "interior-point": InteriorPointSolver}


def velocity_solver(settings: VelocitySettings) -> VelocitySolver:
    """The solver of ``settings`` (its tolerance, iteration limit and options)."""
    if settings.solver not in SOLVERS:
        raise ProblemError(
            f"dynamics.velocity.solver: unknown solver {settings.solver!r} (known: {', '.join(sorted(SOLVERS))})"
        )
    return SOLVERS[settings.solver].from_settings(settings)
