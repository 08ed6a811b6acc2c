"""`onset simulate`: outputs of a short run, restarts that reproduce the uninterrupted run bit for
bit (after a kill, a failure, a step limit, a longer t_end), restarts refused, resource guards,
bad input."""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dynamics.output import read_log, read_pvd, read_state, state_files
from onset.cli import main

PROBLEM = """
[slope]
angle = 20.0
[material]
law = "bingham"
density = 1000.0
yield_stress = 300.0
viscosity = 5.0
[base]
friction = 0.45
[domain]
shape = "interval"
length = 8.0
mesh_size = 0.2
[thickness]
kind = "dome"
center = [2.0, 0.0]
radius = 1.2
height = 1.0
[[walls]]
position = 4.0
[dynamics]
t_end = 0.6
output_interval = 0.05
dry_threshold = 1e-3
[dynamics.alg2]
tolerance = 1e-6
"""

TIMING = ("wall_seconds",)


def _simulate(tmp_path, text, out, *extra):
    f = tmp_path / "p.toml"
    f.write_text(text)
    return main(["simulate", str(f), "--out", str(out), "--no-progress", *extra])


def _same_run(a: Path, b: Path) -> None:
    """Two output folders hold the same run, bit for bit (timings aside)."""
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    for s in (sa, sb):
        for k in TIMING:
            s.pop(k)
    assert sa == sb
    for name in ("front.csv", "wall_forces.csv", "flow.pvd"):
        assert (a / name).read_text() == (b / name).read_text(), name
    fa, fb = state_files(a), state_files(b)
    assert [p.name for p in fa] == [p.name for p in fb]
    for pa, pb in zip(fa, fb):
        (xa, _, ea), (xb, _, eb) = read_state(pa), read_state(pb)
        for field in ("h", "u"):
            np.testing.assert_array_equal(getattr(xa, field), getattr(xb, field))
        assert set(xa.warm) == set(xb.warm)  # the velocity solver's state, as it saved it
        for k in xa.warm:
            np.testing.assert_array_equal(xa.warm[k], xb.warm[k])
        assert ea.keys() == eb.keys() and all(np.array_equal(ea[k], eb[k], equal_nan=True) for k in ea)
    assert [ln["records"] for ln in read_log(a)] == [ln["records"] for ln in read_log(b)]
    assert [ln["steps"] for ln in read_log(a)] == [ln["steps"] for ln in read_log(b)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run (13 outputs)."""
    d = tmp_path_factory.mktemp("ref")
    assert _simulate(d, PROBLEM, d / "out") == 0
    return d / "out"


def test_simulate_writes_outputs_history_once_and_restarts(reference, tmp_path, capsys):
    out = reference
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "complete" and s["stop_reason"] == "t_end reached" and s["final_safety_factor"] is not None
    for name in ("flow.pvd", "snapshot_0012.vtu", "state_0012.npz", "envelopes.vtu", "front.csv", "wall_forces.csv"):
        assert (out / name).stat().st_size > 0
    for name in ("thickness.png", "front_energy.png", "envelopes.png", "wall_force.png"):
        assert (out / name).stat().st_size > 0
    # the history is kept once: one log line per output, the states hold none
    log = read_log(out)
    assert [ln["output"] for ln in log] == list(range(13))
    assert sum(len(ln["records"]) for ln in log) == len(s["history"])
    assert sum(len(ln["steps"]) for ln in log) == s["steps"] == len((out / "front.csv").read_text().splitlines()) - 1
    header = json.loads(np.load(out / "state_0012.npz")["_header"].item())
    assert "history" not in header["state"] and header["meta"]["history_records"] == len(s["history"])
    sizes = [p.stat().st_size for p in state_files(out)]  # one state each: the size does not grow
    assert max(sizes) - min(sizes) < 0.1 * len(json.dumps(s["history"]))  # measured 280 B against 3.3 kB
    # the last snapshot carries the envelopes; the wall force series has its peak in the summary
    import meshio

    m = meshio.read(out / "snapshot_0012.vtu")
    env = meshio.read(out / "envelopes.vtu")
    np.testing.assert_array_equal(m.cell_data["max_thickness"][0], env.cell_data["max_thickness"][0])
    assert np.all(m.cell_data["max_thickness"][0] >= m.cell_data["h"][0])
    wall = s["walls"]["per_wall"][0]
    assert wall["normal"] == [1.0] and wall["peak_normal_N"] > 0 and s["walls"]["series"]["t"][-1] == s["t_final"]
    # restarting a finished run from its last snapshot changes nothing
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    assert _simulate(tmp_path, PROBLEM, copy, "--restart") == 0
    _same_run(out, copy)
    assert "stop reason   : t_end reached" in capsys.readouterr().out


@pytest.mark.parametrize(
    "old, new, key",
    [
        ("output_interval = 0.05", "output_interval = 0.1", "dynamics.output_interval"),
        ("density = 1000.0", "density = 1200.0", "material.density"),
        ("yield_stress = 300.0", "yield_stress = 310.0", "material.yield_stress"),
        ("tolerance = 1e-6", "tolerance = 1e-5", "dynamics.velocity.tolerance"),
        ("mesh_size = 0.2", "mesh_size = 0.25", "domain.mesh_size"),
    ],
)
def test_restart_after_editing_the_problem_is_refused_naming_the_key(reference, tmp_path, capsys, old, new, key):
    copy = tmp_path / "copy"
    shutil.copytree(reference, copy)
    before = {p.name: p.read_bytes() for p in copy.iterdir()}
    assert _simulate(tmp_path, PROBLEM.replace(old, new), copy, "--restart") == 2
    err = capsys.readouterr().err
    assert err.startswith(f"onset: error: {key}: changed") or "does not fit the mesh" in err
    assert err.count("\n") == 1
    assert {p.name: p.read_bytes() for p in copy.iterdir()} == before


def test_restart_with_a_longer_t_end_continues_the_run(reference, tmp_path):
    out = tmp_path / "out"
    assert _simulate(tmp_path, PROBLEM.replace("t_end = 0.6", "t_end = 0.3"), out) == 0
    assert json.loads((out / "summary.json").read_text())["t_final"] == pytest.approx(0.3)
    assert _simulate(tmp_path, PROBLEM, out, "--restart") == 0
    _same_run(reference, out)


def test_failed_run_is_labelled_and_restart_with_more_iterations_finishes_it(reference, tmp_path, capsys):
    out = tmp_path / "out"
    few = PROBLEM.replace("tolerance = 1e-6", "tolerance = 1e-6\nmax_iterations = 20")  # step 1 needs 43
    assert _simulate(tmp_path, few, out) == 3
    assert "ALG2 did not converge" in capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and "ALG2 did not converge" in s["reason"] and s["stop_reason"] == "failed"
    assert s["restart_from"] == state_files(out)[-1].name == "state_0000.npz"
    assert _simulate(tmp_path, PROBLEM, out, "--restart") == 0  # max_iterations may change
    _same_run(reference, out)


def test_step_limit_stops_the_run_and_restart_continues_it(reference, tmp_path, capsys):
    out = tmp_path / "out"
    assert _simulate(tmp_path, PROBLEM, out, "--max-steps", "40") == 0  # estimate 37, the run needs 48
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "stopped" and s["stop_reason"] == "step limit" and s["steps"] == 40
    assert "stop reason   : step limit" in capsys.readouterr().out
    assert _simulate(tmp_path, PROBLEM, out, "--restart") == 0
    _same_run(reference, out)


def test_simulate_killed_at_a_random_moment_keeps_its_outputs_and_restarts_bit_for_bit(reference, tmp_path):
    """SIGKILL at a random moment after the first outputs: every state left is intact (equal to the
    uninterrupted run's), summary.json says "incomplete", and --restart gives the same run."""
    f = tmp_path / "p.toml"
    f.write_text(PROBLEM)
    out = tmp_path / "out"
    code = "import sys; from onset.cli import main; sys.exit(main(sys.argv[1:]))"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-c", code, "simulate", str(f), "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not (out / "state_0001.npz").exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    delay = random.Random().uniform(0.0, 1.5)
    time.sleep(delay)
    killed = proc.poll() is None
    proc.send_signal(signal.SIGKILL) if killed else None
    proc.wait(timeout=60)
    files = state_files(out)
    assert files, f"no state written (kill after {delay:.2f} s)"
    for p in files:  # every state left is the uninterrupted run's
        got, ref = read_state(p)[0], read_state(reference / p.name)[0]
        np.testing.assert_array_equal(got.h, ref.h)
    for _t, name in read_pvd(out / "flow.pvd"):
        assert (out / name).read_bytes() == (reference / name).read_bytes()
    status = json.loads((out / "summary.json").read_text())["status"]
    assert status == ("incomplete" if killed and len(files) < 13 else status)
    assert _simulate(tmp_path, PROBLEM, out, "--restart") == 0
    _same_run(reference, out)


@pytest.mark.parametrize("damage", ["truncated", "empty", "foreign", "text"])
def test_a_damaged_restart_state_is_a_one_line_error(reference, tmp_path, capsys, damage):
    copy = tmp_path / "copy"
    shutil.copytree(reference, copy)
    last = state_files(copy)[-1]
    data = last.read_bytes()
    if damage == "truncated":
        last.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        last.write_bytes(b"")
    elif damage == "foreign":
        np.savez(last.with_suffix(""), x=np.arange(3))
    else:
        last.write_text("not a state\n")
    assert _simulate(tmp_path, PROBLEM, copy, "--restart") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and last.name in err
    assert ("truncated or empty" in err) == (damage in ("truncated", "empty"))


@pytest.mark.parametrize(
    "edit, extra, message",
    [
        (("output_interval = 0.05", "output_interval = 1e-4"), (), "dynamics.output_interval: 0.0001 s writes 6001"),
        (("dry_threshold = 1e-3", "dry_threshold = 1e-3\ndt_max = 1e-7"), (), "dynamics.dt_max: 1e-07 s needs"),
        (("t_end = 0.6", "t_end = 100.0"), ("--max-snapshots", "5000", "--max-steps", "999"), "dynamics.t_end: 100 s"),
        (("t_end = 0.6", "t_end = 100.0"), ("--max-steps", "1000000"), "dynamics.output_interval: 0.05 s writes 2001"),
        ((" ", " "), ("--max-steps", "-5"), "--max-steps: must be a positive integer, got '-5'"),
        ((" ", " "), ("--max-snapshots", "many"), "--max-snapshots: must be a positive integer"),
    ],
)
def test_resource_guards_refuse_before_writing(tmp_path, capsys, edit, extra, message):
    out = tmp_path / "o"
    assert _simulate(tmp_path, PROBLEM.replace(*edit), out, *extra) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize(
    "text, message",
    [
        (PROBLEM.replace("[dynamics]\n", "[dynamics]\nspeed = 3\n"), "dynamics.speed: unknown key"),
        (PROBLEM.replace("tolerance = 1e-6", "tolerance = -1"), "dynamics.alg2.tolerance"),
        (PROBLEM.split("[dynamics]")[0], "no [dynamics] section"),
    ],
)
def test_simulate_bad_input_exit_codes(tmp_path, capsys, text, message):
    assert _simulate(tmp_path, text, tmp_path / "o") == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
