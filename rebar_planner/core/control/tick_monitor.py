"""Counts the control loop's missed ticks and times its computation (for /diagnostics and the action result).

A tick is missed when a control period passes without a command computed for it: the state stamps the
controller answers skip a period (it fell behind and answered a later state), or computing the command took
longer than the period (wall clock: in real time the command came too late). In lockstep the sim waits for
each command, so only the first kind can happen there, and overruns are counted but are not misses.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TickSummary:
    """The loop's figures since the last reset."""

    ticks: int
    skipped_periods: int  # control periods between answered state stamps that got no command
    overruns: int  # ticks whose computation took longer than the period (wall)
    compute_median_s: float
    compute_p99_s: float
    compute_max_s: float

    def missed_ticks(self, real_time: bool) -> int:
        """Periods without a timely command: skipped ones, and in real time the overruns too."""
        return self.skipped_periods + (self.overruns if real_time else 0)


class TickMonitor:
    """Keeps the tick count, skipped periods, overruns and the last ``window`` compute times."""

    def __init__(self, period_s: float, window: int = 5000) -> None:
        if not period_s > 0.0:
            raise ValueError(f"control period must be positive, got {period_s}")
        self.period_s = period_s
        self._compute_s: deque[float] = deque(maxlen=window)
        self.reset()

    def reset(self) -> None:
        """Start counting afresh (a new goal)."""
        self.ticks = 0
        self.skipped_periods = 0
        self.overruns = 0
        self._compute_s.clear()
        self._compute_max_s = 0.0
        self._last_step: int | None = None

    def record(self, stamp_s: float, compute_s: float) -> None:
        """One tick that answered the state stamped ``stamp_s`` (s) after ``compute_s`` (s, wall) of work."""
        step = round(stamp_s / self.period_s)
        if self._last_step is not None and step > self._last_step + 1:
            self.skipped_periods += step - self._last_step - 1
        self._last_step = step
        self.ticks += 1
        self.overruns += compute_s > self.period_s
        self._compute_s.append(compute_s)
        self._compute_max_s = max(self._compute_max_s, compute_s)

    def summary(self) -> TickSummary:
        """The figures so far (compute percentiles over the window; NaN before the first tick)."""
        times = np.asarray(self._compute_s)
        median, p99 = (float(np.median(times)), float(np.percentile(times, 99))) if times.size else (np.nan, np.nan)
        return TickSummary(self.ticks, self.skipped_periods, self.overruns, median, p99, self._compute_max_s)
