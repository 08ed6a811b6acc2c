"""The capped basal threshold on plan-view layers: bounds against the exact sheet formula, the report
that prints the capped factor before the paper's, and the P1 program against a plain formulation.

(The capped shallow factor against the vertical-section model: tests/test_section.py,
test_capped_shallow_factor_is_the_thin_limit_of_the_section.)"""

from __future__ import annotations

import json
import math

import cvxpy as cp
import numpy as np
import pytest
from conftest import make_problem

from onset import Thickness, safety_factor
from onset.bounds.kinematic import KinematicProgram, dissipation_parts, p1_operators
from onset.bounds.sheet import interval_factor
from onset.conic import CLARABEL_DEFAULTS
from onset.fem import discretise
from onset.methods.basal_cap import with_strength_cap
from onset.model import ShallowLaw
from onset.reports.content import report_content
from onset.reports.report import summary_lines, write_report

RAMP = Thickness("expression", expression="0.5 + 0.1*x")  # 0.5 m to 1.5 m downslope, > h* = 0.434 m


def sheet_capped(problem, h) -> float:
    """The exact capped factor of the interval sheet of the same length and thickness h(x1)."""
    law = ShallowLaw.from_problem(with_strength_cap(problem))
    return interval_factor(law, h, problem.domain.length).factor


def test_uniform_capped_rectangle_is_the_capped_sheet_factor():
    """A uniform 1 m Bingham layer (kappa0 2000 Pa, mu_f 0.5, 20 deg): tf = min(4610, 2000) Pa, so
    the capped sheet formula gives kappa0 / (rho g h sin(theta)) = 0.5961; the whole rectangle
    sliding on its capped base is the 2D mechanism and the stress-free field proves it, so the
    certified bracket closes on that number (the paper's P1 bound is far above it)."""
    p = make_problem(shape="rectangle", mesh_size=1.0)
    exact = sheet_capped(p, lambda x: np.ones_like(x))
    assert exact == pytest.approx(2000.0 / (1000.0 * 9.81 * math.sin(math.radians(20.0))), rel=1e-9)
    r = safety_factor(with_strength_cap(p), "bracket")
    assert r.lower == pytest.approx(exact, rel=1e-6) and r.upper == pytest.approx(exact, rel=1e-6)
    paper = safety_factor(p, "p1")
    assert paper.upper > 1.2 * exact


def test_capped_ramp_rectangle_bounds_bracket_the_sheet_side():
    """h = 0.5 + 0.1 x1 on 10 m x 5 m: the sheet's critical block extended across the width is a 2D
    mechanism (free long edges cost nothing), so the sheet factor 0.5336 is an upper bound of the 2D
    capped factor: a certified lower bound must stay below it (with the paper's threshold in the
    static rows it could reach the paper's 2D factor, up to the paper's sheet factor 0.5786)."""
    p = make_problem(shape="rectangle", mesh_size=0.5, thickness=RAMP)
    exact = sheet_capped(p, lambda x: 0.5 + 0.1 * x)
    capped = safety_factor(with_strength_cap(p), "bracket")
    assert capped.lower <= exact * (1 + 1e-9)
    assert capped.lower > 0.85 * exact and capped.upper >= capped.lower
    assert capped.upper < 1.05 * exact  # 2D mechanisms (the corners) lie a little below the sheet's


