"""Walls with a height at onset: the safety factor takes a wall as holding the whole depth of the
layer against it, so a wall with a height must stand above the layer wherever the layer touches it
(docs/report.md, "Walls with a height"). A wall lower than the layer would let the part above its
crest pass (a flow run overtops it: ``dynamics.overtopping``), and a factor computed with it as a
full wall could be above the true one; such a wall is refused. Used by ``onset report``, ``onset
dvds`` and ``onset sweep`` (its base problem)."""

from __future__ import annotations

import numpy as np

from onset.mesh import build_mesh
from onset.model import ProblemError
from onset.model.thickness import ThicknessFunction, problem_thickness

from .dry_walls import cells_meeting_wall
from .thickness import cell_thickness_range


class WallBelowLayer(ProblemError):
    """A wall with a height lower than the layer it touches (a sweep records it for the point)."""


def check_wall_heights(problem, mesh=None) -> None:
    """A wall with a height must stand above the layer along its whole length: the safety factor
    takes a wall as holding the layer to its full depth, which a wall lower than the layer does not
    (the part above its crest could pass: a flow run overtops it). The layer at a wall is the
    largest thickness on the mesh's cells that meet the wall (``onset.fem.dry_walls``: exact for
    values on a mesh and a flow's state, proved for the kinds with a cell range, sampled for an
    expression), and for a thickness function also its values along the wall every mesh_size / 4.
    A wall lower than the layer is refused (one line naming the wall's key and both ways out).
    ``mesh``: the problem's mesh if it is built already (the walls need not be in it)."""
    walls = [(k, w) for k, w in enumerate(problem.walls) if w.height is not None]
    if not walls:
        return
    h = problem_thickness(problem)  # normal to the bed (vertical depths turned: docs/bed.md)
    mesh = mesh or build_mesh(problem.domain, problem.walls, resolve=problem.resolve)
    hi = cell_thickness_range(mesh, h)[1]
    step = max(problem.domain.mesh_size, 1e-9) / 4
    for k, w in walls:
        top = float(hi[cells_meeting_wall(mesh, w)].max(initial=0.0))
        if isinstance(h, ThicknessFunction):
            a, b = np.asarray(w.start), np.asarray(w.end)
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
            pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
            top = max(top, float(h(pts[:, : problem.domain.dim]).max()))
        if top > w.height:
            _lower_than_layer(k, w, top)


def _lower_than_layer(k: int, w, top: float) -> None:
    raise WallBelowLayer(
        f"{w.label or f'walls[{k}]'}.height: the layer is {top:.3g} m thick at the wall, above its "
        f"height {w.height:g} m; the safety factor takes a wall as holding the whole layer: remove the "
        "height (a full wall: its factor is at least the true one, not on the safe side), or remove the "
        "wall (the factor without it is lower: on the safe side)"
    )
