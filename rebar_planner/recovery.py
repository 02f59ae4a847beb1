"""Slip recovery, the client's half: after a goal ends SLIPPED, re-plan from the feet the robot stands on, go on.

The controller has already put its feet down and stands on them (its safe stance, core/control/controller.py).
This client waits for that stance to settle, reads the robot's configuration from its state topics, takes
each foot's foothold on the bar under it (core/modes.py footholds_under_feet; a foot that slid off its bar
goes onto the nearest bar within ``snap_gap_m``), asks ``/plan`` for a plan from those footholds to the grid's
goal (PlanTraversal ``start_footholds``), and executes, without a reset, a re-step of every displaced foot onto
the plan's first stance followed by the plan. Up to ``max_recoveries`` times.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from rebar_planner import execution as ex
from rebar_planner.core.control.fall import FallLimits
from rebar_planner.core.control.outcome import StopCode
from rebar_planner.core.control.reference import CrawlParameters, held_start, restep_reference
from rebar_planner.core.geometry import stance_yaw
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import Foothold, footholds_under_feet
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.trajectory import WholeBodyTrajectory
from rebar_planner.harness import Harness, HarnessError
from rebar_planner.pipeline import PLAN_SERVICE


@dataclass(frozen=True)
class RecoveryParameters:
    """How a slip is recovered from (times in sim seconds unless named wall)."""

    max_recoveries: int = 2
    stance_settle_s: float = 2.0  # after the slip: feet down (0.3 s), stand up (1.0 s), settle (0.5 s)
    snap_gap_m: float = 0.1  # a foot this far from the nearest bar's surface still goes back onto that bar
    restep_tolerance_m: float = 0.005  # feet closer than this to the plan's first stance do not step
    first_knot_hold_s: float = 0.5  # the plan's first knot held after the re-step
    plan_timeout_s: float = 180.0  # PlanTraversal budget (wall)


@dataclass
class RecoveryAttempt:
    """One re-plan after a slip: where the robot stood, what /plan said, how the re-planned run went."""

    start_footholds: list[Foothold]
    plan_status: int | None = None
    plan_message: str = ""
    plan_wall_s: float = 0.0
    result: ex.ExecutionResult | None = None

    def to_dict(self) -> dict:
        return {"start_footholds": [[f.leg, f.bar_id, round(f.coparameter, 4)] for f in self.start_footholds],
                "plan_status": self.plan_status, "plan_message": self.plan_message, "plan_wall_s": self.plan_wall_s,
                "result": self.result.to_dict() if self.result is not None else None}


@dataclass
class RecoveredExecution:
    """The first run and each recovery after it."""

    first: ex.ExecutionResult
    attempts: list[RecoveryAttempt] = field(default_factory=list)
    error: str = ""  # why recovery stopped short (no plan, no state, ...), empty when it did not

    @property
    def final(self) -> ex.ExecutionResult:
        """The last run that was executed."""
        runs = [a.result for a in self.attempts if a.result is not None]
        return runs[-1] if runs else self.first

    @property
    def slipped(self) -> bool:
        return self.first.code == StopCode.SLIPPED

    @property
    def reached_goal(self) -> bool:
        """The last executed run tracked its plan to the grid's goal without a fall."""
        return self.final.success and not self.final.fell

    def to_dict(self) -> dict:
        return {"first": self.first.to_dict(), "attempts": [a.to_dict() for a in self.attempts],
                "error": self.error, "slipped": self.slipped, "reached_goal": self.reached_goal}


def settled_configuration(harness: Harness, robot: RobotModel, settle_s: float,
                          p: ex.ExecutionParameters) -> np.ndarray:
    """The robot's pinocchio q (from /odom and /joint_states) once ``settle_s`` of sim time has passed."""
    log = ex.StateLog(harness)
    try:
        harness.spin_until(lambda: log.latest_s > -np.inf, p.service_timeout_wall_s, "a robot state")
        ex.wait_sim_time(harness, log, log.latest_s + settle_s, p.wall_timeout_s(settle_s), "the safe stance")
        _, qs = log.configurations(robot.joint_names)
        if not len(qs):
            raise ValueError("no /odom and /joint_states pair with one stamp arrived")
        return qs[-1]
    finally:
        log.close()


def replan_from(harness: Harness, grid: RebarGrid, footholds: list[Foothold], timeout_s: float):
    """``/plan`` from ``footholds`` to the grid's goal; the PlanTraversal response."""
    from rebar_msgs_py.srv import PlanTraversal

    from rebar_planner.nodes.conversions import foothold_to_msg

    request = PlanTraversal.Request(use_grid_poses=True, use_torso_path=False, timeout=timeout_s,
                                    start_footholds=[foothold_to_msg(f, grid) for f in footholds])
    return harness.call(PlanTraversal, PLAN_SERVICE, request, timeout_s=timeout_s + 30.0)


def restep_then_plan(robot: RobotModel, q: np.ndarray, plan: WholeBodyTrajectory,
                     p: RecoveryParameters) -> WholeBodyTrajectory:
    """From configuration ``q``: step displaced feet onto ``plan``'s first stance, hold it, then ``plan``."""
    feet = robot.foot_positions(q)
    crawl = CrawlParameters()
    restep = restep_reference(robot, q[0:3], stance_yaw(feet), feet, plan.foot_positions[0], plan.base_pose[0, 0:3],
                              p.restep_tolerance_m, crawl)
    return WholeBodyTrajectory.concatenate([restep, held_start(robot, plan, p.first_knot_hold_s)])


def execute_with_recovery(harness: Harness, trajectory: WholeBodyTrajectory, grid: RebarGrid, robot: RobotModel,
                          params: ex.ExecutionParameters | None = None, recovery: RecoveryParameters | None = None,
                          on_feedback=None, fall_limits: FallLimits | None = None) -> RecoveredExecution:
    """``execute_trajectory``; after each SLIPPED, re-plan from where the feet stand and execute that."""
    from rebar_planner.nodes.conversions import trajectory_from_msg

    p, r = params or ex.ExecutionParameters(), recovery or RecoveryParameters()
    out = RecoveredExecution(ex.execute_trajectory(harness, trajectory, grid, robot, p, on_feedback, fall_limits))
    while out.final.code == StopCode.SLIPPED and len(out.attempts) < r.max_recoveries:
        try:
            q = settled_configuration(harness, robot, r.stance_settle_s, p)
            footholds = list(footholds_under_feet(grid, robot.foot_positions(q), robot.config.foot_radius_m,
                                                  r.snap_gap_m))
        except (HarnessError, ex.ExecutionError, ValueError) as exc:
            out.error = f"no footholds to re-plan from: {exc}"
            return out
        attempt = RecoveryAttempt(footholds)
        out.attempts.append(attempt)
        asked = time.monotonic()
        try:
            response = replan_from(harness, grid, footholds, r.plan_timeout_s)
        except HarnessError as exc:
            out.error = f"/plan did not answer: {exc}"
            return out
        attempt.plan_wall_s = time.monotonic() - asked
        attempt.plan_status, attempt.plan_message = int(response.status), response.message
        if not response.success:
            out.error = f"/plan from the slipped stance failed (status {response.status}): {response.message}"
            return out
        goal = restep_then_plan(robot, q, trajectory_from_msg(response.trajectory), r)
        attempt.result = ex.execute_trajectory(harness, goal, grid, robot, p, on_feedback, fall_limits,
                                               from_current_state=True)
    if out.final.code == StopCode.SLIPPED and not out.error:
        out.error = f"still slipping after {len(out.attempts)} recoveries"
    return out

