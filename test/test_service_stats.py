"""core/service_stats.py: answers by status, durations and rate, as a node's /diagnostics reports them."""

from __future__ import annotations

import math

import pytest

from rebar_planner.core.service_stats import ServiceStatistics


def test_counts_by_status_and_the_recent_durations():
    now = [0.0]
    stats = ServiceStatistics(window=3, rate_window_s=60.0, clock=lambda: now[0])
    for status, duration_s in (("OK", 10.0), ("BUSY", 0.001), ("OK", 0.2), ("OK", 0.4)):
        stats.record(status, duration_s)
    summary = stats.summary()
    assert summary.answered == 4 and summary.by_status == {"OK": 3, "BUSY": 1}
    assert summary.duration_median_s == pytest.approx(0.2)  # the 10 s answer left the 3-answer window
    assert summary.duration_p99_s == pytest.approx(0.396)  # linear percentile of (0.001, 0.2, 0.4)
    assert summary.per_minute == pytest.approx(4.0)
    assert stats.count("OK", "BUSY") == 4
    values = summary.values()
    assert values["status_OK"] == 3 and values["status_BUSY"] == 1 and values["answered"] == 4


def test_the_rate_forgets_answers_older_than_its_window():
    now = [0.0]
    stats = ServiceStatistics(rate_window_s=10.0, clock=lambda: now[0])
    stats.record("OK", 0.1)
    now[0] = 5.0
    stats.record("OK", 0.1)
    assert stats.summary().per_minute == pytest.approx(12.0)  # 2 in 10 s
    now[0] = 12.0
    assert stats.summary().per_minute == pytest.approx(6.0)  # the first is older than 10 s
    assert stats.summary().answered == 2  # counts since start stay


def test_no_answers_yet_gives_nan_durations():
    summary = ServiceStatistics().summary()
    assert summary.answered == 0 and math.isnan(summary.duration_median_s) and summary.per_minute == 0.0


@pytest.mark.parametrize("window, rate_window_s", [(0, 60.0), (10, 0.0)])
def test_bad_windows_are_refused(window, rate_window_s):
    with pytest.raises(ValueError, match="window"):
        ServiceStatistics(window=window, rate_window_s=rate_window_s)
