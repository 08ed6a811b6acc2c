"""`onset report` killed (SIGKILL) at random moments: the earlier output stays intact (or a
commit that had begun is completed by the next run), nothing is left beside the folder, and a
rerun completes and cleans up."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from onset.cli import main
from onset.outdir import LOCK, MANIFEST, TEMP_PREFIX, check_output_folder, foreign_entries, read_manifest, recover

EXAMPLES = Path(__file__).parents[1] / "examples"
OUTPUT = {"report.md", "report.json", "mechanism.png", MANIFEST}


def own_files(out: Path) -> dict:
    """The output files (onset's temporaries and the lock a killed run leaves out): name -> bytes."""
    return {
        p.name: p.read_bytes()
        for p in out.iterdir()
        if p.is_file() and not p.name.startswith(TEMP_PREFIX) and p.name != LOCK
    }


def report(problem: Path, out: Path) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "onset.cli", "report", str(problem), "--out", str(out), "--method", "sheet"]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def assert_complete(out: Path) -> None:
    manifest = read_manifest(out)
    assert "journal" not in manifest and set(own_files(out)) == OUTPUT
    assert foreign_entries(out, manifest) == []


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_killed_reports_keep_the_earlier_output_and_a_rerun_cleans_up(tmp_path):
    problem = tmp_path / "p.toml"
    problem.write_text((EXAMPLES / "uniform_sheet.toml").read_text())
    out = tmp_path / "out"
    t0 = time.perf_counter()
    first = report(problem, out)
    assert first.wait(120) == 0, first.stderr.read()
    duration = time.perf_counter() - t0
    assert_complete(out)
    earlier = own_files(out)
    rng = random.Random(11)
    for _ in range(2):  # kill anywhere from the imports to the last file
        proc = report(problem, out)
        time.sleep(rng.uniform(0.3, 1.05) * duration)
        proc.send_signal(signal.SIGKILL)
        proc.wait(60)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "p.toml"]  # nothing beside the output
        now = own_files(out)
        if now != earlier:  # the kill came after the commit point: the new output is (made) complete
            if "journal" in read_manifest(out):
                recover(out)
            assert_complete(out)
            earlier = own_files(out)
        check_output_folder(out)  # the folder is still onset's own
    assert main(["report", str(problem), "--out", str(out), "--method", "sheet"]) == 0  # the rerun
    assert_complete(out)
    assert not any(p.name.startswith(TEMP_PREFIX) for p in out.iterdir())
