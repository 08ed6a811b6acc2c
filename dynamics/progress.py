"""Progress of a flow run: on a terminal a bar over simulated time that updates in place (tqdm);
elsewhere (a log file, a pipe, CI) one line per output time, never a carriage-return update.

``progress_display(enabled, file, label)`` chooses; the driver (``dynamics.driver``) calls
``start(t0, t_end)``, ``step(state, status)`` after every step, ``output(state)`` at every output
time and ``close()``."""

from __future__ import annotations

import sys
import time


class NoProgress:
    """No display."""

    def start(self, t0: float, t_end: float) -> None:
        pass

    def step(self, state, status) -> None:
        pass

    def output(self, state) -> None:
        pass

    def close(self) -> None:
        pass


class BarProgress(NoProgress):
    """A tqdm bar over simulated time (s), with the step and the solver's iterations."""

    def __init__(self, file, label: str | None = None):
        self.file, self.label, self.bar = file, label, None

    def start(self, t0: float, t_end: float) -> None:
        from tqdm import tqdm

        prefix = "{desc}: " if self.label else ""
        self.bar = tqdm(
            total=t_end,
            unit="s",
            file=self.file,
            desc=self.label,
            bar_format=prefix + "{l_bar}{bar}| t={n:.3g}/{total:.3g} s [{elapsed}<{remaining}{postfix}]",
        )
        self.bar.update(t0)

    def step(self, state, status) -> None:
        self.bar.update(state.t - self.bar.n)
        self.bar.set_postfix(step=state.step, its=status.iterations, refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class LineProgress(NoProgress):
    """One line per output time: t / t_end, the step, the solver's iterations per step so far."""

    def __init__(self, file, label: str | None = None):
        self.file, self.label = file, label
        self.t_end, self.t_wall = 0.0, time.perf_counter()

    def start(self, t0: float, t_end: float) -> None:
        self.t_end, self.t_wall = t_end, time.perf_counter()

    def output(self, state) -> None:
        its = state.velocity_iterations_total / max(state.step, 1)
        head = f"{self.label}: " if self.label else ""
        print(
            f"{head}t = {state.t:.4g} / {self.t_end:.4g} s, step {state.step}, {its:.1f} solver iterations "
            f"per step, {time.perf_counter() - self.t_wall:.3g} s elapsed",
            file=self.file,
            flush=True,
        )


def progress_display(enabled: bool = True, file=None, label: str | None = None) -> NoProgress:
    """The bar on a terminal, one line per output time elsewhere, nothing when not ``enabled``."""
    if not enabled:
        return NoProgress()
    file = file if file is not None else sys.stderr
    isatty = getattr(file, "isatty", None)
    return BarProgress(file, label) if isatty is not None and isatty() else LineProgress(file, label)
