"""Bad input of every kind: exit code 2, one line on stderr naming the key, option or file, and
nothing written or changed (an earlier output in --out stays byte for byte).

The table covers the faults a user makes in a problem file, on the command line and in the output
folder, and the malformed files of tests/test_problem_files.py;
hypothesis then generates malformed problem files on top (test_generated_*).
"""

from __future__ import annotations

import os
import string

import meshio
import numpy as np
import pytest
from conftest import tree
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_problem_files import BAD as PROBLEM_FILE_CASES

from onset.cli import main
from onset.model import ProblemError, load_problem, parse_problem
from onset.model.toml import tomllib
from onset.outdir import write_output

SHEET = """
[slope]
angle = 20.0
[material]
law = "bingham"
density = 1000.0
yield_stress = 2000.0
[base]
friction = 0.5
[domain]
shape = "interval"
length = 10.0
mesh_size = 0.5
[thickness]
kind = "uniform"
value = 1.0
"""
DYNAMICS = "\n[dynamics]\nt_end = 0.2\noutput_interval = 0.1\n"
TRI = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])


def edit(old, new, text=SHEET):
    assert old in text, old
    return text.replace(old, new, 1)


def expression(e):
    return edit('kind = "uniform"\nvalue = 1.0', f'kind = "expression"\nexpression = "{e}"')


def mesh_domain(name="m.vtu", extra=""):
    return edit('shape = "interval"\nlength = 10.0\nmesh_size = 0.5', f'shape = "mesh"\nfile = "{name}"{extra}')


def thickness_file(name="h.txt"):
    return edit('kind = "uniform"\nvalue = 1.0', f'kind = "file"\nfile = "{name}"')


