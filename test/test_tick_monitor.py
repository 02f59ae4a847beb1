"""TickMonitor: skipped control periods, overruns and computation percentiles of the control loop."""

from __future__ import annotations

import math

import pytest

from rebar_planner.core.control.tick_monitor import TickMonitor

PERIOD_S = 0.002


def test_consecutive_stamps_within_the_period_miss_nothing():
    monitor = TickMonitor(PERIOD_S)
    for k in range(100):
        monitor.record(k * PERIOD_S, 0.0005)
    summary = monitor.summary()
    assert (summary.ticks, summary.skipped_periods, summary.overruns) == (100, 0, 0)
    assert summary.missed_ticks(real_time=True) == 0
    assert summary.compute_median_s == pytest.approx(0.0005)


def test_a_gap_of_three_periods_counts_two_skipped_and_overruns_count_only_in_real_time():
    monitor = TickMonitor(PERIOD_S)
    monitor.record(0.0, 0.001)
    monitor.record(3 * PERIOD_S, 0.001)  # states of periods 1 and 2 got no command
    monitor.record(4 * PERIOD_S, 0.003)  # computed longer than the period
    summary = monitor.summary()
    assert summary.skipped_periods == 2 and summary.overruns == 1
    assert summary.missed_ticks(real_time=False) == 2
    assert summary.missed_ticks(real_time=True) == 3
    assert summary.compute_max_s == pytest.approx(0.003)


def test_reset_starts_afresh_and_an_empty_monitor_has_no_percentiles():
    monitor = TickMonitor(PERIOD_S)
    monitor.record(0.0, 0.004)
    monitor.record(10 * PERIOD_S, 0.004)
    monitor.reset()
    summary = monitor.summary()
    assert (summary.ticks, summary.skipped_periods, summary.overruns) == (0, 0, 0)
    assert math.isnan(summary.compute_p99_s)
    monitor.record(1.0, 0.001)  # the first stamp after a reset is not compared with the one before it
    assert monitor.summary().skipped_periods == 0


def test_a_period_that_is_not_positive_is_refused():
    with pytest.raises(ValueError, match="positive"):
        TickMonitor(0.0)
