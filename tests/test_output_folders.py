"""Output folders: onset replaces only its own earlier output (by its manifest) and never deletes
anything else; commits are journaled so that a killed write is completed or discarded later."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from conftest import tree

from onset import outdir
from onset.cli import main
from onset.model import ProblemError
from onset.outdir import MANIFEST, TEMP_PREFIX, OutputFolder, check_output_folder, recover, write_output
from onset.outdir.temp import make_temp

EXAMPLES = Path(__file__).parents[1] / "examples"
SHEET = str(EXAMPLES / "uniform_sheet.toml")


def kill(folder: OutputFolder) -> None:
    """What SIGKILL leaves of an open folder: its files, its running mark, its temporary folder
    (the lock, a process's, goes with the process)."""
    os.close(folder._log_fd)
    outdir.temp.unlock(folder._lock)
    folder._lock = None
    outdir.stream._ACTIVE.clear()


def writer(files: dict):
    def write(tmp: Path) -> None:
        for name, text in files.items():
            (tmp / name).write_text(text)

    return write


def test_report_into_a_folder_with_a_foreign_file_refuses_and_keeps_it(tmp_path, capsys):
    out = tmp_path / "mywork"
    out.mkdir()
    thesis = out / "thesis.tex"
    thesis.write_bytes(b"\\documentclass{article} % two years of work\n")
    before = tree(tmp_path)
    assert main(["report", SHEET, "--out", str(out), "--method", "sheet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and "thesis.tex" in err[0]
    assert tree(tmp_path) == before


def test_out_dot_in_a_folder_with_the_problem_file_refuses(tmp_path, capsys, monkeypatch):
    problem = tmp_path / "p.toml"
    problem.write_text(Path(SHEET).read_text())
    monkeypatch.chdir(tmp_path)
    before = tree(tmp_path)
    assert main(["report", "p.toml", "--out", ".", "--method", "sheet"]) == 2
    assert "p.toml" in capsys.readouterr().err
    assert tree(tmp_path) == before


def test_report_replaces_its_own_output_and_removes_stale_files(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", SHEET, "--out", str(out), "--method", "sheet"]) == 0
    first = json.loads((out / MANIFEST).read_text())
    assert set(first["files"]) == {"report.md", "report.json", "mechanism.png"}
    (out / "report.json").write_text((out / "report.json").read_text())  # same bytes, a new mtime: still ours
    # an earlier output with one more file of onset's (a figure of another method) is replaced whole
    write_output(out, "report", writer({"report.md": "old", "dvds_split.png": "old"}))
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "dvds_split.png", "report.md"]
    assert main(["report", SHEET, "--out", str(out), "--method", "sheet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "mechanism.png", "report.json", "report.md"]
    assert not any(p.name.startswith(TEMP_PREFIX) for p in tmp_path.rglob("*"))
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]  # nothing beside the output folder


def test_an_edited_output_file_is_the_users_and_refused(tmp_path, capsys):
    out = tmp_path / "rep"
    write_output(out, "report", writer({"report.md": "onset wrote this"}))
    (out / "report.md").write_text("my notes on the result")
    with pytest.raises(ProblemError, match="report.md"):
        check_output_folder(out)
    before = tree(tmp_path)
    assert main(["report", SHEET, "--out", str(out), "--method", "sheet"]) == 2
    assert tree(tmp_path) == before


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda d: (d / "sub").mkdir(), "sub"),
        (lambda d: (d / MANIFEST).write_text("{not json"), MANIFEST),
        (lambda d: (d / MANIFEST).write_text('{"format": "other"}'), MANIFEST),
        (lambda d: os.symlink(d.parent, d / "report.md"), "report.md"),
    ],
    ids=["sub-folder", "damaged manifest", "foreign manifest", "symlink"],
)
def test_anything_unrecognised_is_refused(tmp_path, make, message):
    out = tmp_path / "rep"
    out.mkdir()
    make(out)
    with pytest.raises(ProblemError, match=message):
        check_output_folder(out)


def test_out_that_is_a_file_or_under_a_file(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(ProblemError, match="is an existing file"):
        check_output_folder(f)
    with pytest.raises(ProblemError, match="lies under"):
        check_output_folder(f / "a" / "b")


def test_empty_folder_and_stale_temporaries_are_fine(tmp_path):
    """A temporary folder a killed run left (it holds onset's marker) is removed; one named like
    it but without the marker is the user's and refused."""
    out = tmp_path / "rep"
    out.mkdir()
    stale = make_temp(out)
    (stale / "report.md").write_text("half")
    (out / f"{TEMP_PREFIX}empty").mkdir()  # killed between the mkdir and the marker
    write_output(out, "report", writer({"report.md": "new"}))
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "report.md"]
    (out / f"{TEMP_PREFIX}backup").mkdir()
    (out / f"{TEMP_PREFIX}backup" / "thesis.tex").write_text("mine")
    with pytest.raises(ProblemError, match="backup"):
        write_output(out, "report", writer({"report.md": "newer"}))
    assert (out / f"{TEMP_PREFIX}backup" / "thesis.tex").read_text() == "mine"


def test_a_failing_write_changes_nothing(tmp_path):
    out = tmp_path / "rep"
    write_output(out, "report", writer({"report.md": "first"}))
    before = tree(tmp_path)

    def broken(tmp):
        (tmp / "report.md").write_text("second")
        raise RuntimeError("plot failed")

    with pytest.raises(RuntimeError):
        write_output(out, "report", broken)
    assert tree(tmp_path) == before
    with pytest.raises(RuntimeError):
        write_output(tmp_path / "new", "report", broken)
    assert not (tmp_path / "new").exists()  # a folder the failed call created is removed


def test_a_commit_killed_half_way_is_completed_by_the_next_run(tmp_path, monkeypatch):
    """Kill (an exception standing for SIGKILL) after the first file moved: the journal in the
    manifest lets recover() finish the commit, and the folder is recognised as onset's meanwhile."""
    out = tmp_path / "rep"
    write_output(out, "report", writer({"a.txt": "old a", "b.txt": "old b", "c.txt": "old c"}))
    real = os.replace
    moved = []

    def replace_then_die(src, dst):
        real(src, dst)
        if str(dst).endswith(".txt"):
            moved.append(dst)
            if len(moved) == 1:
                raise KeyboardInterrupt

    monkeypatch.setattr(outdir.folder.os, "replace", replace_then_die)
    with pytest.raises(KeyboardInterrupt):
        write_output(out, "report", writer({"a.txt": "new a", "b.txt": "new b"}))
    monkeypatch.setattr(outdir.folder.os, "replace", real)
    assert (out / "a.txt").read_text() == "new a" and (out / "b.txt").read_text() == "old b"
    check_output_folder(out)  # a half-done commit is onset's own, not foreign
    recover(out)
    assert tree(out) == {"a.txt": b"new a", "b.txt": b"new b", MANIFEST: (out / MANIFEST).read_bytes()}
    assert "journal" not in json.loads((out / MANIFEST).read_text())


def test_a_write_killed_before_the_commit_point_leaves_the_old_output(tmp_path):
    out = tmp_path / "rep"
    write_output(out, "report", writer({"a.txt": "old"}))
    before = tree(out)

    def killed(tmp):
        (tmp / "a.txt").write_text("new, half written")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_output(out, "report", killed)
    assert tree(out) == before


def test_streamed_files_are_adopted_also_after_a_kill(tmp_path):
    out = tmp_path / "flow"
    folder = OutputFolder(out, "simulate", streaming=["snapshot_*.vtu"])
    outdir.write_atomically(out / "snapshot_0000.vtu", lambda p: p.write_text("s0"))
    half = outdir.temporary_path(out / "snapshot_0001.vtu")
    half.write_text("half")
    kill(folder)  # no close(): the next run sees a running mark and adopts the snapshot
    check_output_folder(out)
    manifest = recover(out)
    assert set(manifest["files"]) == {"snapshot_0000.vtu"} and not half.exists()
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "snapshot_0000.vtu"]
    folder = OutputFolder(out, "simulate", keep=True, streaming=["snapshot_*.vtu"])
    outdir.write_atomically(out / "snapshot_0001.vtu", lambda p: p.write_text("s1"))
    folder.write_file("summary.json", lambda p: p.write_text("{}"))
    folder.close()
    assert set(json.loads((out / MANIFEST).read_text())["files"]) == {
        "snapshot_0000.vtu",
        "snapshot_0001.vtu",
        "summary.json",
    }
    # a new run (not a restart) removes onset's earlier files and nothing else
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ProblemError, match="notes.txt"):
        OutputFolder(out, "simulate")
    (out / "notes.txt").unlink()
    OutputFolder(out, "simulate").close()
    assert [p.name for p in out.iterdir()] == [MANIFEST]
    # a failed run that keeps nothing removes its own streamed files only
    folder = OutputFolder(out, "simulate", streaming=["snapshot_*.vtu"])
    outdir.write_atomically(out / "snapshot_0000.vtu", lambda p: p.write_text("s0"))
    folder.discard()
    assert [p.name for p in out.iterdir()] == [MANIFEST]


