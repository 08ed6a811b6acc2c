"""``onset simulate`` into a log (stderr not a terminal): one plain line per output time, no
carriage returns, no progress bar."""

from __future__ import annotations

from onset.cli import main

PROBLEM = """
[slope]
angle = 30.0
[material]
law = "bingham"
density = 1000.0
yield_stress = 200.0
viscosity = 5.0
[base]
friction = 0.45
[domain]
shape = "interval"
length = 8.0
mesh_size = 0.4
[thickness]
kind = "dome"
center = [2.0, 0.0]
radius = 1.2
height = 1.0
[dynamics]
t_end = 0.2
output_interval = 0.1
dry_threshold = 1e-3
[dynamics.alg2]
tolerance = 1e-5
"""


def test_a_log_gets_one_line_per_output_and_no_carriage_return(tmp_path, capsys):
    (tmp_path / "p.toml").write_text(PROBLEM)
    assert main(["simulate", str(tmp_path / "p.toml"), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("t = ")]
    assert len(lines) == 3  # t = 0, 0.1, 0.2
    assert lines[0].startswith("t = 0 / 0.2 s, step 0,")
    assert lines[-1].startswith("t = 0.2 / 0.2 s")
