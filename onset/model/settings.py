"""Settings of a flow in time ([dynamics], [dynamics.velocity]) and inflow edges ([[inflow]])."""

from __future__ import annotations

from dataclasses import dataclass, field

from .errors import ProblemError
from .validate import (
    MAX_DISCHARGE,
    MAX_SPEED,
    MAX_THICKNESS,
    MAX_TIME,
    check_at_most,
    check_nonneg,
    check_positive,
    check_range,
)


@dataclass(frozen=True)
class VelocitySettings:
    """The velocity step's solver ([dynamics.velocity]): its name (``dynamics.solvers`` lists
    them), the tolerance on the step's velocity error (relative to g dt, the speed gravity gives in
    one step), the iteration limit, and the solver's own options ([dynamics.velocity.<solver>],
    as (key, value) pairs; the solver checks them). ``[dynamics.alg2]`` is read as
    ``solver = "alg2"`` with its keys."""

    solver: str = "alg2"
    tolerance: float = 1e-6
    max_iterations: int = 5000
    options: tuple = ()

    def __post_init__(self):
        if not isinstance(self.solver, str) or not self.solver:
            raise ProblemError(f"dynamics.velocity.solver: must be a solver name, got {self.solver!r}")
        check_positive("dynamics.velocity.tolerance", self.tolerance)
        if isinstance(self.max_iterations, bool) or int(self.max_iterations) != self.max_iterations:
            raise ProblemError("dynamics.velocity.max_iterations: must be a positive integer")
        if self.max_iterations < 1:
            raise ProblemError("dynamics.velocity.max_iterations: must be a positive integer")

    def option(self, name: str, default=None):
        """The value of one of the solver's options (``default`` when not given)."""
        return dict(self.options).get(name, default)


@dataclass(frozen=True)
class DynamicsSettings:
    """Time stepping: t_end (s), cfl (-), output_interval (s), dry_threshold (m),
    initial_velocity (m/s, uniform over the wet layer), dt_max (s, optional), transport
    ("upwind": conservative momentum transport, "none": u* = u^n), order (1: first-order upwind
    fluxes; 2: limited linear reconstruction of h and u with a two-stage Heun step)."""

    t_end: float = 10.0
    cfl: float = 0.5
    output_interval: float | None = None
    dry_threshold: float = 1e-4
    initial_velocity: tuple[float, float] = (0.0, 0.0)
    dt_max: float | None = None
    transport: str = "upwind"
    order: int = 1
    stop_at_arrest: bool = True
    velocity: VelocitySettings = field(default_factory=VelocitySettings)

    def __post_init__(self):
        check_positive("dynamics.t_end", self.t_end)
        check_at_most("dynamics.t_end", self.t_end, MAX_TIME, "s")
        check_range("dynamics.cfl", self.cfl, 0.0, 1.0, lo_open=True)
        if self.output_interval is not None:
            check_positive("dynamics.output_interval", self.output_interval)
        check_nonneg("dynamics.dry_threshold", self.dry_threshold)
        if self.dt_max is not None:
            check_positive("dynamics.dt_max", self.dt_max)
        for c in self.initial_velocity:
            check_at_most("dynamics.initial_velocity", c, MAX_SPEED, "m/s")
        if self.transport not in ("upwind", "none"):
            raise ProblemError(f"dynamics.transport: unknown scheme {self.transport!r} (expected 'upwind' or 'none')")
        if isinstance(self.order, bool) or self.order not in (1, 2):
            raise ProblemError(f"dynamics.order: must be 1 or 2 (got {self.order!r})")


@dataclass(frozen=True)
class Inflow:
    """An inflow edge: boundary segment where fluid enters.

    Either thickness (m) and velocity (m/s) or discharge (m2/s, per unit edge
    length, normal to the edge). ``times`` (s) makes thickness/velocity/discharge
    time series (piecewise linear); without it they are constants.
    """

    segment: tuple[tuple[float, float], tuple[float, float]]
    thickness: tuple[float, ...] | None = None
    velocity: tuple[tuple[float, float], ...] | None = None
    discharge: tuple[float, ...] | None = None
    times: tuple[float, ...] | None = None

    def __post_init__(self):
        has_hv = self.thickness is not None or self.velocity is not None
        if has_hv == (self.discharge is not None):
            raise ProblemError("inflow: give either thickness and velocity, or discharge")
        if has_hv and (self.thickness is None or self.velocity is None):
            raise ProblemError("inflow: thickness and velocity go together")
        n = None if self.times is None else len(self.times)
        for key in ("thickness", "velocity", "discharge"):
            vals = getattr(self, key)
            if vals is None:
                continue
            if n is not None and len(vals) != n:
                raise ProblemError(f"inflow.{key}: needs {n} values, one per entry of inflow.times")
            if n is None and len(vals) != 1:
                raise ProblemError(f"inflow.{key}: a time series needs inflow.times")
        for t in self.thickness or ():
            check_nonneg("inflow.thickness", t)
            check_at_most("inflow.thickness", t, MAX_THICKNESS, "m")
        for v in self.velocity or ():
            for c in v:
                check_at_most("inflow.velocity", c, MAX_SPEED, "m/s")
        for q in self.discharge or ():
            check_nonneg("inflow.discharge", q)
            check_at_most("inflow.discharge", q, MAX_DISCHARGE, "m2/s")
        if self.times is not None:
            for t in self.times:
                check_at_most("inflow.times", t, MAX_TIME, "s")
            if any(b <= a for a, b in zip(self.times, self.times[1:])):
                raise ProblemError("inflow.times: must increase")
