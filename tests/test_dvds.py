"""DVDS (discontinuous velocity domain splitting): exactness in 1D, bounds and quadrature in 2D."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import make_problem, shipped_example

from dvds.evaluator import SplitEvaluator
from dvds.geometry import Family, parse_family, split_pieces
from dvds.search import search
from onset import Thickness, Wall
from onset.bounds.sheet import interval_factor
from onset.fem import discretise
from onset.methods import safety_factor


def _exact_1d(problem):
    disc = discretise(problem)
    th = disc.thickness
    return interval_factor(
        disc.law,
        lambda x: th(np.asarray(x)[..., None]),
        problem.domain.length,
        problem.domain.origin[0],
        walls=tuple(w.start[0] for w in problem.walls),
    ), disc


def _dvds_1d(disc):
    return search(
        disc,
        Family("points", 2),
        n_starts=32,
        n_polish=4,
        polish_iterations=600,
        workers=1,
        progress=False,
        xatol=1e-10,
    )


CASES_1D = {
    "uniform-bingham-edge": dict(),  # edge collapse (limit)
    "uniform-bingham-sliding": dict(yield_stress=8000.0, basal=0.3),  # whole sheet slides
    "nonuniform-bingham": dict(
        thickness=Thickness("expression", expression="0.6 + 0.5*sin(0.5*x)"), yield_stress=1500.0
    ),
    "nonuniform-dp": dict(
        thickness=Thickness("expression", expression="1.2 - 0.08*x + 0.02*sin(x)"),
        yield_stress=600.0,
        mu=0.3,
        basal=0.45,
    ),
    "wall-inside": dict(
        thickness=Thickness("expression", expression="0.8 + 0.05*x"),
        basal=0.2,
        yield_stress=1500.0,
        walls=[Wall((6.0, 0.0), (6.0, 0.0))],
    ),
    "wall-at-end-dp": dict(yield_stress=300.0, mu=0.2, basal=0.2, walls=[Wall((10.0, 0.0), (10.0, 0.0))]),
}


@pytest.mark.parametrize("name", sorted(CASES_1D))
def test_two_cuts_reproduce_the_exact_interval_factor(name):
    problem = make_problem("interval", mesh_size=0.5, **CASES_1D[name])
    exact, disc = _exact_1d(problem)
    res = _dvds_1d(disc)
    assert math.isfinite(exact.factor)
    # DVDS fields are admissible: never below the exact infimum (up to round-off) ...
    assert res.factor >= exact.factor * (1 - 1e-9)
    # ... and rigid blocks are exact in 1D
    assert res.factor == pytest.approx(exact.factor, rel=1e-6)


def test_safety_factor_dispatch_1d_and_details():
    problem = make_problem(
        "interval",
        mesh_size=0.5,
        thickness=Thickness("expression", expression="0.6 + 0.5*sin(0.5*x)"),
        yield_stress=1500.0,
    )
    res = safety_factor(problem, "dvds", progress=False, workers=1)
    exact = safety_factor(problem, "sheet")
    assert res.safety_factor == pytest.approx(exact.safety_factor, rel=1e-6)
    # the moving piece is the exact formula's block, moving the same way (here the upslope edge)
    moving = [
        p
        for p in res.details["pieces"]
        if abs(p["motion"][0]) > 1e-6 * max(abs(q["motion"][0]) for q in res.details["pieces"])
    ]
    a, b = exact.details["interval"]
    assert len(moving) == 1 and np.sign(moving[0]["motion"][0]) == exact.details["sign"]
    assert moving[0]["interval"] == pytest.approx([a, b], abs=1e-3 * problem.domain.length)
    d = res.details
    assert d["evaluations"] > 32 and d["search_seconds"] > 0
    # the P1 factor on the same mesh is an upper bound too; in 1D DVDS is exact so it is lower
    assert d["p1_factor"] >= res.safety_factor * (1 - 1e-9)
    assert len(d["pieces"]) >= 2


def test_parallel_search_gives_the_same_split():
    problem = make_problem(
        "interval", mesh_size=0.5, yield_stress=1500.0, thickness=Thickness("expression", expression="0.8 + 0.05*x")
    )
    disc = discretise(problem)
    kw = dict(n_starts=16, n_polish=2, polish_iterations=150, progress=False)
    one = search(disc, Family("points", 2), workers=1, **kw)
    two = search(disc, Family("points", 2), workers=2, **kw)
    assert two.workers == 2
    # same starts, same polish; Clarabel re-solves are updated in place, so values agree to ~1e-10
    assert two.factor == pytest.approx(one.factor, rel=1e-8)
    assert np.allclose(two.best.pieces, one.best.pieces, atol=1e-6)  # the same intervals


# ---------------------------------------------------------------------------
# 2D
# ---------------------------------------------------------------------------
def _layer(**kw):
    base = dict(mesh_size=1.0, length=10.0, width=5.0)
    base.update(kw)
    return make_problem("rectangle", **base)


def test_straight_cut_across_a_uniform_layer_is_the_1d_block():
    """A cut across the slope at x = a: translating pieces give the 1D two-piece value per unit width
    (the cut crosses mesh cells: clipping and sub-triangulation must be exact)."""
    p2 = _layer()
    p1 = make_problem("interval", mesh_size=1.0)
    ev2 = SplitEvaluator(discretise(p2), Family("line"), translation_only=True)
    ev1 = SplitEvaluator(discretise(p1), Family("points", 1))
    diam = math.hypot(10.0, 5.0)
    for a in (3.3, 7.77, 9.6):
        off = 0.5 + (a - 5.0) / diam  # normal e1 (angle 0): cut at x = a
        u = (a + 0.5) / 11.0  # 1D cut parameter (maps [0,1] to [-0.5, 10.5])
        f2, f1 = ev2([0.0, off]), ev1([u])
        assert f2 == pytest.approx(f1, rel=1e-7)  # both SOCPs solved to Clarabel's 1e-8 gaps
        # full rigid motions can only do better
        assert SplitEvaluator(discretise(p2), Family("line"))([0.0, off]) <= f2 * (1 + 1e-7)


def test_clipped_pieces_integrate_like_the_whole_mesh():
    """Friction and load integrals of the pieces of an oblique split add up to the mesh totals
    (polynomial h: the quadrature is exact on cells and on clipped sub-triangles)."""
    problem = _layer(thickness=Thickness("expression", expression="1 + 0.1*x + 0.05*y*y"), mesh_size=0.8)
    disc = discretise(problem)
    ev = SplitEvaluator(disc, Family("voronoi", 3), translation_only=True)
    pieces = ev.pieces([0.2, 0.3, 0.7, 0.8, 0.55, 0.1])
    assert len(pieces) == 3
    assert sum(q.area for q in pieces) == pytest.approx(50.0, rel=1e-12)
    system, _ = ev.quad.system(pieces, translation_only=True)
    F_pieces = system.friction[0].sum()  # rows: sum_r int tf over piece r (x-translation)
    assert F_pieces == pytest.approx(disc.layer.F.sum(), rel=1e-11)
    G_x = system.load[0::2]  # x-translation load of each piece, without cuts
    jump_work = system.load[0::2].sum() - disc.layer.G.sum()
    # the pressure work of the cuts cancels when every piece translates the same way
    assert abs(jump_work) <= 1e-9 * disc.layer.G.sum()
    assert np.all(G_x > 0)


def _lower_bound(problem, disc):
    """The certified static (equilibrium-element) lower bound on the same mesh."""
    res = safety_factor(problem, "static", discretisation=disc)
    assert res.status.converged and res.lower == res.safety_factor
    return res.lower


DOME = dict(
    angle=25.0,
    yield_stress=500.0,
    mu=0.2,
    basal=0.35,
    density=1800.0,
    length=12.0,
    width=8.0,
    thickness=Thickness("dome", center=(6.0, 4.0), radius=4.0, height=1.2),
)


@pytest.mark.parametrize("case", ["dome", "wall"])
def test_dvds_is_an_upper_bound_and_compares_with_p1(case):
    if case == "dome":
        problem = _layer(mesh_size=0.8, **DOME)
    else:  # a uniform layer held by a wall along its downslope edge
        problem = _layer(mesh_size=1.0, walls=[Wall((10.0, 0.0), (10.0, 5.0))], yield_stress=1000.0)
    disc = discretise(problem)
    fams = ("line", "star-2") if case == "dome" else ("line", "lines-2")
    res = safety_factor(
        problem,
        "dvds",
        discretisation=disc,
        families=fams,
        n_starts=16,
        n_polish=1,
        polish_iterations=60,
        progress=False,
        workers=1,
    )
    lower = _lower_bound(problem, disc)
    assert lower > 0
    assert res.safety_factor >= lower * (1 - 1e-6)
    # the P1 factor it compares with is the P1 method's on the same discretisation, an upper bound too
    p1 = safety_factor(problem, "p1", discretisation=disc).safety_factor
    assert res.details["p1_factor"] == pytest.approx(p1, rel=1e-6) and p1 >= lower * (1 - 1e-6)
    assert res.status.converged
    if case == "wall":
        # the free upslope edge collapses (a thin strip sliding upslope: the 1D limit 2 kbar / pbar,
        # admissible in 2D): DVDS cuts it exactly, a P1 field only one element from the edge
        edge = disc.law.edge_collapse_factor(1.0)
        assert res.safety_factor <= edge * (1 + 1e-3)
        assert res.safety_factor < 0.8 * res.details["p1_factor"]


def test_wall_across_the_path_holds_pieces():
    """A piece crossed by a wall pays the jump on both faces: moving the whole layer through
    a wall across its full width costs more than sliding it freely."""
    free = _layer(yield_stress=1000.0)
    held = _layer(yield_stress=1000.0, walls=[Wall((5.0, 0.0), (5.0, 5.0))])
    f_free = SplitEvaluator(discretise(free), Family("line"), translation_only=True)([0.0, 0.0])
    f_held = SplitEvaluator(discretise(held), Family("line"), translation_only=True)([0.0, 0.0])
    law = discretise(free).law
    assert f_free == pytest.approx(law.sliding_factor(), rel=1e-9)
    # whole layer sliding through the wall: friction + 2 faces x 2 kbar width, per load
    expected = (law.basal_friction_threshold(1.0) * 50.0 + 2 * 2 * law.shallow_yield_limit(1.0) * 5.0) / (
        law.driving_force(1.0) * 50.0
    )
    assert f_held == pytest.approx(float(expected), rel=1e-9)


def test_families_give_pieces_that_cover_the_domain():
    problem = _layer()
    ev = SplitEvaluator(discretise(problem), Family("line"))
    rng = np.random.default_rng(3)
    kbar = float(ev.quad.law.shallow_yield_limit(1.0))
    for text in ("line", "lines-2", "spline-3", "star-2", "voronoi-3"):
        fam = parse_family(text)
        for _ in range(10):
            pieces = split_pieces(fam, rng.random(fam.n_params), ev.domain)
            assert 1 <= len(pieces) <= fam.max_pieces
            assert sum(q.area for q in pieces) == pytest.approx(50.0, rel=1e-9)
            # every cut is charged once, over its whole length (system() also checks it)
            ev.quad.system(pieces)  # raises SplitGeometryError if a cut is lost
            cuts = 0.5 * (sum(q.length for q in pieces) - 30.0)
            _, _, _, _, Kr, _ = ev.quad._cut_rows(pieces)
            assert Kr.sum() / kbar == pytest.approx(cuts, rel=1e-9, abs=1e-9)


def test_cli_report_dvds(tmp_path):
    from onset.cli import main

    toml = shipped_example(tmp_path, "uniform_sheet", edits={"mesh_size = 0.05": "mesh_size = 0.5"})
    out = tmp_path / "out"
    assert main(["report", str(toml), "--method", "dvds", "--out", str(out)]) == 0
    data = json.loads((out / "report.json").read_text())
    assert data["method"] == "dvds"
    assert (out / "dvds_split.png").stat().st_size > 0
    law = discretise(make_problem("interval", mesh_size=0.5)).law
    assert data["safety_factor"] == pytest.approx(min(law.sliding_factor(), law.edge_collapse_factor(1.0)), rel=1e-6)
    assert data["details"]["evaluations"] > 0 and data["details"]["p1_factor"] is not None


def test_cli_dvds_rejects_a_family_of_the_wrong_dimension(tmp_path, capsys):
    from onset.cli import main

    out = tmp_path / "out"
    sheet = Path(__file__).resolve().parent.parent / "examples" / "uniform_sheet.toml"
    assert main(["dvds", str(sheet), "--families", "voronoi-3", "--quiet", "--out", str(out)]) == 2
    assert "voronoi-3" in capsys.readouterr().err
    assert not out.exists()
    assert main(["dvds", str(sheet), "--families", "points-x", "--quiet", "--out", str(out)]) == 2
    assert "whole number" in capsys.readouterr().err
    assert main(["dvds", str(sheet), "--friction-cells", "-1", "--quiet", "--out", str(out)]) == 2
    assert "--friction-cells" in capsys.readouterr().err
    assert not out.exists()


def test_coarse_friction_grid_is_a_looser_bound_exact_for_translations():
    problem = _layer(mesh_size=0.8, **DOME)
    disc = discretise(problem)
    fam = Family("voronoi", 3)
    fine = SplitEvaluator(disc, fam)
    coarse = SplitEvaluator(disc, fam, friction_cells=6)
    rng = np.random.default_rng(5)
    for p in rng.random((4, fam.n_params)):
        e_f, e_c = fine.evaluate(p), coarse.evaluate(p)
        assert e_c.factor >= e_f.factor * (1 - 1e-7)  # Jensen twice: never tighter
        assert e_c.factor <= e_f.factor * 1.05
        # translations: |v| is constant on a piece, the grid changes nothing
        sys_f, _ = fine.quad.system(e_f.pieces)
        sys_c, _ = coarse.quad.system(e_f.pieces)
        zt = np.zeros(sys_f.nz)
        zt[0::3], zt[1::3] = 1.0, 0.3
        from dvds.rigid import dissipation

        assert dissipation(sys_c, zt)[0] == pytest.approx(dissipation(sys_f, zt)[0], rel=1e-10)
        assert sys_c.friction.shape[1] < sys_f.friction.shape[1]


def test_mesh_thickness_values_are_integrated_exactly_on_clipped_cells():
    """P0 thickness on a polygon with a hole: the clipped pieces see the parent cell's value."""
    from onset import Base, Domain, Material, Problem, Slope
    from onset.model.thickness import MeshThickness

    problem = Problem(
        Slope(25.0),
        Material("bingham", 1000.0, 1500.0),
        Base(0.4),
        Domain("polygon", 0.8, vertices=((0, 0), (10, 0), (10, 6), (0, 6)), holes=(((4, 2), (6, 2), (6, 4), (4, 4)),)),
        Thickness("uniform", value=1.0),
    )
    mesh = discretise(problem).mesh
    vals = 0.5 + 0.1 * mesh.p[0, mesh.t].mean(axis=0)
    disc = discretise(problem, mesh=mesh, thickness=MeshThickness(vals, "cell"))
    ev = SplitEvaluator(disc, Family("voronoi", 3), translation_only=True)
    pieces = ev.pieces([0.2, 0.3, 0.7, 0.8, 0.5, 0.1])
    assert sum(q.area for q in pieces) == pytest.approx(56.0, rel=1e-12)
    system, _ = ev.quad.system(pieces, translation_only=True)
    assert system.friction[0].sum() == pytest.approx(disc.layer.F.sum(), rel=1e-12)
    assert system.load[0::2].sum() == pytest.approx(disc.layer.G.sum(), rel=1e-9)


