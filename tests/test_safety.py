"""Never lose a file, and refuse what cannot be read before reading it: a table of hostile output
folders and inputs (each on temporary folders), and a property-based test (Hypothesis) that builds
random manifests, journals and folder contents and checks that no file but onset's own is ever
removed or changed."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onset import outdir
from onset.cli import main
from onset.model import ProblemError, load_problem
from onset.outdir import LOCK, MANIFEST, TEMP_PREFIX, OutputFolder, check_output_folder, recover, write_output

ROOT = Path(__file__).parents[1]
SHEET = (ROOT / "examples" / "uniform_sheet.toml").read_text()


def files_of(folder: Path) -> dict:
    """Every regular file under ``folder`` (links not followed): relative path -> bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file() and not p.is_symlink()}


def writer(files: dict):
    def write(staging: Path) -> None:
        for name, text in files.items():
            (staging / name).write_text(text)

    return write


def edit_manifest(out: Path, change) -> None:
    data = json.loads((out / MANIFEST).read_text())
    change(data)
    (out / MANIFEST).write_text(json.dumps(data))


def report(problem: Path, out: Path) -> int:
    return main(["report", str(problem), "--out", str(out), "--method", "sheet"])


@pytest.fixture
def site(tmp_path):
    """A problem file, an earlier report in out/, and a user's file beside the folder."""
    problem = tmp_path / "p.toml"
    problem.write_text(SHEET)
    out = tmp_path / "out"
    write_output(out, "report", writer({"report.md": "an earlier report", "report.json": "{}"}))
    (tmp_path / "victim.txt").write_text("a user's file")
    (tmp_path / "user").mkdir()
    (tmp_path / "user" / "thesis.tex").write_text("two years of work")
    return problem, out


def _victim_entry(tmp: Path) -> dict:
    return outdir.file_entry(tmp / "victim.txt")


# ---------------------------------------------------------------------------
# the table of hostile output folders
# ---------------------------------------------------------------------------
HOSTILE_MANIFESTS = {
    "parent path in files": lambda d, e, tmp: d["files"].update({"../victim.txt": e}),
    "absolute path in files": lambda d, e, tmp: d["files"].update({str(tmp / "victim.txt"): e}),
    "path with a separator": lambda d, e, tmp: d["files"].update({"sub/x.txt": e}),
    "entry not an object": lambda d, e, tmp: d["files"].update({"report.md": 3}),
    "entry with a bad hash": lambda d, e, tmp: d["files"].update({"x.txt": {"size": 1, "mtime_ns": 0, "sha256": "0"}}),
    "journal removes a parent path": lambda d, e, tmp: d.update(
        journal={"staging": f"{TEMP_PREFIX}x", "move": [], "remove": ["../victim.txt"], "previous": {}}
    ),
    "journal staging outside": lambda d, e, tmp: d.update(
        journal={"staging": "../user", "move": ["thesis.tex"], "remove": [], "previous": {}}
    ),
    "running patterns *": lambda d, e, tmp: d.update(running={"patterns": ["*"], "scratch": ["*"], "temp": None}),
    "running temp outside": lambda d, e, tmp: d.update(running={"patterns": ["*"], "temp": "../user"}),
    "the lock named as a file": lambda d, e, tmp: d["files"].update({LOCK: e}),
}


@pytest.mark.parametrize("case", list(HOSTILE_MANIFESTS))
def test_a_manifest_that_points_anywhere_makes_the_folder_foreign(site, capsys, case):
    problem, out = site
    tmp = out.parent
    if case == "running patterns *":
        (out / "notes.txt").write_text("mine")
    edit_manifest(out, lambda d: HOSTILE_MANIFESTS[case](d, _victim_entry(tmp), tmp))
    before = files_of(tmp)
    for command in (["report", str(problem), "--method", "sheet"],):
        assert main([*command, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--out" in err[0], err
    assert files_of(tmp) == before  # nothing removed, moved or changed, inside or outside


def test_through_simulate_and_sweep_too(site, capsys):
    problem, out = site
    tmp = out.parent
    edit_manifest(out, lambda d: d["files"].update({"../victim.txt": _victim_entry(tmp)}))
    flow = tmp / "flow.toml"
    flow.write_text(SHEET + "\n[dynamics]\nt_end = 0.01\n")
    sweep = tmp / "s.toml"
    sweep.write_text('problem = "p.toml"\nmethod = "sheet"\n[grid]\n"base.friction" = [0.4, 0.5]\n')
    before = files_of(tmp)
    assert main(["simulate", str(flow), "--out", str(out), "--no-progress"]) == 2
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "0"]) == 2
    assert files_of(tmp) == before


