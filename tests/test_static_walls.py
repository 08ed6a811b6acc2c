"""Certified static bounds with walls anywhere: across, along and beside a rough surveyed deposit and
a dome, several walls crossing, a wall ending on the boundary; dry walls left out; a failed
certification that keeps the best bound it has."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import LOBE_DOMAIN, make_problem, write_lobe

from onset import SolverError, Thickness, Wall, safety_factor
from onset.bounds import bracket as bracket_module
from onset.bounds.bracket import bracket_factor
from onset.bounds.kinematic import p1_operators, solve_kinematic
from onset.bounds.sheet import interval_factor
from onset.bounds.static import solve_static
from onset.bounds.static.certify import EQUALITY_TOLERANCE, certify_with_reason
from onset.bounds.static.program import Program
from onset.bounds.static.rows import ConeRows
from onset.bounds.static.stress_free import stress_free_bound
from onset.fem import discretise
from onset.fem.dry_walls import cells_meeting_wall, dry_walls
from onset.model import ShallowLaw


def lobe_problem(tmp_path, walls=(), mesh_size=2.0):
    file = write_lobe(tmp_path / "lobe.asc")
    p = make_problem(
        shape="polygon",
        vertices=LOBE_DOMAIN,
        angle=28.0,
        density=1900.0,
        yield_stress=2000.0,
        basal=0.42,
        mesh_size=mesh_size,
        thickness=Thickness("raster", file=str(file), outside="zero"),
    )
    return dataclasses.replace(p, walls=tuple(Wall(*w) for w in walls))


def dome_problem(walls=(), mesh_size=1.5):
    p = make_problem(
        shape="rectangle",
        length=12.0,
        width=8.0,
        angle=25.0,
        mu=0.2,
        yield_stress=500.0,
        density=1800.0,
        basal=0.35,
        mesh_size=mesh_size,
        thickness=Thickness("dome", center=(6.0, 4.0), radius=4.0, height=1.2),
    )
    return dataclasses.replace(p, walls=tuple(Wall(*w) for w in walls))


LOBE_WALLS = {
    "across the toe": [((21.0, 2.0), (21.0, 12.0))],
    "along the flow": [((6.0, 9.0), (20.0, 9.0))],
    "beside, touching the rim": [((4.0, 3.5), (22.0, 3.5))],
    "two crossing": [((8.0, 3.0), (20.0, 15.0)), ((8.0, 15.0), (20.0, 3.0))],
    "from the boundary": [((12.0, -1.0), (14.0, 10.0))],
    "crossing the boundary": [((21.0, -5.0), (21.0, 12.0))],
}
DOME_WALLS = {
    "across": [((9.0, 1.5), (9.0, 6.5))],
    "along": [((2.0, 4.0), (10.0, 4.0))],
    "beside": [((2.0, 1.0), (10.0, 1.0))],
    "crossing the whole domain": [((9.0, 0.0), (9.0, 8.0)), ((4.0, 1.0), (10.0, 7.0))],
}


def _bounds_on_the_wall_mesh(problem, degree, weight):
    """(static with walls, static without walls, p1 with walls) on the mesh of the walls."""
    disc = discretise(problem)
    st = solve_static(disc.mesh, disc.thickness, disc.law, problem.walls, degree=degree, weight=weight)
    free = solve_static(disc.mesh, disc.thickness, disc.law, (), degree=degree, weight=weight)
    up = solve_kinematic(p1_operators(disc.mesh, disc.layer, problem.walls))
    return st, free, up


def _check_ordered(st, free, up):
    # a wall only removes traction conditions: the wall-free optimum is feasible with the walls (the
    # solvers stop within ~1e-7 of their optima, so the comparison allows that much)
    assert st.factor >= free.factor * (1 - 1e-6), (st.factor, free.factor)
    assert st.factor <= up.factor * (1 + 1e-9), (st.factor, up.factor)
    assert st.equality_residual <= EQUALITY_TOLERANCE


@pytest.mark.parametrize("case", list(LOBE_WALLS))
def test_lobe_with_walls_is_at_least_the_wall_free_bound_and_below_the_upper(tmp_path, case):
    st, free, up = _bounds_on_the_wall_mesh(lobe_problem(tmp_path, LOBE_WALLS[case]), 1, "none")
    _check_ordered(st, free, up)
    assert st.factor > 0.5 * up.factor  # a bound that says something, not a certification collapse


@pytest.mark.parametrize("case", list(DOME_WALLS))
def test_dome_with_walls_is_at_least_the_wall_free_bound_and_below_the_upper(case):
    st, free, up = _bounds_on_the_wall_mesh(dome_problem(DOME_WALLS[case]), 2, "pressure")
    _check_ordered(st, free, up)
    assert st.factor > 0.8 * up.factor


@pytest.mark.slow
@pytest.mark.parametrize("case", list(LOBE_WALLS))
def test_lobe_with_walls_degree_2_below_refined_upper_bounds(tmp_path, case):
    """The default report's element (degree 2) against the wall-free bound, and below the P1 upper
    bound with the same walls on a uniformly refined mesh."""
    p = lobe_problem(tmp_path, LOBE_WALLS[case])
    st, free, _ = _bounds_on_the_wall_mesh(p, 2, "none")
    _check_ordered(st, free, _)
    fine = discretise(p, discretise(p).mesh.refined(1))
    up = solve_kinematic(p1_operators(fine.mesh, fine.layer, p.walls))
    assert st.factor <= up.factor


def test_sheet_with_a_wall_at_its_toe_against_the_interval_formula():
    """A uniform sheet held by a wall at its downslope end: the exact factor of the interval formula
    lies in the certified bracket, which is tight."""
    p = make_problem(length=10.0, mesh_size=0.25, angle=30.0, basal=0.4, walls=[Wall((10.0, 0.0), (10.0, 0.0))])
    law = ShallowLaw.from_problem(p)
    exact = interval_factor(law, lambda x: np.ones_like(x), 10.0, walls=(10.0,)).factor
    r = safety_factor(p, "bracket", static_degree=2)
    assert r.lower <= exact * (1 + 1e-9) and exact <= r.upper * (1 + 1e-9)
    assert (r.upper - r.lower) / r.upper < 0.03
    free = safety_factor(dataclasses.replace(p, walls=()), "bracket", static_degree=2)
    assert r.lower > free.upper  # this wall holds: the factor rises above the free sheet's


def test_rectangle_held_on_three_sides_is_above_the_sheet_with_a_toe_wall():
    """Walls along the toe and both sides of a uniform rectangle: any mechanism of the rectangle is
    constrained at least as much as the sheet's, whose 1D admissible field extends to the plane (the
    side walls take N22), so lambda_c(2D) >= lambda_c(sheet): the P1 upper bound must stay above it."""
    L, W = 10.0, 4.0
    walls = [((L, 0.0), (L, W)), ((0.0, 0.0), (L, 0.0)), ((0.0, W), (L, W))]
    p = make_problem(shape="rectangle", length=L, width=W, mesh_size=1.0, angle=30.0, basal=0.4)
    p = dataclasses.replace(p, walls=tuple(Wall(*w) for w in walls))
    law = ShallowLaw.from_problem(p)
    sheet = interval_factor(law, lambda x: np.ones_like(x), L, walls=(L,)).factor
    r = safety_factor(p, "bracket")
    assert r.upper >= sheet * (1 - 1e-9) and r.lower <= r.upper


def test_a_wall_crossing_the_boundary_is_meshed_inside_and_loads_from_a_file(tmp_path):
    from shapely.geometry import LineString, Polygon

    from onset import load_problem
    from onset.mesh import wall_facets
    from onset.model import ProblemError

    p = lobe_problem(tmp_path, LOBE_WALLS["crossing the boundary"])
    mesh = discretise(p).mesh
    f = mesh.facets[:, wall_facets(mesh, p.walls)]
    covered = np.linalg.norm(mesh.p[:, f[1]] - mesh.p[:, f[0]], axis=0).sum()
    inside = Polygon(LOBE_DOMAIN).intersection(LineString([(21.0, -5.0), (21.0, 12.0)])).length
    assert covered == pytest.approx(inside, rel=1e-9)
    text = (
        '[slope]\nangle = 28.0\n[material]\nlaw = "bingham"\ndensity = 1900.0\nyield_stress = 2000.0\n'
        'viscosity = 50.0\n[base]\nfriction = 0.42\n[domain]\nshape = "rectangle"\nlength = 10.0\n'
        'width = 5.0\nmesh_size = 1.0\n[thickness]\nkind = "uniform"\nvalue = 1.0\n[[walls]]\nsegment = '
    )
    (tmp_path / "a.toml").write_text(text + "[[8.0, -3.0], [8.0, 9.0]]\n")
    q = load_problem(tmp_path / "a.toml")
    m = discretise(q).mesh
    assert np.sum(wall_facets(m, q.walls)) >= 5  # the whole width, 5 m at 1 m
    (tmp_path / "b.toml").write_text(text + "[[12.0, -3.0], [12.0, 9.0]]\n")
    with pytest.raises(ProblemError, match="walls\\[0\\].segment"):
        load_problem(tmp_path / "b.toml")


def test_cells_meeting_a_wall_against_shapely(tmp_path):
    from shapely.geometry import LineString, Polygon

    disc = discretise(lobe_problem(tmp_path))
    rng = np.random.default_rng(5)
    V = disc.mesh.p[:, disc.mesh.t]
    tris = [Polygon(V[:, :, k].T) for k in range(V.shape[2])]
    for _ in range(6):
        a, b = rng.uniform((0, 0), (30, 18), (2, 2))
        got = cells_meeting_wall(disc.mesh, Wall(tuple(a), tuple(b)))
        seg = LineString([a, b])
        want = np.array([t.distance(seg) <= 1e-9 for t in tris])
        assert np.array_equal(got, want)


def test_dry_wall_is_left_out_and_the_factor_is_the_plain_one(tmp_path):
    dry = [((29.0, 2.0), (29.0, 12.0))]  # below the toe, on bare ground
    p = lobe_problem(tmp_path, dry)
    plain = lobe_problem(tmp_path)
    disc = discretise(p, skip_dry_walls=True)
    assert disc.skipped_walls == p.walls and disc.walls == ()
    assert np.array_equal(disc.mesh.p, discretise(plain).mesh.p)
    with_wall = discretise(p)  # kept (the dynamics): its mesh runs along the wall
    assert dry_walls(with_wall.mesh, with_wall.thickness, p.walls) == (0,)
    a, b = safety_factor(p, "p1"), safety_factor(plain, "p1")
    assert a.safety_factor == b.safety_factor
    wet = lobe_problem(tmp_path, LOBE_WALLS["across the toe"])
    assert discretise(wet, skip_dry_walls=True).skipped_walls == ()
    both = lobe_problem(tmp_path, dry + LOBE_WALLS["across the toe"])
    d2 = discretise(both, skip_dry_walls=True)
    assert d2.skipped_walls == both.walls[:1] and d2.walls == both.walls[1:]
    # the report's variants (a wall removed) on the same discretisation keep the wet wall
    variant = dataclasses.replace(both, walls=both.walls[1:])
    assert dataclasses.replace(d2, problem=variant).walls == both.walls[1:]


def test_stress_free_bound_closed_form():
    p = dome_problem()
    disc = discretise(p)
    law = disc.law
    h = 1.2  # the dome's top is a vertex of no cell, but the proved range reaches it
    theta = math.radians(25.0)
    want = min(0.35 / math.tan(theta), math.sqrt(3) * law.shallow_yield_limit(h) / law.depth_integrated_pressure(h))
    got = stress_free_bound(disc.mesh, disc.thickness, law)
    assert got == pytest.approx(want, rel=1e-9)
    st = solve_static(disc.mesh, disc.thickness, law, (), degree=1)
    assert st.factor >= got * (1 - 1e-9)  # the stress-free field is one of the static fields


def _program(A, c):
    cones = (ConeRows("yield", (sp.identity(2, format="csr"),), (np.zeros(2),), np.ones(2), np.zeros(2, dtype=int)),)
    return Program(sp.identity(2, format="csr"), cones, sp.csr_matrix(A), np.asarray(c, float), math.inf)


def test_certification_corrects_a_small_residual_and_refuses_an_impossible_one():
    # consistent: z1 + z2 = 0; a solver's point off by 1e-5 is corrected and certified
    cert, why = certify_with_reason(_program([[1.0, 1.0]], [0.0]), np.array([0.3, -0.29999]), 0.7, 1)
    assert cert is not None and why == "" and cert.projected and cert.factor == pytest.approx(0.7)
    assert abs(cert.z.sum()) <= EQUALITY_TOLERANCE
    # z1 + z2 = 0 and z1 + z2 + lambda = 0 only hold for lambda = 0: refused, with the reason
    cert, why = certify_with_reason(_program([[1.0, 1.0], [1.0, 1.0]], [0.0, 1.0]), np.array([0.3, -0.3]), 0.7, 1)
    assert cert is None and "could not be removed" in why


def test_a_failed_static_solve_keeps_the_stress_free_bound_and_stops_refining(monkeypatch):
    p = dome_problem(mesh_size=2.0)
    disc = discretise(p)
    floor = stress_free_bound(disc.mesh, disc.thickness, disc.law)

    def fails(*args, **kw):
        raise SolverError("CLARABEL gave no usable answer (test)")

    monkeypatch.setattr(bracket_module, "solve_static_with_fallback", fails)
    run = bracket_factor(p, disc, refine="adaptive", target_gap=1e-6, static_weight="pressure", static_degree=2)
    assert run.best_bounds[0] == floor and run.static.stress is None
    assert len(run.history) == 2 and all(not s.static_solved for s in run.history)
    assert "level 0" in run.failure and "(test)" in run.history[0].static_failure
    assert "refinement stopped at level 1" in run.failure