def test_cut_inside_a_cell_of_a_nonuniform_1d_mesh_sees_that_cell():
    """P0 thickness on an interval mesh with unequal cells: a cut inside a cell charges
    2 kbar(h of that cell) (not of the cell whose centre is nearest), a cut on a node the mean."""
    from skfem import MeshLine

    from onset.model.thickness import MeshThickness

    problem = make_problem("interval", mesh_size=0.5)
    mesh = MeshLine(np.array([0.0, 1.0, 4.0, 10.0]))
    vals = np.array([0.5, 1.0, 1.5])
    cx = mesh.p[0, mesh.t].mean(axis=0)
    h_cell = vals[np.argsort(np.argsort(cx))]  # cell values by position, whatever the order
    disc = discretise(problem, mesh=mesh, thickness=MeshThickness(h_cell, "cell"))
    quad = SplitEvaluator(disc, Family("points", 1)).quad
    kbar = disc.law.shallow_yield_limit
    for x, h in ((1.2, 1.0), (0.9, 0.5), (4.5, 1.5), (4.0, 1.25), (1.0, 0.75)):
        system, _ = quad.system([(0.0, x), (x, 10.0)])
        assert system.jump.shape[1] == 1
        assert abs(system.jump[0, 0]).max() == pytest.approx(2 * float(kbar(h)), rel=1e-12)


def test_unknown_dvds_option_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown option"):
        safety_factor(make_problem("interval", mesh_size=0.5), "dvds", n_start=3)