@pytest.mark.parametrize("make", ["folder", "file"])
def test_user_entries_named_like_onset_temporaries_are_refused_not_deleted(site, make):
    problem, out = site
    p = out / f"{TEMP_PREFIX}backup"
    if make == "folder":
        p.mkdir()
        (p / "notes.txt").write_text("mine")
    else:
        p.write_text("mine")
    before = files_of(out.parent)
    assert report(problem, out) == 2
    assert files_of(out.parent) == before


def _kill(folder: OutputFolder) -> None:
    """What SIGKILL leaves of an open folder (its lock goes with the process)."""
    os.close(folder._log_fd)
    outdir.temp.unlock(folder._lock)
    folder._lock = None
    outdir.stream._ACTIVE.clear()


@pytest.mark.parametrize("edit", ["rewrite", "append", "replace by a file of the same size"])
def test_an_edit_after_a_kill_is_not_adopted(tmp_path, edit):
    out = tmp_path / "flow"
    folder = OutputFolder(out, "simulate", streaming=["front.csv", "*.png"])
    outdir.write_atomically(out / "front.csv", lambda p: p.write_text("t,x\n0,1\n"))
    outdir.append_bytes(out / "front.csv", b"1,2\n")
    _kill(folder)
    path = out / "front.csv"
    if edit == "rewrite":
        path.write_text("my own table\n")
    elif edit == "append":
        with open(path, "a") as fh:
            fh.write("my note\n")
    else:
        path.write_text("t,x\n0,1\n1,3\n")
    before = files_of(tmp_path)
    with pytest.raises(ProblemError, match="front.csv"):
        check_output_folder(out)
    with pytest.raises(ProblemError, match="front.csv"):
        OutputFolder(out, "simulate")
    assert files_of(tmp_path) == before


def test_a_killed_stream_is_adopted_exactly(tmp_path):
    """Without an edit, every file the killed run recorded is adopted (a cut append included) and
    the next run replaces it; the user's file beside is never touched."""
    out = tmp_path / "flow"
    folder = OutputFolder(out, "simulate", streaming=["*"])
    outdir.write_atomically(out / "summary.json", lambda p: p.write_text("{}"))
    outdir.append_bytes(out / "history.jsonl", b'{"a": 1}\n')
    real = outdir.stream._append
    outdir.stream._append = lambda path, data: real(path, data[:3])  # killed half way
    try:
        outdir.append_bytes(out / "history.jsonl", b'{"b": 2}\n')
    finally:
        outdir.stream._append = real
    _kill(folder)
    manifest = recover(out)
    assert set(manifest["files"]) == {"summary.json", "history.jsonl"}
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "history.jsonl", "summary.json"]
    OutputFolder(out, "simulate").close()
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST]


def test_concurrent_commands_are_serialised_by_the_lock(site, capsys):
    problem, out = site
    folder = OutputFolder(out, "report-like", keep=True)
    try:
        before = files_of(out)
        assert report(problem, out) == 2
        assert "another onset command is writing" in capsys.readouterr().err
        assert {k: v for k, v in files_of(out).items() if not k.startswith(TEMP_PREFIX)} == {
            k: v for k, v in before.items() if not k.startswith(TEMP_PREFIX)
        }
    finally:
        folder.close()
    assert report(problem, out) == 0  # released


@pytest.mark.slow  # three processes (40 s on a shared machine); the lock itself: the test above
def test_two_processes_into_one_folder_never_fail_internally(tmp_path):
    problem = tmp_path / "p.toml"
    problem.write_text(SHEET)
    out = tmp_path / "out"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "onset.cli", "report", str(problem), "--out", str(out), "--method", "sheet"]
    procs = [subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for _ in range(3)]
    codes = [(p.wait(180), p.stderr.read().decode()) for p in procs]
    assert all(code in (0, 2) for code, _ in codes), codes
    assert any(code == 0 for code, _ in codes)
    for code, err in codes:
        if code == 2:
            assert "another onset command" in err or "--out" in err, err
    assert report(problem, out) == 0


