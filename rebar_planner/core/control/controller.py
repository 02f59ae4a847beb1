"""The locomotion controller: estimator, 100 Hz MPC and 500 Hz WBC around a reference.

The estimator is the motion-capture complementary filter (core/control/estimator.py) or, with
``EstimatorParameters.use_motion_capture`` False, the kinematic-inertial Kalman filter (core/control/ekf.py).

Modes: idle (damping), tracking a reference (stand or execute), a safe stance and a safe stop.
The safe stance is entered when a stance foot slips (core/control/slip.py): the tracked reference is
left, any swinging foot is put down where the reference would have landed it, and the base stands over
the four feet, tracked by MPC + WBC as before, so a re-plan can start from there. The safe stop (zero
feed-forward, joint damping only) is entered on request, when the state goes stale for longer than the
watchdog timeout, or when the estimated base has fallen (core/control/fall.py). ``stop_code`` says why
tracking ended (core/control/outcome.py). Time is whatever clock the caller uses (sim or wall).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rebar_planner.core.control.ekf import KinematicInertialEstimator
from rebar_planner.core.control.estimator import EstimatorParameters, StateEstimator
from rebar_planner.core.control.fall import FallCheck, FallLimits, check_fall
from rebar_planner.core.control.friction import friction_demand
from rebar_planner.core.control.mpc import CentroidalMpc, CentroidalState, MpcParameters, MpcSolution
from rebar_planner.core.control.outcome import StopCode
from rebar_planner.core.control.reference import (
    CrawlParameters,
    Reference,
    safe_stance_reference,
    stand_reference_from_state,
)
from rebar_planner.core.control.slip import SlipDetector, SlipEvent, SlipLimits
from rebar_planner.core.control.threads import limit_blas_threads
from rebar_planner.core.control.wbc import WbcParameters, WbcSolution, WholeBodyController
from rebar_planner.core.params_doc import param
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.robot_io import JointCommand, SensorReading


def make_estimator(robot: RobotModel, params: EstimatorParameters | None = None
                   ) -> StateEstimator | KinematicInertialEstimator:
    """The estimator ``params`` selects: on motion capture (the paper's robot), or IMU + leg kinematics only."""
    params = params or EstimatorParameters()
    return StateEstimator(robot, params) if params.use_motion_capture else KinematicInertialEstimator(robot, params)


class ControllerMode(enum.Enum):
    """What the controller commands: damping (idle), the tracked reference, or damping after a stop."""

    IDLE = "idle"
    TRACKING = "tracking"
    SAFE_STANCE = "safe_stance"  # after a slip: four feet down, standing, tracked
    SAFE_STOP = "safe_stop"


# The controller node's parameters besides ControllerParameters' fields (nodes/controller.py): its file's other keys.
CONTROLLER_NODE_PARAMETERS = ("robot_file", "use_sim_time", "tf_period_s", "world_frame", "mpc", "wbc", "estimator")


@dataclass(frozen=True)
class ControllerParameters:
    """Rates, watchdog, fall limits and safe-stop gains."""

    mpc_period_s: float = param(0.01, "MPC period, s (100 Hz)", low=0.0)
    wbc_period_s: float = param(0.002, "WBC period and command step, s (500 Hz)", low=0.0)
    state_timeout_s: float = param(0.02, "watchdog: a state older than this enters the safe stop, s", low=0.0)
    # The node's second watchdog, on the wall clock: on sim time the clock stops with the sim (a killed sim sends
    # neither state nor /clock), so no state for this many wall seconds triggers the same safe stop (STATE_STALE).
    state_timeout_wall_s: float = param(
        1.0, "wall-clock watchdog: no state for this long enters the same safe stop (a killed sim stops sim time), s",
        low=0.0)
    safe_stop_kp: float = param(
        0.0, "safe stop joint stiffness toward the last measured joints, N m/rad (0: damping only)", low=0.0, live=True)
    safe_stop_kd: float = param(2.0, "safe stop joint damping, N m s/rad", low=0.0, live=True)
    stand_up_s: float = param(1.0, "duration of the stand-up reference, s", low=0.0, live=True)
    fallback_kp: float = param(20.0, "joint PD stiffness to the reference while the WBC QP is infeasible, N m/rad",
                               low=0.0, live=True)
    fallback_kd: float = param(1.0, "joint PD damping while the WBC QP is infeasible, N m s/rad", low=0.0, live=True)
    # The MPC's and WBC's friction cones (core/control/friction.py) widen to what the reference's own forces
    # use plus a headroom, up to this. 0.5 is above the TO's own cone (friction_coefficient 0.4, to_server.yaml):
    # no plan force is out of reach, and the sim's foot-bar friction (0.6) keeps a margin for a contact normal
    # tilted off a round bar's crest.
    max_reference_friction: float = param(
        0.5, "MPC/WBC friction cones widen to the reference's use + headroom, up to this", low=0.0, live=True)
    reference_friction_headroom: float = param(0.0, "friction added to the reference's own use", low=0.0, live=True)
    # Fall detection (core/control/fall.py) on the estimated base against the reference's, each tick while tracking:
    # beyond any of these the robot has fallen and the controller stops (inf switches one off). Tracked case1 plans
    # (test/data/plans) stay within 4 mm below, 0.04 rad and 39 mm of their reference (rigid feet: 11 mm, 0.05 rad,
    # 106 mm, upright); a standing robot shoved sideways for 0.1 s recovers from 135 N (0.125 m off) and falls
    # from 140 N, its base 0.15 m off about 0.3 s before it sinks 0.08 m.
    fall_height_drop_m: float = param(0.08, "fall: base this far below the reference's base height, m (.inf: off)",
                                      low=0.0, live=True)
    # plans tilt the base at most 0.25 rad
    fall_tilt_rad: float = param(0.6, "fall: base z-axis this far from the reference's, rad (.inf: off)",
                                 low=0.0, live=True)
    fall_position_error_m: float = param(0.15, "fall: base this far from the reference's base position, m (.inf: off)",
                                         low=0.0, live=True)
    # Slip detection (core/control/slip.py) while tracking: a settled stance foot this far from where its stance
    # began has slipped (inf: off); the controller then goes to its safe stance, each swinging foot put down in
    # safe_stance_swing_s over a bump of safe_stance_swing_height_m.
    slip_distance_m: float = param(0.015, "slip: a settled stance foot this far from where it stood, m (.inf: off)",
                                   low=0.0, live=True)
    slip_settle_s: float = param(0.05, "stance time before a foot's position is taken as where it stands, s",
                                 low=0.0, live=True)
    safe_stance_swing_s: float = param(0.3, "after a slip, each swinging foot is put down within this, s",
                                       low=0.0, live=True)
    safe_stance_swing_height_m: float = param(0.02, "after a slip, swing bump height of the feet put down, m",
                                              low=0.0, live=True)

    def __post_init__(self) -> None:
        """Refuse fall and slip limits that are not positive (inf switches one off)."""
        _ = self.fall_limits  # FallLimits refuses a limit that is not positive
        _ = self.slip_limits

    @property
    def slip_limits(self) -> SlipLimits:
        """The slip detector's limits."""
        return SlipLimits(self.slip_distance_m, self.slip_settle_s)

    @property
    def fall_limits(self) -> FallLimits:
        """The fall detector's limits."""
        return FallLimits(self.fall_height_drop_m, self.fall_tilt_rad, self.fall_position_error_m)


@dataclass
class TickResult:
    """One controller tick: the command and what produced it."""

    command: JointCommand
    mode: ControllerMode
    reference_time_s: float
    base_position_error_m: float
    wbc: WbcSolution | None = None
    mpc: MpcSolution | None = None
    qp_fallback: bool = False  # the WBC QP failed: the fallback joint PD held the reference


class LocomotionController:
    """Tracks a Reference with MPC + WBC on estimated state; owns the mode and the watchdog."""

    def __init__(self, robot: RobotModel, params: ControllerParameters | None = None,
                 mpc_params: MpcParameters | None = None, wbc_params: WbcParameters | None = None,
                 estimator_params: EstimatorParameters | None = None) -> None:
        self.robot = robot
        self.p = params or ControllerParameters()
        limit_blas_threads(1)
        self.estimator = make_estimator(robot, estimator_params)
        wbc_params = wbc_params or WbcParameters(control_period_s=self.p.wbc_period_s)
        self.wbc = WholeBodyController(robot, wbc_params)
        q0 = robot.configuration(np.zeros(3), 0.0)
        pin.ccrba(robot.model, robot.data, q0, np.zeros(robot.nv))
        self.mpc = CentroidalMpc(robot.mass_kg, robot.data.Ig.inertia.copy(), mpc_params)
        self.mode = ControllerMode.IDLE
        self.reference: Reference | None = None
        self.reference_start_s = 0.0
        self.last_state_s: float | None = None
        self.stop_reason = ""
        self.stop_code: StopCode | None = None  # why the last safe stop was entered; None while never stopped
        self.last_fall_check: FallCheck | None = None  # the latest tick's fall check while tracking
        self._fall_limits = self.p.fall_limits
        self.slip = SlipDetector(self.p.slip_limits)
        self.last_slip: SlipEvent | None = None  # the slip that ended the last tracked reference
        self._q: np.ndarray | None = None
        self._v: np.ndarray | None = None
        self._last_mpc_s = -np.inf
        self._mpc: MpcSolution | None = None
        self._last_good_effort = np.zeros(robot.nj)

    def retune(self, params: ControllerParameters | None = None, mpc_params: MpcParameters | None = None,
               wbc_params: WbcParameters | None = None) -> None:
        """Use new gains, weights and limits from the next tick on (a live parameter change): the MPC and WBC
        are rebuilt with them, keeping the friction cones the current reference widened them to."""
        if params is not None:
            if params.wbc_period_s != self.p.wbc_period_s:
                raise ValueError("wbc_period_s cannot change while the controller runs")
            self.p = params
            self._fall_limits = params.fall_limits
            self.slip.limits = params.slip_limits
        if wbc_params is not None:
            friction = self.wbc.friction
            self.wbc = WholeBodyController(self.robot, wbc_params)
            self.wbc.set_friction(max(friction, wbc_params.friction))
        if mpc_params is not None:
            friction = self.mpc.friction
            self.mpc = CentroidalMpc(self.mpc.mass_kg, self.mpc.inertia_body, mpc_params)
            self.mpc.set_friction(max(friction, mpc_params.friction))
            self._mpc = None  # re-solve at the next tick with the new weights

    # ------------------------------------------------------------------ inputs
    def update_state(self, reading: SensorReading, now_s: float | None = None) -> None:
        """Fuse a new sensor reading (stamped with ``reading.time_s``)."""
        stance = self._planned_contact(reading.time_s)
        self._q, self._v = self.estimator.update(reading, stance)
        self.last_state_s = reading.time_s if now_s is None else now_s

    def execute(self, reference: Reference, now_s: float) -> None:
        """Start tracking ``reference`` from its beginning at time ``now_s``."""
        self.reference = reference
        self.reference_start_s = now_s
        demand = friction_demand(reference.forces)
        demand = min(demand + self.p.reference_friction_headroom, self.p.max_reference_friction) if demand else 0.0
        self.wbc.set_friction(max(self.wbc.p.friction, demand))
        self.mpc.set_friction(max(self.mpc.p.friction, demand))
        self._last_mpc_s = -np.inf
        self.mode = ControllerMode.TRACKING
        self.stop_reason = ""
        self.stop_code = None
        self.last_fall_check = None
        self.last_slip = None
        self.slip.reset()

    def stand(self, now_s: float, params: CrawlParameters | None = None) -> None:
        """Rise (or settle) to the nominal height above the feet where they stand now."""
        if self._q is None:
            raise RuntimeError("stand: no state received yet")
        feet = self.robot.foot_positions(self._q)
        yaw = float(pin.rpy.matrixToRpy(pin.Quaternion(self._q[6], *self._q[3:6]).matrix())[2])
        p = params or CrawlParameters(stand_up_s=self.p.stand_up_s)
        self.execute(Reference(stand_reference_from_state(self.robot, self._q[0:3], yaw, feet, p), self.robot), now_s)

    def stop(self, reason: str = "stop requested", code: StopCode = StopCode.STOP_REQUESTED) -> None:
        """Safe stop: zero feed-forward, damping only; ``code`` is the typed reason, ``reason`` its words."""
        self.mode = ControllerMode.SAFE_STOP
        self.stop_reason = reason
        self.stop_code = code

    # ------------------------------------------------------------------ output
    def reference_time(self, now_s: float) -> float:
        return now_s - self.reference_start_s

    def finished(self, now_s: float) -> bool:
        return self.reference is not None and self.reference_time(now_s) >= self.reference.duration_s

    @property
    def follows_reference(self) -> bool:
        """Tracking a reference: the goal's (TRACKING) or the safe stance after a slip."""
        return self.mode in (ControllerMode.TRACKING, ControllerMode.SAFE_STANCE)

    def tick(self, now_s: float) -> TickResult:
        """The command for ``now_s``: WBC every call, MPC when its period has elapsed."""
        if self.follows_reference and self.is_stale(now_s):
            self.stop(f"state stale: last at {self.last_state_s}, now {now_s:.3f} s", StopCode.STATE_STALE)
        if not self.follows_reference or self.reference is None or self._q is None:
            return TickResult(self.safe_command(), self.mode, 0.0, float("nan"))
        t_ref = self.reference_time(now_s)
        ref = self.reference.sample(t_ref)
        q, v = self._q, self._v
        rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().matrix()
        self.last_fall_check = check_fall(q[0:3], rotation, ref.base_position, ref.base_rotation, self._fall_limits)
        if self.last_fall_check.fell:  # tracking a fallen robot only flails: damp it instead
            self.stop(f"fell: {self.last_fall_check.describe()}", StopCode.FELL)
            return TickResult(self.safe_command(), self.mode, t_ref, self.last_fall_check.position_error_m)
        if self.mode == ControllerMode.TRACKING:
            slip = self.slip.update(t_ref, ref.contact, self.robot.foot_positions(q))
            if slip is not None:
                self._enter_safe_stance(slip, t_ref, now_s)
                t_ref, ref = 0.0, self.reference.sample(0.0)
        if now_s - self._last_mpc_s >= self.p.mpc_period_s - 1e-9 or self._mpc is None:
            self._mpc = self.mpc.solve(self._centroidal_state(q, v), self.reference, t_ref)
            self._last_mpc_s = now_s
        solution = self.wbc.solve(q, v, ref, self._mpc.forces, ref.contact)
        command = solution.command
        solved = solution.solved
        if solved:
            self._last_good_effort = command.effort.copy()
        else:  # keep the last feasible torques and hold the reference joints until the QP recovers
            nj = self.robot.nj
            command = JointCommand(position=ref.joint_positions.copy(), velocity=ref.joint_velocities.copy(),
                                   effort=self._last_good_effort.copy(), kp=np.full(nj, self.p.fallback_kp),
                                   kd=np.full(nj, self.p.fallback_kd))
        error = float(np.linalg.norm(ref.base_position - q[0:3]))
        return TickResult(command, self.mode, t_ref, error, solution, self._mpc, qp_fallback=not solved)

    @property
    def estimated_configuration(self) -> np.ndarray | None:
        """The estimated pinocchio configuration (base xyz, quaternion xyzw, joints); None before a state."""
        return self._q

    def _enter_safe_stance(self, slip: SlipEvent, t_ref: float, now_s: float) -> None:
        """Leave the reference for the safe stance: swinging feet down where they would land, then stand."""
        q = self._q
        contact = self.reference.contact_at(t_ref)
        feet = self.robot.foot_positions(q)
        landings = {}
        for leg in np.flatnonzero(~contact):
            target = self.reference.next_touchdown(int(leg), t_ref)
            landings[int(leg)] = target if target is not None else feet[leg]
        yaw = float(pin.rpy.matrixToRpy(pin.Quaternion(q[6], *q[3:6]).matrix())[2])
        stance = safe_stance_reference(self.robot, q[0:3], yaw, feet, landings, self.p.safe_stance_swing_s,
                                       self.p.safe_stance_swing_height_m, CrawlParameters(stand_up_s=self.p.stand_up_s))
        self.reference = Reference(stance, self.robot)
        self.reference_start_s = now_s
        self._last_mpc_s = -np.inf  # plan forces for the new reference on this tick
        self.mode = ControllerMode.SAFE_STANCE
        self.last_slip = slip
        self.stop_code = StopCode.SLIPPED
        self.stop_reason = slip.describe(self.robot.legs)

    def restart_watchdog(self, now_s: float) -> None:
        """Count state age from ``now_s``: after work that blocked the caller (building a reference)."""
        if self.last_state_s is not None:
            self.last_state_s = max(self.last_state_s, now_s)

    def is_stale(self, now_s: float) -> bool:
        return self.last_state_s is None or now_s - self.last_state_s > self.p.state_timeout_s + 1e-9

    def safe_command(self) -> JointCommand:
        nj = self.robot.nj
        hold = self.estimator.joints.copy()
        return JointCommand(position=hold, velocity=np.zeros(nj), effort=np.zeros(nj),
                            kp=np.full(nj, self.p.safe_stop_kp), kd=np.full(nj, self.p.safe_stop_kd))

    def _planned_contact(self, time_s: float) -> np.ndarray:
        if self.follows_reference and self.reference is not None:
            return self.reference.contact_at(self.reference_time(time_s))
        return np.ones(4, dtype=bool)

    def _centroidal_state(self, q: np.ndarray, v: np.ndarray) -> CentroidalState:
        model, data = self.robot.model, self.robot.data
        com = pin.centerOfMass(model, data, q, v).copy()
        rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().matrix()
        return CentroidalState(rpy=pin.rpy.matrixToRpy(rotation), com=com, angular_velocity=rotation @ v[3:6],
                               com_velocity=data.vcom[0].copy())
