"""A command run twice into its own output folder replaces its output, the GeoPackage included
(it is written through the folder's atomic write, so the folder knows it as onset's)."""

from __future__ import annotations

import json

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
shape = "rectangle"
length = 8.0
width = 2.0
mesh_size = 0.5
[thickness]
kind = "dome"
center = [2.0, 1.0]
radius = 1.2
height = 1.0
[dynamics]
t_end = 0.1
output_interval = 0.1
dry_threshold = 1e-3
[dynamics.velocity]
tolerance = 1e-5
"""


def test_simulate_twice_into_one_folder_replaces_flow_gpkg(tmp_path):
    (tmp_path / "p.toml").write_text(PROBLEM)
    out = tmp_path / "out"
    for _ in range(2):
        assert main(["simulate", str(tmp_path / "p.toml"), "--out", str(out), "--no-progress"]) == 0
    manifest = json.loads((out / ".onset-manifest.json").read_text())
    assert "flow.gpkg" in manifest["files"]
    assert not [p.name for p in out.iterdir() if "tmp" in p.name]
