"""`onset simulate` on an interval: the summary speaks of a 1D layer (no x2, forces per metre of
width and no second 'max per metre' equal to them) and says what its final factor is; the printed
numbers are summary.json's."""

from __future__ import annotations

import json

from test_dynamics_cli import PROBLEM, _simulate


def _line(out: str, label: str) -> str:
    return next(x for x in out.splitlines() if x.startswith(label))


def test_the_interval_summary_in_words(tmp_path, capsys):
    short = PROBLEM.replace("t_end = 0.6", "t_end = 0.1").replace("position = 4.0", "position = 3.3")
    assert _simulate(tmp_path, short, tmp_path / "out") == 0
    out = capsys.readouterr().out
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["dim"] == 1
    wall = _line(out, "wall 1")
    w = s["walls"]["per_wall"][0]
    assert f"peak normal force {w['peak_normal_N'] / 1e3:.4g} kN per m of width" in wall
    assert "kN/m at s" not in wall and f"final {w['final_normal_N'] / 1e3:.4g} kN per m" in wall
    runout = _line(out, "runout")
    assert "x2" not in runout and f"x1 = {s['runout']['x1_m']:.4g} m" in runout
    final = _line(out, "final factor")
    assert final.startswith(f"final factor  : {s['final_safety_factor']:.4g} (p1 on the run's mesh")
