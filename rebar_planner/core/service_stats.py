"""Counts and durations of a service's answers, for a node's ``/diagnostics`` (solve times, failures, rates)."""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ServiceSummary:
    """What a node reports: answers by status since start, and the durations (s) and rate of the recent ones."""

    answered: int
    by_status: dict[str, int]
    duration_median_s: float  # over the last ``window`` answers; nan before the first
    duration_p99_s: float
    per_minute: float  # answers within the last ``rate_window_s``, per minute

    def values(self) -> dict[str, object]:
        """Flat key/values for a DiagnosticStatus."""
        return {"answered": self.answered, **{f"status_{k}": v for k, v in sorted(self.by_status.items())},
                "duration_median_s": self.duration_median_s, "duration_p99_s": self.duration_p99_s,
                "per_minute": self.per_minute}


class ServiceStatistics:
    """Thread-safe record of answers: callbacks of several executor threads record, a timer summarises."""

    def __init__(self, window: int = 200, rate_window_s: float = 60.0, clock=time.monotonic) -> None:
        if window < 1 or rate_window_s <= 0.0:
            raise ValueError(f"need window >= 1 and rate_window_s > 0, got {window}, {rate_window_s}")
        self._durations: deque[float] = deque(maxlen=window)
        self._stamps: deque[float] = deque()
        self._by_status: Counter[str] = Counter()
        self._rate_window_s, self._clock = rate_window_s, clock
        self._lock = threading.Lock()

    def record(self, status: str, duration_s: float) -> None:
        """One answer with ``status`` (an enum name) that took ``duration_s`` seconds."""
        with self._lock:
            self._by_status[status] += 1
            self._durations.append(float(duration_s))
            self._stamps.append(self._clock())

    def count(self, *statuses: str) -> int:
        """Answers with any of ``statuses`` since start."""
        with self._lock:
            return sum(self._by_status[s] for s in statuses)

    def summary(self) -> ServiceSummary:
        with self._lock:
            now = self._clock()
            while self._stamps and self._stamps[0] < now - self._rate_window_s:
                self._stamps.popleft()
            durations = np.asarray(self._durations, dtype=float)
            median, p99 = (np.percentile(durations, [50, 99]) if durations.size else (np.nan, np.nan))
            return ServiceSummary(answered=sum(self._by_status.values()), by_status=dict(self._by_status),
                                  duration_median_s=float(median), duration_p99_s=float(p99),
                                  per_minute=len(self._stamps) * 60.0 / self._rate_window_s)