def test_disk_full_while_writing_is_one_line_and_keeps_the_earlier_output(site, capsys, monkeypatch):
    problem, out = site
    before = files_of(out)

    def full(path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(outdir.folder, "set_mode", full)
    assert report(problem, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left" in err[0]
    assert files_of(out) == before


def test_a_long_folder_name_is_one_line(tmp_path, capsys):
    problem = tmp_path / "p.toml"
    problem.write_text(SHEET)
    assert report(problem, tmp_path / ("x" * 300)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "255 bytes" in err[0]


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any folder")
def test_a_folder_without_read_permission_is_one_line(site, capsys):
    problem, out = site
    out.chmod(0o300)
    try:
        assert report(problem, out) == 2
    finally:
        out.chmod(0o755)


def test_every_output_file_gets_the_same_mode(tmp_path):
    old = os.umask(0o022)
    try:
        out = tmp_path / "flow"
        folder = OutputFolder(out, "simulate", streaming=["*"])
        outdir.write_atomically(out / "summary.json", lambda p: p.write_text("{}"))
        outdir.append_bytes(out / "history.jsonl", b"{}\n")
        folder.write_file("report.md", lambda p: p.write_text("r"))
        folder.close()
        modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    finally:
        os.umask(old)
    assert set(modes.values()) == {0o644}, modes


# ---------------------------------------------------------------------------
# the table of hostile inputs
# ---------------------------------------------------------------------------
def _problem(tmp: Path, thickness: str = "", domain: str = "", extra: str = "") -> Path:
    text = SHEET
    if thickness:
        text = text.replace('kind = "uniform"\nvalue = 1.0               # m', thickness)
    if domain:
        text = text.replace(
            'shape = "interval"\nlength = 10.0             # m, along x1 (downslope)\nmesh_size = 0.05          # m',
            domain,
        )
    path = tmp / "p.toml"
    path.write_text(text + extra)
    return path


ASC = "ncols {nx}\nnrows {ny}\nxllcorner 0\nyllcorner 0\ncellsize 1\nNODATA_value -9999\n{rows}"


def _asc(tmp: Path, rows: str, nx: int = 3, ny: int = 3) -> Path:
    path = tmp / "h.asc"
    path.write_text(ASC.format(nx=nx, ny=ny, rows=rows))
    return path


def _sparse_tif(tmp: Path) -> Path:
    import rasterio
    from affine import Affine

    path = tmp / "big.tif"
    profile = dict(driver="GTiff", width=60000, height=60000, count=1, dtype="float32", tiled=True)
    with rasterio.open(path, "w", **profile, sparse_ok=True, transform=Affine(1, 0, 0, 0, -1, 60000)):
        pass
    return path


def _fifo(tmp: Path) -> Path:
    path = tmp / "pipe.csv"
    os.mkfifo(path)
    return path


def _zero_link(tmp: Path, name: str) -> Path:
    path = tmp / name
    os.symlink("/dev/zero", path)
    return path


RASTER = 'kind = "raster"\nfile = "{f}"\noutside = "zero"'
POINTS = 'kind = "points"\nfile = "{f}"\noutside = "zero"'
BAD_INPUTS = {
    "raster link to /dev/zero": (lambda t: RASTER.format(f=_zero_link(t, "z.asc")), "", "is a device"),
    "points link to /dev/zero": (lambda t: POINTS.format(f=_zero_link(t, "z.csv")), "", "is a device"),
    "points from a named pipe": (lambda t: POINTS.format(f=_fifo(t)), "", "named pipe"),
    "raster that is a folder": (lambda t: RASTER.format(f=t), "", "is a folder"),
    "sparse GeoTIFF of 60000 x 60000": (lambda t: RASTER.format(f=_sparse_tif(t)), "", "60000 x 60000 pixels"),
    "asc header of 200000 x 200000": (
        lambda t: RASTER.format(f=_asc(t, "1 2 3\n", 200000, 200000)),
        "",
        "200000 x 200000 pixels",
    ),
    "asc with a word": (lambda t: RASTER.format(f=_asc(t, "1 2 3\n4 abc 6\n7 8 9\n")), "", "'abc' is not a number"),
    "asc with too few values": (lambda t: RASTER.format(f=_asc(t, "1 2 3\n4 5 6\n")), "", "6 grid values"),
    "points with h = inf": (
        lambda t: POINTS.format(f=_write(t / "p.csv", "x,y,h\n0,0,1\n1,0,1\n0,1,inf\n")),
        "",
        "h is infinite",
    ),
    "points with x = nan": (
        lambda t: POINTS.format(f=_write(t / "p.csv", "x,y,h\n0,0,1\nnan,0,1\n0,1,1\n")),
        "",
        "no x or y",
    ),
}


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_files_are_refused_in_one_line_before_reading(tmp_path, capsys, case):
    make, _, message = BAD_INPUTS[case]
    domain = 'shape = "rectangle"\nlength = 2.0\nwidth = 2.0\nmesh_size = 0.5'
    problem = _problem(tmp_path, thickness=make(tmp_path), domain=domain)
    out = tmp_path / "out"
    code = main(["report", str(problem), "--out", str(out), "--method", "p1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not out.exists()


def _mesh_file(tmp: Path, t: list) -> Path:
    import meshio

    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.5, 0.0]])
    path = tmp / "m.vtu"
    meshio.write(path, meshio.Mesh(pts, [("triangle", np.array(t))]))
    return path


@pytest.mark.parametrize(
    "cells, message",
    [
        ([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 1, 4]], "given twice"),
        ([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 1, 2]], "overlapping"),
        ([[0, 1, 2], [0, 2, 3], [0, 1, 4]], "overlapping"),
    ],
    ids=["duplicate", "overlapping", "a triangle over two"],
)
def test_duplicate_or_overlapping_mesh_triangles_are_refused(tmp_path, cells, message):
    from onset.mesh import read_mesh

    with pytest.raises(ProblemError, match=message):
        read_mesh(_mesh_file(tmp_path, cells))
    assert read_mesh(_mesh_file(tmp_path, [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])).t.shape[1] == 4


