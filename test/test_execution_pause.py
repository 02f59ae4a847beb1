"""Between the reset and the goal, the idle robot must not be left to sag: a slow client still starts from the knot.

Regression (CI, `rebar demo` on a loaded machine): after the reset to the plan's first knot the idle
controller answers every lockstep state with damping only, so the sim stepped on while the harness was
still sending the goal; 0.8 s of wall time later the goal's first tick found the base 14 cm below its
reference and stopped FELL. The execution now pauses a lockstep sim (sensors muted) until the controller has
the goal.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest

from rebar_planner import execution as ex
from rebar_planner.core.control.outcome import StopCode
from rebar_planner.core.grid import load_grid
from rebar_planner.core.plan_check import read_plan
from rebar_planner.harness import Harness

REPO = Path(__file__).resolve().parents[1]
CASE1 = REPO / "config" / "grids" / "case1.yaml"
PLAN = REPO / "test" / "data" / "plans" / "case1_seed0"
FIRST_S = 0.5  # s of the plan: its first support phase, every foot down
CLIENT_DELAY_S = 0.8  # wall s the slow client spins before it sends the goal (the CI run: 0.8 s)


def first_seconds(trajectory, duration_s: float):
    """The trajectory's knots up to ``duration_s`` (s)."""
    keep = int(np.searchsorted(trajectory.time_s, duration_s, side="right"))
    arrays = {f.name: getattr(trajectory, f.name)[:keep] for f in dataclasses.fields(trajectory)
              if isinstance(getattr(trajectory, f.name), np.ndarray)}
    return dataclasses.replace(trajectory, **arrays, segment_starts=[0])


class SlowClientHarness(Harness):
    """A harness that dawdles (spinning) before it sends the goal, as a loaded machine did."""

    def spin_until(self, predicate, timeout_s: float, what: str = "condition") -> None:
        if what == f"the {ex.EXECUTE_ACTION} action":  # before the goal is sent
            until = time.monotonic() + CLIENT_DELAY_S
            while time.monotonic() < until:
                self.spin_once(0.02)
        super().spin_until(predicate, timeout_s, what)


@pytest.mark.slow
def test_a_slow_client_still_starts_the_plan_from_its_first_knot(tmp_path, robot):
    grid = load_grid(CASE1)
    trajectory = first_seconds(read_plan(PLAN).trajectory, FIRST_S)
    with SlowClientHarness(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(ex.package_source_root())}) as h:
        ex.start_execution_nodes(h, CASE1)
        result = ex.execute_trajectory(h, trajectory, grid, robot)
    assert result.code == StopCode.SUCCEEDED, result.message
    assert result.start_base_offset_m < 0.01, result.start_base_offset_m
