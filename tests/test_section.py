"""The full in-plane (vertical section) model: bounds, incompressibility, asymptotics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import make_problem

from onset import ShallowLaw, Thickness, safety_factor, uniform_sheet_factor
from onset.cli import main
from onset.section import section_factor, solve_section
from onset.section.mesh import SectionGeometry, section_mesh
from onset.section.upper import plastic_power

RHO, G = 1000.0, 9.81
VERTICAL_CUT = (3.7752, 3.7776)  # published bounds of rho g h / kappa0 (docs/model.md, section 4)


def cut_problem(mesh_size, length=3.0):
    """Uniform sheet h = 1 m on level ground with kappa0 = rho g h: the factor is the critical
    rho g h / kappa0 of the vertical cut."""
    return make_problem(angle=0.0, yield_stress=RHO * G * 1.0, basal=0.5, length=length, mesh_size=mesh_size)


def dome_problem(aspect, mesh_per_h=8, angle=0.0, basal=0.0, bingham=0.25):
    """Parabolic dome of height H = 1 m over the whole interval l = H / aspect; kappa0 = bingham rho g H."""
    length = 1.0 / aspect
    return make_problem(
        angle=angle,
        yield_stress=bingham * RHO * G,
        basal=basal,
        length=length,
        mesh_size=1.0 / mesh_per_h,
        thickness=Thickness("dome", center=(length / 2, 0.0), radius=length / 2, height=1.0),
    )


# ---------------------------------------------------------------------------
# the dissipation of the plane-strain norm
# ---------------------------------------------------------------------------
def test_simple_shear_dissipates_the_shear_yield_stress():
    """v1 = gamma x3: the plastic power per unit area is kappa0 * gamma (||A|| = sqrt(A:A/2))."""
    geom = SectionGeometry(lambda x: np.full(np.shape(x), 0.7), 2.0)
    mesh = section_mesh(geom, 0.2, "unstructured")
    gamma, k0 = 0.37, 1234.0
    z = mesh.p[1, mesh.t].T  # (m, 3)
    v = np.stack([gamma * z, np.zeros_like(z)], axis=2)
    power = plastic_power(mesh, v, k0)
    area = 2.0 * 0.7
    assert power.sum() == pytest.approx(k0 * gamma * area, rel=1e-12)
    # pure shear v = (x1, -x3): ||D|| = 1, power 2 kappa0 per unit area
    x = mesh.p[0, mesh.t].T
    v = np.stack([x, -z], axis=2)
    assert plastic_power(mesh, v, k0).sum() == pytest.approx(2 * k0 * area, rel=1e-12)


# ---------------------------------------------------------------------------
# incompressibility and locking
# ---------------------------------------------------------------------------
def test_mechanism_is_divergence_free_and_slip_lines_tangential():
    res = section_factor(cut_problem(0.25), method="upper", base="no-slip", pattern="unstructured")
    mech = res.mechanism.upper.mechanism
    vmax = np.abs(mech.velocity).max()
    size = 0.25
    # after projection: round-off; as the solver returned it: its tolerance
    assert np.abs(mech.divergence).max() * size <= 1e-10 * vmax
    assert mech.max_normal_jump <= 1e-10 * vmax
    assert mech.divergence_solver <= 1e-6
    assert res.details["upper"]["max_divergence_1_per_s"] * size <= 1e-10 * vmax
    # the mechanism really deforms (it is not a rigid motion hidden in the jumps)
    assert res.details["upper"]["dissipation_parts"]["plastic"] > 0.2 * res.upper


def test_no_locking_under_refinement():
    """An incompressible continuous P1 field locks (factor -> inf); these elements do not:
    the upper bound stays bounded by the one-wedge value 4 (+ a coarse-mesh margin) and improves."""
    f = [
        section_factor(cut_problem(s), method="upper", base="no-slip", pattern="crossed", shallow=False).upper
        for s in (0.5, 0.25, 0.125)
    ]
    assert all(v < 4.1 for v in f)
    assert f[2] < f[1] < f[0]


# ---------------------------------------------------------------------------
# the vertical cut
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("pattern", ["crossed", "unstructured"])
def test_vertical_cut_bracket(pattern):
    gaps = []
    for size in (0.25, 0.125):
        res = section_factor(cut_problem(size), method="bracket", base="no-slip", pattern=pattern, shallow=False)
        assert res.converged
        assert res.lower < VERTICAL_CUT[0] and res.upper > VERTICAL_CUT[1]
        gaps.append(res.upper - res.lower)
    assert gaps[1] < 0.8 * gaps[0]


@pytest.mark.slow
def test_vertical_cut_bracket_fine():
    gaps = []
    for size in (0.0625, 0.04):
        res = section_factor(cut_problem(size), method="bracket", base="no-slip", pattern="crossed", shallow=False)
        assert res.lower < VERTICAL_CUT[0] and res.upper > VERTICAL_CUT[1]
        gaps.append(res.upper - res.lower)
    assert gaps[1] < gaps[0] < 0.11


def test_an_inaccurate_certified_lower_bound_is_kept_with_its_note(monkeypatch):
    """A solve stopped early (16 interior-point iterations, no retries) still gives a rigorous,
    certified lower bound: reported with a note saying so, not thrown away, and not above the
    bound of the converged solve."""
    import onset.section.static as static_module

    monkeypatch.setattr(static_module, "STATIC_RETRIES", ())
    monkeypatch.setattr(static_module, "DEFAULT_RETRIES", ())
    pr = cut_problem(0.25)
    full = section_factor(pr, method="static", base="no-slip", pattern="crossed", shallow=False)
    early = section_factor(
        pr, method="static", base="no-slip", pattern="crossed", shallow=False, solver_options={"max_iter": 16}
    )
    st = early.mechanism.lower.status
    assert st.certified and st.outcome.value == "inaccurate" and "solver inaccurate" in st.note
    assert early.lower <= full.lower * (1 + 1e-9)
    assert early.lower == pytest.approx(full.lower, rel=1e-3)


def test_friction_base_with_large_mu_f_behaves_like_the_rough_base():
    """Friction base with mu_f large enough behaves like the rough base: kinematic side, tf capped
    at kappa0; static side, |s13| <= tf is implied by the yield condition when tf >= kappa0."""
    a = section_factor(cut_problem(0.25), method="bracket", base="no-slip", pattern="crossed", shallow=False)
    b = section_factor(
        make_problem(angle=0.0, yield_stress=RHO * G, basal=5.0, length=3.0, mesh_size=0.25),
        method="bracket",
        base="friction",
        pattern="crossed",
        shallow=False,
    )
    assert b.upper == pytest.approx(a.upper, rel=1e-6)
    assert b.lower == pytest.approx(a.lower, rel=1e-6)


# ---------------------------------------------------------------------------
# whole-sheet sliding
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["uniform", "dome"])
def test_whole_sheet_sliding_both_models(kind):
    theta, muf = 20.0, 0.3
    exact = muf / math.tan(math.radians(theta))
    if kind == "uniform":
        pr = make_problem(angle=theta, yield_stress=2e5, basal=muf, length=4.0, mesh_size=0.25)
        pattern = "crossed"
    else:
        pr = dome_problem(0.25, mesh_per_h=4, angle=theta, basal=muf, bingham=20.0)
        pattern = "crossed"
    sec = section_factor(pr, method="bracket", base="friction", pattern=pattern)
    assert exact * (1 - 1e-12) <= sec.upper <= exact * (1 + 1e-6)  # solver tolerance above
    assert exact * (1 - 1e-4) <= sec.lower <= exact * (1 + 1e-9)
    assert sec.details["shallow_sheet_factor"] == pytest.approx(exact, rel=1e-9)
    p1 = safety_factor(pr, method="p1")
    assert p1.safety_factor == pytest.approx(exact, rel=1e-6)
    if kind == "uniform":
        assert uniform_sheet_factor(ShallowLaw.from_problem(pr), 1.0).factor == pytest.approx(exact)


# ---------------------------------------------------------------------------
# dome: the section factor tends to the shallow one
# ---------------------------------------------------------------------------
def test_dome_section_factor_approaches_shallow_factor():
    """Level ground, frictionless base: shallow factor 4 kappa0 / (rho g H) (cut at the crest) = 1.
    The section bracket closes on it as h/l -> 0 at a rate about 2 (measured: docs/section_model.md)."""
    out = {}
    for aspect in (0.2, 0.1):
        res = section_factor(dome_problem(aspect), method="bracket", base="frictionless", pattern="crossed")
        sh = res.details["shallow_sheet_factor"]
        assert sh == pytest.approx(1.0, rel=1e-6)
        out[aspect] = (res.lower, res.upper, sh)
    lo2, up2, sh = out[0.2]
    lo1, up1, _ = out[0.1]
    # the bracket itself closes as the section thins (measured relative gaps 0.008 and 0.0027)
    assert (up1 - lo1) / up1 < 0.5 * (up2 - lo2) / up2
    # the section is weaker than the shallow model, and the bracket's distance shrinks
    assert up2 < sh and up1 < sh
    worst_fine = sh - lo1  # largest possible section/shallow difference at h/l = 0.1
    best_coarse = sh - up2  # smallest possible difference at h/l = 0.2
    rate = math.log(best_coarse / worst_fine) / math.log(2.0)
    assert rate > 1.4
    assert worst_fine < 0.02


# ---------------------------------------------------------------------------
# the command line and the report
# ---------------------------------------------------------------------------
TOML = """
[slope]
angle = 0.0
[material]
law = "bingham"
density = 1000.0
yield_stress = 9810.0
[base]
friction = 0.5
[domain]
shape = "interval"
length = 3.0
mesh_size = 0.5
[thickness]
kind = "uniform"
value = 1.0
"""


def test_cli_section_report_has_the_shallow_keys(tmp_path):
    prob = tmp_path / "cut.toml"
    prob.write_text(TOML)
    assert main(["report", str(prob), "--out", str(tmp_path / "shallow"), "--method", "sheet"]) == 0
    rc = main(
        [
            "report",
            str(prob),
            "--model",
            "section",
            "--method",
            "bracket",
            "--base",
            "no-slip",
            "--pattern",
            "crossed",
            "--mesh-size",
            "0.25",
            "--out",
            str(tmp_path / "sec"),
        ]
    )
    assert rc == 0
    a = json.loads((tmp_path / "shallow" / "report.json").read_text())
    b = json.loads((tmp_path / "sec" / "report.json").read_text())
    assert set(a) <= set(b)
    assert b["method"] == "section-bracket"
    assert b["bounds"]["lower"] < VERTICAL_CUT[0] < VERTICAL_CUT[1] < b["bounds"]["upper"]
    assert b["safety_factor"] == b["bounds"]["upper"]
    assert b["status"]["converged"] is True
    assert b["details"]["shallow_sheet_factor"] == pytest.approx(4.0)
    assert (tmp_path / "sec" / "section.png").stat().st_size > 1000
    # default method with --model section is the upper bound
    assert main(["report", str(prob), "--model", "section", "--mesh-size", "0.5", "--out", str(tmp_path / "up")]) == 0
    c = json.loads((tmp_path / "up" / "report.json").read_text())
    assert c["method"] == "section-upper" and c["bounds"]["lower"] is None


def test_cli_section_bad_input(tmp_path, capsys):
    prob = tmp_path / "cut.toml"
    prob.write_text(TOML)
    assert main(["report", str(prob), "--model", "section", "--method", "p1", "--out", str(tmp_path / "x")]) == 2
    assert "--model section" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert main(["report", str(prob), "--method", "upper", "--out", str(tmp_path / "y")]) == 2
    dp = tmp_path / "dp.toml"
    dp.write_text(TOML.replace('law = "bingham"', 'law = "drucker-prager"\nfriction_coefficient = 0.3'))
    assert main(["report", str(dp), "--model", "section", "--out", str(tmp_path / "z")]) == 2
    assert "not supported" in capsys.readouterr().err
    rect = tmp_path / "rect.toml"
    rect.write_text(TOML.replace('shape = "interval"', 'shape = "rectangle"\nwidth = 2.0'))
    assert main(["report", str(rect), "--model", "section", "--out", str(tmp_path / "w")]) == 2


def test_walls_hold_the_sheet():
    """A wall at the toe of a uniform sheet on a frictionless slope: the sheet cannot slide away;
    both bounds stay finite and ordered, and a wall only raises the factor."""
    free = make_problem(angle=20.0, yield_stress=5000.0, basal=0.0, length=3.0, mesh_size=0.25)
    from onset import Wall

    held = make_problem(
        angle=20.0, yield_stress=5000.0, basal=0.0, length=3.0, mesh_size=0.25, walls=(Wall((3.0, 0.0), (3.0, 0.0)),)
    )
    a = section_factor(free, method="upper", base="frictionless", pattern="crossed", shallow=False)
    b = section_factor(held, method="bracket", base="frictionless", pattern="crossed")
    assert a.upper == pytest.approx(0.0, abs=1e-9)
    # held at its toe, the sheet parts from the wall by a neck, which the plug-flow shallow model
    # prices as a vertical cut: the rigorous section lower bound lies well above the shallow factor
    # (measured 2.34 against 1.83), and the bracket is tight (measured relative gap 0.098)
    assert b.lower > 1.1 * b.details["shallow_sheet_factor"]
    assert (b.upper - b.lower) / b.upper < 0.12
    sol = solve_section(held, method="upper", base="frictionless", pattern="crossed")
    assert np.any(sol.boundary.wall)


def test_interior_wall_section_is_stronger_than_the_shallow_cut_at_the_wall():
    """The shallow model lets the sheet part from a wall at the cost 2 kbar of an interior cut; in
    the section a neck needs a V of width 2 h, which does not fit against the wall, so the rigorous
    section lower bound lies above the shallow factor (by the shift of the cut, O(h / block))."""
    from onset import Wall

    pr = make_problem(
        angle=20.0, yield_stress=5000.0, basal=0.2, length=6.0, mesh_size=0.25, walls=(Wall((3.0, 0.0), (3.0, 0.0)),)
    )
    r = section_factor(pr, method="bracket", base="friction", pattern="crossed")
    assert int(r.mechanism.boundary.wall.sum()) == 4  # the wall's 4 edges are found
    assert r.details["shallow_sheet_factor"] * 1.05 < r.lower


def test_level_sheet_between_two_walls_carries_no_load():
    """Level ground, uniform sheet, walls at both ends: the hydrostatic stress holds any load
    (static: unbounded) and every admissible field has L(v) = 0 (kinematic: L = 1 infeasible);
    both bounds say "no load", as the shallow interval formula does."""
    from onset import Wall

    pr = make_problem(
        angle=0.0,
        yield_stress=5000.0,
        basal=0.2,
        length=3.0,
        mesh_size=0.5,
        walls=(Wall((0.0, 0.0), (0.0, 0.0)), Wall((3.0, 0.0), (3.0, 0.0))),
    )
    res = section_factor(pr, method="bracket", base="friction", pattern="crossed")
    assert res.no_load and res.safety_factor == math.inf
    assert res.upper is None and res.lower is None
    assert res.details["shallow_sheet_factor"] == math.inf
    # one wall only: the free end collapses, both bounds finite again
    one = make_problem(
        angle=0.0, yield_stress=5000.0, basal=0.2, length=3.0, mesh_size=0.5, walls=(Wall((3.0, 0.0), (3.0, 0.0)),)
    )
    r1 = section_factor(one, method="bracket", base="friction", pattern="crossed", shallow=False)
    assert not r1.no_load
    # the 45-degree wedge of the free end is admissible in the section, and its factor is the
    # shallow edge collapse 4 kappa0 / (rho g h): the discrete upper bound improves on it (1.928);
    # the bracket is tight (relative gap 0.104 on this 0.5 m mesh)
    assert r1.upper < 0.97 * 4 * 5000.0 / (RHO * G)
    assert (r1.upper - r1.lower) / r1.upper < 0.12


def test_unstructured_friction_base_lower_bound_holds_along_the_base():
    """On an unstructured mesh the base nodes are not below the top nodes: tf(h_d(x1)) has kinks
    inside base edges. The equilibrium field must satisfy |s13| <= tf(h_d) along every base edge,
    not only at its ends (a convex kink would let a linear s13 pass above tf)."""
    from onset.fem.p1 import local_vertex_index as local_index
    from onset.section.mesh import discrete_thickness

    pr = make_problem(
        angle=15.0,
        yield_stress=3000.0,
        basal=0.1,
        length=3.0,
        mesh_size=0.23,
        thickness=Thickness("expression", expression="0.5 + 0.25*cos(2.5*x)"),
    )
    sol = solve_section(pr, method="static", base="friction", pattern="unstructured")
    fac, be = sol.boundary.facets, np.flatnonzero(sol.boundary.base)
    c0 = fac.cells[be, 0]
    s13 = [sol.lower.stress.stress[c0, local_index(sol.mesh, c0, fac.nodes[be, a]), 2] for a in (0, 1)]
    x = [sol.mesh.p[0, fac.nodes[be, a]] for a in (0, 1)]
    t = np.linspace(0.0, 1.0, 101)[None, :]
    s_line = s13[0][:, None] * (1 - t) + s13[1][:, None] * t
    x_line = x[0][:, None] * (1 - t) + x[1][:, None] * t
    tf = sol.law.coulomb_friction_threshold(discrete_thickness(sol.mesh)(x_line))
    assert np.all(np.abs(s_line) <= tf * (1 + 1e-7) + 1e-9 * tf.max())
    # a lower bound of the sliding factor mu_f / tan(theta) of the whole sheet
    assert 0 < sol.lower.factor <= 0.1 / math.tan(math.radians(15.0)) * (1 + 1e-9)


# ---------------------------------------------------------------------------
# the basal strength cap: the capped shallow factor is the thin-sheet limit of the section
# ---------------------------------------------------------------------------
def end_refined_columns(length, dz, max_columns=60, edge=3.0):
    """Column positions: square cells (dz) within ``edge`` m of both ends, at most max_columns."""
    n_edge = math.ceil(edge / dz)
    n_mid = max(1, max_columns - 2 * n_edge)
    return np.unique(
        np.concatenate(
            [
                np.linspace(0, edge, n_edge + 1),
                np.linspace(edge, length - edge, n_mid + 1),
                np.linspace(length - edge, length, n_edge + 1),
            ]
        )
    )


def capped_sheet(aspect, bingham=0.235, angle=20.0, basal=0.5):
    """Uniform sheet H = 1 m, l = H / aspect, kappa0 = bingham rho g H < tf = mu_f rho g cos H."""
    return make_problem(angle=angle, yield_stress=bingham * RHO * G, basal=basal, length=1.0 / aspect, mesh_size=0.25)


def test_capped_shallow_factor_is_the_thin_limit_of_the_section():
    """The capped shallow factor from below. Uniform sheet, 30 deg, mu_f = 0.6, kappa0 = 0.3 rho g H
    (tf = 0.52 rho g H > kappa0): the paper's shallow factor is sliding mu_f / tan(theta) = 1.039,
    the capped one sliding on a shear band above the bed, kappa0 / (rho g H sin(theta)) = 0.6. The
    section's upper bound is that sliding (to the solver's tolerance) and its certified lower bound
    approaches it at the rate 1 in h/l (measured 0.99, 0.99): the section factor is the capped
    shallow factor up to O(h/l), 1.73 times below the paper's."""
    d_lo = []
    for aspect in (0.1, 0.05, 0.025):
        res = section_factor(
            capped_sheet(aspect, bingham=0.3, angle=30.0, basal=0.6), "bracket", base="friction",
            pattern="crossed", mesh_size=0.25, n_layers=4, columns=end_refined_columns(1.0 / aspect, 0.25),
        )  # fmt: skip
        capped, paper = res.details["shallow_sheet_factor_capped"], res.details["shallow_sheet_factor"]
        assert capped == pytest.approx(0.3 / math.sin(math.radians(30.0)), rel=1e-12)
        assert paper == pytest.approx(0.6 / math.tan(math.radians(30.0)), rel=1e-12)
        assert res.upper == pytest.approx(capped, rel=1e-6)
        d_lo.append(capped - res.lower)
    rates = [math.log2(d_lo[k] / d_lo[k + 1]) for k in range(2)]
    assert all(0.85 < r < 1.15 for r in rates), rates
    assert d_lo[-1] < 0.003 * capped


