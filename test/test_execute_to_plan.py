"""Issue #6: a chained whole-body TO plan on case1's cross bars, executed by MPC + WBC in the MuJoCo sim.

The plan (core/to/example_plan.py) is solved once per session. It runs in process (lockstep) and
through the sim and controller nodes (execution.execute_trajectory), both starting at the plan's own
first knot. Checks: no fall, every landing on its planned bar within 5 mm of the bar axis at
touchdown, base position RMS below 2 cm.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.control.reference import held_start
from rebar_planner.core.to.example_lead import straight_lead
from rebar_planner.core.to.example_plan import load_trajectory, save_trajectory, straight_plan
from test.support.lockstep_plan import run_plan_in_process

CASE1 = Path(__file__).resolve().parents[1] / "config" / "grids" / "case1.yaml"
STEPS = 10
HOLD_S = 0.5
SETTLE_S = 0.2  # run on past the last knot (the last touchdown) with the reference held
MAX_LANDING_LATERAL_M = 0.005
MAX_BASE_RMS_M = 0.02
MAX_SAG_M = 0.03  # no fall: the base never sinks this far below its lowest planned height


@pytest.fixture(scope="module")
def plan(robot, case1_grid):
    return straight_plan(robot, case1_grid, STEPS)


@pytest.fixture(scope="module")
def planned_landings(robot, case1_grid):
    """(leg, bar id) of each transition's touchdown, in order."""
    modes = straight_lead(robot, case1_grid, STEPS).modes
    return [(m.family.swing_leg, modes[i + 1].family.bar_of(m.family.swing_leg)) for i, m in enumerate(modes[:-1])]


def _assert_issue_6(report, base_z, plan, planned_landings):
    assert [(landing.leg, landing.bar_id) for landing in report.landings] == planned_landings
    for landing in report.landings:
        assert landing.lateral_error_m < MAX_LANDING_LATERAL_M, landing
    assert report.base_position_rms_m < MAX_BASE_RMS_M
    assert base_z.min() > plan.base_pose[:, 2].min() - MAX_SAG_M


def test_plan_chains_every_transition_and_round_trips_through_npz(plan, tmp_path):
    assert plan.segment_starts == [50 * i for i in range(STEPS)]
    assert plan.duration_s == pytest.approx(0.5 * STEPS)
    assert np.all(plan.contact.sum(axis=1) >= 3)  # one swing foot at a time
    back = load_trajectory(save_trajectory(tmp_path / "plan.npz", plan))
    for name in ("time_s", "base_pose", "joint_positions", "contact_forces", "foot_positions", "contact"):
        np.testing.assert_array_equal(getattr(back, name), getattr(plan, name))
    assert back.joint_names == plan.joint_names and back.segment_starts == plan.segment_starts


def test_held_start_stands_still_on_the_first_knot_then_runs_the_plan(robot, plan):
    held = held_start(robot, plan, HOLD_S)
    hold_knots = round(HOLD_S / 0.01)
    assert held.duration_s == pytest.approx(plan.duration_s + HOLD_S)
    assert held.contact[:hold_knots].all()
    np.testing.assert_allclose(held.base_pose[:hold_knots], np.tile(plan.base_pose[0], (hold_knots, 1)))
    np.testing.assert_allclose(held.joint_positions[hold_knots:], plan.joint_positions)
    np.testing.assert_allclose(held.contact_forces[0, :, 2].sum(), robot.mass_kg * 9.81, rtol=1e-6)


@pytest.mark.slow
def test_to_plan_in_process_lands_every_foot_on_its_bar(robot, case1_grid, plan, planned_landings):
    record, moving, report = run_plan_in_process(robot, case1_grid, plan, HOLD_S, settle_s=SETTLE_S)
    _assert_issue_6(report, record["base_position"][:, 2], plan, planned_landings)
    # The hold kept the robot on the plan's first knot: the motion starts where it was planned.
    start = np.flatnonzero(moving)[0]
    assert np.linalg.norm(record["base_position"][start] - plan.base_pose[0, :3]) < 0.005
    assert np.max(np.linalg.norm(record["foot_positions"][start] - plan.foot_positions[0], axis=1)) < 0.005


@pytest.mark.slow
def test_to_plan_through_the_sim_and_controller_nodes(tmp_path, robot, case1_grid, plan, planned_landings):
    from rebar_planner import execution as ex
    from rebar_planner.harness import Harness

    params = ex.ExecutionParameters(first_knot_hold_s=HOLD_S, last_knot_hold_s=SETTLE_S)
    with Harness(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(ex.package_source_root())}) as harness:
        ex.start_execution_nodes(harness, CASE1)
        result = ex.execute_trajectory(harness, plan, case1_grid, robot, params)
    assert result.success, result.message
    assert result.tracking is not None and result.measured is not None, result.message
    assert result.tracking.duration_s == pytest.approx(plan.duration_s + SETTLE_S, abs=0.05)
    _assert_issue_6(result.tracking, result.measured.base_position[:, 2], plan, planned_landings)
    assert result.start_base_offset_m < 0.01 and result.start_foot_offset_m < 0.01, result.to_dict()
