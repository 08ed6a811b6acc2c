"""Progress of ``onset report`` on stderr (stdout keeps the summary alone).

One line per refinement level of a bracket (``BracketStep``): cells, bounds, gap against the
target, seconds. On a terminal a status line below them also says what is being computed and for
how long, refreshed every second with a carriage return and erased before each level's line;
elsewhere (a pipe, a log file) only the level lines are written, plain and flushed at once.
"""

from __future__ import annotations

import sys
import threading
import time

TICK = 1.0  # seconds between refreshes of the status line


def _bound(x) -> str:
    return "-" if x is None else f"{x:.6g}"


def step_line(index: int, step, target_gap: float | None = None) -> str:
    """One level in words: 'level 2: 5295 cells, 0.69 <= lambda <= 0.703, gap 1.9 % (target 2 %), 10.2 s'."""
    gap = "gap -" if step.gap is None else f"gap {100 * step.gap:.3g} %"
    if target_gap is not None and step.gap is not None:
        gap += f" (target {100 * target_gap:.3g} %)"
    notes = []
    if step.static_degree is not None:
        notes.append(f"static degree {step.static_degree}")
    if not step.static_solved:
        notes.append("static field of the previous mesh" if step.lower is not None else "static solve failed")
    if step.upper is None:
        notes.append("kinematic solve failed")
    tail = f" ({', '.join(notes)})" if notes else ""
    return (
        f"level {index}: {step.n_cells} cells, {_bound(step.lower)} <= lambda <= {_bound(step.upper)}, "
        f"{gap}, {step.seconds:.3g} s{tail}"
    )


class ReportProgress:
    """``on_step`` for the bracket, and the status of the other phases (module docstring).

    stream: where to write (default stderr); live: a terminal (default: ``stream.isatty()``);
    enabled: False writes nothing (``--no-progress``)."""

    def __init__(self, stream=None, live: bool | None = None, enabled: bool = True, target_gap=None):
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.live = bool(isatty()) if live is None and isatty is not None else bool(live)
        self.enabled = enabled
        self.target_gap = target_gap
        self.levels = 0
        self.what, self.since = "", time.monotonic()
        self.shown = 0  # width of the status line on screen
        self.lock = threading.Lock()
        self.stop_event = threading.Event()
        self.thread = None

    def __enter__(self):
        if self.enabled and self.live:
            self.thread = threading.Thread(target=self._tick, daemon=True)
            self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop_event.set()
        if self.thread is not None:
            self.thread.join()
        with self.lock:
            self._erase()
        return False

    def status(self, what: str) -> None:
        """What is being computed now (shown on a terminal with its running time)."""
        with self.lock:
            self.what, self.since = what, time.monotonic()
            self._show()

    def __call__(self, step) -> None:
        """A level is done: its line."""
        if not self.enabled:
            return
        with self.lock:
            self._erase()
            self.stream.write(step_line(self.levels, step, self.target_gap) + "\n")
            self.stream.flush()
            self.levels += 1
            self.what, self.since = f"level {self.levels}: refining and solving", time.monotonic()
            self._show()

    def _tick(self) -> None:
        while not self.stop_event.wait(TICK):
            with self.lock:
                self._show()

    def _show(self) -> None:
        if not (self.enabled and self.live and self.what):
            return
        text = f"{self.what} ... {time.monotonic() - self.since:.0f} s"
        self.stream.write("\r" + text.ljust(self.shown))
        self.stream.flush()
        self.shown = len(text)

    def _erase(self) -> None:
        if self.live and self.shown:
            self.stream.write("\r" + " " * self.shown + "\r")
            self.stream.flush()
            self.shown = 0
