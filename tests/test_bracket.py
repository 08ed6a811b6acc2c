"""Brackets lower <= lambda_c <= upper: the gap split over the cells, adaptive against uniform
refinement (a corner and a thin edge), the report."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import make_problem, shipped_example

from onset import ShallowLaw, SolverError, Thickness, Wall, safety_factor
from onset.bounds.bracket import bracket_factor, doerfler_marking, gap_indicator, refine_cells, relative_gap
from onset.bounds.kinematic import p1_operators, solve_kinematic
from onset.bounds.static import solve_static
from onset.fem import discretise
from onset.mesh import structured_interval, wall_facets, wall_resolved
from onset.model import ProblemError
from onset.model.thickness import MeshThickness

CORNER = dict(shape="rectangle", mesh_size=1.0)  # uniform Bingham layer 10 m x 5 m, edge collapse dominant
THIN_EDGE = dict(
    shape="rectangle",
    mesh_size=1.0,
    yield_stress=1000.0,
    basal=0.6,
    thickness=Thickness("dome", center=(5.0, 2.5), radius=4.0, height=1.0),
)


def test_bracket_is_the_p1_factor_above_a_certified_lower_bound():
    """The bracket's upper bound is the P1 factor of the same discretisation (an independent
    solve), its certified lower bound stays below every upper bound (the continuous and the
    discontinuous P1 factor, the rigid sliding mu_f / tan(theta) of a layer without walls), and
    its stress field is admissible (slack in [0, 1])."""
    p = make_problem(**THIN_EDGE)
    r = safety_factor(p, "bracket")
    assert r.method == "bracket" and r.safety_factor == r.upper
    p1 = safety_factor(p, "p1", discretisation=r.discretisation)
    assert r.upper == pytest.approx(p1.safety_factor, rel=1e-6)
    sliding = r.discretisation.law.sliding_factor()
    assert 0 < r.lower <= min(r.upper, sliding) * (1 + 1e-9)
    assert np.all(r.stress.slack >= -1e-9) and np.all(r.stress.slack <= 1 + 1e-12)
    d = safety_factor(p, "bracket", upper_method="p1-discontinuous", discretisation=r.discretisation)
    assert d.lower == pytest.approx(r.lower, rel=1e-7) and r.lower <= d.upper * (1 + 1e-9)


@pytest.mark.parametrize(
    "case, degree, weight",
    [
        ("1d", 1, "none"),
        ("2d", 1, "none"),
        ("1d", 2, "none"),
        ("2d", 2, "none"),
        ("1d", 2, "pressure"),
        ("2d", 2, "pressure"),
    ],
)
def test_gap_indicator_adds_up_to_the_gap(case, degree, weight):
    """sum_T eta_T = j(v) - lambda_s L(v) = upper - lower (the facet terms of int S : d(v) cancel by the
    traction conditions; the identity fails if the static field or the indicator is wrong)."""
    if case == "1d":
        p = make_problem(
            mu=0.2,
            basal=0.6,
            yield_stress=1000.0,
            walls=[Wall((8.0, 0.0), (8.0, 0.0))],
            thickness=Thickness("dome", center=(5.0, 0.0), radius=5.0, height=1.0),
        )
        disc = discretise(p, mesh=structured_interval(10.0, 30))
    else:
        p = make_problem(**THIN_EDGE, walls=[Wall((7.0, 1.0), (7.0, 4.0))])
        disc = discretise(p)
    st = solve_static(disc.mesh, disc.thickness, disc.law, p.walls, degree=degree, weight=weight)
    kin = solve_kinematic(p1_operators(disc.mesh, disc.layer, p.walls))
    eta = gap_indicator(disc, st, kin)
    assert kin.factor - st.factor > 1e-3
    assert eta.sum() == pytest.approx(kin.factor - st.factor, rel=1e-5, abs=1e-7)


def test_refinement_keeps_walls_and_works_on_intervals():
    p = make_problem(
        "polygon", mesh_size=1.5, vertices=((0, 0), (6, 0), (6, 4), (0, 4)), walls=[Wall((4.0, 1.0), (4.0, 3.0))]
    )
    mesh = discretise(p).mesh
    fine = refine_cells(mesh, np.arange(0, mesh.t.shape[1], 3))
    assert fine.t.shape[1] > mesh.t.shape[1]
    assert wall_resolved(fine, p.walls[0]) and wall_facets(fine, p.walls).sum() > wall_facets(mesh, p.walls).sum()
    line = structured_interval(10.0, 5)
    fl = refine_cells(line, np.array([4]))
    assert fl.t.shape[1] == 6 and np.isclose(np.sort(fl.p[0])[-2], 9.0)
    assert list(doerfler_marking(np.array([0.0, 5.0, 1.0, 4.0]), bulk=0.5)) == [1]
    assert list(doerfler_marking(np.array([0.0, 5.0, 1.0, 4.0]), bulk=0.6)) == [1, 3]


def _cells_to_reach(problem, refine, target, degree):
    r = safety_factor(problem, "bracket", refine=refine, target_gap=target, max_cells=7000, static_degree=degree)
    hist = r.details["history"]
    for h in hist:
        assert h["lower"] <= h["upper"] * (1 + 1e-9)
    assert r.details["reached_target"], hist
    return hist[-1]["n_cells"], hist


@pytest.mark.parametrize("case, target, degree", [("corner", 0.14, 1), ("thin-edge", 0.30, 1), ("thin-edge", 0.30, 2)])
def test_adaptive_beats_uniform(case, target, degree):
    """Start mesh 100 triangles: corner 0.14 -> uniform 1600
    cells, adaptive ~170; thin edge 0.30 (linear S) -> uniform 1600, adaptive ~330; thin edge 0.30
    (quadratic S) -> uniform 1600, adaptive ~173."""
    p = make_problem(**(CORNER if case == "corner" else THIN_EDGE))
    n_uni, h_uni = _cells_to_reach(p, "uniform", target, degree)
    n_ada, h_ada = _cells_to_reach(p, "adaptive", target, degree)
    assert n_ada * 3 < n_uni, (h_ada, h_uni)
    # every bound of either history is a bound: the best lower stays below the best upper
    assert max(h["lower"] for h in h_uni + h_ada) <= min(h["upper"] for h in h_uni + h_ada) * (1 + 1e-9)


def test_adaptive_needs_a_thickness_function_and_valid_options():
    p = make_problem(**CORNER)
    disc = discretise(p)
    # values on a mesh cannot follow a refinement: the method makes them a function first (test_mesh_thickness)
    on_mesh = discretise(p, disc.mesh, MeshThickness(np.ones(disc.mesh.t.shape[1]), "cell"))
    with pytest.raises(ProblemError, match="refine"):
        bracket_factor(p, on_mesh, refine="adaptive")
    with pytest.raises(ValueError, match="refine"):
        bracket_factor(p, disc, refine="sometimes")
    with pytest.raises(ValueError, match="upper_method"):
        bracket_factor(p, disc, upper_method="p2")
    with pytest.raises(ValueError, match="max_steps"):
        bracket_factor(p, disc, max_steps=0)
    assert relative_gap(math.inf, math.inf) == 0.0


def test_report_shows_both_bounds(tmp_path):
    from onset.cli import main

    toml = shipped_example(tmp_path, "uniform_layer", edits={"mesh_size = 0.25": "mesh_size = 1.0"})
    out = tmp_path / "rep"
    assert (
        main(
            [
                "report",
                str(toml),
                "--method",
                "bracket",
                "--refine",
                "adaptive",
                "--target-gap",
                "0.15",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads((out / "report.json").read_text())
    lo, up = data["bounds"]["lower"], data["bounds"]["upper"]
    assert lo is not None and up is not None and lo <= up
    assert data["bounds"]["relative_gap"] <= 0.15
    assert len(data["details"]["history"]) > 1
    for name in ("mechanism.png", "stress.png", "history.png"):
        assert (out / name).stat().st_size > 1000
    md = (out / "report.md").read_text()
    assert "<= lambda <=" in md and "stress.png" in md and "history.png" in md
    out2 = tmp_path / "static"
    assert main(["report", str(toml), "--method", "static", "--static-degree", "2", "--out", str(out2)]) == 0
    d2 = json.loads((out2 / "report.json").read_text())
    # uniform layer: sqrt(3) kbar / pbar for either degree (the corner argument does not use the degree)
    assert d2["bounds"]["lower"] == pytest.approx(lo, rel=1e-6) and d2["bounds"]["upper"] is None
    assert d2["details"]["degree"] == 2


def test_a_failed_level_keeps_the_best_bracket(monkeypatch):
    """The static solve fails on the second mesh of an adaptive run with every field (as a solver that gives no usable
    answer would): the first mesh's certified field is carried to it (the same function, so the same
    bound), the refinement goes on, the result is the best bracket reached and says what failed."""
    import onset.bounds.bracket as bracket

    calls = {"n": 0}
    real = bracket.solve_static_with_fallback

    def failing_on_the_second_level(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise SolverError("CLARABEL gave no usable answer in 3 attempts: insufficient progress")
        return real(*args, **kw)

    monkeypatch.setattr(bracket, "solve_static_with_fallback", failing_on_the_second_level)
    p = make_problem(**THIN_EDGE)
    r = safety_factor(p, "bracket", refine="adaptive", target_gap=0.2, max_cells=3000)
    hist = r.details["history"]
    assert len(hist) >= 3 and not hist[1]["static_solved"] and hist[2]["static_solved"]
    assert hist[1]["lower"] == hist[0]["lower"]  # the carried field: the same bound on the finer mesh
    assert hist[1]["upper"] < hist[0]["upper"]  # ... and the upper side went on improving
    assert r.lower == max(h["lower"] for h in hist) and r.upper == min(h["upper"] for h in hist)
    assert f"the static solve failed at level 1 ({hist[1]['n_cells']} cells)" in r.details["failure"]
    assert "insufficient progress" in hist[1]["static_failure"]
    assert any("static solve failed" in w for w in r.warnings)


def test_a_carried_field_is_admissible_on_the_refined_mesh():
    """The transfer of a certified field to a refinement of its mesh is exact: the restricted
    polynomials reproduce the parent's values at the children's centroids, and the field's
    integrals on the new mesh add up to the old ones (int S over the domain is unchanged)."""
    from onset.bounds.static.bernstein import basis
    from onset.bounds.static.transfer import parents, transfer_static
    from onset.fem.quadrature import barycentric_coordinates

    p = make_problem(**THIN_EDGE)
    disc = discretise(p)
    st = solve_static(disc.mesh, disc.thickness, disc.law, p.walls, degree=2)
    fine = refine_cells(disc.mesh, np.arange(0, disc.mesh.t.shape[1], 2))
    moved = transfer_static(st, disc.mesh, fine, disc.thickness, disc.law)
    assert moved.factor == st.factor and moved.stress.control.shape == (fine.t.shape[1], 6, 3)
    assert np.allclose(moved.stress.integral.sum(axis=0), st.stress.integral.sum(axis=0), rtol=1e-9, atol=1e-6)
    par = parents(disc.mesh, fine)
    x = fine.p[:, fine.t].mean(axis=1)  # a point of each child: its centroid
    lam_child = np.full((fine.t.shape[1], 3), 1 / 3)
    verts = np.moveaxis(disc.mesh.p[:, disc.mesh.t], 0, -1).transpose(1, 0, 2)[par]
    lam_parent = barycentric_coordinates(verts, x.T)
    S_parent = np.einsum("ma,mac->mc", basis(3, 2, lam_parent), st.stress.control[par])
    S_child = np.einsum("a,mac->mc", basis(3, 2, lam_child)[0], moved.stress.control)
    assert np.allclose(S_child, S_parent, rtol=1e-10, atol=1e-8 * np.abs(S_parent).max())


def test_static_solve_falls_back_to_other_settings(monkeypatch):
    """The first attempt of the static SOCP fails outright: the retry (other Clarabel settings, the same
    SOCP) gives the certified bound, and the status counts the attempts."""
    import onset.conic as conic

    real, calls = conic.solve_once, {"n": 0}

    def first_fails(problem, settings=None):
        calls["n"] += 1
        st = real(problem, settings)
        return dataclasses.replace(st, outcome=conic.Outcome.FAILED) if calls["n"] == 1 else st

    monkeypatch.setattr(conic, "solve_once", first_fails)
    p = make_problem()  # uniform sheet: the static factor is the closed form
    r = safety_factor(p, "static", mesh=structured_interval(10.0, 20))
    assert r.status.attempts == 2 and r.status.certified and r.converged
    assert r.lower == pytest.approx(ShallowLaw.from_problem(p).edge_collapse_factor(1.0), rel=1e-7)


def test_a_stopped_solve_is_a_certified_bound_with_its_note():
    """An iteration limit far too small: every attempt stops early, the best certified field is kept
    as a lower bound (below the converged one), reported as not converged, with the reason in words."""
    p = make_problem(
        mu=0.3, yield_stress=1000.0, basal=0.8, thickness=Thickness("dome", center=(5.0, 0.0), radius=5.0, height=1.0)
    )
    mesh = structured_interval(10.0, 40)
    full = safety_factor(p, "static", mesh=mesh)
    r = safety_factor(p, "static", mesh=mesh, solver_settings={"max_iter": 4})
    assert 0 < r.lower < full.lower and r.status.certified and not r.converged
    assert r.status.outcome.value == "stopped" and "iteration limit" in r.status.note
    assert any("iteration limit" in w for w in r.warnings)
