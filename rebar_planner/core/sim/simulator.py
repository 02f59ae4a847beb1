"""A torque-level MuJoCo simulator of the robot on the rebar grid (docs/architecture.md, execution).

Joint commands follow the JointCommand message: ``effort = tau_ff + kp (q_des - q) +
kd (dq_des - dq)``, clamped to the effort limits and re-evaluated at every physics step.
A command takes effect ``latency_s`` of sim time after it was set (the robot's command and
state transport delay as one round-trip figure); until then the previous one is held.
Sensors: joint encoders, an IMU at the base (orientation, angular velocity, linear
acceleration) and a motion-capture base pose and twist, each with optional seeded noise.
Disturbances: a push (an external force on the base for a while) and a slip (one foot's sliding
friction scaled for a while; ``RebarSim.slip`` says how it gets past MuJoCo's friction mixing).
Configurations use pinocchio's convention (quaternion x y z w, base twist in the base frame).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
from numbers import Integral

import mujoco
import numpy as np
import pinocchio as pin

from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.robot_io import JointCommand, SensorReading
from rebar_planner.core.sim.parameters import SimParameters
from rebar_planner.core.sim.world import build_world

_TIME_SLACK_S = 1e-12  # a disturbance that ends at t is over at a step starting within this of t (float sums)


@dataclass(frozen=True)
class _GeomContact:
    """A geom's own contact parameters, kept to be restored after a slip."""

    friction: np.ndarray  # (3,) sliding, torsional (m), rolling (m)
    priority: int
    condim: int
    solref: np.ndarray
    solimp: np.ndarray

    @classmethod
    def of(cls, model: mujoco.MjModel, geom: int) -> _GeomContact:
        """The contact parameters of ``geom`` in ``model`` now."""
        return cls(model.geom_friction[geom].copy(), int(model.geom_priority[geom]), int(model.geom_condim[geom]),
                   model.geom_solref[geom].copy(), model.geom_solimp[geom].copy())

    def apply(self, model: mujoco.MjModel, geom: int) -> None:
        """Give ``geom`` these contact parameters."""
        model.geom_friction[geom] = self.friction
        model.geom_priority[geom] = self.priority
        model.geom_condim[geom] = self.condim
        model.geom_solref[geom] = self.solref
        model.geom_solimp[geom] = self.solimp


