"""The kinematic upper bounds on a bed: a plane given as a bed (tilted in any direction, on the
plane's mesh mapped to the horizontal) gives the plane model's factors; b = 0 is the plane path;
on a curved bed the bounds converge and stay above the better bound."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
import skfem
from conftest import make_problem

from onset import Slope, Thickness, Wall, safety_factor
from onset.bounds.kinematic import OPERATORS, solve_kinematic
from onset.fem import discretise
from onset.mesh import structured_interval
from onset.model.bed import Bed
from onset.model.thickness import ThicknessFunction

THETA, PHI = 25.0, 30.0  # the plane's angle, and its fall line's direction in the horizontal (deg)


def _affine(theta: float, phi: float) -> np.ndarray:
    """Plane coordinates -> horizontal: x1 -> cos(theta) x1 along the fall line, rotated by phi."""
    c, s = math.cos(math.radians(phi)), math.sin(math.radians(phi))
    return np.array([[c, -s], [s, c]]) @ np.diag([math.cos(math.radians(theta)), 1.0])


def _mapped_thickness(h: ThicknessFunction, A: np.ndarray) -> ThicknessFunction:
    """h o A^-1 with its proved cell ranges (an affine map keeps cells convex and their vertices)."""
    Ai = np.linalg.inv(A)

    def func(x, y):
        q = np.einsum("ij,j...->i...", Ai, np.stack(np.broadcast_arrays(x, y)))
        return h.func(q[0], q[1])

    def wrap(g):
        return None if g is None else (lambda verts, *rest: g(verts @ Ai.T, *rest))

    return ThicknessFunction(
        func,
        h.description,
        wrap(h.cell_range),
        wrap(h.remainder_range),
        wrap(h.quadratic_remainder_range),
        wrap(h.positive_part_of),
    )


def _tilted_plane_as_bed(problem):
    """(plane discretisation, the same layer on the plane given as a bed over the horizontal)."""
    disc = discretise(problem)
    A = _affine(THETA, PHI)
    t = math.tan(math.radians(THETA))
    b = f"{-t * math.cos(math.radians(PHI))!r} * x + {-t * math.sin(math.radians(PHI))!r} * y"
    walls = tuple(Wall(tuple(A @ np.array(w.start)), tuple(A @ np.array(w.end))) for w in problem.walls)
    bed_problem = dc.replace(problem, slope=Slope(0.0, problem.slope.gravity), bed=Bed(expression=b), walls=walls)
    mesh = skfem.MeshTri(A @ disc.mesh.p, disc.mesh.t)
    return disc, discretise(bed_problem, mesh, _mapped_thickness(disc.thickness, A))


DOME = Thickness("dome", center=(6.0, 4.0), radius=4.0, height=1.2)
WALL = (Wall((9.0, 1.5), (9.0, 6.5)),)


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
@pytest.mark.parametrize("law,mu", [("bingham", 0.0), ("drucker-prager", 0.2)])
def test_a_tilted_plane_given_as_a_bed_gives_the_plane_factors(method, law, mu):
    p = make_problem(
        "rectangle", angle=THETA, basal=0.35, yield_stress=500.0, mu=mu, law=law, length=12.0, width=8.0,
        mesh_size=0.6, thickness=DOME, walls=WALL,
    )  # fmt: skip
    plane, bed = _tilted_plane_as_bed(p)
    assert bed.layer.bed is not None and not np.all(bed.layer.bed.grad_b == 0)
    f0 = solve_kinematic(OPERATORS[method](plane.mesh, plane.layer, plane.walls)).factor
    f1 = solve_kinematic(OPERATORS[method](bed.mesh, bed.layer, bed.walls)).factor
    assert f1 == pytest.approx(f0, rel=1e-6)


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
def test_a_tilted_line_given_as_a_bed_gives_the_plane_factor_in_1d(method):
    th = math.radians(20.0)
    p = make_problem(
        basal=0.3, yield_stress=500.0, mu=0.3, thickness=Thickness("dome", center=(5.0, 0.0), radius=5.0, height=1.0)
    )
    h = f"maximum(0, 1 - (x / {math.cos(th)!r} - 5)**2 / 25)"
    pb = dc.replace(
        p,
        slope=Slope(0.0, 9.81),
        bed=Bed(expression=f"{-math.tan(th)!r} * x"),
        thickness=Thickness("expression", expression=h),
    )
    mesh = structured_interval(10.0, 80)
    f0 = safety_factor(p, method, mesh=mesh).safety_factor
    f1 = safety_factor(pb, method, mesh=skfem.MeshLine(np.sort(mesh.p[0]) * math.cos(th))).safety_factor
    assert f1 == pytest.approx(f0, rel=1e-6)


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
@pytest.mark.parametrize("shape", ["interval", "rectangle"])
def test_a_flat_bed_is_the_plane_path(method, shape):
    """b = 0 over [slope] angle theta: the facets are the plane's (J = 1, Q = I, no kink), the
    same cones as the plane's program; the factor to the round-off of the layer's integrals."""
    p = make_problem(
        shape,
        angle=20.0,
        basal=0.4,
        yield_stress=800.0,
        mu=0.2,
        mesh_size=0.8,
        thickness=DOME if shape == "rectangle" else None,
    )
    pb = dc.replace(p, bed=Bed(expression="0 * x"))
    plane, bed = discretise(p), discretise(pb)
    o0 = OPERATORS[method](plane.mesh, plane.layer, plane.walls)
    o1 = OPERATORS[method](bed.mesh, bed.layer, bed.walls)
    assert [M.shape for M in o1.friction + o1.jump] == [M.shape for M in o0.friction + o0.jump]
    assert solve_kinematic(o1).factor == pytest.approx(solve_kinematic(o0).factor, rel=1e-10)
