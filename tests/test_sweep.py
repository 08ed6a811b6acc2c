"""Sweeps (onset.sweeps, onset sweep): sweep files, parametrised solves, Dask runs that lose no point,
reruns that compute only the missing points, and the probability of flow against an exact answer.

Everything runs on the loopback interface: one LocalCluster of 2 workers for the module (closed at
its end; a test checks that closing leaves no process behind), small meshes, few points. A
watchdog ends the run with a traceback if a test hangs.
"""

from __future__ import annotations

import faulthandler
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import make_problem, tree

import onset
from onset.model import ProblemError, Thickness
from onset.model.vary import numeric_keys, numeric_value
from onset.outdir import MANIFEST, check_output_folder, foreign_entries, read_manifest, write_output
from onset.sweeps import Sample, Sweep, load_sweep, parse_sweep
from onset.sweeps.distributions import Distribution
from onset.sweeps.runner import run_sweep
from onset.sweeps.stats import clopper_pearson, flow_probability, sensitivities

ROOT = Path(__file__).resolve().parents[1]
TEST_TIMEOUT = 240  # seconds per test before the watchdog dumps the stacks and exits
RUN_TIMEOUT = 180  # seconds for a whole run on the cluster


@pytest.fixture(autouse=True)
def watchdog():
    faulthandler.dump_traceback_later(TEST_TIMEOUT, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture(scope="module")
def client():
    from onset.sweeps.cluster import local_cluster

    with local_cluster(2) as c:
        yield c


def grid_sweep(mesh_size=1.0, method="p1", angles=(15.0, 20.0, 25.0), kappas=(1000.0, 2000.0), **kw):
    problem = make_problem("rectangle", mesh_size=mesh_size)
    grid = (("slope.angle", tuple(angles)), ("material.yield_stress", tuple(kappas)))
    return Sweep(problem=problem, method=method, grid=grid, **kw)


def sheet_sample(method, n, seed=3, low=1000.0, high=4000.0, mesh_size=0.25, **options):
    """A uniform Bingham sheet (theta = 20 deg, mu_f = 0.5, h = 1 m) with kappa0 ~ U(low, high)."""
    problem = make_problem("interval", mesh_size=mesh_size, basal=0.5)
    dist = Distribution("uniform", (("low", low), ("high", high)))
    sample = Sample(n, seed, "random", (("material.yield_stress", dist),))
    return Sweep(problem=problem, method=method, sample=sample, options=options)


# ------------------------------------------------------------------ keys and sweep files
def test_a_point_changes_its_keys_through_vary_and_the_keys_are_checked():
    p = make_problem("interval")
    sw = Sweep(problem=p, method="sheet", grid=(("slope.angle", (25.0,)), ("material.yield_stress", (10,))))
    q = sw.point_problem(sw.points[0])
    assert q == onset.vary(p, {"slope.angle": 25.0, "material.yield_stress": 10.0})
    assert q.slope.angle_degrees == 25.0 and q.material.yield_stress == 10.0 and p.slope.angle_degrees == 20.0
    assert q.base == p.base and q.domain is p.domain
    assert numeric_value(p, "slope.angle") == numeric_value(p, "slope.angle_degrees") == 20.0
    assert {"slope.angle", "material.yield_stress", "base.friction", "thickness.value"} <= set(numeric_keys(p))
    with pytest.raises(ProblemError, match=r"^grid: point \(.*\): material.yield_stress: must be >= 0"):
        sw.point_problem([25.0, -1.0])
    with pytest.raises(ProblemError, match=r"slope.angle: must be in \[0.0, 90.0\)"):
        sw.point_problem([90.0, 10.0])
    with pytest.raises(ProblemError, match=r"^material.yield_strength: not a key of the problem \(numeric keys: "):
        numeric_value(p, "material.yield_strength")
    with pytest.raises(ProblemError, match=r"^material.law: not a numeric key"):
        numeric_value(p, "material.law")
    with pytest.raises(ProblemError, match=r"^domain.radius: not set"):
        numeric_value(p, "domain.radius")


BASE = {"problem": "uniform_sheet.toml", "method": "sheet"}
GRID = {"grid": {"material.yield_stress": [1000.0, 2000.0]}}
UNIFORM = {"distribution": "uniform", "low": 1.0, "high": 2.0}


@pytest.mark.parametrize(
    "data, message",
    [
        ({**BASE, **GRID, "methd": "p1"}, r"^methd: unknown key"),
        ({**BASE}, r"^grid: missing"),
        ({**BASE, **GRID, "sample": {"n": 3}}, r"^sample: give either"),
        ({**BASE, **GRID, "method": "p2"}, r"^method: unknown method 'p2'"),
        ({**BASE, **GRID, "method": "p1", "options": {"refine": "adaptive"}}, r"^options: .*unknown option"),
        ({**BASE, **GRID, "format": "xlsx"}, r"^format: unknown table format"),
        ({**BASE, "grid": {"material.yield_strength": [1.0]}}, r"^grid.material.yield_strength: not a key"),
        ({**BASE, "grid": {"material.yield_stress": [1.0, "x"]}}, r"^grid.material.yield_stress\[1\]: must be"),
        ({**BASE, "grid": {"slope.angle": {"start": 1, "stop": 2, "num": 0}}}, r"^grid.slope.angle.num: must be"),
        ({**BASE, "grid": {"slope": {"angle": [10.0, 95.0]}}}, r"^grid: point 1 \(slope.angle = 95\): slope.angle"),
        ({**BASE, "sample": {"n": 4, "base.friction": {**UNIFORM, "low": 3.0}}}, r"^sample.base.friction.high"),
        ({**BASE, "sample": {"n": 4, "base.friction": {**UNIFORM, "mode": 1.0}}}, r"^sample.base.friction.mode"),
        ({**BASE, "sample": {"n": 4, "base.friction": {"distribution": "cauchy"}}}, r"^sample.base.friction.dist"),
        ({**BASE, "sample": {"n": 0, "base.friction": UNIFORM}}, r"^sample.n: must be an integer >= 1"),
        ({**BASE, "sample": {"n": 4, "design": "grid", "base.friction": UNIFORM}}, r"^sample.design: unknown"),
        (
            {
                **BASE,
                "sample": {"n": 99, "material.yield_stress": {"distribution": "normal", "mean": 10.0, "std": 50.0}},
            },
            r"^sample: point \d+ \(material.yield_stress = -[\d.]+\): material.yield_stress: must be >= 0",
        ),
        ({**BASE, **GRID, "chart": ["slope.angle", "material.yield_stress"]}, r"^chart: must name two"),
        ({**GRID, "method": "sheet", "problem": "nowhere.toml"}, r"^problem: no problem file"),
    ],
)
def test_sweep_file_errors_name_the_key(data, message):
    with pytest.raises(ProblemError, match=message):
        parse_sweep(data, folder=ROOT / "examples")


def test_bad_sweep_file_is_one_line_and_exit_code_2(tmp_path, capsys):
    from onset.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text(f'problem = "{ROOT / "examples" / "uniform_sheet.toml"}"\n[grid]\n"base.fricton" = [0.1]\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "grid.base.fricton: not a key of the problem" in err
    assert not (tmp_path / "o").exists()


def test_example_sweep_files_are_valid():
    chart = load_sweep(ROOT / "examples" / "sweeps" / "stability_chart.toml")
    assert chart.method == "bracket" and len(chart.points) == 36
    fp = load_sweep(ROOT / "examples" / "sweeps" / "failure_probability.toml")
    assert fp.sample.design == "sobol" and len(fp.points) == 256


def test_point_ids_are_stable_across_processes_and_orders():
    sw = grid_sweep()
    ids = [p.point_id for p in sw.points]
    assert len(set(ids)) == len(ids)
    code = (
        "import sys; sys.path.insert(0, 'tests'); from test_sweep import grid_sweep; "
        "print(' '.join(p.point_id for p in grid_sweep(angles=(25.0, 20.0, 15.0)).points))"
    )
    other = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    reordered = other.stdout.split()
    assert sorted(reordered) == sorted(ids) and reordered != ids


def test_import_onset_does_not_import_dask_or_pandas():
    heavy = "('dask', 'distributed', 'pandas')"
    code = f"import sys, onset; print(onset.sweep.__module__, [m for m in {heavy} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.split(" ", 1) == ["onset.sweeps.api", "[]\n"], out.stdout + out.stderr


# ------------------------------------------------------------------ parametrised solves
@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
def test_one_compiled_program_serves_every_member_of_the_basis(method):
    """The basis program, compiled at one layer, gives every other layer of the family (material,
    slope, base, a scaled thickness) the factor of a program built for it; a layer outside the
    family (another thickness shape) does not fit."""
    from onset.bounds.kinematic import OPERATORS, solve_kinematic
    from onset.fem import discretise
    from onset.sweeps.programs import ProgramCache, solve_with_cache

    dome = Thickness("dome", center=(5.0, 2.5), radius=3.0, height=1.0)
    base = make_problem("rectangle", mesh_size=0.7, thickness=dome, mu=0.2, yield_stress=800.0)
    mesh = discretise(base).mesh
    cache = ProgramCache(parametric=True)
    changes = [
        {},
        {"material.yield_stress": 1500.0, "material.friction_coefficient": 0.35},
        {"slope.angle": 32.0, "material.density": 1800.0, "slope.gravity": 9.0},
        {"base.friction": 0.2, "thickness.height": 1.7},
    ]
    for i, change in enumerate(changes):
        p = onset.vary(base, change)
        disc = discretise(p, mesh)
        res, compiled = solve_with_cache(cache, "mesh", disc, method, p.walls)
        ref = solve_kinematic(OPERATORS[method](mesh, disc.layer, p.walls))
        assert compiled == (i == 0)
        assert res.status.converged and res.factor == pytest.approx(ref.factor, rel=2e-6)
    other = discretise(base.with_(thickness__radius=2.0), mesh)
    solve_with_cache(cache, "mesh", other, method, base.walls)
    assert cache.builds == 2  # another thickness shape: not a member, compiled anew
    for friction, builds in ((0.0, 3), (0.4, 3), (0.0, 3)):  # no friction rows: another structure, kept
        p = base.with_(base__friction=friction)
        disc = discretise(p, mesh)
        res, _ = solve_with_cache(cache, "mesh", disc, method, p.walls)
        ref = solve_kinematic(OPERATORS[method](mesh, disc.layer, p.walls))
        assert cache.builds == builds and res.factor == pytest.approx(ref.factor, rel=2e-6)


def test_parametrised_sweep_gives_the_numbers_of_a_rebuild():
    sw = grid_sweep()
    fast = run_sweep(sw, workers=0)
    slow = run_sweep(sw, workers=0, parametric=False)
    np.testing.assert_allclose(fast["factor"], slow["factor"], rtol=2e-6)
    assert fast["compiled"].sum() == 1 and slow["compiled"].sum() == len(sw.points)
    assert (fast["verdict"] == slow["verdict"]).all() and fast["converged"].all()


# ------------------------------------------------------------------ Dask
def test_cluster_gives_the_serial_numbers(client):
    sw = grid_sweep(method="p1-discontinuous")
    serial = run_sweep(sw, workers=0)
    dask = run_sweep(sw, client=client, timeout=RUN_TIMEOUT)
    assert list(dask["point_id"]) == list(serial["point_id"])
    for col in ("factor", "upper"):
        np.testing.assert_allclose(dask[col], serial[col], rtol=1e-12)
    assert (dask["verdict"] == serial["verdict"]).all()
    assert set(dask["worker"]) <= set(client.scheduler_info()["workers"])
    assert all(w.startswith("tcp://127.0.0.1:") for w in dask["worker"])


def test_sweep_against_an_existing_scheduler_by_address(client, tmp_path):
    """--scheduler ADDRESS: the sweep connects to a running cluster, and leaves it running."""
    sw = grid_sweep(angles=(20.0,))
    df = run_sweep(sw, tmp_path / "out", scheduler=client.scheduler.address, timeout=RUN_TIMEOUT)
    assert len(df) == 2 and df["error"].eq("").all()
    assert len(client.scheduler_info()["workers"]) == 2 and client.status == "running"


def test_killing_a_worker_mid_sweep_loses_no_point(client, tmp_path):
    sw = grid_sweep(mesh_size=0.35, angles=(15.0, 20.0, 25.0, 30.0), kappas=(1000.0, 2000.0))
    pids = client.run(os.getpid)
    killed = []

    def kill_one(row):
        if not killed:
            pid = next(iter(pids.values()))
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    df = run_sweep(sw, tmp_path / "out", client=client, on_row=kill_one, timeout=RUN_TIMEOUT)
    client.wait_for_workers(2, timeout=60)
    assert killed and killed[0] not in client.run(os.getpid).values()  # the worker died and was replaced
    assert len(df) == len(sw.points) and df["point_id"].is_unique and df["error"].eq("").all()
    serial = run_sweep(sw, workers=0)
    np.testing.assert_allclose(df["factor"], serial["factor"], rtol=1e-12)
    import pandas as pd

    assert len(pd.read_parquet(tmp_path / "out" / "results.parquet")) == len(sw.points)


def test_interrupted_cluster_sweep_reruns_only_the_missing_points(client, tmp_path):
    sw = grid_sweep()
    seen = []

    def interrupt(row):
        seen.append(row["point_id"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, tmp_path / "out", client=client, on_row=interrupt, timeout=RUN_TIMEOUT)
    again = []
    df = run_sweep(sw, tmp_path / "out", client=client, on_row=lambda r: again.append(r["point_id"]))
    assert sorted(again + seen) == sorted(p.point_id for p in sw.points)
    assert len(df) == len(sw.points) and df.attrs["stored"] == 2


def test_closing_the_local_cluster_leaves_no_process_or_port():
    import socket

    import psutil

    from onset.sweeps.cluster import local_cluster

    before = {p.pid for p in psutil.Process().children(recursive=True)}
    with local_cluster(1) as c:
        host, port = c.scheduler.address.removeprefix("tcp://").rsplit(":", 1)
        assert host == "127.0.0.1"
        # Python's multiprocessing resource tracker is this process's helper (it ends with it), not the cluster's
        started = [
            p
            for p in psutil.Process().children(recursive=True)
            if p.pid not in before and "resource_tracker" not in " ".join(p.cmdline())
        ]
        assert started  # the worker process
        listening = [
            c.laddr for p in [psutil.Process(), *started] for c in p.net_connections("inet") if c.status == "LISTEN"
        ]
        assert len(listening) >= 3 and all(a.ip == "127.0.0.1" for a in listening)
    gone, alive = psutil.wait_procs(started, timeout=30)
    assert not alive
    with socket.socket() as s:
        assert s.connect_ex((host, int(port))) != 0


# ------------------------------------------------------------------ tables and folders
@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_rerun_after_an_interruption_computes_only_the_missing_points(tmp_path, fmt):
    import pandas as pd

    sw = grid_sweep(table_format=fmt)
    out = tmp_path / "out"
    first = []

    def interrupt(row):
        first.append(row)
        if len(first) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, out, workers=0, on_row=interrupt)
    table = out / ("results.parquet" if fmt == "parquet" else "results.csv")
    stored = pd.read_parquet(table) if fmt == "parquet" else pd.read_csv(table)
    assert len(stored) == 3
    second = []
    df = run_sweep(sw, out, workers=0, on_row=second.append)
    assert len(second) == len(sw.points) - 3
    assert {r["point_id"] for r in second}.isdisjoint(r["point_id"] for r in first)
    assert len(df) == len(sw.points) and df["point_id"].is_unique and df.attrs["stored"] == 3
    kept = df.set_index("point_id").loc[[r["point_id"] for r in first], "seconds"]
    assert list(kept) == pytest.approx([r["seconds"] for r in first])  # the stored rows, not recomputed
    third = []
    run_sweep(sw, out, workers=0, on_row=third.append)
    assert third == []
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "sweep.json", table.name])
    assert set(read_manifest(out)["files"]) == {"sweep.json", table.name}  # the table is onset's own


