"""The progress line of ``animtool generate`` on a terminal (stderr).

It names the phase (loading, balancing, checking, writing), counts the generator's
strategies ("strategy 2 of 5": a preset with ``strategies`` may run the reaction again
from the same start with other step settings) and estimates the time left from the
simulated time: the generator reports the fraction of the clip's simulated seconds it has
done, and the wall time per simulated second so far in this strategy, measured from its
first report (the model building and the first QP set-up before it are not simulation),
gives the rest. The line is redrawn in place with a carriage return and erased when the
run ends, so that the next message (``wrote ...``, ``animtool: interrupted``) starts on a
clean line with no blank line before it.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TextIO

RESTART_DROP = 0.1
"""A reported fraction this much below the last one is a new strategy's run from the start
(the generator's fraction only grows within one run)."""


@dataclass
class ProgressLine:
    """State and text of the progress line.

    Attributes:
        sim_duration_s: simulated seconds of one run of the generator [s] (None: unknown,
            the line shows percentages only).
        strategies: runs the preset may make (1 + its ``strategies``).
        clock: wall clock [s] (``time.monotonic``).
    """

    sim_duration_s: float | None = None
    strategies: int = 1
    clock: Callable[[], float] = time.monotonic
    phase: str = "starting"
    strategy: int = 1
    fraction: float = 0.0
    _t_first: float | None = field(default=None, repr=False)
    _f_first: float = field(default=0.0, repr=False)

    def set_phase(self, phase: str) -> None:
        """A new phase (``loading the rig``, ``checking``, ...): no fraction, no estimate."""
        self.phase = phase
        self._t_first = None

    def update(self, fraction: float) -> None:
        """The generator's report: the fraction [0, 1] of the simulated time done."""
        fraction = min(max(float(fraction), 0.0), 1.0)
        if self.phase == "balancing" and fraction < self.fraction - RESTART_DROP:
            self.strategy += 1
            self._t_first = None
        if self.phase != "balancing":
            self.phase = "balancing"
            self._t_first = None
        if self._t_first is None:
            self._t_first, self._f_first = self.clock(), fraction
        self.fraction = fraction

    def eta_s(self) -> float | None:
        """Wall seconds left in this run [s], from the wall time per simulated fraction
        since the run's first report (None before two reports a measurable time apart)."""
        if self._t_first is None or self.fraction <= self._f_first:
            return None
        spent = self.clock() - self._t_first
        if spent <= 0.0:
            return None
        return spent / (self.fraction - self._f_first) * (1.0 - self.fraction)

    def text(self) -> str:
        """The line, e.g. ``balancing, strategy 2 of 5: 1.20 of 3.00 s simulated (40%), about 6 s left``."""
        if self.phase != "balancing":
            return f"{self.phase} ..."
        out = "balancing"
        if self.strategies > 1:
            out += f", strategy {self.strategy} of {max(self.strategies, self.strategy)}"
        pct = f"{self.fraction * 100:.0f}%"
        if self.sim_duration_s:
            out += f": {self.fraction * self.sim_duration_s:.2f} of {self.sim_duration_s:.2f} s simulated ({pct})"
        else:
            out += f": {pct} of the simulated time"
        eta = self.eta_s()
        if eta is not None:
            out += f", about {_duration_text(eta)} left"
        return out


def _duration_text(s: float) -> str:
    s = max(0.0, s)
    if s < 60:
        return f"{s:.0f} s"
    return f"{int(s // 60)} min {int(s % 60):02d} s"


class TerminalProgress:
    """Draws a :class:`ProgressLine` on a terminal stream; does nothing off a terminal."""

    def __init__(self, line: ProgressLine, stream: TextIO | None = None, enabled: bool | None = None,
                 min_interval_s: float = 0.1):
        self.line = line
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.min_interval_s = min_interval_s
        self._last_draw = -1e9
        self._width = 0

    def phase(self, name: str) -> None:
        self.line.set_phase(name)
        self._draw(force=True)

    def update(self, fraction: float) -> None:
        """The generator's progress callback."""
        self.line.update(fraction)
        self._draw()

    def _draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last_draw < self.min_interval_s:
            return
        self._last_draw = now
        text = self.line.text()
        pad = max(0, self._width - len(text))
        self.stream.write("\r" + text + " " * pad)
        self.stream.flush()
        self._width = len(text)

    def close(self) -> None:
        """Erase the line (the cursor back at its start)."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._width = 0
