"""A sweep point gives what `onset report` gives for the same problem and method: the same factor and
bounds to the digit, the same warnings; a bracket sweep refines as the report does (or not, with
refine = "none"), and its table says so."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from onset.cli import main

ROOT = Path(__file__).resolve().parents[1]

SHEET = """
[slope]
angle = 20.0
[material]
law = "bingham"
density = 1000.0
yield_stress = {kappa}
[base]
friction = 0.5
[domain]
shape = "interval"
length = 10.0
mesh_size = 2.0
[thickness]
kind = "dome"
center = [5.0, 0.0]
radius = 4.0
height = 1.0
"""

LAYER = """
[slope]
angle = 25.0
[material]
law = "bingham"
density = 1800.0
yield_stress = {kappa}
[base]
friction = 0.6
[domain]
shape = "rectangle"
length = 6.0
width = 3.0
mesh_size = 1.0
[thickness]
kind = "expression"
expression = "0.4 + 0.1 * x + 0.05 * abs(y - 1.5)"
"""

KAPPAS = (600.0, 1400.0)


def sweep_rows(tmp_path, base: str, method: str, options: str = "", kappas=KAPPAS) -> pd.DataFrame:
    (tmp_path / "base.toml").write_text(base.format(kappa=KAPPAS[0]))
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f'problem = "base.toml"\nmethod = "{method}"\nformat = "csv"\n{options}'
        f'[grid]\n"material.yield_stress" = {list(kappas)}\n'
    )
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "sweep"), "--workers", "0", "--no-progress"]) == 0
    return pd.read_csv(tmp_path / "sweep" / "results.csv", keep_default_na=False)


def report(tmp_path, base: str, kappa: float, *args: str) -> dict:
    problem = tmp_path / f"point_{kappa:g}.toml"
    problem.write_text(base.format(kappa=kappa))
    out = tmp_path / f"report_{kappa:g}_{'_'.join(args)}"
    assert main(["report", str(problem), "--out", str(out), "--no-progress", *args]) == 0
    return json.loads((out / "report.json").read_text())


def same(row, rep, rel: float = 1e-12) -> None:
    """The row's numbers are the report's: to ``rel`` (1e-12: the same computation; a kinematic sweep
    reuses one compiled program for all its points, whose solves agree to the solver's tolerance),
    and to every printed digit."""
    bounds = rep["bounds"]
    for col, value in (("factor", rep["safety_factor"]), ("lower", bounds["lower"]), ("upper", bounds["upper"])):
        if value is None:
            assert math.isnan(float(row[col]))
        else:
            assert float(row[col]) == pytest.approx(value, rel=rel, abs=0.0), col
            assert f"{float(row[col]):.6g}" == f"{value:.6g}"
    assert row["warnings"] == "; ".join(rep["warnings"])
    assert int(row["n_cells"]) == rep["n_cells"]


def test_a_bracket_sweep_refines_as_the_report_does(tmp_path, capsys):
    rows = sweep_rows(tmp_path, SHEET, "bracket")
    for (_, row), kappa in zip(rows.iterrows(), KAPPAS):
        rep = report(tmp_path, SHEET, kappa)  # the default report: a refined bracket
        same(row, rep)
        levels = len(rep["details"]["history"])
        assert int(row["levels"]) == levels and rep["details"]["refine"] == "adaptive"
        reached = rep["details"]["reached_target"]
        assert row["refinement"] == ("target reached" if reached else "target not reached")
        assert float(row["bracket_gap"]) <= 0.02 or not reached
    assert (rows["levels"] >= 2).all()  # the sheet's first mesh is not enough: the sweep refined


def test_method_bracket_is_the_default_report():
    from onset.cli import build_parser
    from onset.cli.report import method_and_options

    parse = build_parser().parse_args
    default = method_and_options(parse(["report", "p.toml"]))
    assert method_and_options(parse(["report", "p.toml", "--method", "bracket"])) == default
    assert default[1]["refine"] == "adaptive" and default[1]["target_gap"] == 0.02
    assert method_and_options(parse(["report", "p.toml", "--refine", "none"]))[1]["refine"] is None


@pytest.mark.slow
def test_refine_none_turns_the_refinement_off_and_the_table_says_so(tmp_path, capsys):
    rows = sweep_rows(tmp_path, SHEET, "bracket", '[options]\nrefine = "none"\n', KAPPAS[:1])
    assert list(rows["refinement"]) == ["off"] and list(rows["levels"]) == [1]
    assert "1 brackets were not refined" in capsys.readouterr().out
    same(rows.iloc[0], report(tmp_path, SHEET, KAPPAS[0], "--refine", "none"))


def test_a_p1_sweep_keeps_the_warnings_of_the_report(tmp_path):
    rows = sweep_rows(tmp_path, LAYER, "p1", kappas=KAPPAS[:1])
    rep = report(tmp_path, LAYER, KAPPAS[0], "--method", "p1")
    assert len(rep["warnings"]) >= 2  # a coarse mesh, basal friction above the strength: warned
    same(rows.iloc[0], rep, rel=1e-8)
    assert rows.iloc[0]["refinement"] == "" and int(rows.iloc[0]["levels"]) == 1


def test_point_ids_from_the_base_fingerprint_equal_the_full_conversion(tmp_path):
    """The sweep's fast point ids (sections shared with the base problem copied from its
    fingerprint, no second JSON conversion) are the ids of their definition, so that a folder of an
    earlier run resumes; keys in several sections."""
    import hashlib

    from onset.sweeps.points import ID_LENGTH, ID_VERSION, canonical_json, problem_fingerprint
    from onset.sweeps.spec import parse_sweep

    def reference_id(problem):  # the definition: SHA-256 of the canonical JSON of the whole point
        data = {"v": ID_VERSION, "problem": problem_fingerprint(problem), "method": sw.method, "options": sw.options}
        return hashlib.sha256(canonical_json(data).encode()).hexdigest()[:ID_LENGTH]

    data = {
        "problem": str(ROOT / "examples" / "uniform_sheet.toml"),
        "method": "sheet",
        "grid": {
            "material.yield_stress": {"start": 1000.0, "stop": 4000.0, "num": 3},
            "base.friction": {"start": 0.3, "stop": 0.6, "num": 2},
            "slope.angle": {"start": 15.0, "stop": 25.0, "num": 2},
        },
    }
    sw = parse_sweep(data, tmp_path)
    for p in sw.points:
        assert p.point_id == reference_id(sw.point_problem(p))
    assert len({p.point_id for p in sw.points}) == 12


DRY_WALL = """
[[walls]]
segment = [[5.4, 0.2], [5.6, 2.8]]
"""


def test_a_p1_sweep_leaves_a_dry_wall_out_of_the_mesh_as_the_report_does(tmp_path):
    """A wall on dry ground (a dome of radius 1.2 m about x1 = 1.5 m here) is left out of the report's mesh; a sweep
    kept it, so its mesh and factor differed from the report's (538 against 540 cells on a site)."""
    dome = 'kind = "dome"\ncenter = [1.5, 1.5]\nradius = 1.2\nheight = 0.5'
    base = LAYER.replace('kind = "expression"\nexpression = "0.4 + 0.1 * x + 0.05 * abs(y - 1.5)"', dome)
    base += DRY_WALL
    rows = sweep_rows(tmp_path, base, "p1", kappas=KAPPAS[:1])
    rep = report(tmp_path, base, KAPPAS[0], "--method", "p1")
    assert "dry ground" in json.dumps(rep)
    same(rows.iloc[0], rep, rel=1e-8)
