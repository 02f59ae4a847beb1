"""Slip detection and the safe stance: the detector on foot tracks, and a slipping foot in the lockstep sim.

In process (sim + controller, no ROS): the hand-built case1 crawl; during the first swing a stance foot's
sliding friction drops to 5 % for 0.2 s while the base is pushed across that foot's bar, so the foot slides
off. The controller must see the slip, end the reference with StopCode.SLIPPED and stand on four feet.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.control.controller import ControllerMode, ControllerParameters, LocomotionController
from rebar_planner.core.control.loop import run_lockstep
from rebar_planner.core.control.outcome import StopCode
from rebar_planner.core.control.reference import (
    Reference,
    crawl_reference,
    restep_reference,
    two_bar_crawl_footholds,
)
from rebar_planner.core.control.slip import SlipDetector, SlipLimits
from rebar_planner.core.plan_check import read_plan
from rebar_planner.core.sim import RebarSim
from rebar_planner.recovery import RecoveryParameters, restep_then_plan

LEFT_BAR, RIGHT_BAR = 7, 5  # case1's along-x bars at y = 1.05 and y = 0.75
FEET = np.array([[0.7, 1.05, 0.03], [0.7, 0.75, 0.03], [0.4, 1.05, 0.03], [0.4, 0.75, 0.03]])
ALL = np.ones(4, dtype=bool)


def test_still_stance_feet_never_slip_and_a_foot_that_moves_past_the_limit_does():
    detector = SlipDetector(SlipLimits(distance_m=0.015, settle_s=0.05))
    for k in range(50):
        assert detector.update(0.002 * k, ALL, FEET + 0.001 * np.sin(k)) is None  # rolling, noise: no slip
    moved = FEET.copy()
    moved[3, 1] -= 0.016
    event = detector.update(0.1, ALL, moved)
    assert event is not None and event.leg == 3 and event.distance_m == pytest.approx(0.016, abs=0.001)
    assert "RR foot slipped" in event.describe(("FL", "FR", "RL", "RR"))


def test_a_foot_is_anchored_only_after_its_stance_settles_and_a_swing_forgets_the_anchor():
    detector = SlipDetector(SlipLimits(distance_m=0.015, settle_s=0.05))
    swing_fl = np.array([False, True, True, True])
    detector.update(0.0, swing_fl, FEET)
    landing = FEET.copy()
    landing[0] += [0.05, 0.0, 0.0]  # the swing foot is elsewhere when it lands
    assert detector.update(0.01, ALL, landing) is None  # landed: its stance has not settled yet
    settling = landing.copy()
    settling[0, 0] += 0.02  # the touch-down transient moves it: not a slip
    assert detector.update(0.04, ALL, settling) is None
    assert detector.update(0.07, ALL, settling) is None  # anchored here
    swung = settling.copy()
    swung[0, 0] += 0.1
    assert detector.update(0.08, swing_fl, swung) is None  # swinging: not watched
    assert detector.update(0.2, ALL, swung) is None  # landed again: a new anchor once settled
    assert SlipDetector(SlipLimits(distance_m=np.inf)).update(1.0, ALL, FEET + 1.0) is None  # off


def test_slip_limits_must_be_positive():
    with pytest.raises(ValueError, match="slip limits"):
        SlipLimits(distance_m=0.0)
    with pytest.raises(ValueError, match="slip limits"):
        ControllerParameters(slip_settle_s=-0.1)


def test_restep_moves_each_displaced_foot_to_its_target_and_only_those(robot):
    feet = FEET.copy()
    target = FEET.copy()
    target[3, 1] += 0.03  # RR back onto its bar
    base = np.array([0.55, 0.9, 0.32])
    trajectory = restep_reference(robot, base, 0.0, feet, target, base + np.array([0.01, 0.0, 0.0]), tolerance_m=0.005)
    assert np.allclose(trajectory.foot_positions[-1], target, atol=1e-9)
    swinging = ~trajectory.contact
    assert swinging[:, 3].any() and not swinging[:, :3].any()
    assert np.allclose(trajectory.base_pose[-1, :3], base + np.array([0.01, 0.0, 0.0]))


@pytest.mark.slow
def test_a_slipping_stance_foot_ends_the_reference_in_the_safe_stance_on_four_feet(robot, case1_grid):
    start, landings = two_bar_crawl_footholds(LEFT_BAR, RIGHT_BAR, 0.1125, 0.2625, 0.075)
    trajectory = crawl_reference(robot, case1_grid, start, landings, stand_up=False)
    sim = RebarSim(robot, case1_grid)
    sim.reset(np.concatenate([trajectory.base_pose[0], trajectory.joint_positions[0]]))
    controller = LocomotionController(robot)
    controller.update_state(sim.read_sensors())
    controller.execute(Reference(trajectory, robot), sim.time_s)
    first_swing = int(np.flatnonzero(~trajectory.contact.all(axis=1))[0])
    slip_at = trajectory.time_s[first_swing] + 0.1
    rr = robot.legs.index("RR")
    modes = []

    def on_tick(t: float, result) -> None:
        if abs(t - slip_at) < 1e-6:  # RR stands on the right bar: push the base away from the left bar
            sim.slip(rr, 0.2, 0.05)
            sim.push(np.array([0.0, -15.0, 0.0]), 0.2)
        modes.append((t, result.mode))

    record = run_lockstep(sim, controller, slip_at + 3.0, on_tick=on_tick).arrays()
    before = record["foot_positions"][np.argmin(np.abs(record["time_s"] - slip_at)), rr]
    slid = np.linalg.norm(record["foot_positions"][:, rr] - before, axis=1)
    assert slid.max() > 0.03  # the foot really slid
    assert controller.stop_code == StopCode.SLIPPED and controller.last_slip.leg == rr
    entered = next(t for t, mode in modes if mode == ControllerMode.SAFE_STANCE)
    assert entered - slip_at < 0.15  # detected within 150 ms of the slip's start
    assert all(mode == ControllerMode.SAFE_STANCE for t, mode in modes if t >= entered)  # no fall, no stop
    q, _ = sim.configuration()
    feet = robot.foot_positions(q)
    assert sim.foot_contacts().all()  # four feet down
    assert q[2] - feet[:, 2].mean() == pytest.approx(robot.nominal_base_height_m - robot.config.foot_radius_m,
                                                     abs=0.02)  # standing at its height


def test_a_recovery_goal_steps_a_displaced_foot_onto_the_plans_first_stance_then_follows_the_plan(robot):
    """rebar_planner/recovery.py restep_then_plan: from where the robot stands to the plan's first knot, then
    the plan itself, knot for knot."""
    plan = read_plan(Path(__file__).parent / "data" / "plans" / "case1_seed0").trajectory
    q = np.concatenate([plan.base_pose[0], plan.joint_positions[0]])
    feet = robot.foot_positions(q)
    assert np.allclose(feet, plan.foot_positions[0], atol=1e-3)
    rr = robot.legs.index("RR")
    q_slipped = q.copy()
    q_slipped[0:3] += np.array([0.0, 0.004, 0.0])  # the base 4 mm aside: every foot is 4 mm off (< 5 mm)
    goal = restep_then_plan(robot, q_slipped, plan, RecoveryParameters())
    assert not (~goal.contact[: goal.knots - plan.knots]).any()  # within the tolerance: no foot steps
    assert np.allclose(goal.base_pose[0, :3], q_slipped[:3])
    assert np.allclose(goal.joint_positions[-plan.knots:], plan.joint_positions)  # then the plan as it is
    displaced = robot.foot_positions(q).copy()
    displaced[rr, 1] -= 0.03  # RR slid 3 cm off its foothold
    step = restep_reference(robot, q[:3], 0.0, displaced, plan.foot_positions[0], plan.base_pose[0, :3],
                            RecoveryParameters().restep_tolerance_m)
    swinging = ~step.contact
    assert swinging[:, rr].any() and not np.delete(swinging, rr, axis=1).any()
    assert np.allclose(step.foot_positions[-1], plan.foot_positions[0], atol=1e-9)