KILLED_SWEEP = """
import os, signal, sys
sys.path.insert(0, "tests")
import onset.sweeps.table as table
from onset.sweeps.runner import run_sweep
from test_sweep import grid_sweep

import onset.outdir.stream as stream
table.FLUSH_SECONDS = 0.0  # every row is stored as it arrives
fmt, out = sys.argv[1], sys.argv[2]
rows = []
appends = []
real_append = stream._append

def torn_append(path, data):  # the fourth row's append is killed half way through its line
    appends.append(path)
    if len(appends) == 4:
        real_append(path, data[: len(data) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
    real_append(path, data)

stream._append = torn_append

def kill(row):
    rows.append(row)
    if len(rows) == 3 and fmt != "csv":
        os.kill(os.getpid(), signal.SIGKILL)

run_sweep(grid_sweep(table_format=fmt), out, workers=0, on_row=kill)
"""


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_a_killed_sweep_is_resumed_not_refused(tmp_path, fmt):
    """SIGKILL after the third row: the table files the killed run left (Parquet parts not merged,
    a CSV line torn) are onset's own for the next run, which adopts them and computes the rest."""
    out = tmp_path / "out"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    run = [sys.executable, "-c", KILLED_SWEEP, fmt, str(out)]
    killed = subprocess.run(run, cwd=ROOT, env=env, capture_output=True, text=True, timeout=180)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert "running" in read_manifest(out)  # killed while the table was streaming
    check_output_folder(out)  # not foreign
    sw = grid_sweep(table_format=fmt)
    second = []
    df = run_sweep(sw, out, workers=0, on_row=second.append)
    assert len(second) == len(sw.points) - 3 and df.attrs["stored"] == 3
    assert len(df) == len(sw.points) and df["point_id"].is_unique and df["error"].eq("").all()
    np.testing.assert_allclose(df["factor"], run_sweep(sw, workers=0)["factor"], rtol=1e-12)
    table = "results.parquet" if fmt == "parquet" else "results.csv"
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "sweep.json", table])
    manifest = read_manifest(out)
    assert set(manifest["files"]) == {"sweep.json", table} and "running" not in manifest
    assert foreign_entries(out, manifest) == []


