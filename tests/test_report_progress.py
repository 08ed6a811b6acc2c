"""`onset report` progress on stderr: one plain line per refinement level off a terminal, a refreshed
status line (carriage returns) on one, nothing with --no-progress; the stdout summary unchanged."""

from __future__ import annotations

import io
import json
import re
import sys
import time
from pathlib import Path

import pytest

from onset.bounds.bracket import BracketStep
from onset.cli import main
from onset.cli.progress import ReportProgress, step_line

EXAMPLES = Path(__file__).parents[1] / "examples"
LEVEL = re.compile(
    r"^level (\d+): (\d+) cells, ([0-9.e+-]+) <= lambda <= ([0-9.e+-]+), gap ([0-9.e+-]+) % \(target 0.5 %\), "
    r"[0-9.e+-]+ s( \(.*\))?$"
)


SECONDS = re.compile(r", [0-9.e+-]+ s")


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def test_step_line_says_cells_bounds_gap_and_time():
    line = step_line(2, BracketStep(5295, 0.690123, 0.703456, 0.019, 10.24, static_degree=2), 0.02)
    assert (
        line == "level 2: 5295 cells, 0.690123 <= lambda <= 0.703456, gap 1.9 % (target 2 %), 10.2 s (static degree 2)"
    )
    failed = step_line(3, BracketStep(9000, 0.69, None, None, 4.0, static_solved=False))
    assert "<= lambda <= -" in failed and "kinematic solve failed" in failed


def test_a_terminal_gets_a_status_line_and_a_pipe_only_plain_lines():
    step = BracketStep(100, 0.5, 0.6, 1 / 6, 1.0, static_degree=1)
    pipe, tty = io.StringIO(), Terminal()
    for stream in (pipe, tty):
        with ReportProgress(stream, target_gap=0.02) as p:
            p.status("bracket: solving")
            p(step)
            p(step)
    assert "\r" not in pipe.getvalue()
    assert pipe.getvalue().splitlines() == [step_line(0, step, 0.02), step_line(1, step, 0.02)]
    shown = tty.getvalue()
    assert "\r" in shown and "bracket: solving ... 0 s" in shown
    # the level lines are whole lines on the terminal too, and the status line is erased at the end
    lines = [seg.split("\r")[-1] for seg in shown.split("\n")]
    assert lines[:2] == [step_line(0, step, 0.02), step_line(1, step, 0.02)]
    assert lines[-1].strip() == ""
    assert ReportProgress(Terminal()).live and not ReportProgress(io.StringIO()).live


def test_the_status_line_ticks_while_a_level_runs(monkeypatch):
    import onset.cli.progress as progress

    monkeypatch.setattr(progress, "TICK", 0.02)
    tty = Terminal()
    with ReportProgress(tty) as p:
        p.status("level 1: refining and solving")
        time.sleep(0.2)
    assert tty.getvalue().count("\rlevel 1: refining and solving") >= 3


def test_report_writes_one_line_per_level_to_stderr_and_the_summary_to_stdout(tmp_path, capsys):
    out = tmp_path / "rep"
    args = ["report", str(EXAMPLES / "uniform_sheet.toml"), "--out", str(out), "--target-gap", "0.005"]
    assert main(args) == 0
    cap = capsys.readouterr()
    history = json.loads((out / "report.json").read_text())["details"]["history"]
    lines = cap.err.splitlines()
    assert len(lines) == len(history) >= 2 and "\r" not in cap.err
    for k, (line, step) in enumerate(zip(lines, history)):
        m = LEVEL.match(line)
        assert m, line
        assert int(m.group(1)) == k and int(m.group(2)) == step["n_cells"]
        assert float(m.group(3)) == float(f"{step['lower']:.6g}") and float(m.group(4)) == float(f"{step['upper']:.6g}")
    assert cap.out.startswith("safety factor :") and "level" not in cap.out


@pytest.mark.slow
def test_report_on_a_terminal_shows_the_status_line_between_the_same_level_lines(tmp_path, capsys, monkeypatch):
    args = ["report", str(EXAMPLES / "uniform_sheet.toml"), "--out", str(tmp_path / "rep"), "--target-gap", "0.005"]
    assert main(args) == 0
    piped = capsys.readouterr()
    tty = Terminal()
    monkeypatch.setattr(sys, "stderr", tty)
    assert main(args) == 0
    shown = tty.getvalue()
    assert "\r" in shown and "bracket: solving ... " in shown
    untimed_lines = [SECONDS.sub("", ln) for ln in piped.err.splitlines()]
    assert [SECONDS.sub("", seg.split("\r")[-1]) for seg in shown.split("\n")][:-1] == untimed_lines
    untimed = [ln for ln in piped.out.splitlines() if not ln.startswith("time")]
    assert [ln for ln in capsys.readouterr().out.splitlines() if not ln.startswith("time")] == untimed


def test_no_progress_writes_nothing_even_on_a_terminal():
    from onset.cli import build_parser

    tty = Terminal()
    args = build_parser().parse_args(["report", "p.toml", "--no-progress"])
    with ReportProgress(tty, enabled=not args.no_progress) as p:
        p.status("bracket: solving")
        p(BracketStep(100, 0.5, 0.6, 1 / 6, 1.0))
    assert tty.getvalue() == ""
