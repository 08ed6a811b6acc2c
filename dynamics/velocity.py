"""The velocity solvers' protocol: ``solver.solve(step, warm) -> VelocityResult``.

A solver is data (``[dynamics.velocity] solver = "..."``, ``dynamics.solvers``): it reads one
``onset.fem.velocity_step.VelocityStep`` and returns the physical result of the step,

    velocity  u^{n+1} (n, dim) (m/s; 0 off the active nodes)
    membrane  n_T (n_strain, m) (N/m): the depth-integrated stress of every cell in the norm
              coordinates of the strain (the dual of e_T: the internal force of the cells is
              S^T (|T| n)); N' = E^T n, (N'_11, N'_22, 2 N'_12), in 2D; N'_11 = n in 1D
    basal     b_i (dim, n) (N): the basal shear force lumped at the nodes (|b_i| <= F_i; on a bed
              W_i^T times the shear in the node's tangent frame, of size <= F_i + B_i: the friction
              and the bound of the jumps between facets, ``onset.fem.bed_field``)

with which the step's discrete momentum balance reads, on every free node i,

    M_i (u_i - u*_i) / dt = l_i - (S^T (|T| n))_i - b_i

(on a bed M_i is the nodal metric M_i (I + c_i c_i^T) of the field along the bed),
and a status (iterations, the error estimate relative to U = g dt, the tolerance). What the
solver needs from step to step (multipliers, penalties, factorisations) is its ``warm`` state:
opaque to the time loop, which hands it back on the next step; restart files store
``warm.arrays()`` and give them back through ``solver.warm_from_arrays``. A step that does not
reach the tolerance raises ``VelocityNotConverged``; it is never returned as a result.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from onset.conic import SolverError
from onset.fem.velocity_step import VelocityStep


@dataclass(frozen=True)
class VelocityStatus:
    """What a solver did on one step."""

    converged: bool
    iterations: int
    error_estimate: float  # the velocity error of the step over U = g dt
    tolerance: float  # the error asked for, over U
    velocity_scale: float  # U = g dt (m/s)
    max_speed: float  # max |u_i| over the active nodes (m/s)
    factorisations: int = 0  # matrix factorisations done in the step (0: reused)
    factor_seconds: float = 0.0
    solve_seconds: float = 0.0
    details: dict = field(default_factory=dict)  # the solver's own figures (JSON-ready)

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "details"} | dict(self.details)


class VelocityNotConverged(SolverError):
    """A velocity step whose error estimate stayed above the tolerance."""

    def __init__(self, message, status: VelocityStatus):
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class VelocityResult:
    """The physical result of a velocity step (module docstring) and the solver's warm state."""

    velocity: np.ndarray  # (n, dim) m/s
    membrane: np.ndarray  # (n_strain, m) N/m
    basal: np.ndarray  # (dim, n) N
    status: VelocityStatus
    warm: object = None

    def internal_force(self, step: VelocityStep) -> np.ndarray:
        """S^T (|T| n) (dim n,) (N): the cells' stress on the nodes."""
        return step.ops.strain.T @ (self.membrane * step.ops.area[None, :]).ravel()


class VelocitySolver(Protocol):
    """A velocity solver (module docstring)."""

    name: str

    def solve(self, step: VelocityStep, warm=None) -> VelocityResult: ...

    def initial_warm(self, step_ops, velocity: np.ndarray):
        """The warm state of a layer moving with ``velocity`` (n, dim), no stress known yet."""
        ...

    def at_rest(self, warm):
        """The warm state for a solve from rest (u* = 0) that keeps what ``warm`` knows of the stress."""
        ...

    def warm_from_arrays(self, arrays: dict[str, np.ndarray]):
        """The warm state saved as ``warm.arrays()`` (a restart)."""
        ...