def test_a_vtu_declaring_many_cells_is_refused_before_it_is_read(tmp_path):
    from onset.mesh import read_mesh

    path = tmp_path / "big.vtu"
    path.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" compressor="vtkZLibDataCompressor">\n'
        '<UnstructuredGrid><Piece NumberOfPoints="10000000" NumberOfCells="20000000">\n' + "garbage" * 100
    )
    with pytest.raises(ProblemError, match="20000000 cells, above the limit"):
        read_mesh(path)


def test_a_polygon_estimate_counts_its_vertices(tmp_path):
    from onset.mesh.generate import estimate_cells
    from onset.model import Domain

    angles = np.linspace(0.0, 2 * np.pi, 100_000, endpoint=False)
    ring = tuple((float(50 * np.cos(a)), float(50 * np.sin(a))) for a in angles)
    domain = Domain(shape="polygon", vertices=ring, mesh_size=20.0)
    assert estimate_cells(domain) >= 6 * 100_000  # Triangle built 1.1e6 cells from 2e5 vertices


EXTREMES = {
    "friction = 1e308": ("friction = 0.5 ", "friction = 1e308 #", "base.friction"),
    "a 1e-300 m domain": ("length = 10.0 ", "length = 1e-300 #", "domain.length"),
    "max_cells = 1e10": ("mesh_size = 0.05 ", "max_cells = 10000000000\nmesh_size = 0.05 #", "domain.max_cells"),
    "t_end = 1e308": (None, "\n[dynamics]\nt_end = 1e308\n", "dynamics.t_end"),
    "initial_velocity = 1e308": (None, "\n[dynamics]\ninitial_velocity = [1e308, 0.0]\n", "initial_velocity"),
    "a 400-digit integer": (
        'kind = "uniform"\nvalue = 1.0 ',
        'kind = "expression"\nexpression = "1 + 0 * ' + "7" * 400 + '" #',
        "digits is too large",
    ),
    "inflow discharge 1e308": (
        None,
        "\n[[inflow]]\nsegment = [[0.0, 0.0], [0.0, 1.0]]\ndischarge = [1e308]\n[dynamics]\nt_end = 1.0\n",
        "inflow.discharge",
    ),
}