def test_2d_report_prints_the_capped_factor_first(tmp_path):
    """The paper's threshold exceeds the basal strength over the whole uniform layer: the report
    computes the capped factor too (same method, same mesh) and prints it before the paper's; it
    equals the closed form kappa0 / (rho g h sin(theta)) (rigid sliding on the capped base, in the
    P1 space), and report.json carries both."""
    p = make_problem(shape="rectangle", mesh_size=1.0)
    r = safety_factor(p, "p1")
    content = report_content(r, p)
    assert content.capped is not None
    exact = 2000.0 / (1000.0 * 9.81 * math.sin(math.radians(20.0)))
    capped = content.capped.result
    assert capped.upper == pytest.approx(exact, rel=1e-6) and capped.n_cells == r.n_cells
    lines = summary_lines(r, content)
    first_capped = next(i for i, x in enumerate(lines) if x.startswith("capped base"))
    first_paper = next(i for i, x in enumerate(lines) if x.startswith("safety factor"))
    assert first_capped < first_paper
    assert f"{capped.safety_factor:.6g}" in lines[first_capped] and f"{r.safety_factor:.6g}" in lines[first_paper]
    write_report(r, p, tmp_path / "out", content=content)
    d = json.loads((tmp_path / "out" / "report.json").read_text())
    assert d["capped_base"]["safety_factor"] == pytest.approx(capped.safety_factor, rel=1e-12)
    assert d["safety_factor"] == pytest.approx(r.safety_factor, rel=1e-12) and d["safety_factor"] > 1.4 * exact


def test_no_capped_factor_where_the_paper_threshold_is_conservative():
    """A thin layer (0.3 m < h* = 0.434 m) and a layer computed with the cap get no second solve."""
    p = make_problem(shape="rectangle", mesh_size=1.0, thickness=Thickness("uniform", value=0.3))
    assert report_content(safety_factor(p, "p1"), p).capped is None
    q = with_strength_cap(make_problem(shape="rectangle", mesh_size=1.0))
    assert report_content(safety_factor(q, "p1"), q).capped is None


def test_p1_program_optimum_equals_a_plain_formulation():
    """Our P1 program (cones scaled by their weights and the load, unknowns scaled by dof_scaling)
    and a plain cvxpy formulation of the same discrete problem (min sum 2 K_T |S_T x| + sum F_i |x_i|
    s.t. l . x = 1) reach the same optimum to solver tolerance, on a dome with a dry rim."""
    p = make_problem(
        shape="rectangle", mesh_size=0.5, thickness=Thickness("dome", center=(5.0, 2.5), radius=2.0, height=1.0)
    )
    disc = discretise(p)
    ops = p1_operators(disc.mesh, disc.layer, p.walls)
    ours = KinematicProgram(ops).solve()
    x = cp.Variable(ops.expand.shape[1])
    obj = ops.strain_weight @ cp.norm(cp.vstack([M @ x for M in ops.strain]), 2, axis=0)
    obj = obj + ops.friction_weight @ cp.norm(cp.vstack([M @ x for M in ops.friction]), 2, axis=0)
    plain = cp.Problem(cp.Minimize(obj), [ops.load @ x == 1.0])
    plain.solve(solver=cp.CLARABEL, **CLARABEL_DEFAULTS)
    plain_factor = dissipation_parts(ops, x.value)[0] / float(ops.load @ x.value)
    assert ours.status.converged
    assert ours.factor == pytest.approx(plain.value, rel=2e-6)
    assert ours.factor <= plain_factor * (1 + 1e-9)  # both rigorous: ours is at least as good


def test_a_failed_capped_solve_keeps_the_paper_report(tmp_path):
    """The capped solve raising SolverError leaves the paper's report whole, and says so."""
    from onset.conic import SolverError
    from onset.reports.capped_base import capped_companion

    p = make_problem(shape="rectangle", mesh_size=1.0)
    r = safety_factor(p, "p1")

    def fails(_):
        raise SolverError("test failure")

    capped = capped_companion(r, p, solve=fails)
    assert capped.result is None and "test failure" in capped.failure
    content = report_content(r, p, compare_cap=False)
    content = type(content)(**{**content.__dict__, "capped": capped})
    lines = summary_lines(r, content)
    assert lines[0].startswith("capped base") and "not computed" in lines[0]
    write_report(r, p, tmp_path / "out", content=content)
    d = json.loads((tmp_path / "out" / "report.json").read_text())
    assert d["capped_base"]["safety_factor"] is None and d["safety_factor"] == pytest.approx(r.safety_factor)
