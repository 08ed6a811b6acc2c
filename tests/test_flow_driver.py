"""The one flow driver (dynamics.driver): the stop reason and status it writes, a failed run's
summary, the in-memory run of the examples, and the progress display off a terminal."""

from __future__ import annotations

import dataclasses as dc
import io
import json

import pytest
from conftest import make_problem

from dynamics.driver import plan_run, run_flow
from dynamics.progress import BarProgress, LineProgress, NoProgress, progress_display
from dynamics.velocity import VelocityNotConverged
from onset import Thickness
from onset.model import DynamicsSettings, ProblemError, VelocitySettings


def _problem(**dyn):
    pb = make_problem(
        length=6.0,
        mesh_size=0.2,
        basal=0.3,
        yield_stress=100.0,
        thickness=Thickness("dome", center=(2.0, 0.0), radius=1.0, height=0.6),
    )
    v = dyn.pop("velocity", VelocitySettings(tolerance=1e-5, max_iterations=20000))
    return dc.replace(pb, dynamics=DynamicsSettings(**{"t_end": 0.4, "output_interval": 0.1, **dyn}, velocity=v))


def test_in_memory_run_reports_the_scheme_stop_reason_and_one_line_per_output():
    text = io.StringIO()  # not a terminal
    progress = progress_display(file=text, label="dome")
    assert isinstance(progress, LineProgress)
    run = run_flow(plan_run(_problem()), progress)
    lines = text.getvalue().splitlines()
    assert "\r" not in text.getvalue()
    assert len(lines) == len(run.snapshots) == 5  # t = 0 and the four output times
    assert all(ln.startswith("dome: t = ") for ln in lines) and lines[-1].startswith("dome: t = 0.4 / 0.4 s")
    assert run.summary["stop_reason"] == run.result.stop_reason == "t_end reached"
    assert run.summary["status"] == "complete" and len(run.rows) == run.result.state.step


def test_run_into_a_folder_writes_the_summary_with_status_and_stops_at_the_step_limit(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(ProblemError, match="^dynamics.t_end: .* needs at least 19 time steps"):
        plan_run(_problem(), out, max_steps=3)  # checked before anything is written
    assert not out.exists()
    # a run that reaches the limit anyway (the estimate is a lower bound) stops, labelled
    run = run_flow(dc.replace(plan_run(_problem(), out), max_steps=3))
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "stopped" and s["stop_reason"] == "step limit" == run.result.stop_reason
    assert s["steps"] == 3 and (out / "front.csv").read_text().count("\n") == 4
    # it continues from its last state: a restart is planned from the folder
    again = plan_run(_problem(), out, restart=True)
    assert again.restart and again.state.t == max(r["t"] for r in run.summary["history"])


def test_a_failed_step_leaves_a_failed_summary_naming_the_state_to_restart_from(tmp_path):
    out = tmp_path / "run"
    pb = _problem(velocity=VelocitySettings(tolerance=1e-12, max_iterations=2))
    with pytest.raises(VelocityNotConverged):
        run_flow(plan_run(pb, out))
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["stop_reason"] == "failed"
    assert s["restart_from"] == "state_0000.npz" and "max_iterations" in s["restart_hint"]


def test_plan_refuses_a_run_without_dynamics_and_writes_nothing(tmp_path):
    pb = dc.replace(_problem(), dynamics=None)
    with pytest.raises(ProblemError, match="no \\[dynamics\\] section"):
        plan_run(pb, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_progress_is_a_bar_on_a_terminal_and_nothing_when_disabled():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    assert isinstance(progress_display(file=Tty()), BarProgress)
    assert type(progress_display(enabled=False)) is NoProgress