@pytest.mark.parametrize("case", list(EXTREMES))
def test_extreme_values_are_one_line_errors(tmp_path, case):
    old, new, key = EXTREMES[case]
    text = SHEET.replace(old, new, 1) if old else SHEET + new
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(ProblemError, match=key) as info:
        load_problem(path)
    assert "\n" not in str(info.value)


def test_a_dt_max_of_1e_308_is_refused_by_the_step_count(tmp_path, capsys):
    path = _problem(tmp_path, extra="\n[dynamics]\nt_end = 1.0\ndt_max = 1e-308\n")
    assert main(["simulate", str(path), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert "time steps" in capsys.readouterr().err


def test_a_byte_order_mark_is_accepted_in_toml_and_csv(tmp_path):
    (tmp_path / "p.csv").write_bytes(b"\xef\xbb\xbfx,y,h\n0,0,1\n2,0,1\n0,2,1\n2,2,1\n")
    text = SHEET.replace('kind = "uniform"\nvalue = 1.0               # m', POINTS.format(f="p.csv"))
    text = text.replace(
        'shape = "interval"\nlength = 10.0             # m, along x1 (downslope)\nmesh_size = 0.05          # m',
        'shape = "rectangle"\nlength = 2.0\nwidth = 2.0\nmesh_size = 0.5',
    )
    (tmp_path / "p.toml").write_bytes(b"\xef\xbb\xbf" + text.encode())
    problem = load_problem(tmp_path / "p.toml")
    from onset.model.survey import read_points

    assert read_points(problem.resolve("p.csv")).h.tolist() == [1.0] * 4


def test_huge_coordinates_are_not_on_one_line(tmp_path):
    from onset.model.survey import read_points

    path = _write(tmp_path / "p.csv", "x,y,h\n1e300,0,1\n0,1e300,1\n1e300,1e300,1\n")
    assert len(read_points(path).h) == 3


def test_a_deeply_nested_sweep_file_is_one_line(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text("x = " + "[" * 3000 + "]" * 3000 + "\n")
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_a_sweep_range_of_2e8_points_is_refused_before_it_is_made(tmp_path):
    from onset.sweeps.spec import parse_sweep

    (tmp_path / "p.toml").write_text(SHEET)
    data = {
        "problem": "p.toml",
        "method": "sheet",
        "grid": {"base.friction": {"start": 0.1, "stop": 0.9, "num": 200_000_000}},
    }
    with pytest.raises(ProblemError, match="at most 1000000"):
        parse_sweep(data, folder=tmp_path)


@pytest.mark.parametrize("damage", [b"", b"PAR1 not a parquet file"])
def test_a_damaged_results_table_is_one_line(tmp_path, damage):
    from onset.sweeps.table import ResultTable

    (tmp_path / "results.parquet").write_bytes(damage)
    with pytest.raises(ProblemError, match="results table is damaged"):
        ResultTable(tmp_path, "parquet", ["point_id"]).read()


def test_warnings_are_not_printed_before_a_one_line_error(monkeypatch, capsys):
    import warnings

    import onset.cli.report as rep

    def run(args):
        warnings.warn("overflow encountered", RuntimeWarning, stacklevel=1)
        raise ProblemError("thickness.file: refused")

    monkeypatch.setattr(rep, "run", run)
    assert main(["report", "x.toml"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == ["onset: error: thickness.file: refused"]

    def succeed(args):
        warnings.warn("overflow encountered", RuntimeWarning, stacklevel=1)
        print("result")
        return 0

    monkeypatch.setattr(rep, "run", succeed)
    assert main(["report", "x.toml"]) == 0
    out = capsys.readouterr()
    assert out.out == "result\n" and "RuntimeWarning: overflow encountered" in out.err  # after the result


# ---------------------------------------------------------------------------
# the property: no file but onset's own is ever removed or changed
# ---------------------------------------------------------------------------
NAMES = st.sampled_from(
    [
        "report.md",
        "front.csv",
        "notes.txt",
        "../victim.txt",
        "../user/thesis.tex",
        "/etc/passwd",
        "a/b",
        "",
        ".",
        "..",
        MANIFEST,
        LOCK,
        f"{TEMP_PREFIX}x",
        f"{TEMP_PREFIX}backup",
        "*",
    ]
)
ENTRY = st.one_of(
    st.just("victim"),  # the true size and hash of the user's file outside
    st.just("notes"),  # the true size and hash of the user's file inside
    st.fixed_dictionaries({"size": st.integers(-1, 40), "mtime_ns": st.integers(0, 2), "sha256": st.text(max_size=4)}),
    st.integers(),
    st.none(),
)
MANIFESTS = st.fixed_dictionaries(
    {
        "files": st.dictionaries(NAMES, ENTRY, max_size=4),
        "journal": st.one_of(
            st.none(),
            st.fixed_dictionaries(
                {
                    "staging": st.one_of(NAMES, st.just("../user")),
                    "move": st.lists(NAMES, max_size=3),
                    "remove": st.lists(NAMES, max_size=3),
                    "previous": st.dictionaries(NAMES, ENTRY, max_size=3),
                }
            ),
        ),
        "running": st.one_of(
            st.none(),
            st.fixed_dictionaries({"patterns": st.lists(NAMES, max_size=2), "temp": st.one_of(st.none(), NAMES)}),
        ),
    }
)
STREAM_LOGS = st.one_of(
    st.none(),
    st.lists(
        st.one_of(
            st.fixed_dictionaries({"name": NAMES, "entry": ENTRY}),
            st.fixed_dictionaries({"name": NAMES, "base": ENTRY, "new": ENTRY}),
            st.just("{not json"),
        ),
        max_size=3,
    ),
)
ACTIONS = st.sampled_from(["check", "recover", "report", "stream", "restart"])
USER_FILES = st.lists(st.sampled_from(["notes.txt", "front.csv", f"{TEMP_PREFIX}backup/k.txt", "sub/x"]), max_size=3)


def _resolve(entry, tmp: Path, name: str = "", users=()):
    """A strategy's entry made concrete: the true size and hash of the victim outside, or of a user
    file's content under another name (under the user file's own name it would make the file
    onset's by definition: a forged record of what onset wrote is not what this test is about)."""
    if entry == "notes" and name in users:
        return {"size": 4, "mtime_ns": 0, "sha256": "0" * 64}
    if entry == "victim":
        return outdir.file_entry(tmp / "victim.txt")
    if entry == "notes":
        return {"size": 4, "mtime_ns": 0, "sha256": __import__("hashlib").sha256(b"mine").hexdigest()}
    return entry


def _act(action: str, out: Path) -> None:
    if action == "check":
        check_output_folder(out)
    elif action == "recover":
        recover(out)
    elif action == "report":
        write_output(out, "report", writer({"report.md": "new"}))
    else:
        folder = OutputFolder(out, "simulate", keep=action == "restart", streaming=["*"])
        outdir.write_atomically(out / "front.csv", lambda p: p.write_text("t\n"))
        folder.close()


@settings(max_examples=60, derandomize=True, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    manifest=MANIFESTS,
    users=USER_FILES,
    earlier=st.booleans(),
    log=STREAM_LOGS,
    actions=st.lists(ACTIONS, min_size=1, max_size=3),
)
def test_no_file_but_onsets_own_is_ever_removed_or_changed(manifest, users, earlier, log, actions):
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        (tmp / "victim.txt").write_text("a user's file")
        (tmp / "user").mkdir()
        (tmp / "user" / "thesis.tex").write_text("two years of work")
        out = tmp / "out"
        if earlier:
            write_output(out, "report", writer({"report.md": "old", "summary.json": "{}"}))
        out.mkdir(exist_ok=True)
        for rel in users:
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            (out / rel).write_text("mine")
        data = json.loads((out / MANIFEST).read_text()) if earlier else {"format": outdir.FORMAT, "command": "x"}
        data["files"] = {
            **data.get("files", {}),
            **{k: _resolve(v, tmp, k, users) for k, v in manifest["files"].items()},
        }
        for key in ("journal", "running"):
            if manifest[key] is not None:
                data[key] = {k: v for k, v in manifest[key].items()}
                if key == "journal":
                    data[key]["previous"] = {
                        k: _resolve(v, tmp, k, users) for k, v in manifest[key]["previous"].items()
                    }
        if log is not None:  # a killed stream's marked temporary folder and its log
            folder = outdir.temp.make_temp(out)
            lines = [
                r if isinstance(r, str) else json.dumps({k: _resolve(v, tmp, r["name"], users) for k, v in r.items()})
                for r in log
            ]
            (folder / outdir.streamlog.LOG).write_text("".join(line + "\n" for line in lines))
            data["running"] = {"patterns": ["*"], "temp": folder.name}
        (out / MANIFEST).write_text(json.dumps(data))
        theirs = {k: v for k, v in files_of(tmp).items() if not k.startswith("out/") or k[4:] in users}
        for action in actions:
            try:
                _act(action, out)
            except ProblemError as exc:
                assert "\n" not in str(exc)
        now = files_of(tmp)
        assert {k: now.get(k) for k in theirs} == theirs  # every user file, inside or outside, as it was


# ---------------------------------------------------------------------------
# restarts and flows
# ---------------------------------------------------------------------------
def test_a_restart_may_change_max_cells_but_not_the_mesh(tmp_path):
    from dynamics.fingerprint import check_restart, run_fingerprint
    from onset.mesh import build_mesh

    path = _problem(tmp_path, extra="\n[dynamics]\nt_end = 1.0\n")
    a = load_problem(path)
    path.write_text(path.read_text().replace("mesh_size = 0.05 ", "max_cells = 5000\nmesh_size = 0.05 #"))
    b = load_problem(path)
    check_restart(run_fingerprint(a, build_mesh(a.domain)), run_fingerprint(b, build_mesh(b.domain)), "out")
    path.write_text(path.read_text().replace("mesh_size = 0.05 ", "mesh_size = 0.1 #"))
    c = load_problem(path)
    with pytest.raises(ProblemError, match="changed since"):
        check_restart(run_fingerprint(a, build_mesh(a.domain)), run_fingerprint(c, build_mesh(c.domain)), "out")


@pytest.mark.parametrize(
    "meta_output, state_t, log_times, message",
    [
        (2, 0.2, [0.0, 0.1, 0.2], None),
        (1, 0.2, [0.0, 0.1, 0.2], "is not output 2"),
        (2, 0.1, [0.0, 0.1, 0.2], "is not output 2"),
        (2, 0.1, [0.0, 0.2, 0.1], "not in time order"),
    ],
    ids=["in order", "renamed", "swapped", "log backwards"],
)
def test_a_restart_state_out_of_time_order_is_refused(tmp_path, meta_output, state_t, log_times, message):
    from types import SimpleNamespace

    from dynamics.output import check_time_order

    lines = [{"output": k, "t": t} for k, t in enumerate(log_times)]

    def call():
        state = SimpleNamespace(t=state_t)
        check_time_order(tmp_path / "state_0002.npz", 2, state, {"output": meta_output}, lines)

    if message is None:
        call()
    else:
        with pytest.raises(ProblemError, match=message):
            call()


def test_an_empty_layer_gets_a_valid_colour_scale():
    from onset.reports.flow_figures import thickness_norm

    norm = thickness_norm(1e-3, 0.0)  # a dome of height 0: nothing wet
    assert 0 < norm.vmin < norm.vmax and np.isfinite(norm.inverse(0.5))


def test_a_full_disk_during_a_stream_keeps_what_was_written(tmp_path):
    out = tmp_path / "flow"
    folder = OutputFolder(out, "simulate", streaming=["*"])
    outdir.write_atomically(out / "summary.json", lambda p: p.write_text('{"status": "incomplete"}'))

    def full(path):
        path.write_text("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        outdir.write_atomically(out / "summary.json", full)
    folder.close()
    assert (out / "summary.json").read_text() == '{"status": "incomplete"}'
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "summary.json"]
    check_output_folder(out)  # still onset's own