def test_simulate_refuses_a_foreign_folder(tmp_path, capsys):
    out = tmp_path / "flow"
    out.mkdir()
    (out / "data.csv").write_text("1,2\n")
    before = tree(tmp_path)
    problem = tmp_path / "p.toml"
    problem.write_text(Path(SHEET).read_text() + "\n[dynamics]\nt_end = 0.1\n")
    before = tree(tmp_path)
    assert main(["simulate", str(problem), "--out", str(out), "--no-progress"]) == 2
    assert "data.csv" in capsys.readouterr().err
    assert tree(tmp_path) == before


def test_a_batch_is_committed_whole_beside_a_stream_and_a_created_folder_is_discarded(tmp_path):
    out = tmp_path / "sweep"
    folder = OutputFolder(out, "sweep", streaming=["rows.csv"])
    assert folder.created
    outdir.append_bytes(out / "rows.csv", b"1\n")

    def broken(staging):
        (staging / "report.md").write_text("half")
        raise RuntimeError("plot failed")

    with pytest.raises(RuntimeError):
        folder.write_files(broken)
    # (while the folder is open: its lock and its one marked temporary folder besides)
    names = sorted(p.name for p in out.iterdir())
    assert [n for n in names if not n.startswith(TEMP_PREFIX)] == [outdir.LOCK, MANIFEST, "rows.csv"]
    assert len(names) == 4
    assert folder.write_files(writer({"report.md": "r", "chart.png": "c"})) == ["chart.png", "report.md"]
    folder.close()
    assert set(json.loads((out / MANIFEST).read_text())["files"]) == {"rows.csv", "report.md", "chart.png"}
    assert not OutputFolder(out, "sweep", keep=True).created
    # a run that keeps nothing removes the folder it created, and only that one
    other = OutputFolder(tmp_path / "other", "sweep", streaming=["rows.csv"])
    outdir.append_bytes(tmp_path / "other" / "rows.csv", b"1\n")
    other.discard()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep"]