def test_a_row_is_stored_within_a_second_without_waiting_for_the_next(tmp_path):
    import time

    import pandas as pd

    from onset.sweeps.table import FLUSH_SECONDS, ResultTable, table_columns

    table = ResultTable(tmp_path, "parquet", table_columns(("k",)))
    table.append({"point_id": "a", "index": 0, "k": 1.0})
    table.append({"point_id": "b", "index": 1, "k": 2.0})  # arrives right after: buffered
    time.sleep(FLUSH_SECONDS + 1.0)
    parts = sorted(tmp_path.glob("results.part-*.parquet"))
    assert sum(len(pd.read_parquet(p)) for p in parts) == 2  # stored by the timer
    table.finish()
    assert list(pd.read_parquet(tmp_path / "results.parquet")["point_id"]) == ["a", "b"]
    assert not list(tmp_path.glob("results.part-*"))


def csv_sweep_file(tmp_path: Path) -> Path:
    path = tmp_path / "one_key.toml"
    path.write_text(
        f'problem = "{ROOT / "examples" / "uniform_sheet.toml"}"\nmethod = "sheet"\nformat = "csv"\n'
        '[grid]\n"material.yield_stress" = [1500.0, 3000.0]\n'
    )
    return path


FOREIGN_NAMES = ["notes.txt", "results.csv", "sweep_report.md", "sweep.json", "results.part-1.parquet"]


