"""lambda(split) as a function of the split parameters: geometry -> quadrature -> rigid SOCP.

``SplitEvaluator(disc, family)`` holds the precomputed quadrature of the mesh
and one compiled ``RigidSolver``; ``evaluator(p)`` returns the upper bound
lambda(split(p)) (inf for a split that carries no load or that the solver
could not solve: the search just moves on; such failures are counted).
``EvaluatorSpec`` is the picklable recipe that builds the same evaluator in a
worker process.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .bed_quadrature import BedSplitQuadrature
from .geometry import Family, interval_pieces, plan_domain, split_pieces
from .quadrature import PieceMotion, SplitGeometryError, SplitQuadrature
from .rigid import DirectRigidSolver, RigidResult, RigidSolver


@dataclass(frozen=True)
class Evaluation:
    """One split: its factor, pieces, rigid motions and the SOCP result."""

    factor: float
    params: np.ndarray
    pieces: list
    motion: PieceMotion | None
    result: RigidResult


class SplitEvaluator:
    """Evaluate splits of one family on one discretised problem."""

    def __init__(
        self,
        disc,
        family: Family,
        translation_only: bool = False,
        solver_options: dict | None = None,
        friction_cells: int | None = None,
    ):
        self.disc, self.family = disc, family
        self.dim = disc.mesh.p.shape[0]
        self.translation_only = bool(translation_only) or self.dim == 1
        if self.dim == 1 and family.name != "points":
            raise ValueError(f"split family {family.label()!r} is for plan-view domains; use 'points' on an interval")
        if self.dim == 2 and family.name == "points":
            raise ValueError("split family 'points' is for intervals")
        self.domain = None if self.dim == 1 else plan_domain(disc.problem, disc.mesh)
        self.on_bed = disc.layer.bed is not None
        if self.on_bed:  # each piece's field lifted to the facets (dvds.bed_quadrature)
            self.quad = BedSplitQuadrature(disc, self.domain)
        else:
            self.quad = SplitQuadrature(disc, self.domain, friction_cells=None if self.dim == 1 else friction_cells)
        dofs = 1 if self.dim == 1 else (2 if self.translation_only else 3)
        if self.on_bed and self.dim == 2:  # a piece's motion in space: a translation and a rotation
            dofs = 3 if self.translation_only else 6
        ncomp = 1 if self.dim == 1 else 2
        ncomp_jump = 3 if self.on_bed and self.dim == 2 else ncomp  # cut cones and the pieces' strain rates
        n_nodes = disc.mesh.p.shape[1]
        # row capacities: padded rows are cones too, so start tight; the solver grows them
        # (one recompilation, x1.5) when a split needs more
        rf = (
            family.max_pieces
            if (self.translation_only or self.dim == 1)
            else n_nodes + 2 * int(math.sqrt(n_nodes)) * family.max_pieces + 16
        )
        if self.quad.friction_grid is not None and not self.translation_only:
            nx, ny = self.quad.friction_grid.shape
            rf = min(rf, (nx + 1) * (ny + 1) + 2 * (nx + ny) * family.max_pieces + 16)
        rj = (
            4 * (family.max_pieces + len(disc.problem.walls))
            if self.dim == 1
            else 16 * family.max_pieces + 16 * len(disc.problem.walls) + 32
        )
        if self.on_bed and self.dim == 2:
            self.solver = DirectRigidSolver(family.max_pieces, dofs, solver_options)
        else:
            self.solver = RigidSolver(family.max_pieces, dofs, ncomp, ncomp_jump, rf, rj, solver_options)
        self.evaluations = 0
        self.failures = 0
        self.seconds = 0.0

    def pieces(self, params):
        if self.dim == 1:
            return interval_pieces(
                params, self.quad.x0, self.quad.x1, min_length=1e-12 * self.quad.ell, snap=tuple(self.quad.wall_x)
            )
        return split_pieces(self.family, params, self.domain)

    def evaluate(self, params) -> Evaluation:
        t0 = time.perf_counter()
        p = np.clip(np.asarray(params, dtype=float), 0.0, 1.0)
        pieces = self.pieces(p)
        try:
            system, centroids = self.quad.system(pieces, self.translation_only)
        except SplitGeometryError:  # not a valid bound: skipped, counted as a failure
            self.evaluations += 1
            self.failures += 1
            self.seconds += time.perf_counter() - t0
            return Evaluation(math.inf, p, pieces, None, RigidResult(math.inf, None, False, None))
        res = self.solver.solve(system)
        self.evaluations += 1
        if not math.isfinite(res.factor) and not res.no_load:
            self.failures += 1
        motion = None
        if res.z is not None:
            motion = PieceMotion(pieces, centroids, self.quad.ell, res.z, system.dofs, *_bed_motion(system, res.z))
        self.seconds += time.perf_counter() - t0
        f = res.factor if math.isfinite(res.factor) else math.inf
        return Evaluation(f, p, pieces, motion, res)

    def __call__(self, params) -> float:
        return self.evaluate(params).factor


def _bed_motion(system, z):
    """On a bed: (the projected nodal velocities (K, n, 2) of each piece's field, the rigid motions
    (A, Omega) (K, dofs) of the pieces); (None, None) on a plane."""
    if system.node_maps is None:
        return None, None
    zk = z.reshape(system.n_pieces, system.dofs)
    return np.einsum("knaz,z->kna", system.node_maps, z), np.einsum("kab,kb->ka", system.motion_basis, zk)


@dataclass(frozen=True)
class EvaluatorSpec:
    """Picklable recipe of a SplitEvaluator (for worker processes)."""

    disc: object
    family: Family
    translation_only: bool = False
    friction_cells: int | None = None

    def build(self) -> SplitEvaluator:
        return SplitEvaluator(self.disc, self.family, self.translation_only, friction_cells=self.friction_cells)
