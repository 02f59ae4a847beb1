"""The closed loop in one process: simulator and controller in lockstep, recorded as arrays.

Each control period the controller reads the sensors, computes one command, and the
simulator advances by exactly that period: deterministic, and what the two nodes do over
DDS in lockstep mode. The record feeds the tracking report (core/tracking.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from rebar_planner.core.control.controller import ControllerMode, LocomotionController, TickResult
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.robot_io import JointCommand, SensorReading


class LockstepSimulator(Protocol):
    """What the loop needs of a simulator (core/sim/simulator.py RebarSim has it): control code does not import
    MuJoCo."""

    robot: RobotModel
    params: Any  # with control_period_s (s)

    @property
    def time_s(self) -> float: ...

    def read_sensors(self) -> SensorReading: ...

    def set_command(self, command: JointCommand) -> None: ...

    def advance(self) -> None: ...

    def configuration(self) -> tuple[np.ndarray, np.ndarray]: ...

    def foot_contacts(self) -> np.ndarray: ...


@dataclass
class LoopRecord:
    """Arrays recorded at every control period (leg order FL FR RL RR)."""

    time_s: list[float] = field(default_factory=list)
    base_position: list[np.ndarray] = field(default_factory=list)  # true (simulator)
    base_quat: list[np.ndarray] = field(default_factory=list)
    reference_base_position: list[np.ndarray] = field(default_factory=list)
    reference_base_quat: list[np.ndarray] = field(default_factory=list)
    foot_positions: list[np.ndarray] = field(default_factory=list)
    reference_foot_positions: list[np.ndarray] = field(default_factory=list)
    planned_contact: list[np.ndarray] = field(default_factory=list)
    measured_contact: list[np.ndarray] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)
    wbc_status: list[str] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.array(v) for k, v in self.__dict__.items()}


def run_lockstep(sim: LockstepSimulator, controller: LocomotionController, duration_s: float,
                 record: LoopRecord | None = None, deliver_state: Callable[[float], bool] | None = None,
                 on_tick: Callable[[float, TickResult], None] | None = None, keep_record: bool = True) -> LoopRecord:
    """Run sim + controller for ``duration_s``; ``deliver_state(t)`` False withholds the state (watchdog tests).

    ``keep_record=False`` records nothing (timing runs).
    """
    record = record or LoopRecord()
    period = sim.params.control_period_s
    steps = round(duration_s / period)
    for _ in range(steps):
        now = sim.time_s
        if deliver_state is None or deliver_state(now):
            controller.update_state(sim.read_sensors())
        result = controller.tick(now)
        sim.set_command(result.command)
        if on_tick is not None:
            on_tick(now, result)
        if not keep_record:
            sim.advance()
            continue
        q, _ = sim.configuration()
        record.time_s.append(now)
        record.base_position.append(q[0:3].copy())
        record.base_quat.append(q[3:7].copy())
        record.foot_positions.append(sim.robot.foot_positions(q))
        record.measured_contact.append(sim.foot_contacts())
        record.mode.append(result.mode.value)
        record.wbc_status.append(result.wbc.status if result.wbc else "")
        if controller.reference is not None and result.mode in (ControllerMode.TRACKING, ControllerMode.SAFE_STANCE):
            ref = controller.reference.sample(result.reference_time_s)
            record.reference_base_position.append(ref.base_position)
            record.reference_base_quat.append(_quat(ref.base_rotation))
            record.reference_foot_positions.append(ref.foot_positions)
            record.planned_contact.append(ref.contact)
        else:
            record.reference_base_position.append(np.full(3, np.nan))
            record.reference_base_quat.append(np.full(4, np.nan))
            record.reference_foot_positions.append(np.full((4, 3), np.nan))
            record.planned_contact.append(np.ones(4, dtype=bool))
        sim.advance()
    return record


def _quat(rotation: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return pin.Quaternion(rotation).coeffs().copy()
