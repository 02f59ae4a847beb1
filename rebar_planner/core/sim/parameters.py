"""Simulator parameters: defaults, and loading from a ROS 2 ``ros__parameters`` YAML file."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from rebar_planner.core.params_doc import param
from rebar_planner.core.params_file import load_parameters

T = TypeVar("T")
_MULTIPLE_TOLERANCE = 1e-9  # how far a ratio of durations may be from an integer and still count as a multiple
SIM_NODE_PARAMETERS = ("robot_file", "lockstep", "real_time_factor", "reset_configuration", "use_sim_time")


@dataclass(frozen=True)
class SimParameters:
    """MuJoCo world and sensor settings (the tracking experiment, paper Fig. 8c; docs/parameters.md)."""

    timestep_s: float = param(0.001, "MuJoCo physics step, s", low=0.0)
    control_period_s: float = param(0.002, "one WBC tick: lockstep advances by this much, s", low=0.0)
    friction: float = param(0.6, "foot-bar Coulomb friction coefficient", low=0.0)
    torsional_friction_m: float = param(0.005, "MuJoCo torsional friction length, m", low=0.0)
    rolling_friction_m: float = param(0.02, "rolling resistance length (foot_condim 6 only), m", low=0.0)
    foot_condim: int = param(6, "MuJoCo contact dimensionality of the feet: 1, 3, 4 or 6", low=1, high=6)
    # How a foot sphere hangs on its calf: "ball" (a damped ball joint at its centre, so with rolling friction the
    # contact holds while the calf turns) or "fixed" (the URDF's rigid sphere: it rolls with the calf, its centre
    # moving by radius x rotation, 7-18 mm across a cross bar over one stance of a case1 plan).
    foot_joint: str = param("ball", "ball: a damped ball joint at the foot centre; fixed: the URDF's rigid sphere",
                            choices=("ball", "fixed"))
    foot_joint_damping_n_m_s_rad: float = param(0.01, "damping of the foot ball joint, N m s/rad", low=0.0)
    # keeps the light sphere's own rotation numerically stable
    foot_joint_armature_kg_m2: float = param(1e-5, "armature of the foot ball joint, kg m^2", low=0.0)
    contact_time_constant_s: float = param(0.004, "MuJoCo solref time constant of the foot contacts, s", low=0.0)
    # MuJoCo solimp of the foot contacts: impedance from contact_dmin to contact_dmax over contact_width_m of
    # penetration. Near 1 the contact is hard: a loaded foot sinks less into a thin bar.
    contact_dmin: float = param(0.9, "MuJoCo solimp dmin of the foot contacts", low=0.0, high=1.0)
    contact_dmax: float = param(0.95, "MuJoCo solimp dmax of the foot contacts", low=0.0, high=1.0)
    contact_width_m: float = param(0.001, "MuJoCo solimp width of the foot contacts, m", low=0.0)
    impratio: float = param(10.0, "MuJoCo elliptic-cone friction-to-normal impedance ratio", low=0.0)
    noslip_iterations: int = param(2, "MuJoCo no-slip solver iterations", low=0)
    floor_gap_m: float = param(0.0, "floor top this far below the lower bar layer's bottom, m")
    seed: int = param(0, "sensor noise seed", low=0)
    noise_joint_position_rad: float = param(0.0, "joint position noise std, rad", low=0.0)
    noise_joint_velocity_rad_s: float = param(0.0, "joint velocity noise std, rad/s", low=0.0)
    noise_gyro_rad_s: float = param(0.0, "gyro noise std, rad/s", low=0.0)
    noise_accelerometer_m_s2: float = param(0.0, "accelerometer noise std, m/s^2", low=0.0)
    noise_orientation_rad: float = param(0.0, "IMU orientation noise std, rad", low=0.0)
    noise_mocap_position_m: float = param(0.0, "motion-capture position noise std, m", low=0.0)
    noise_mocap_orientation_rad: float = param(0.0, "motion-capture orientation noise std, rad", low=0.0)
    # Command + state transport delay as one round-trip figure: a joint command takes effect this much sim time
    # after it was set. A multiple of timestep_s; 0: at the next physics step.
    latency_s: float = param(0.0, "command + state transport delay (a multiple of timestep_s), s", low=0.0)
    # Model mismatch: the MuJoCo trunk's mass and inertia scaled, and a point payload rigidly attached to the trunk
    # at payload_position_m (trunk frame). The controller keeps the URDF's model, so the sim's robot differs from it.
    base_mass_scale: float = param(1.0, "model mismatch: the trunk's mass times this", low=0.0)
    base_inertia_scale: float = param(1.0, "model mismatch: the trunk's rotational inertia times this", low=0.0)
    payload_kg: float = param(0.0, "point mass welded to the trunk, unknown to the controller, kg", low=0.0)
    payload_position_m: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), "payload position in the trunk frame, m (x, y, z)")
    # Command watchdog of the joint drivers (RebarSim.check_command_timeout, run by the sim node before each
    # real-time step): once a controller has commanded, no new command for this much sim time (a controller that
    # died) switches them to damping only, command_timeout_kd_n_m_s_rad with no stiffness and no feed-forward
    # effort, until the next command; 0: off. A lockstep sim only steps on commands.
    command_timeout_s: float = param(
        0.1, "command watchdog: this much sim time without a command puts the joints on damping only, s (0: off)",
        low=0.0)
    command_timeout_kd_n_m_s_rad: float = param(2.0, "joint damping after a command timeout, N m s/rad", low=0.0)

    def __post_init__(self) -> None:
        """Refuse settings MuJoCo or the joint driver cannot honour; lists (YAML, ROS) become tuples."""
        try:
            position = tuple(float(x) for x in self.payload_position_m)
        except (TypeError, ValueError):
            position = ()
        if len(position) != 3 or not all(math.isfinite(x) for x in position):
            raise ValueError(f"payload_position_m must be 3 finite numbers (m, trunk frame), got "
                             f"{self.payload_position_m!r}")
        object.__setattr__(self, "payload_position_m", position)  # frozen: normalise once, here
        if not (0.0 < self.timestep_s <= self.control_period_s):
            raise ValueError(f"timestep_s must be in (0, control_period_s], got {self.timestep_s}")
        steps = self.control_period_s / self.timestep_s
        if abs(steps - round(steps)) > _MULTIPLE_TOLERANCE:
            raise ValueError(f"control_period_s {self.control_period_s} is not a multiple of timestep_s "
                             f"{self.timestep_s}")
        if self.contact_time_constant_s < 2.0 * self.timestep_s:
            raise ValueError(f"contact_time_constant_s {self.contact_time_constant_s} must be at least twice "
                             f"timestep_s {self.timestep_s}")
        if not (0.0 < self.contact_dmin <= self.contact_dmax < 1.0) or self.contact_width_m <= 0.0:
            raise ValueError(f"contact impedance needs 0 < dmin <= dmax < 1 and width > 0, got {self.contact_dmin}, "
                             f"{self.contact_dmax}, {self.contact_width_m}")
        if self.foot_joint not in ("ball", "fixed"):
            raise ValueError(f"foot_joint must be 'ball' or 'fixed', got {self.foot_joint!r}")
        if self.foot_joint_damping_n_m_s_rad < 0.0 or self.foot_joint_armature_kg_m2 < 0.0:
            raise ValueError(f"foot joint damping and armature must be >= 0, got {self.foot_joint_damping_n_m_s_rad}, "
                             f"{self.foot_joint_armature_kg_m2}")
        if self.foot_condim not in (1, 3, 4, 6):
            raise ValueError(f"foot_condim must be 1, 3, 4 or 6 (MuJoCo condim), got {self.foot_condim}")
        if self.friction <= 0.0:
            raise ValueError(f"friction must be positive, got {self.friction}")
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0.0):
            raise ValueError(f"latency_s must be a finite number >= 0, got {self.latency_s}")
        if abs(self.latency_steps - self.latency_s / self.timestep_s) > _MULTIPLE_TOLERANCE:
            raise ValueError(f"latency_s {self.latency_s} is not a multiple of timestep_s {self.timestep_s}: "
                             f"a command can only take effect at a physics step")
        for name in ("base_mass_scale", "base_inertia_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value}")
        if not (math.isfinite(self.command_timeout_s) and self.command_timeout_s >= 0.0):
            raise ValueError(f"command_timeout_s must be a finite number >= 0 (0: off), got {self.command_timeout_s}")
        if not (math.isfinite(self.command_timeout_kd_n_m_s_rad) and self.command_timeout_kd_n_m_s_rad >= 0.0):
            raise ValueError(f"command_timeout_kd_n_m_s_rad must be a finite number >= 0, got "
                             f"{self.command_timeout_kd_n_m_s_rad}")
        if not (math.isfinite(self.payload_kg) and self.payload_kg >= 0.0):
            raise ValueError(f"payload_kg must be a finite number >= 0, got {self.payload_kg}")

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period_s / self.timestep_s)

    @property
    def latency_steps(self) -> int:
        """Physics steps between setting a joint command and its taking effect."""
        return round(self.latency_s / self.timestep_s)

    @classmethod
    def from_yaml(cls, path: str | Path) -> SimParameters:
        """Read the sim node's parameter file (config/params/sim.yaml); its node-only keys are skipped."""
        return load_parameters(cls, path, ignore=SIM_NODE_PARAMETERS)
