"""A problem on its mesh: the one discretisation that onset, dvds and the dynamics share."""

from __future__ import annotations

from dataclasses import dataclass

from onset.mesh import Mesh, build_mesh
from onset.model import Problem, ShallowLaw, problem_thickness

from .bed import problem_facets
from .dry_walls import dry_walls
from .layer import LayerIntegrals, layer_integrals


@dataclass(frozen=True)
class Discretisation:
    """A problem on its mesh: the mesh, the thickness, the shallow law and the layer integrals.
    ``skipped_walls``: the problem's walls left out of the mesh and of the discrete problems because
    they are on dry ground (``onset.fem.dry_walls``; the walls themselves, not their indices, so that
    a variant of the problem with fewer walls keeps them right); ``walls`` are the others."""

    problem: Problem
    mesh: Mesh
    thickness: object  # ThicknessFunction or MeshThickness
    law: ShallowLaw
    layer: LayerIntegrals
    skipped_walls: tuple = ()

    @property
    def walls(self) -> tuple:
        """The walls of the discrete problems (the problem's walls but the skipped dry ones)."""
        return tuple(w for w in self.problem.walls if w not in self.skipped_walls)


def discretise(
    problem: Problem, mesh: Mesh | None = None, thickness=None, skip_dry_walls: bool = False
) -> Discretisation:
    """Mesh the problem (unless a mesh is given) and integrate the layer on it.

    ``skip_dry_walls`` (safety factors only: a flow may reach a dry wall): the walls that are dry
    on the mesh are left out of it and of the discrete problems (``onset.fem.dry_walls``: they
    provably cannot change the factor), so that the mesh is the one of the same site without them."""
    if thickness is None:
        thickness = problem_thickness(problem)
    skipped: tuple[int, ...] = ()
    if mesh is None:
        mesh, skipped = _mesh(problem, thickness, skip_dry_walls)
    elif skip_dry_walls:
        skipped = dry_walls(mesh, thickness, problem.walls)
    skipped_walls = tuple(problem.walls[k] for k in skipped)
    law = ShallowLaw.from_problem(problem)
    layer = layer_integrals(mesh, thickness, law, bed=problem_facets(problem, mesh))
    return Discretisation(
        problem=problem, mesh=mesh, thickness=thickness, law=law, layer=layer, skipped_walls=skipped_walls
    )


def _mesh(problem: Problem, thickness, skip_dry_walls: bool) -> tuple[Mesh, tuple[int, ...]]:
    """The mesh without the walls that are dry on it (all walls kept unless ``skip_dry_walls``): a
    wall found wet is added and the mesh rebuilt, until every left-out wall is dry on the mesh."""
    walls = problem.walls
    if not (skip_dry_walls and walls):
        return build_mesh(problem.domain, walls, resolve=problem.resolve), ()
    kept: set[int] = set()
    while True:
        mesh = build_mesh(problem.domain, tuple(walls[k] for k in sorted(kept)), resolve=problem.resolve)
        out = [k for k in range(len(walls)) if k not in kept]
        dry = set(dry_walls(mesh, thickness, tuple(walls[k] for k in out)))
        wet = {k for j, k in enumerate(out) if j not in dry}
        if not wet:
            return mesh, tuple(out)
        kept |= wet