class RebarSim:
    """MuJoCo world of one robot on one grid; advance it with commands, read its sensors."""

    def __init__(self, robot: RobotModel, grid: RebarGrid, params: SimParameters | None = None) -> None:
        self.robot = robot
        self.grid = grid
        self.params = params or SimParameters()
        self.model, self.index = build_world(robot, grid, self.params)
        self.data = mujoco.MjData(self.model)
        self.rng = np.random.default_rng(self.params.seed)
        self.command = JointCommand.zero(robot.nj)  # the one in effect now
        self._pending: deque[tuple[float, JointCommand]] = deque()  # (sim time it takes effect s, command), FIFO
        self._applied = np.zeros(robot.nj)
        self._command_set_s: float | None = None  # sim time of the newest set_command since the reset
        self.command_timed_out_at_s: float | None = None  # when the command watchdog last switched to damping
        self.command_timeouts = 0  # times it did
        self._push_force = np.zeros(3)
        self._push_until_s = -np.inf
        self._slips: dict[int, tuple[float, _GeomContact]] = {}  # leg -> (sim time it ends s, the foot's own)
        self._sensor = {name: self.model.sensor(name) for name in ("imu_quat", "imu_gyro", "imu_accel")}
        self.reset(robot.nominal_configuration(grid.start.x, grid.start.y, grid.start.yaw))

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def reset(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Place the robot at pinocchio configuration ``q`` (velocity ``v``, default zero); time restarts at 0."""
        mujoco.mj_resetData(self.model, self.data)
        q = np.asarray(q, dtype=float)
        v = np.zeros(self.robot.nv) if v is None else np.asarray(v, dtype=float)
        if q.shape != (self.robot.nq,) or v.shape != (self.robot.nv,) or not (np.all(np.isfinite(q))
                                                                               and np.all(np.isfinite(v))):
            raise ValueError(f"reset needs finite q ({self.robot.nq},) and v ({self.robot.nv},), got {q.shape}, "
                             f"{v.shape}")
        rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().matrix()
        self.data.qpos[0:3] = q[0:3]
        self.data.qpos[3:7] = [q[6], q[3], q[4], q[5]]
        self.data.qpos[self.index.qpos_of_joint] = q[7:]
        self.data.qvel[0:3] = rotation @ v[0:3]
        self.data.qvel[3:6] = v[3:6]
        self.data.qvel[self.index.dof_of_joint] = v[6:]
        self.command = JointCommand.zero(self.robot.nj)
        self._pending.clear()
        self._command_set_s, self.command_timed_out_at_s = None, None
        self._push_until_s = -np.inf
        self._end_slips(everything=True)
        mujoco.mj_forward(self.model, self.data)

    def set_command(self, command: JointCommand) -> None:
        """Hold ``command`` from ``latency_s`` from now until the next one (a zero-order hold, like a joint driver)."""
        for name in ("position", "velocity", "effort", "kp", "kd"):
            value = np.asarray(getattr(command, name), dtype=float)
            if value.shape != (self.robot.nj,) or not np.all(np.isfinite(value)):
                raise ValueError(f"joint command {name}: expected {self.robot.nj} finite values, got {value}")
        self._command_set_s, self.command_timed_out_at_s = self.time_s, None
        if self.params.latency_steps == 0:
            self.command = command
        else:
            self._pending.append((self.time_s + self.params.latency_s, command))

    @property
    def command_set_s(self) -> float | None:
        """Sim time the newest command arrived since the reset (None: none yet)."""
        return self._command_set_s

    @property
    def command_timed_out(self) -> bool:
        """Whether the joint drivers are on the watchdog's damping (no command for ``command_timeout_s``)."""
        return self.command_timed_out_at_s is not None

    def check_command_timeout(self) -> bool:
        """The joint drivers' watchdog, for a caller that steps without waiting for commands (the sim node in real
        time) to run before each step: once the newest command is older than ``command_timeout_s`` (sim time), hold
        damping only. True when it switched now. A plain RebarSim is a zero-order hold and never checks by itself."""
        timeout_s = self.params.command_timeout_s
        if timeout_s <= 0.0 or self._command_set_s is None or self.command_timed_out:
            return False
        if self.time_s - self._command_set_s > timeout_s + 0.5 * self.params.timestep_s:
            nj = self.robot.nj
            self.command = replace(JointCommand.zero(nj), kd=np.full(nj, self.params.command_timeout_kd_n_m_s_rad))
            self._pending.clear()
            self.command_timed_out_at_s = self.time_s
            self.command_timeouts += 1
            return True
        return False

    def _take_due_command(self) -> None:
        """Make the newest pending command whose time has come the one in effect (half a step of float slack)."""
        due_by_s = self.time_s + 0.5 * self.params.timestep_s
        while self._pending and self._pending[0][0] <= due_by_s:
            self.command = self._pending.popleft()[1]

    def push(self, force_n: np.ndarray, duration_s: float) -> None:
        """Apply an external force (N, world frame) at the base origin for ``duration_s`` from now."""
        force = np.asarray(force_n, dtype=float)
        if force.shape != (3,) or not np.all(np.isfinite(force)) or not np.isfinite(duration_s) or duration_s < 0:
            raise ValueError(f"push: need a finite 3-vector force and a duration >= 0, got {force}, {duration_s}")
        self._push_force = force
        self._push_until_s = self.time_s + duration_s

    def slip(self, leg: int, duration_s: float, friction_scale: float) -> None:
        """Scale foot ``leg``'s sliding friction by ``friction_scale`` for ``duration_s`` from now, then restore it.

        ``leg`` is an index in the robot's leg order; a reset restores the foot too, and a new slip of the same
        foot replaces the running one. MuJoCo gives a contact of two geoms of equal priority the larger of their
        frictions, so scaling the foot geom's own coefficient alone would change nothing: for the slip the foot
        geom takes a priority above the world's, with the friction, condim, solref and solimp the mixed contact
        had (MuJoCo's rules, against the world geoms, which share one set), its sliding coefficient scaled.
        Nothing but that coefficient changes.
        """
        n_legs = len(self.index.foot_geoms)
        if isinstance(leg, bool) or not isinstance(leg, Integral) or not 0 <= leg < n_legs:
            raise ValueError(f"slip: leg must be an integer index in [0, {n_legs}) (legs {list(self.robot.legs)}), "
                             f"got {leg!r}")
        if not (np.isfinite(duration_s) and duration_s > 0.0):
            raise ValueError(f"slip: duration_s must be a finite number > 0, got {duration_s}")
        if not (np.isfinite(friction_scale) and 0.0 <= friction_scale <= 1.0):
            raise ValueError(f"slip: friction_scale must be in [0, 1], got {friction_scale}")
        leg = int(leg)
        geom = int(self.index.foot_geoms[leg])
        if leg in self._slips:
            self._slips.pop(leg)[1].apply(self.model, geom)
        own = _GeomContact.of(self.model, geom)
        slipping = self._mixed_with_world(geom, own)
        slipping.friction[0] *= friction_scale
        slipping.apply(self.model, geom)
        self._slips[leg] = (self.time_s + duration_s, own)

    def _mixed_with_world(self, geom: int, foot: _GeomContact) -> _GeomContact:
        """Contact parameters for foot geom ``geom`` that reproduce its mixed contact with a world geom.

        MuJoCo mixes two geoms of equal priority (friction and condim: the larger; solref and solimp: weighted
        by solmix); the result is returned as the foot's own, at a priority above the world's.
        """
        world = sorted(self.index.world_geoms)
        m = self.model
        shared = [m.geom_friction[world], m.geom_priority[world], m.geom_condim[world], m.geom_solref[world],
                  m.geom_solimp[world], m.geom_solmix[world]]
        if any(np.ptp(np.asarray(values, dtype=float), axis=0).max() > 0.0 for values in shared):
            raise ValueError("slip: the world geoms differ in their contact parameters; one foot parameter set "
                             "cannot reproduce each of its contacts")
        w = world[0]
        if m.geom_priority[w] != foot.priority:
            raise ValueError(f"slip: the foot geom's priority {foot.priority} differs from the world's "
                             f"{m.geom_priority[w]}; its contacts do not mix")
        foot_mix, world_mix = float(m.geom_solmix[geom]), float(m.geom_solmix[w])
        if foot_mix >= mujoco.mjMINVAL and world_mix >= mujoco.mjMINVAL:
            mix = foot_mix / (foot_mix + world_mix)
        elif foot_mix < mujoco.mjMINVAL and world_mix < mujoco.mjMINVAL:
            mix = 0.5
        else:
            mix = 0.0 if foot_mix < mujoco.mjMINVAL else 1.0
        if foot.solref[0] > 0.0 and m.geom_solref[w][0] > 0.0:
            solref = mix * foot.solref + (1.0 - mix) * m.geom_solref[w]
        else:
            solref = np.minimum(foot.solref, m.geom_solref[w])
        return _GeomContact(np.maximum(foot.friction, m.geom_friction[w]), int(m.geom_priority[w]) + 1,
                            max(foot.condim, int(m.geom_condim[w])), solref,
                            mix * foot.solimp + (1.0 - mix) * m.geom_solimp[w])

    def _end_slips(self, everything: bool = False) -> None:
        """Give every foot whose slip is over (or, with ``everything``, every foot) its own contact back."""
        for leg, (until_s, own) in list(self._slips.items()):
            if everything or self.time_s >= until_s - _TIME_SLACK_S:
                own.apply(self.model, int(self.index.foot_geoms[leg]))
                del self._slips[leg]

    def slipping_legs(self) -> list[int]:
        """Indices (robot leg order) of the feet slipping now."""
        return sorted(self._slips)

    def step(self) -> None:
        """One physics step with the held command re-evaluated on the current joint state."""
        self._take_due_command()
        self._end_slips()
        q = self.data.qpos[self.index.qpos_of_joint]
        dq = self.data.qvel[self.index.dof_of_joint]
        self._applied = self.command.torques(q, dq, self.robot.effort_limits)
        self.data.ctrl[self.index.actuator_of_joint] = self._applied
        self.data.xfrc_applied[self.index.root_body, :] = 0.0
        if self.time_s < self._push_until_s - _TIME_SLACK_S:
            self.data.xfrc_applied[self.index.root_body, 0:3] = self._push_force
        mujoco.mj_step(self.model, self.data)

    def advance(self, duration_s: float | None = None) -> None:
        """Advance by ``duration_s`` (default: one control period)."""
        steps = self.params.substeps if duration_s is None else round(duration_s / self.params.timestep_s)
        for _ in range(steps):
            self.step()

    # ------------------------------------------------------------------ ground truth and sensors
    def configuration(self) -> tuple[np.ndarray, np.ndarray]:
        """True pinocchio (q, v): base twist in the base frame."""
        q = np.empty(self.robot.nq)
        v = np.empty(self.robot.nv)
        w, x, y, z = self.data.qpos[3:7]
        q[0:3] = self.data.qpos[0:3]
        q[3:7] = [x, y, z, w]
        q[7:] = self.data.qpos[self.index.qpos_of_joint]
        rotation = pin.Quaternion(w, x, y, z).matrix()
        v[0:3] = rotation.T @ self.data.qvel[0:3]
        v[3:6] = self.data.qvel[3:6]
        v[6:] = self.data.qvel[self.index.dof_of_joint]
        return q, v

    def foot_contacts(self) -> np.ndarray:
        """(4,) bool: which foot spheres touch the world now, leg order."""
        touching = np.zeros(len(self.index.foot_geoms), dtype=bool)
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            for leg, geom in enumerate(self.index.foot_geoms):
                if geom in (contact.geom1, contact.geom2):
                    touching[leg] = True
        return touching

    def foot_contact_geoms(self) -> list[set[str]]:
        """Names of the world geoms each foot touches now (e.g. ``bar_12``), leg order."""
        names: list[set[str]] = [set() for _ in self.index.foot_geoms]
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            for leg, geom in enumerate(self.index.foot_geoms):
                if geom == contact.geom1:
                    names[leg].add(self.model.geom(contact.geom2).name)
                elif geom == contact.geom2:
                    names[leg].add(self.model.geom(contact.geom1).name)
        return names

    def read_sensors(self) -> SensorReading:
        """Sensor values now, with the configured noise (seeded)."""
        p = self.params
        q, v = self.configuration()
        nj = self.robot.nj
        imu_quat_wxyz = self._read("imu_quat")
        orientation = _perturb_quaternion(np.array([*imu_quat_wxyz[1:], imu_quat_wxyz[0]]),
                                          p.noise_orientation_rad, self.rng)
        mocap_quat = _perturb_quaternion(q[3:7].copy(), p.noise_mocap_orientation_rad, self.rng)
        return SensorReading(
            time_s=self.time_s,
            joint_positions=q[7:] + self._noise(p.noise_joint_position_rad, nj),
            joint_velocities=v[6:] + self._noise(p.noise_joint_velocity_rad_s, nj),
            joint_efforts=self._applied.copy(),
            imu_orientation=orientation,
            imu_angular_velocity=self._read("imu_gyro") + self._noise(p.noise_gyro_rad_s, 3),
            imu_linear_acceleration=self._read("imu_accel") + self._noise(p.noise_accelerometer_m_s2, 3),
            base_position=q[0:3] + self._noise(p.noise_mocap_position_m, 3),
            base_orientation=mocap_quat,
            base_linear_velocity=self.data.qvel[0:3].copy(),
            base_angular_velocity=v[3:6].copy(),
        )

    def _read(self, name: str) -> np.ndarray:
        sensor = self._sensor[name]
        return self.data.sensordata[sensor.adr[0]:sensor.adr[0] + sensor.dim[0]].copy()

    def _noise(self, std: float, n: int) -> np.ndarray:
        return self.rng.normal(0.0, std, n) if std > 0.0 else np.zeros(n)


def _perturb_quaternion(quat_xyzw: np.ndarray, std_rad: float, rng: np.random.Generator) -> np.ndarray:
    if std_rad <= 0.0:
        return quat_xyzw
    delta = pin.exp3(rng.normal(0.0, std_rad, 3))
    rotation = pin.Quaternion(quat_xyzw[3], *quat_xyzw[:3]).matrix() @ delta
    return pin.Quaternion(rotation).coeffs().copy()
