"""What a report says about a mechanism, the closed-form limits and the walls, checked on cases
whose answer is known independently: the exact interval formula's critical block, whole-layer
sliding, a wall-held layer, refined meshes (Richardson), the certified static bound."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import make_problem

from onset import ShallowLaw, Thickness, Wall, load_problem, safety_factor
from onset.reports.content import report_content, size_words
from onset.reports.limits import closed_form_limits
from onset.reports.mechanism_summary import moving_region, superlevel_fraction
from onset.reports.plan_view import crosses_walls, outline_segments
from onset.reports.report import summary_lines, write_report


def _sampled_fraction(vals, c, n=400):
    """Share of a reference triangle (or interval) where the linear interpolant of vals is >= c,
    from a fine barycentric grid (midpoint rule on n^2 sub-triangles)."""
    if len(vals) == 2:
        t = (np.arange(n) + 0.5) / n
        return np.mean(vals[0] * (1 - t) + vals[1] * t >= c)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    keep = i + j < n
    pts = [((i + 1 / 3) / n, (j + 1 / 3) / n), ((i + 2 / 3) / n, (j + 2 / 3) / n)]
    hits, count = 0, 0
    for k, (a, b) in enumerate(pts):
        ok = keep if k == 0 else (i + j < n - 1)
        val = vals[0] * (1 - a - b) + vals[1] * a + vals[2] * b
        hits += np.sum((val >= c) & ok)
        count += np.sum(ok)
    return hits / count


@pytest.mark.parametrize("nv", [2, 3])
def test_superlevel_fraction_is_exact_for_linear_fields(nv):
    rng = np.random.default_rng(1)
    s = rng.random((12, nv))
    for c in (0.1, 0.35, 0.7):
        exact = superlevel_fraction(s, c)
        sampled = np.array([_sampled_fraction(row, c) for row in s])
        assert np.max(np.abs(exact - sampled)) < 5e-3


def _region(problem, method="p1"):
    r = safety_factor(problem, method)
    return r, moving_region(r.discretisation, r.mechanism)


def test_uniform_sheet_edge_collapse_moves_one_cell_at_a_free_end():
    """Exact: the block shrinks to zero width at a free end (factor 4 kbar / (rho g h^2 cos))."""
    p = make_problem("interval", mesh_size=0.25)
    r, reg = _region(p)
    assert reg.kind == "toe failure" and reg.at_toe and not reg.at_head
    assert 10.0 - 0.25 <= reg.x1[0] and reg.x1[1] == pytest.approx(10.0)
    assert 0 < reg.volume <= 0.25 * 1.0 and reg.n_cells == 1
    sheet = safety_factor(p, "sheet")
    exact = report_content(sheet, p).region
    assert exact.kind == "edge collapse" and exact.volume == 0.0 and exact.area == 0.0


def test_whole_layer_sliding_moves_everything_and_the_sliding_limit_binds():
    """mu_f / tan(theta) = 0.549 < sqrt(3) kbar / pbar = 0.752: lambda_c = mu_f / tan(theta) exactly."""
    for p in (make_problem("interval", basal=0.2), make_problem("rectangle", basal=0.2, mesh_size=0.5)):
        r, reg = _region(p)
        law = ShallowLaw.from_problem(p)
        assert r.safety_factor == pytest.approx(law.sliding_factor(), rel=1e-6)
        assert reg.kind == "whole-layer sliding"
        assert reg.volume == pytest.approx(reg.layer_volume, rel=1e-9)
        assert reg.area == pytest.approx(10.0 if p.domain.dim == 1 else 50.0, rel=1e-9)
        lim = closed_form_limits(p, r.discretisation)
        assert lim.sliding_is_exact and lim.stress_free_lower == pytest.approx(law.sliding_factor())
        text = "\n".join(summary_lines(r, report_content(r, p)))
        assert "no yield stress can stabilise this layer" in text


@pytest.mark.parametrize("x_wall", [6.0, 10.0])
def test_wall_held_sheet_moves_the_exact_block(x_wall):
    """The moving region of the P1 field is the critical block of the interval formula (to a cell)."""
    p = make_problem("interval", basal=0.2, walls=[Wall((x_wall, 0.0), (x_wall, 0.0))])
    r, reg = _region(p)
    sheet = safety_factor(p, "sheet")
    a, b = sheet.details["interval"]
    assert abs(reg.x1[0] - a) <= 0.25 and abs(reg.x1[1] - b) <= 0.25
    assert reg.volume == pytest.approx(b - a, abs=0.25)
    c = report_content(r, p)
    wall = c.contacts[0]
    assert wall.touches and wall.reached and wall.max_thickness == pytest.approx(1.0)
    # without the wall the layer slides as a whole: mu_f / tan(theta), on the same mesh
    assert c.walls.solved and c.walls.factor_without == pytest.approx(ShallowLaw.from_problem(p).sliding_factor(), 1e-6)
    assert c.walls.factor_with == r.safety_factor > c.walls.factor_without


def test_2d_wall_across_the_layer_holds_the_upslope_part():
    p = make_problem("rectangle", basal=0.2, mesh_size=0.5, walls=[Wall((6.0, 0.0), (6.0, 5.0))])
    r, reg = _region(p)
    assert reg.x1[0] == pytest.approx(6.0, abs=0.5) and reg.x1[1] == pytest.approx(10.0)
    assert reg.x2 == pytest.approx((0.0, 5.0)) and reg.kind == "toe failure across the whole width"
    assert reg.area == pytest.approx(20.0, abs=2.5) and reg.direction_degrees == pytest.approx(0.0, abs=1.0)
    c = report_content(r, p)
    assert c.contacts[0].touches and c.contacts[0].reached
    assert c.contacts[0].wetted_length == pytest.approx(5.0) and c.contacts[0].length == pytest.approx(5.0)
    assert c.walls.factor_without == pytest.approx(ShallowLaw.from_problem(p).sliding_factor(), rel=1e-6)
    assert not c.limits.sliding_is_upper  # the wall holds the layer: sliding is no upper bound


@pytest.mark.parametrize("basal", [0.2, 0.5])
def test_bracket_without_walls_is_its_upper_bound_and_keeps_a_proved_verdict(basal):
    """A bracket's comparison without walls prints the bracket's number (its upper bound) and verdict.
    basal 0.2: without the wall the layer slides (mu_f / tan(theta) = 0.55 < 1): the p1 bound alone
    gives the number of the whole bracket on the same mesh and its verdict "flows". basal 0.5: the
    sliding factor 1.37 >= 1, so only the certified lower bound can say "at rest": the whole bracket
    is solved."""
    p = make_problem("rectangle", basal=basal, yield_stress=2e4, mesh_size=1.0, walls=[Wall((6.0, 0.0), (6.0, 5.0))])
    r = safety_factor(p, "bracket", static_degree=1)
    c = report_content(r, p, options={"static_degree": 1}, compare_cap=False)
    variant = dataclasses.replace(p, walls=())
    full = safety_factor(
        variant, "bracket", static_degree=1, discretisation=dataclasses.replace(r.discretisation, problem=variant)
    )
    sliding = ShallowLaw.from_problem(p).sliding_factor()
    assert c.walls.solved and c.walls.factor_without == pytest.approx(full.safety_factor, rel=1e-9)
    assert c.walls.factor_without == pytest.approx(sliding, rel=1e-6)
    assert c.walls.verdict_without == full.verdict == ("flows" if sliding < 1 else "at rest")
    assert c.walls.method_without == ("p1" if sliding < 1 else "bracket")
    assert ("upper bound" in c.walls.lines()[-1]) == (sliding < 1)


def test_a_wall_on_dry_ground_changes_nothing():
    """No material beside the wall: no second solve, and indeed the same factor without it."""
    h = Thickness("expression", expression="heaviside(7 - x)")
    p = make_problem("interval", basal=0.2, thickness=h, walls=[Wall((9.0, 0.0), (9.0, 0.0))])
    r = safety_factor(p, "p1")
    c = report_content(r, p)
    assert not c.contacts[0].touches and not c.walls.solved
    free = safety_factor(dataclasses.replace(p, walls=()), "p1", discretisation=r.discretisation)
    assert free.safety_factor == pytest.approx(r.safety_factor, rel=1e-9)
    assert c.limits.sliding_is_upper  # the wall does not hold the layer


def test_edge_collapse_cap_is_the_limit_of_refined_p1_factors():
    """P1 factors of the uniform sheet, Richardson-extrapolated (errors c1 dx + c2 dx^2), tend to
    the edge-collapse cap 4 kbar / (rho g h^2 cos(theta)) of its free ends."""
    f = [safety_factor(make_problem("interval", mesh_size=dx), "p1").safety_factor for dx in (0.25, 0.125, 0.0625)]
    r1 = [2 * f[1] - f[0], 2 * f[2] - f[1]]
    r2 = (4 * r1[1] - r1[0]) / 3
    p = make_problem("interval", mesh_size=0.25)
    lim = closed_form_limits(p, safety_factor(p, "p1").discretisation)
    assert lim.edge_collapse == pytest.approx(ShallowLaw.from_problem(p).edge_collapse_factor(1.0), rel=1e-12)
    assert r2 == pytest.approx(lim.edge_collapse, rel=2e-4)
    assert min(f) > lim.edge_collapse  # every P1 factor is above the cap: P1 cannot resolve a zero-width block


def test_closed_forms_bracket_the_certified_static_bound_in_2d():
    """The stress-free field lies in the static space of a uniform layer: static >= stress-free bound;
    the edge-collapse cap is an upper bound: static <= cap; and a thinning layer's weakest free edge
    is its thickest one."""
    h = Thickness("expression", expression="1.2 - 0.06 * x")
    p = make_problem("rectangle", mesh_size=1.0, thickness=h)
    st = safety_factor(p, "static")
    lim = closed_form_limits(p, st.discretisation)
    assert lim.stress_free_lower <= st.lower * (1 + 1e-6)
    assert st.lower <= lim.edge_collapse
    assert lim.edge_at[0] == pytest.approx(0.0) and lim.edge_thickness == pytest.approx(1.2, rel=1e-6)
    law = ShallowLaw.from_problem(p)
    assert lim.h_max == pytest.approx(1.2, rel=1e-9)
    assert lim.yield_lower == pytest.approx(
        math.sqrt(3) * law.shallow_yield_limit(1.2) / law.depth_integrated_pressure(1.2)
    )


def test_unknowns_say_what_they_are():
    p = make_problem("rectangle", mesh_size=1.0, walls=[Wall((5.0, 0.0), (5.0, 5.0))])
    r = safety_factor(p, "p1")
    mesh = r.discretisation.mesh
    on_wall = np.isclose(mesh.p[0], 5.0)
    assert r.n_dofs == 2 * int((~on_wall).sum())
    assert f"{r.n_dofs} unknowns: velocity components at the nodes off the walls" in size_words(r)
    b = safety_factor(p, "bracket")
    words = size_words(b)
    static = b.details["static"]["n_dofs"]
    assert f"{b.n_dofs - static} velocity components" in words and f"{static} stress coefficients" in words


def test_report_files_carry_mechanism_limits_walls_and_every_warning(tmp_path):
    p = make_problem("rectangle", basal=0.2, mesh_size=1.0, walls=[Wall((6.0, 0.0), (6.0, 5.0))])
    r = dataclasses.replace(safety_factor(p, "p1"), warnings=("basal resistance capped (test)",))
    content = report_content(r, p)
    out = write_report(r, p, tmp_path / "rep", content=content)
    d = json.loads((out / "report.json").read_text())
    md = (out / "report.md").read_text()
    assert d["warnings"] == ["basal resistance capped (test)"] and "basal resistance capped (test)" in md
    assert any("basal resistance capped" in x for x in summary_lines(r, content))
    assert d["mechanism"]["kind"] and d["mechanism"]["volume"] > 0
    assert d["limits"]["sliding"] == pytest.approx(ShallowLaw.from_problem(p).sliding_factor())
    assert d["walls"]["walls"][0]["touches"] and d["walls"]["factor_without"] is not None
    for heading in ("## Onset mechanism", "## Closed-form limits", "## Walls", "## Warnings"):
        assert heading in md


def test_dvds_report_lists_pieces_in_words_not_coordinates(tmp_path):
    p = make_problem("rectangle", mesh_size=1.0)
    r = safety_factor(p, "dvds", families=["line"], n_starts=6, polish_iterations=15, n_polish=1, progress=False)
    content = report_content(r, p)
    assert sum(pc.area for pc in content.pieces) == pytest.approx(50.0, rel=1e-6)
    assert sum(pc.volume for pc in content.pieces) == pytest.approx(50.0, rel=1e-6)
    assert len(content.pieces) == len(r.details["pieces"]) and any(not pc.at_rest for pc in content.pieces)
    assert max(pc.max_speed for pc in content.pieces) == pytest.approx(1.0)
    out = write_report(r, p, tmp_path / "rep", content=content)
    md = (out / "report.md").read_text()
    assert "piece 0:" in md and "[[" not in md and len(md.splitlines()) < 120
    assert json.loads((out / "report.json").read_text())["details"]["pieces"][0]["rings"]
    assert f"the rigid motions of the {len(content.pieces)} pieces" in content.size
    assert r.n_dofs == 3 * len(content.pieces)


def test_plan_view_helpers():
    P = np.array([[0.0, 0.0], [0.0, 2.0], [3.0, 0.0]])
    Q = np.array([[2.0, 0.0], [0.5, 2.0], [3.0, 1.0]])
    wall = Wall((1.0, -1.0), (1.0, 1.0))
    assert crosses_walls(P, Q, [wall]).tolist() == [True, False, False]
    # the deposit outline of a uniform rectangle is its boundary; of half of it, half + the cut
    r = safety_factor(make_problem("rectangle", mesh_size=1.0), "p1")
    mesh, h = r.discretisation.mesh, r.discretisation.layer.h_mean
    seg = outline_segments(mesh, h > 0)
    assert np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum() == pytest.approx(30.0)
    left = mesh.p[0, mesh.t].mean(axis=0) < 5.0
    seg = outline_segments(mesh, left)
    assert np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum() == pytest.approx(20.0)


def test_closed_forms_decide_what_one_kinematic_bound_cannot():
    from onset.reports.limits import closed_form_verdict

    # a thinning layer on a coarse mesh: P1 says 1.03 (not decided), the edge-collapse cap < 1 proves flow
    h = Thickness("expression", expression="1.2 - 0.06 * x")
    p = make_problem("rectangle", mesh_size=1.0, thickness=h)
    r = safety_factor(p, "p1")
    lim = closed_form_limits(p, r.discretisation)
    assert r.verdict == "not decided" and lim.edge_collapse < 1 < r.safety_factor
    assert closed_form_verdict(lim, r).startswith("FLOWS")
    # a strong layer: the stress-free field proves rest, min(0.6 / tan 20, sqrt(3) kbar / pbar) = 1.648
    p = make_problem("rectangle", mesh_size=1.0, basal=0.6, yield_stress=20000.0)
    r = safety_factor(p, "p1")
    lim = closed_form_limits(p, r.discretisation)
    assert lim.stress_free_lower == pytest.approx(0.6 / math.tan(math.radians(20.0)))
    assert r.verdict == "not decided" and closed_form_verdict(lim, r).startswith("at rest")


def test_shallow_closed_forms_are_not_claimed_for_the_section_model():
    """The section's factor may lie below the shallow stress-free bound (a shear band above the base)."""
    from onset.reports.limits import closed_form_verdict, limit_lines

    p = make_problem("interval", mesh_size=0.5)
    sheet = safety_factor(p, "sheet")
    section_like = dataclasses.replace(sheet, method="section-bracket", upper=0.58, lower=0.57, safety_factor=0.58)
    lim = closed_form_limits(p)
    assert lim.stress_free_lower > 0.58  # it would contradict the section's bracket if read as its bound
    assert "not the section's" in limit_lines(lim, section_like)[0]
    assert closed_form_verdict(lim, section_like) is None


