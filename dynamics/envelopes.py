"""Envelopes of a flow run: what a hazard map shows, accumulated over every step.

After every time step (``update``, an ``on_step`` observer; also for the initial state):

    max_thickness[T]        = max_n h_T^n                                  (m, per cell)
    max_speed[i]            = max_n |u_i^n|                                (m/s, per node)
    max_dynamic_pressure[i] = max_n rho |u_i^n|^2                          (Pa, per node)
    arrival_time[T]         = min { t^n : h_T^n > h_f }                    (s, per cell; NaN: never)

with h_f = ``dynamics.front.front_thickness`` (max(10 dry_threshold, 1 mm)): a cell counts as
reached when its thickness first exceeds the level of the front, so the arrival-time map's
isochrone at t is (to a cell) the front at t. The speed is that of the nodes of the velocity
problem (the scheme sets u = 0 on dry ground and on walls). ``rho |u|^2`` is the dynamic
pressure of a flow stopped by an obstacle with no splash (twice the stagnation pressure
rho |u|^2 / 2: the usual design load of an avalanche on a structure facing it).

The maxima are taken at the steps, not between them: a value reached inside a step is not
seen. Every update is a max or a first time, so updating twice with one state changes nothing,
and the arrays saved with a snapshot (``arrays`` / ``from_arrays``) continue bit for bit on a
restart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ARRAY_NAMES = ("max_thickness", "max_speed", "max_dynamic_pressure", "arrival_time")


@dataclass
class Envelopes:
    """Running maxima and arrival times (see the module docstring); mutable, updated in place."""

    density: float  # kg/m3
    level: float  # h_f (m)
    max_thickness: np.ndarray  # (m,) m
    max_speed: np.ndarray  # (n,) m/s
    max_dynamic_pressure: np.ndarray  # (n,) Pa
    arrival_time: np.ndarray  # (m,) s, NaN where never reached

    @classmethod
    def empty(cls, n_cells: int, n_nodes: int, density: float, level: float) -> Envelopes:
        return cls(
            density=float(density),
            level=float(level),
            max_thickness=np.zeros(n_cells),
            max_speed=np.zeros(n_nodes),
            max_dynamic_pressure=np.zeros(n_nodes),
            arrival_time=np.full(n_cells, np.nan),
        )

    def update(self, t: float, h: np.ndarray, u: np.ndarray, speed: np.ndarray | None = None) -> None:
        """Include the state (t, h per cell, u per node) in the envelopes; ``speed`` (n,) m/s: the
        nodes' speed when it is not |u| (on a bed, along the bed)."""
        speed = np.sqrt(np.einsum("nd,nd->n", u, u)) if speed is None else speed
        np.maximum(self.max_thickness, h, out=self.max_thickness)
        np.maximum(self.max_speed, speed, out=self.max_speed)
        np.maximum(self.max_dynamic_pressure, self.density * speed * speed, out=self.max_dynamic_pressure)
        new = np.isnan(self.arrival_time) & (h > self.level)
        self.arrival_time[new] = t

    def arrays(self) -> dict[str, np.ndarray]:
        """The four arrays by name (for the restart state and the VTU files)."""
        return {k: getattr(self, k) for k in ARRAY_NAMES}

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        """Continue from saved arrays (a restart); shapes must match."""
        for k in ARRAY_NAMES:
            a = np.asarray(arrays[k], dtype=float)
            if a.shape != getattr(self, k).shape:
                raise ValueError(f"envelope {k}: saved shape {a.shape} does not fit {getattr(self, k).shape}")
            setattr(self, k, a.copy())

    def summary(self) -> dict:
        """Largest values over the domain (JSON-ready)."""
        reached = ~np.isnan(self.arrival_time)
        return {
            "front_thickness_m": self.level,
            "max_thickness_m": float(self.max_thickness.max(initial=0.0)),
            "max_speed_m_s": float(self.max_speed.max(initial=0.0)),
            "max_dynamic_pressure_Pa": float(self.max_dynamic_pressure.max(initial=0.0)),
            "cells_reached": int(reached.sum()),
            "last_arrival_s": float(np.max(self.arrival_time[reached])) if np.any(reached) else None,
        }