def vtu(points, cells) -> bytes:
    """The bytes of a VTU file (meshio writes whatever it is given, bad indices included)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "m.vtu")
        meshio.write(path, meshio.Mesh(points, [("triangle", np.asarray(cells))]))
        return open(path, "rb").read()


def npy(array) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


RECT = edit('shape = "interval"\nlength = 10.0', 'shape = "rectangle"\nlength = 10.0\nwidth = 5.0')
POLY = edit(
    'shape = "interval"\nlength = 10.0',
    'shape = "polygon"\nvertices = [[0.0, 0.0], [12.0, 0.0], [12.0, 8.0], [0.0, 8.0]]',
)
REPORT = ["report", "{p}", "--out", "{out}"]
SIM = ["simulate", "{p}", "--out", "{out}", "--no-progress"]
DVDS = ["dvds", "{p}", "--out", "{out}", "--quiet"]

# (name, problem text, other files {name: bytes | str}, command line, what the message must name)
CASES = [
    (f"file: {name}", text, {}, REPORT, key) for name, text, key in PROBLEM_FILE_CASES
] + [
    # the problem file itself
    ("not UTF-8", SHEET.encode("utf-8") + b"# caf\xe9\n", {}, REPORT, "not UTF-8"),
    ("UTF-16 file", SHEET.encode("utf-16"), {}, REPORT, "not UTF-8"),
    ("missing problem file", None, {}, ["report", "{dir}/nope.toml", "--out", "{out}"], "nope.toml"),
    ("problem file is a folder", None, {"sub/x": ""}, ["report", "{dir}/sub", "--out", "{out}"], "sub"),
    ("problem file too large", " " * 10_000_001, {}, REPORT, "larger than"),
    ("nested too deeply", "a = " + "[" * 5000 + "]" * 5000, {}, REPORT, "p.toml"),
    ("empty problem file", "", {}, REPORT, "[slope]"),
    # magnitudes
    ("thickness 1e200", edit("value = 1.0", "value = 1e200"), {}, REPORT, "thickness.value"),
    ("thickness 1e300", edit("value = 1.0", "value = 1e300"), {}, REPORT, "thickness.value"),
    ("thickness 1e300 bracket", edit("value = 1.0", "value = 1e300"), {}, REPORT + ["--method", "bracket"], "thick"),
    ("density 1e300", edit("density = 1000.0", "density = 1e300"), {}, REPORT, "material.density"),
    ("yield stress 1e300", edit("yield_stress = 2000.0", "yield_stress = 1e300"), {}, REPORT, "material.yield_stress"),
    ("gravity 1e10", edit("angle = 20.0", "angle = 20.0\ngravity = 1e10"), {}, REPORT, "slope.gravity"),
    ("length 1e300", edit("length = 10.0", "length = 1e300"), {}, REPORT, "domain.length"),
    ("vertex 1e300", POLY.replace("12.0, 8.0", "1e300, 8.0"), {}, REPORT, "domain.vertices"),
    ("expression 1e200 + x", expression("1e200 + x"), {}, REPORT, "thickness"),
    # expressions
    ("max(x)", expression("max(x)"), {}, REPORT, "thickness.expression"),
    ("where(x)", expression("where(x)"), {}, REPORT, "thickness.expression"),
    ("heaviside 3 args", expression("heaviside(x, 1, 2)"), {}, REPORT, "thickness.expression"),
    ("2**2**40", expression("2**2**40"), {}, REPORT, "thickness.expression"),
    ("10**400", expression("10**400"), {}, REPORT, "thickness.expression"),
    ("chained comparison", expression("where(0 < x < 1, 1, 0)"), {}, REPORT, "thickness.expression"),
    ("function as a value", expression("sqrt + x"), {}, REPORT, "thickness.expression"),
    ("long expression", expression("+".join(["x"] * 1500)), {}, REPORT, "thickness.expression"),
    ("5000-digit number", expression("9" * 5000), {}, REPORT, "thickness.expression"),
    ("keyword argument", expression("clip(x, a_min=0, a_max=1)"), {}, REPORT, "thickness.expression"),
    ("attribute", expression("x.real"), {}, REPORT, "thickness.expression"),
    ("lambda", expression("(lambda: 1)()"), {}, REPORT, "thickness.expression"),
    # cell guard
    ("rectangle mesh_size 1e-4", edit("mesh_size = 0.5", "mesh_size = 1e-4", RECT), {}, REPORT, "domain.mesh_size"),
    ("interval mesh_size 1e-9", edit("mesh_size = 0.5", "mesh_size = 1e-9"), {}, REPORT, "domain.mesh_size"),
    ("polygon mesh_size 1e-3", edit("mesh_size = 0.5", "mesh_size = 1e-3", POLY), {}, REPORT, "domain.mesh_size"),
    ("max_cells key", edit("mesh_size = 0.5", "mesh_size = 0.5\nmax_cells = 10"), {}, REPORT, "domain.mesh_size"),
    ("--max-cells small", SHEET, {}, REPORT + ["--max-cells", "10"], "domain.mesh_size"),
    ("simulate mesh guard", edit("mesh_size = 0.5", "mesh_size = 1e-9") + DYNAMICS, {}, SIM, "domain.mesh_size"),
    ("dvds mesh guard", edit("mesh_size = 0.5", "mesh_size = 1e-9"), {}, DVDS, "domain.mesh_size"),
    ("max_cells -5 key", edit("mesh_size = 0.5", "mesh_size = 0.5\nmax_cells = -5"), {}, REPORT, "domain.max_cells"),
    ("max_cells 1.5 key", edit("mesh_size = 0.5", "mesh_size = 0.5\nmax_cells = 1.5"), {}, REPORT, "domain.max_cells"),
    ("--max-cells -5", SHEET, {}, REPORT + ["--max-cells", "-5"], "--max-cells"),
    ("--max-cells 0", SHEET, {}, REPORT + ["--max-cells", "0"], "--max-cells"),
    ("--max-cells abc", SHEET, {}, REPORT + ["--max-cells", "abc"], "--max-cells"),
    ("simulate --max-cells -5", SHEET + DYNAMICS, {}, SIM + ["--max-cells", "-5"], "--max-cells"),
    ("section mesh guard", SHEET, {}, REPORT + ["--model", "section", "--mesh-size", "1e-5"], "--mesh-size"),
    # mesh files
    ("cell index out of range", mesh_domain(), {"m.vtu": vtu(TRI[:3], [[0, 1, 7]])}, REPORT, "domain.file"),
    ("negative cell index", mesh_domain(), {"m.vtu": vtu(TRI[:3], [[0, 1, -1]])}, REPORT, "domain.file"),
    ("NaN coordinate", mesh_domain(), {"m.vtu": vtu(TRI * [1, np.nan, 1], [[0, 1, 2]])}, REPORT, "domain.file"),
    ("degenerate triangle", mesh_domain(), {"m.vtu": vtu(TRI, [[0, 1, 1]])}, REPORT, "domain.file"),
    ("text named .vtu", mesh_domain(), {"m.vtu": "this is not a mesh\n"}, REPORT, "domain.file"),
    ("empty .vtu", mesh_domain(), {"m.vtu": ""}, REPORT, "domain.file"),
    ("unknown mesh format", mesh_domain("m.xyz"), {"m.xyz": "1 2 3\n"}, REPORT, "domain.file"),
    ("mesh above max_cells", mesh_domain(extra="\nmax_cells = 1"), {"m.vtu": vtu(TRI, [[0, 1, 2], [1, 3, 2]])},
     REPORT, "domain.file"),
    # thickness files
    ("200 x 2 table", thickness_file(), {"h.txt": "1.0 2.0\n" * 200}, REPORT, "thickness.file"),
    ("2D npy", thickness_file("h.npy"), {"h.npy": npy(np.ones((10, 2)))}, REPORT, "thickness.file"),
    ("empty thickness file", thickness_file(), {"h.txt": ""}, REPORT, "thickness.file"),
    ("words in thickness file", thickness_file(), {"h.txt": "one\ntwo\n"}, REPORT, "thickness.file"),
    ("binary thickness file", thickness_file(), {"h.txt": b"\xff\xfe\x00\x01" * 10}, REPORT, "thickness.file"),
    ("missing thickness file", thickness_file("nope.txt"), {}, REPORT, "thickness.file"),
    ("wrong count", thickness_file(), {"h.txt": "1.0\n" * 7}, REPORT, "thickness.file"),
    ("thickness file 1e300", thickness_file(), {"h.txt": "1e300\n" * 20}, REPORT, "thickness"),
    # options
    ("--target-gap -1", SHEET, {}, REPORT + ["--method", "bracket", "--target-gap", "-1"], "--target-gap"),
    ("--target-gap nan", SHEET, {}, REPORT + ["--method", "bracket", "--target-gap", "nan"], "--target-gap"),
    ("--target-gap inf", SHEET, {}, REPORT + ["--method", "bracket", "--target-gap", "inf"], "--target-gap"),
    ("--method foo", SHEET, {}, REPORT + ["--method", "foo"], "--method"),
    ("--static-degree 3", SHEET, {}, REPORT + ["--static-degree", "3"], "--static-degree"),
    ("--mesh-size 0", SHEET, {}, REPORT + ["--model", "section", "--mesh-size", "0"], "--mesh-size"),
    ("--mesh-size nan", SHEET, {}, REPORT + ["--model", "section", "--mesh-size", "nan"], "--mesh-size"),
    ("unknown option", SHEET, {}, REPORT + ["--colour", "red"], "--colour"),
    ("no problem given", SHEET, {}, ["report"], "problem"),
    ("unknown command", SHEET, {}, ["reprot", "{p}"], "reprot"),
    ("--starts 0", SHEET, {}, DVDS + ["--starts", "0"], "--starts"),
    ("--workers 100000", SHEET, {}, DVDS + ["--workers", "100000"], "--workers"),
    ("--friction-cells -1", SHEET, {}, DVDS + ["--friction-cells", "-1"], "--friction-cells"),
    ("--families lines-1000", SHEET, {}, DVDS + ["--families", "points-1000"], "--families"),
    ("--families bogus", SHEET, {}, DVDS + ["--families", "bogus"], "--families"),
    ("--iterations 1e9", SHEET, {}, DVDS + ["--iterations", "1000000000"], "--iterations"),
    # output folders
    ("--out is a file", SHEET, {"f.txt": "mine"}, ["report", "{p}", "--out", "{dir}/f.txt"], "--out"),
    ("--out under a file", SHEET, {"f.txt": "mine"}, ["report", "{p}", "--out", "{dir}/f.txt/rep"], "--out"),
    ("--out foreign file", SHEET, {"mine/thesis.tex": "x"}, ["report", "{p}", "--out", "{dir}/mine"], "thesis.tex"),
    ("--out holds the problem", SHEET, {}, ["report", "{p}", "--out", "{dir}"], "--out"),
    ("--out not writable", SHEET, {}, ["report", "{p}", "--out", "/proc/onset-test/rep"], "--out"),
    ("dvds --out foreign", SHEET, {"mine/a.csv": "1"}, ["dvds", "{p}", "--out", "{dir}/mine", "--quiet"], "a.csv"),
    ("simulate --out foreign", SHEET + DYNAMICS, {"mine/a.csv": "1"}, ["simulate", "{p}", "--out", "{dir}/mine"],
     "a.csv"),
    # restart states
    ("truncated restart state", SHEET + DYNAMICS, {"@flow/state_0000.npz": npy(np.ones(100))[:40]},
     ["simulate", "{p}", "--out", "{dir}/flow", "--restart"], "--restart"),
    ("empty restart state", SHEET + DYNAMICS, {"@flow/state_0000.npz": b""},
     ["simulate", "{p}", "--out", "{dir}/flow", "--restart"], "--restart"),
    ("zip-looking restart state", SHEET + DYNAMICS, {"@flow/state_0000.npz": b"PK\x03\x04" + b"\x00" * 30},
     ["simulate", "{p}", "--out", "{dir}/flow", "--restart"], "--restart"),
    ("restart without state", SHEET + DYNAMICS, {}, SIM + ["--restart"], "--restart"),
    ("restart from a foreign file", SHEET + DYNAMICS, {"flow/state_0000.npz": b""},
     ["simulate", "{p}", "--out", "{dir}/flow", "--restart"], "state_0000.npz"),
]  # fmt: skip


def run_cli(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse
        return exc.code


@pytest.mark.parametrize("name, text, files, argv, key", CASES, ids=[c[0] for c in CASES])
def test_bad_input_one_line_exit_2_nothing_changed(tmp_path, capsys, name, text, files, argv, key):
    p = tmp_path / "p.toml"
    if text is not None:
        p.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    for fname, content in files.items():
        content = content if isinstance(content, bytes) else content.encode("utf-8")
        if fname.startswith("@"):  # a file in an output folder of onset's (listed in its manifest)
            folder, fname = fname[1:].split("/")
            write_output(tmp_path / folder, "simulate", lambda d: (d / fname).write_bytes(content))
            continue
        (tmp_path / fname).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / fname).write_bytes(content)
    out = tmp_path / "out"  # holds an earlier output of onset's: it must stay as it is
    write_output(out, "report", lambda d: (d / "report.md").write_text("an earlier report\n"))
    before = tree(tmp_path)
    argv = [a.format(p=p, out=out, dir=tmp_path) for a in argv]
    code = run_cli(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert key in err, err
    assert "Traceback" not in err
    assert tree(tmp_path) == before


# the sections and commands the cases above leave out, so that the table covers all of them
COVERAGE_CASES = [
    ("inflow without a rate", SHEET + DYNAMICS + "[[inflow]]\nsegment = [[0.0, 0.0], [0.0, 0.0]]\n", {}, SIM, "inflow"),
    (
        "unknown velocity solver",
        SHEET + DYNAMICS + '[dynamics.velocity]\nsolver = "magic"\n',
        {},
        SIM,
        "dynamics.velocity.solver",
    ),
    ("site unknown key", SHEET + "\n[site]\ncolour = 1\n", {}, REPORT, "site"),
    ("bed unknown key", SHEET + "\n[bed]\ncolour = 1\n", {}, REPORT, "bed.colour"),
    ("sweep file missing", None, {}, ["sweep", "{dir}/nope.toml", "--out", "{out}"], "nope.toml"),
]


@pytest.mark.parametrize("name, text, files, argv, key", COVERAGE_CASES, ids=[c[0] for c in COVERAGE_CASES])
def test_bad_input_in_the_other_sections(tmp_path, capsys, name, text, files, argv, key):
    test_bad_input_one_line_exit_2_nothing_changed(tmp_path, capsys, name, text, files, argv, key)


def test_the_table_covers_every_section_and_every_command():
    """Every section of the problem file is named by the message of some case, and every
    subcommand is run by some case (the cases of a section or command cannot silently go)."""
    from onset.cli import SUBCOMMANDS
    from onset.model.toml import _SECTIONS

    cases = CASES + COVERAGE_CASES
    named = {c[4].split(".")[0].split("[")[0] for c in cases}
    assert _SECTIONS <= named, _SECTIONS - named
    commands = {c[3][0] for c in cases if c[3]}
    assert {m.rsplit(".", 1)[-1] for m in SUBCOMMANDS} <= commands


def test_heaviside_with_its_second_argument_is_accepted(tmp_path):
    p = tmp_path / "p.toml"
    p.write_text(expression("heaviside(x - 5, 1)"))
    assert load_problem(p).thickness.expression == "heaviside(x - 5, 1)"


# ---------------------------------------------------------------------------
# generated malformed files (hypothesis)
# ---------------------------------------------------------------------------
GOOD_DATA = tomllib.loads(SHEET)
SCALARS = st.one_of(
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, -0.0, 90.0, 1e-12]),
    st.text(string.printable, max_size=12),
    st.booleans(),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=8,
)
KEYS = [(s, k) for s, table in GOOD_DATA.items() for k in table]
EXTRA_KEYS = [
    ("domain", "width"),
    ("domain", "radius"),
    ("domain", "vertices"),
    ("domain", "holes"),
    ("domain", "max_cells"),
    ("thickness", "expression"),
    ("thickness", "file"),
    ("thickness", "height"),
    ("material", "friction_angle"),
    ("walls", None),
    ("dynamics", None),
]
SHAPES = st.sampled_from(["interval", "rectangle", "disc", "polygon", "mesh", "hexagon", 3])
KINDS = st.sampled_from(["uniform", "dome", "expression", "file", "blob"])


@st.composite
def malformed(draw):
    """The good problem with a few keys removed, replaced by random values, or added."""
    import copy

    data = copy.deepcopy(GOOD_DATA)
    for _ in range(draw(st.integers(1, 4))):
        action = draw(st.sampled_from(["replace", "delete", "add", "shape", "kind"]))
        if action == "shape":
            data["domain"]["shape"] = draw(SHAPES)
        elif action == "kind":
            data["thickness"]["kind"] = draw(KINDS)
        elif action == "delete":
            sec, key = draw(st.sampled_from(KEYS))
            data.get(sec, {}).pop(key, None)
        else:
            sec, key = draw(st.sampled_from(KEYS if action == "replace" else EXTRA_KEYS))
            value = draw(VALUES)
            if key is None:
                data[sec] = value
            elif isinstance(data.get(sec), dict):
                data[sec][key] = value
    return data


def _check_guarded(problem) -> None:
    """What the commands do before any large allocation: the cell estimate and the thickness."""
    from onset.mesh import check_cell_budget
    from onset.model import thickness_from_spec

    check_cell_budget(problem.domain, problem.resolve)
    thickness_from_spec(problem.thickness, problem.domain.dim, resolve=problem.resolve)


@settings(max_examples=300, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(malformed())
def test_generated_problems_parse_or_fail_with_one_line(data):
    try:
        problem = parse_problem(data, source="/nonexistent")
        _check_guarded(problem)
    except ProblemError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg.strip(), msg
        assert any(ch in msg for ch in ".[:"), msg  # names a key, a section or a file


@settings(max_examples=200, deadline=None, database=None)
@given(st.binary(max_size=64), st.integers(0, len(SHEET)))
def test_generated_bytes_in_a_problem_file(tmp_path_factory, junk, at):
    raw = SHEET.encode()
    path = tmp_path_factory.mktemp("gen") / "p.toml"
    path.write_bytes(raw[:at] + junk + raw[at:])
    try:
        load_problem(path)
    except ProblemError as exc:
        assert "\n" not in str(exc).strip()