@pytest.mark.parametrize("name", FOREIGN_NAMES)
def test_a_foreign_file_is_refused_and_left_byte_for_byte(tmp_path, capsys, name):
    """A file onset did not write, even one named like a sweep's output (the user's results.csv
    before the first run), is refused: exit code 2, one line naming it, the folder unchanged."""
    from onset.cli import main

    sweep_file = csv_sweep_file(tmp_path)
    out = tmp_path / "mine"
    out.mkdir()
    (out / name).write_bytes(b"point_id,index\nmy own data, 1\n")
    before = tree(tmp_path)
    assert main(["sweep", str(sweep_file), "--out", str(out), "--workers", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--out {out}: the folder holds files onset did not write ({name})" in err
    assert tree(tmp_path) == before


def test_a_sweep_folder_is_recognised_by_its_manifest_not_by_its_names(tmp_path):
    sw = grid_sweep(angles=(20.0,), kappas=(1000.0,), table_format="csv")
    out = tmp_path / "out"
    run_sweep(sw, out, workers=0)
    # a copy of every file but the manifest: names and a matching sweep.json prove nothing
    copy = tmp_path / "copy"
    copy.mkdir()
    for p in out.iterdir():
        if p.name != MANIFEST:
            (copy / p.name).write_bytes(p.read_bytes())
    before = tree(tmp_path)
    with pytest.raises(ProblemError, match=r"^--out .*copy: the folder holds files onset did not write \(results"):
        run_sweep(sw, copy, workers=0)
    assert tree(tmp_path) == before
    # a table edited since onset wrote it is the user's
    with open(out / "results.csv", "a") as f:
        f.write("my,own,row\n")
    before = tree(tmp_path)
    with pytest.raises(ProblemError, match=r"did not write \(results.csv\)"):
        run_sweep(sw, out, workers=0)
    assert tree(tmp_path) == before


def test_a_folder_holds_one_sweep_and_replaces_other_output(tmp_path):
    sw = grid_sweep(angles=(20.0,), kappas=(1000.0,))
    (tmp_path / "with_dir" / "sub").mkdir(parents=True)
    with pytest.raises(ProblemError, match=r"did not write \(sub\)"):
        run_sweep(sw, tmp_path / "with_dir", workers=0)
    out = tmp_path / "out"
    write_output(out, "report", lambda d: (d / "report.md").write_text("an earlier report of onset's"))
    run_sweep(sw, out, workers=0)  # onset's own earlier output of another command: replaced
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "sweep.json", "results.parquet"])
    before = tree(out)
    with pytest.raises(ProblemError, match="holds the results of another sweep"):
        run_sweep(grid_sweep(angles=(20.0,), kappas=(1000.0,), method="p1-discontinuous"), out, workers=0)
    assert tree(out) == before
    with pytest.raises(ProblemError, match="method 'sheet': needs domain.shape = 'interval'"):
        run_sweep(grid_sweep(angles=(20.0,), kappas=(1000.0,), method="sheet"), tmp_path / "new", workers=0)
    assert not (tmp_path / "new").exists()  # failed before its first row: nothing left
    (tmp_path / "file").write_text("")
    with pytest.raises(ProblemError, match="is an existing file"):
        run_sweep(sw, tmp_path / "file", workers=0)


