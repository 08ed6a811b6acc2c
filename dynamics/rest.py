"""The factor of a thickness at rest under the velocity step's own loads.

From rest (u* = 0, nothing moves in the transport) the step keeps v = 0 exactly when the
dissipation j(v) of every admissible velocity is at least the power of the step's load,
l(v) = (l - R) . v with R the reference lakes' load (``onset.fem.lake``: the well-balanced
load). That is the P1 kinematic program of ``onset.bounds.kinematic`` on the cell thickness, with
its load replaced by the step's:

    lambda_rest = min j(v)  s.t.  (l - R) . v = 1,

so a layer stays exactly at rest iff lambda_rest >= 1. It differs from onset's P1 factor of the
same cells (the bound of the P0 layer's own loads, ``final_safety_factor``) by R, of the size of
the scheme's error on a lake; for a lake (no strength) it is infinite or 0.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from onset.bounds.kinematic import p1_operators, solve_kinematic
from onset.fem.lake import lake_load
from onset.fem.layer import layer_integrals
from onset.fem.velocity_step import wet_thickness
from onset.model import MeshThickness


def rest_factor(setup, h: np.ndarray) -> float:
    """lambda_rest (module docstring) of the cell thickness h (m) on the run's mesh, bed and walls
    (``setup``: a ``dynamics.simulate.FlowSetup``)."""
    hw = wet_thickness(h, setup.settings.dry_threshold)
    if not np.any(hw > 0):
        return float("inf")
    layer = layer_integrals(setup.mesh, MeshThickness(hw, "cell"), setup.law, bed=setup.ops.bed)
    kin = p1_operators(setup.mesh, layer, setup.problem.walls, ops=setup.ops)
    R = lake_load(setup.ops, setup.law, hw, setup.settings.dry_threshold)
    kin = dc.replace(kin, load=kin.load - kin.expand.T @ R)
    return float(solve_kinematic(kin).factor)
