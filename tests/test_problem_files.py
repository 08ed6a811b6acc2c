"""Problem files: every malformed file gives a one-line error naming the key, exit code 2, no output."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from onset import load_problem
from onset.cli import main

GOOD = """
[slope]
angle = 20.0
[material]
law = "bingham"
density = 1000.0
yield_stress = 2000.0
viscosity = 10.0
[base]
friction = 0.5
[domain]
shape = "rectangle"
length = 4.0
width = 2.0
mesh_size = 0.5
[thickness]
kind = "uniform"
value = 1.0
"""


def _edit(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


POLY = GOOD.replace(
    'shape = "rectangle"\nlength = 4.0\nwidth = 2.0',
    'shape = "polygon"\nvertices = [[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]]',
)

BAD = [
    # (name, file text, the key the message must name)
    ("missing section", GOOD.replace("[base]\nfriction = 0.5\n", ""), "[base]"),
    ("unknown section", GOOD + "\n[extra]\na = 1\n", "extra"),
    ("unknown key", _edit(GOOD, "viscosity = 10.0", "viscosity = 10.0\ncolour = 1"), "material.colour"),
    ("negative thickness", _edit(GOOD, "value = 1.0", "value = -1.0"), "thickness.value"),
    ("negative density", _edit(GOOD, "density = 1000.0", "density = -5.0"), "material.density"),
    ("angle 90", _edit(GOOD, "angle = 20.0", "angle = 90.0"), "slope.angle"),
    ("angle above 90", _edit(GOOD, "angle = 20.0", "angle = 120.0"), "slope.angle"),
    ("NaN", _edit(GOOD, "yield_stress = 2000.0", "yield_stress = nan"), "material.yield_stress"),
    ("inf", _edit(GOOD, "friction = 0.5", "friction = inf"), "base.friction"),
    ("string for number", _edit(GOOD, "length = 4.0", 'length = "four"'), "domain.length"),
    ("unknown law", _edit(GOOD, 'law = "bingham"', 'law = "newton"'), "material.law"),
    (
        "bingham with friction",
        _edit(GOOD, "viscosity = 10.0", "viscosity = 10.0\nfriction_coefficient = 0.3"),
        "material.friction_coefficient",
    ),
    ("unknown shape", _edit(GOOD, 'shape = "rectangle"', 'shape = "hexagon"'), "domain.shape"),
    ("missing width", _edit(GOOD, "width = 2.0\n", ""), "domain.width"),
    ("zero mesh size", _edit(GOOD, "mesh_size = 0.5", "mesh_size = 0.0"), "domain.mesh_size"),
    (
        "empty polygon",
        _edit(POLY, "vertices = [[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]]", "vertices = []"),
        "domain.vertices",
    ),
    (
        "self-intersecting polygon",
        _edit(
            POLY, "[[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]]", "[[0.0, 0.0], [4.0, 2.0], [4.0, 0.0], [0.0, 2.0]]"
        ),
        "domain.vertices",
    ),
    (
        "hole outside",
        POLY.replace("[thickness]", "holes = [[[5.0, 0.5], [6.0, 0.5], [6.0, 1.0]]]\n[thickness]"),
        "domain.holes[0]",
    ),
    ("wall outside the domain", GOOD + "\n[[walls]]\nsegment = [[5.0, 0.0], [5.0, 2.0]]\n", "walls[0]"),
    ("wall with one point", GOOD + "\n[[walls]]\nsegment = [[1.0, 0.0]]\n", "walls[0].segment"),
    (
        "unreadable mesh",
        _edit(
            GOOD,
            'shape = "rectangle"\nlength = 4.0\nwidth = 2.0\nmesh_size = 0.5',
            'shape = "mesh"\nfile = "no_such_mesh.msh"',
        ),
        "domain.file",
    ),
    (
        "bad expression",
        _edit(GOOD, 'kind = "uniform"\nvalue = 1.0', 'kind = "expression"\nexpression = "__import__(1)"'),
        "thickness.expression",
    ),
    (
        "negative expression",
        _edit(GOOD, 'kind = "uniform"\nvalue = 1.0', 'kind = "expression"\nexpression = "x - 3"'),
        "thickness",
    ),
    (
        "friction angle and coefficient",
        _edit(GOOD, 'law = "bingham"', 'law = "drucker-prager"\nfriction_angle = 30.0\nfriction_coefficient = 0.5'),
        "material.friction_angle",
    ),
    (
        "bad convention",
        _edit(GOOD, 'law = "bingham"', 'law = "drucker-prager"\nfriction_angle = 30.0\nconvention = "x"'),
        "material.convention",
    ),
    ("unknown dynamics key", GOOD + "\n[dynamics]\nt_end = 1.0\nspeed = 3\n", "dynamics.speed"),
    ("not TOML", "[slope\nangle = ", "not valid TOML"),
]


@pytest.mark.parametrize("name,text,key", BAD, ids=[b[0] for b in BAD])
def test_bad_input_one_line_error_exit_2_no_output(tmp_path, capsys, name, text, key):
    path = tmp_path / "p.toml"
    path.write_text(text)
    out = tmp_path / "out"
    code = main(["report", str(path), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert key in err, err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["p.toml"]  # nothing written half-way


def test_good_file_parses_with_si_units_and_radians(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(GOOD)
    p = load_problem(path)
    assert p.slope.angle_radians == pytest.approx(math.radians(20.0))
    assert p.to_dict()["slope"]["angle_degrees"] == pytest.approx(20.0)


def test_friction_angle_conventions(tmp_path):
    phi = 30.0
    expected = {
        "tan": math.tan(math.radians(phi)),
        "plane-strain": math.sin(math.radians(phi)),
        "triaxial": 6 * math.sin(math.radians(phi)) / (math.sqrt(3) * (3 - math.sin(math.radians(phi)))),
    }
    for conv, mu in expected.items():
        text = _edit(GOOD, 'law = "bingham"', f'law = "drucker-prager"\nfriction_angle = {phi}\nconvention = "{conv}"')
        path = tmp_path / f"{conv}.toml"
        path.write_text(text)
        assert load_problem(path).material.friction_coefficient == pytest.approx(mu, rel=1e-14)


def test_examples_parse_and_the_documented_ones_exist():
    """Every example problem file parses (a flow example with its velocity solver built, as
    ``onset simulate`` does before writing anything), and every examples/*.toml the user's guide
    or the README names is there."""
    import re

    from dynamics.solvers import velocity_solver

    root = Path(__file__).parents[1]
    files = sorted(root.glob("examples/*.toml"))
    assert files
    for f in files:
        p = load_problem(f)
        if p.dynamics is not None:
            assert velocity_solver(p.dynamics.velocity).tolerance == p.dynamics.velocity.tolerance
    texts = [d.read_text() for d in [root / "README.md", *sorted((root / "docs").glob("*.md"))]]
    named = {m for t in texts for m in re.findall(r"examples/([A-Za-z0-9_]+\.toml)", t)}
    assert named, "the guide names no example file"
    missing = sorted(n for n in named if not (root / "examples" / n).exists())
    assert not missing, missing
