"""Fall detection: the detector on single poses and recorded runs, and the controller's safe stop on a real fall.

The in-process fall: the robot stands on two case1 bars (lockstep sim + controller, no ROS) and is shoved
sideways with PUSH_N for PUSH_S; without a fall detector it lands on the mat (a 135 N shove still recovers,
its base 0.125 m off). A foot slides off its bar first (the controller leaves the plan for its safe stance,
184 ms after the push's start), then the base falls: the controller must stop with StopCode.FELL within
FALL_WITHIN_S of the push (324 ms) and command damping only from then on.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rebar_planner.core.control.controller import ControllerMode, ControllerParameters, LocomotionController
from rebar_planner.core.control.fall import FallLimits, check_fall, first_fall
from rebar_planner.core.control.loop import run_lockstep
from rebar_planner.core.control.outcome import StopCode
from rebar_planner.core.control.reference import (
    CrawlParameters,
    Reference,
    standing_reference,
    two_bar_crawl_footholds,
)
from rebar_planner.core.sim import RebarSim

LIMITS = ControllerParameters().fall_limits
BASE = np.array([0.5, 0.9, 0.32])
LEFT_BAR, RIGHT_BAR = 7, 5  # case1's along-x bars at y = 1.05 and y = 0.75
STEADY_S = 0.3  # standing before the push
PUSH_N = np.array([0.0, 200.0, 0.0])  # sideways, world frame
PUSH_S = 0.1
AFTER_S = 0.7  # watched after the push
DETECT_WITHIN_S = 0.3  # from the push's start to leaving the plan (a slip or the fall)
FALL_WITHIN_S = 0.5  # from the push's start to the fall
FALLEN_HEIGHT_M = 0.12  # the base this low above the mat has fallen (standing: 0.32 m)


def _rotation(roll_rad: float = 0.0, pitch_rad: float = 0.0, yaw_rad: float = 0.0) -> np.ndarray:
    return pin.rpy.rpyToMatrix(roll_rad, pitch_rad, yaw_rad)


def test_a_pose_near_the_reference_is_no_fall():
    check = check_fall(BASE + np.array([0.01, -0.02, -0.01]), _rotation(0.1, -0.1), BASE, np.eye(3), LIMITS)
    assert not check.fell and check.exceeded == ()
    assert check.height_drop_m == pytest.approx(0.01) and check.tilt_rad < 0.15
    assert check.describe() == "no fall"


def test_a_yaw_error_is_no_fall():
    assert not check_fall(BASE, _rotation(yaw_rad=1.0), BASE, np.eye(3), LIMITS).fell


@pytest.mark.parametrize(("position", "rotation", "broken"), [
    (BASE - np.array([0.0, 0.0, 0.1]), np.eye(3), "below the reference"),
    (BASE, _rotation(roll_rad=0.7), "tilted"),
    (BASE, _rotation(pitch_rad=-0.7, yaw_rad=0.5), "tilted"),
    (BASE + np.array([0.0, 0.16, 0.0]), np.eye(3), "from the reference"),
])
def test_a_sunk_tilted_or_displaced_base_is_a_fall(position, rotation, broken):
    check = check_fall(position, rotation, BASE, np.eye(3), LIMITS)
    assert check.fell and len(check.exceeded) == 1 and broken in check.exceeded[0], check.exceeded


def test_tilt_is_measured_against_the_references_own_tilt():
    tilted = _rotation(pitch_rad=0.25)  # the most a plan tilts the base
    assert not check_fall(BASE, tilted, BASE, tilted, LIMITS).fell
    assert check_fall(BASE, _rotation(pitch_rad=-0.4), BASE, tilted, LIMITS).tilt_rad == pytest.approx(0.65)


def test_fall_limits_must_be_positive_and_inf_switches_one_off():
    with pytest.raises(ValueError, match="tilt_rad"):
        FallLimits(0.08, 0.0, 0.15)
    with pytest.raises(ValueError, match="fall limit"):
        ControllerParameters(fall_position_error_m=-1.0)
    off = FallLimits(np.inf, np.inf, np.inf)
    assert not check_fall(BASE - np.array([0.0, 0.0, 1.0]), _rotation(roll_rad=3.0), BASE, np.eye(3), off).fell


def test_first_fall_finds_the_first_sample_beyond_a_limit_and_skips_samples_without_reference():
    n = 50
    t = np.arange(n) * 0.01
    reference = np.tile(BASE, (n, 1))
    base = reference.copy()
    base[30:, 2] -= np.linspace(0.0, 0.2, n - 30)  # sinks from t = 0.30 s, past 0.08 m at the 13th sample
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    reference_quat = quat.copy()
    reference[:5] = np.nan  # no reference yet (the record before a goal)
    base[:5] -= 1.0
    fall = first_fall(t, base, quat, reference, reference_quat, LIMITS)
    drop = BASE[2] - base[:, 2]
    k = int(np.flatnonzero(drop[5:] > LIMITS.height_drop_m)[0]) + 5
    assert fall is not None and fall.time_s == pytest.approx(t[k])
    assert fall.check.height_drop_m == pytest.approx(drop[k]) and "below the reference" in fall.describe()
    assert first_fall(t[:30], base[:30], quat[:30], reference[:30], reference_quat[:30], LIMITS) is None


def test_stop_code_of_an_unknown_value_is_unknown():
    assert StopCode.of(2) is StopCode.FELL
    assert StopCode.of(200) is StopCode.UNKNOWN


def test_a_shoved_robot_is_detected_as_fallen_and_only_damped_afterwards(robot, case1_grid):
    start, _ = two_bar_crawl_footholds(LEFT_BAR, RIGHT_BAR, 0.1125, 0.2625, 0.075)
    trajectory = standing_reference(robot, case1_grid, start, params=CrawlParameters(settle_s=3.0),
                                    from_crouch=False)
    sim = RebarSim(robot, case1_grid)
    sim.reset(np.concatenate([trajectory.base_pose[0], trajectory.joint_positions[0]]))
    controller = LocomotionController(robot)
    controller.update_state(sim.read_sensors())
    controller.execute(Reference(trajectory, robot), sim.time_s)
    ticks = []
    record = run_lockstep(sim, controller, STEADY_S, on_tick=lambda t, res: ticks.append((t, res)))
    assert all(res.mode == ControllerMode.TRACKING for _, res in ticks)  # standing still is no fall
    push_s = sim.time_s
    sim.push(PUSH_N, PUSH_S)
    record = run_lockstep(sim, controller, AFTER_S, record=record,
                          on_tick=lambda t, res: ticks.append((t, res))).arrays()

    # The shove first slides a foot off its bar (the safe stance, core/control/slip.py), then the base falls.
    left = [t for t, res in ticks if res.mode != ControllerMode.TRACKING]
    assert left and push_s < left[0] <= push_s + DETECT_WITHIN_S, (push_s, left[:1])
    stops = [t for t, res in ticks if res.mode == ControllerMode.SAFE_STOP]
    assert stops, f"no fall detected; base at {record['base_position'][-1]}"
    detected_s = stops[0]
    assert push_s < detected_s <= push_s + FALL_WITHIN_S, (push_s, detected_s)
    assert controller.mode == ControllerMode.SAFE_STOP and controller.stop_code == StopCode.FELL
    assert controller.stop_reason.startswith("fell: ")
    after = [res for t, res in ticks if t >= detected_s]
    assert all(res.mode == ControllerMode.SAFE_STOP for res in after)  # it stays stopped
    for res in after:  # damping only: no feed-forward, no stiffness
        np.testing.assert_array_equal(res.command.effort, 0.0)
        np.testing.assert_array_equal(res.command.kp, controller.p.safe_stop_kp)
        np.testing.assert_array_equal(res.command.kd, controller.p.safe_stop_kd)
    # It really fell (the ground truth agrees with the estimate), and the detection came before it hit the mat.
    assert record["base_position"][:, 2].min() < FALLEN_HEIGHT_M
    k = int(np.argmin(np.abs(record["time_s"] - detected_s)))
    assert record["base_position"][k, 2] > FALLEN_HEIGHT_M
    # Against the reference the controller followed at each tick (after the slip, its safe stance's).
    truth = first_fall(record["time_s"], record["base_position"], record["base_quat"],
                       record["reference_base_position"], record["reference_base_quat"], LIMITS)
    assert truth is not None and abs(truth.time_s - detected_s) <= 2 * controller.p.wbc_period_s + 1e-9