def test_cli_writes_table_report_and_chart(tmp_path, capsys):
    from onset.cli import main

    sweep_file = tmp_path / "one_key.toml"
    sweep_file.write_text(
        f'problem = "{ROOT / "examples" / "uniform_sheet.toml"}"\nmethod = "bracket"\nformat = "csv"\n'
        '[grid]\n"material.yield_stress" = { start = 1500.0, stop = 3000.0, num = 4 }\n'
    )
    out = tmp_path / "out"
    assert main(["sweep", str(sweep_file), "--out", str(out), "--workers", "0", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "verdicts      :" in printed and "report        :" in printed
    names = sorted(p.name for p in out.iterdir())
    report = ["sweep_chart.png", "sweep_report.json", "sweep_report.md"]
    assert names == sorted([MANIFEST, "results.csv", "sweep.json", *report])
    assert set(read_manifest(out)["files"]) == set(names) - {MANIFEST}
    rep = json.loads((out / "sweep_report.json").read_text())
    s = rep["summary"]
    assert s["points"] == 4 and s["complete"] and sum(s["verdicts"].values()) == 4
    assert rep["run"]["computed"] == 4 and set(rep["columns"]) >= {"factor", "lower", "upper", "verdict"}
    assert "![chart](sweep_chart.png)" in (out / "sweep_report.md").read_text()


# ------------------------------------------------------------------ statistics
def test_clopper_pearson_is_the_exact_binomial_interval():
    from scipy.stats import binomtest

    for k, n in [(0, 10), (3, 10), (10, 10), (47, 200)]:
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
        assert clopper_pearson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def exact_sheet_factor(kappa0, law):
    """min(mu_f / tan(theta), 4 kappa0 / (rho g h cos(theta))) for h = 1 m (docs/model.md, section 4)."""
    return np.minimum(law.sliding_factor(), 4.0 * kappa0 / law.normal_weight)


def test_probability_of_flow_brackets_the_exact_probability():
    """kappa0 ~ U(1000, 4000) Pa: the sheet flows iff kappa0 < rho g h cos(theta) / 4 (mu_f / tan(theta)
    = 1.37 > 1), so P(lambda < 1) = (kappa* - 1000) / 3000 = 0.435 exactly. The certified bracket's
    verdicts are never wrong, and the interval of P(lambda < 1) holds the exact value. (The bracket of
    the sheet's own mesh, refine = "none": the refined one, the default, only decides more points.)"""
    from onset.model import ShallowLaw

    sw = sheet_sample("bracket", n=60, refine="none")
    law = ShallowLaw.from_problem(sw.problem)
    assert law.sliding_factor() > 1.0
    kstar = law.normal_weight / 4.0
    exact = (kstar - 1000.0) / 3000.0
    df = run_sweep(sw, workers=0)
    lam = exact_sheet_factor(df["material.yield_stress"].to_numpy(), law)
    assert (lam[df["verdict"] == "flows"] < 1.0).all() and (lam[df["verdict"] == "at rest"] >= 1.0).all()
    assert (df["lower"] <= lam * (1 + 1e-9)).all() and (df["upper"] >= lam * (1 - 1e-9)).all()
    fp = flow_probability(df["verdict"])
    assert fp.low <= exact <= fp.high
    assert fp.not_decided < 0.2 * fp.n  # a bracket decides most points (those far from kappa*)
    exact_method = flow_probability(run_sweep(sheet_sample("sheet", n=400), workers=0)["verdict"])
    assert exact_method.not_decided == 0 and exact_method.low <= exact <= exact_method.high
    assert exact_method.high - exact_method.low < 0.11


def test_rank_correlation_finds_the_input_that_matters():
    """lambda = 4 kappa0 / (rho g h cos(theta)) below the sliding factor does not depend on the
    viscosity at all, and grows with kappa0."""
    problem = make_problem("interval", basal=0.8)
    dists = (
        ("material.yield_stress", Distribution("uniform", (("low", 500.0), ("high", 2500.0)))),
        ("material.viscosity", Distribution("loguniform", (("low", 1.0), ("high", 100.0)))),
    )
    sw = Sweep(problem=problem, method="sheet", sample=Sample(64, 5, "latin-hypercube", dists))
    df = run_sweep(sw, workers=0)
    s = sensitivities(df, sw.keys)
    assert s[0].key == "material.yield_stress" and s[0].rank_correlation == pytest.approx(1.0)
    assert abs(s[1].rank_correlation) < 0.3
    assert not math.isnan(s[1].rank_correlation)


def test_onset_sweep_api_runs_a_sweep_file(tmp_path):
    df = onset.sweep(ROOT / "examples" / "sweeps" / "failure_probability.toml", tmp_path / "fp", workers=0)
    assert len(df) == 256 and set(df["verdict"]) <= {"flows", "at rest"}
    assert list(df.columns[:5]) == ["point_id", "index", "material.yield_stress", "base.friction", "material.viscosity"]