def test_capped_shallow_factor_is_the_thin_limit_of_the_section_from_above():
    """The capped shallow factor from above. Uniform sheet, 20 deg, mu_f = 0.5, kappa0 = 0.235 rho g H: the
    paper's shallow factor is the edge collapse 1.0003, the capped one 0.687. Here the end zones
    lower the section factor below the capped one by O(h/l): the upper bound's distance to it falls
    at the rate 1 (measured 0.87, 0.97 with 4 layers), while the paper's factor stays 45 % above the
    section. (The lower bound of a fixed layer count stops improving with l here: 0.658, 0.668,
    0.670 with 4, 8, 12 layers, docs/sheet_factor.md, section 5.)"""
    d_up = []
    for aspect in (0.2, 0.1, 0.05):
        res = section_factor(
            capped_sheet(aspect), "upper", base="friction", pattern="crossed", mesh_size=0.25, n_layers=4,
            columns=end_refined_columns(1.0 / aspect, 0.25),
        )  # fmt: skip
        capped, paper = res.details["shallow_sheet_factor_capped"], res.details["shallow_sheet_factor"]
        assert capped == pytest.approx(0.235 / math.sin(math.radians(20.0)), rel=1e-12)
        assert paper > 1.45 * res.upper
        d_up.append(capped - res.upper)
    assert all(d > 0 for d in d_up)
    rates = [math.log2(d_up[k] / d_up[k + 1]) for k in range(2)]
    assert all(0.8 < r < 1.2 for r in rates), rates