def test_dvds_command_compares_without_the_wall(tmp_path):
    """`onset dvds` with its own families: the search is repeated without the wall (1D: milliseconds)."""
    from conftest import shipped_example

    from onset.cli import main

    toml = shipped_example(
        tmp_path, "uniform_sheet", edits={"mesh_size = 0.05": "mesh_size = 0.25", "friction = 0.5 ": "friction = 0.2 "}
    )
    toml.write_text(toml.read_text() + "\n[[walls]]\nposition = 6.0\n")
    out = tmp_path / "out"
    assert (
        main(["dvds", str(toml), "--families", "points-2", "--starts", "8", "--quiet", "--no-p1", "--out", str(out)])
        == 0
    )
    d = json.loads((out / "report.json").read_text())
    law = ShallowLaw.from_problem(load_problem(toml))
    assert d["walls"]["solved"] and d["walls"]["factor_without"] == pytest.approx(law.sliding_factor(), rel=1e-6)
    assert d["mechanism"]["x1"] == pytest.approx([6.0, 10.0], abs=0.25)


def test_capped_sliding_limit_follows_the_basal_threshold():
    """With the basal strength cap (where the model has it) sliding is int tf / int f: on the uniform
    sheet tf = min(4610, 2000) Pa, so kappa0 / (rho g h sin(theta)) = 0.596, the exact capped factor."""
    from onset import Base

    if "strength_cap" not in {f.name for f in dataclasses.fields(Base)}:
        pytest.skip("this version has no basal strength cap")
    p = dataclasses.replace(make_problem("interval", mesh_size=0.25), base=Base(0.5, strength_cap=True))
    r = safety_factor(p, "p1")
    lim = closed_form_limits(p, r.discretisation)
    band = 2000.0 / (1000.0 * 9.81 * math.sin(math.radians(20.0)))
    assert lim.capped and lim.sliding == pytest.approx(band, rel=1e-9) and lim.coulomb > 1
    assert lim.sliding_is_exact and r.safety_factor == pytest.approx(band, rel=1e-6)
    from onset.reports.limits import limit_lines

    assert not any("no yield stress" in x for x in limit_lines(lim, r))
