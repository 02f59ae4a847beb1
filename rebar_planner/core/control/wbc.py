"""Hierarchical QP whole-body controller (paper section VI-D, 500 Hz).

Decision variables ``x = [qdd (nv), f (4 x 3), s (4 x 3)]``. Level 1 (hard constraints):
floating-base rows of the dynamics ``M_b qdd + h_b = J_b^T f``, swing feet carry no force, stance
forces in friction polygons (core/control/friction.py), joint torques within the effort limits.
Stance feet do not accelerate (but for a stiff pull back onto their foothold if they creep) up to
a slack ``s`` weighted far above every task: nearly hard, yet the QP stays feasible when the torque
limits and friction cannot hold every foot still. Level 2 (weighted least squares, solved inside
level 1's feasible set in the same proxsuite QP): the swing foot follows its reference arc (the
end-effector constraint that matters on bars), the base follows its pose reference, the contact
forces follow the MPC, a light posture task fills the null space. The torques
``tau = M_j qdd + h_j - J_j^T f``, plus the URDF's Coulomb joint friction in the direction of the
commanded joint velocity (unmodelled, it made swing feet land ~3 mm behind their target), go out
with PD targets integrated from ``qdd``. The stance pull never lifts a foot off its support.
Dynamics from pinocchio (crba/nle, frame Jacobians, classical frame accelerations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import proxsuite

from rebar_planner.core.control.friction import friction_bounds, friction_polygon
from rebar_planner.core.control.qp import cold_solve
from rebar_planner.core.control.reference import ReferenceSample
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim.simulator import JointCommand

LWA = pin.LOCAL_WORLD_ALIGNED
_SKEW_Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # [z]x: z cross (.)


@dataclass
class ModelTerms:
    """Pinocchio terms at one state (world-aligned frames)."""

    mass: np.ndarray
    nle: np.ndarray
    foot_jacobians: list[np.ndarray]  # (3, nv) each, sphere centres
    foot_drifts: list[np.ndarray]  # J-dot v of the centres, m/s^2
    contact_jacobians: list[np.ndarray]  # (3, nv), rolling contact points
    contact_drifts: list[np.ndarray]
    base_jacobian: np.ndarray  # (6, nv)
    base_drift: np.ndarray  # (6,)


@dataclass(frozen=True)
class WbcParameters:
    """Gains, task weights and limits of the whole-body QP."""

    control_period_s: float = 0.002
    # Cone of the inscribed friction polygon, below the foot-bar friction of the sim (0.6): a foot sphere rolls
    # across a thin bar as its calf turns, and the contact normal tilts with it (by ~13 degrees 6 mm off the
    # axis), so the vertical cone needs a margin. A TO plan uses up to its own mu (0.5): the controller widens
    # this per reference (ControllerParameters.max_reference_friction; set_friction).
    friction: float = 0.4
    friction_sides: int = 8  # of the polygon inscribed in the cone (at 4, the TO's pyramid, plans fell)
    min_normal_force_n: float = 0.0
    max_normal_force_n: float = 200.0
    kp_base_position: float = 400.0  # 1/s^2
    kd_base_position: float = 40.0  # 1/s
    kp_base_orientation: float = 400.0
    kd_base_orientation: float = 40.0
    # Stiff: on bars a swing foot that sags a few mm behind its arc hits the landing bar's flank (at 900 it sagged
    # 6-9 mm in a fast descent), and a stance foot that floats or creeps must go back onto its foothold at once.
    kp_swing: float = 2500.0
    kd_swing: float = 100.0
    kp_stance: float = 900.0  # 1/s^2: a stance foot that creeps is pulled back to its foothold
    kd_stance: float = 60.0
    stance_pull_limit_m: float = 0.01  # the pull acts on at most this much error: a misplaced foot is not dragged
    kp_posture: float = 100.0
    kd_posture: float = 20.0
    weight_swing: float = 100.0
    weight_base: float = 1.0
    weight_force: float = 1e-3  # per N^2, against the MPC forces
    weight_posture: float = 1e-3
    weight_regularisation: float = 1e-6
    # Per (m/s^2)^2 on the stance feet's acceleration rows: a slack there keeps the QP feasible when torque
    # limits and friction cannot hold every foot still (as hard rows it went infeasible for 10-25 % of a plan).
    weight_contact_slack: float = 1e4
    joint_kp_stance: float = 0.0  # N m/rad, PD around the integrated WBC targets
    joint_kd_stance: float = 1.0  # N m s/rad
    joint_kp_swing: float = 10.0
    joint_kd_swing: float = 1.0
    base_frame: str = "base"
    rolling_contact: bool = False  # True: the foot sphere rolls (contact point still); False: its centre stays
    # Fraction of the model's Coulomb joint friction (URDF <dynamics friction>, N m) added to the torque in
    # the direction of the commanded joint velocity, smoothed over friction_velocity_scale_rad_s.
    joint_friction_compensation: float = 1.0
    friction_velocity_scale_rad_s: float = 0.05
    max_iterations: int = 200
    eps_abs: float = 1e-6


@dataclass
class WbcSolution:
    """Torques and the PD command, plus what the QP decided."""

    command: JointCommand
    joint_accelerations: np.ndarray  # (nv,)
    contact_forces: np.ndarray  # (4, 3) N
    status: str


_EYE3 = np.eye(3)


class WholeBodyController:
    """The 500 Hz QP: builds the two levels from pinocchio terms and solves them with proxsuite."""

    def __init__(self, robot: RobotModel, params: WbcParameters | None = None) -> None:
        self.robot = robot
        self.p = params or WbcParameters()
        self.model = robot.model
        self.data = robot.model.createData()
        if not self.model.existFrame(self.p.base_frame):
            raise ValueError(f"WBC base frame {self.p.base_frame!r} is not in the robot model")
        self.base_frame_id = self.model.getFrameId(self.p.base_frame)
        self.nv, self.nj = robot.nv, robot.nj
        self.forces = slice(self.nv, self.nv + 12)
        self.slack = slice(self.nv + 12, self.nv + 24)  # of the stance feet's acceleration rows
        self.nx = self.nv + 24
        self.n_eq = 6 + 12
        self.n_friction = 4 * (self.p.friction_sides + 1)
        self.n_in = self.n_friction + self.nj
        self.qp = proxsuite.proxqp.dense.QP(self.nx, self.n_eq, self.n_in)
        self.qp.settings.eps_abs = self.p.eps_abs
        self.qp.settings.max_iter = self.p.max_iterations
        self.qp.settings.verbose = False
        self.qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialised = False
        self.set_friction(self.p.friction)
        self.leg_of_joint = self._leg_of_joint()
        self.joint_friction_n_m = self.p.joint_friction_compensation * np.asarray(self.model.friction[6:], dtype=float)
        # Per tick only the terms that change are written: the constant cost and bound pieces are built once.
        self._h_constant = self.p.weight_regularisation * np.eye(self.nx)
        self._h_constant[self.slack, self.slack] += self.p.weight_contact_slack * np.eye(12)
        self._h_constant[self.forces, self.forces] += self.p.weight_force * np.eye(12)
        self._h_constant[6:self.nv, 6:self.nv] += self.p.weight_posture * np.eye(self.nj)
        self._foot_bounds = {loaded: friction_bounds(self.p.friction_sides, loaded, self.p.min_normal_force_n,
                                                     self.p.max_normal_force_n) for loaded in (False, True)}

    def set_friction(self, mu: float) -> None:
        """Keep stance forces in the polygon inscribed in the cone ``|f_t| <= mu f_z`` from the next solve on."""
        if not mu > 0.0:
            raise ValueError(f"WBC friction must be positive, got {mu}")
        self.friction = float(mu)
        self.friction_rows = np.kron(np.eye(4), friction_polygon(mu, self.p.friction_sides))

    def _leg_of_joint(self) -> np.ndarray:
        """(nj,) index of the leg each actuated joint moves (from the kinematic tree, not from its order)."""
        owner = np.full(self.nj, -1)
        for leg, fid in enumerate(self.robot.foot_frame_ids):
            for joint in self.model.supports[self.model.frames[fid].parentJoint]:
                iv = self.model.joints[joint].idx_v
                if iv >= 6:
                    owner[iv - 6 : iv - 6 + self.model.joints[joint].nv] = leg
        return owner

    def update_model(self, q: np.ndarray, v: np.ndarray) -> ModelTerms:
        """Mass matrix, nonlinear terms, foot and base Jacobians and drifts (J-dot v), from pinocchio."""
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, q, v)
        upper = np.triu(data.M)
        mass = upper + upper.T
        mass[np.diag_indices(self.nv)] *= 0.5
        nle = data.nle.copy()
        pin.forwardKinematics(model, data, q, v, np.zeros(self.nv))
        pin.updateFramePlacements(model, data)
        centre, centre_drift, contact, contact_drift = [], [], [], []
        rolling = self.robot.config.foot_radius_m * _SKEW_Z * float(self.p.rolling_contact)
        for fid in self.robot.foot_frame_ids:
            jac = pin.getFrameJacobian(model, data, fid, LWA)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
            centre.append(jac[:3])
            centre_drift.append(acc.linear.copy())
            # rolling_contact: the sphere rolls, so the point r below its centre stands still instead.
            contact.append(jac[:3] + rolling @ jac[3:])
            contact_drift.append(acc.linear + rolling @ acc.angular)
        jb = pin.getFrameJacobian(model, data, self.base_frame_id, LWA)
        db = pin.getFrameClassicalAcceleration(model, data, self.base_frame_id, LWA).vector.copy()
        return ModelTerms(mass, nle, centre, centre_drift, contact, contact_drift, jb, db)

    def solve(self, q: np.ndarray, v: np.ndarray, ref: ReferenceSample, mpc_forces: np.ndarray,
              contact: np.ndarray | None = None) -> WbcSolution:
        """Torques and PD targets tracking ``ref`` from state (q, v) with the given stance flags."""
        p, nv = self.p, self.nv
        contact = ref.contact if contact is None else np.asarray(contact, dtype=bool)
        terms = self.update_model(q, v)
        mass, nle, jb, db = terms.mass, terms.nle, terms.base_jacobian, terms.base_drift
        jac, drift = terms.foot_jacobians, terms.foot_drifts
        jcontact, dcontact = terms.contact_jacobians, terms.contact_drifts
        jc = np.vstack(jcontact)  # (12, nv): forces act at the contact points
        x_feet = np.array([self.data.oMf[fid].translation for fid in self.robot.foot_frame_ids])
        # ---- level 1: dynamics, contacts, friction, torque limits
        a_eq = np.zeros((self.n_eq, self.nx))
        b_eq = np.zeros(self.n_eq)
        a_eq[0:6, :nv] = mass[0:6]
        a_eq[0:6, self.forces] = -jc[:, 0:6].T
        b_eq[0:6] = -nle[0:6]
        for leg in range(4):
            rows = slice(6 + 3 * leg, 9 + 3 * leg)
            if contact[leg]:
                a_eq[rows, :nv] = jcontact[leg]
                a_eq[rows, self.slack.start + 3 * leg:self.slack.start + 3 * leg + 3] = -_EYE3
                creep = np.clip(ref.foot_positions[leg] - x_feet[leg], -p.stance_pull_limit_m, p.stance_pull_limit_m)
                creep[2] = min(creep[2], 0.0)  # never pull a stance foot up off its support, only back onto it
                pull = p.kp_stance * creep - p.kd_stance * (jcontact[leg] @ v)
                b_eq[rows] = pull - dcontact[leg]
            else:
                a_eq[rows, nv + 3 * leg:nv + 3 * leg + 3] = _EYE3
        c_in = np.zeros((self.n_in, self.nx))
        lower = np.full(self.n_in, -np.inf)
        upper = np.full(self.n_in, np.inf)
        nf, rows_per_foot = self.n_friction, p.friction_sides + 1
        c_in[0:nf, self.forces] = self.friction_rows
        for leg in range(4):
            i = rows_per_foot * leg
            lower[i:i + rows_per_foot], upper[i:i + rows_per_foot] = self._foot_bounds[bool(contact[leg])]
        tau_limit = self.robot.effort_limits
        c_in[nf:, :nv] = mass[6:]
        c_in[nf:, self.forces] = -jc[:, 6:].T
        lower[nf:] = -tau_limit - nle[6:]
        upper[nf:] = tau_limit - nle[6:]
        # ---- level 2: weighted tasks, each 0.5 w |rows x - target|^2 added into the blocks of x it reads
        h = self._h_constant.copy()
        g = np.zeros(self.nx)
        h_acc, g_acc = h[:nv, :nv], g[:nv]  # views: tasks on the accelerations

        def acceleration_task(jacobian: np.ndarray, target: np.ndarray, weight: float) -> None:
            h_acc[:, :] += weight * jacobian.T @ jacobian
            g_acc[:] -= weight * jacobian.T @ target

        for leg in range(4):
            if contact[leg]:
                continue
            vel = jac[leg] @ v
            acc = (ref.foot_accelerations[leg] + p.kp_swing * (ref.foot_positions[leg] - x_feet[leg])
                   + p.kd_swing * (ref.foot_velocities[leg] - vel))
            acceleration_task(jac[leg], acc - drift[leg], p.weight_swing)
        base = self.data.oMf[self.base_frame_id]
        twist = jb @ v
        acc_lin = (ref.base_linear_acceleration + p.kp_base_position * (ref.base_position - base.translation)
                   + p.kd_base_position * (ref.base_linear_velocity - twist[0:3]))
        acc_ang = (ref.base_angular_acceleration
                   + p.kp_base_orientation * (base.rotation @ pin.log3(base.rotation.T @ ref.base_rotation))
                   + p.kd_base_orientation * (ref.base_angular_velocity - twist[3:6]))
        acceleration_task(jb, np.concatenate([acc_lin, acc_ang]) - db, p.weight_base)
        # The force and posture tasks select x directly: their h blocks are in _h_constant.
        g[self.forces] -= p.weight_force * np.where(np.repeat(contact, 3), np.asarray(mpc_forces, dtype=float).ravel(),
                                                    0.0)
        qj, dqj = q[7:], v[6:]
        qdd_posture = p.kp_posture * (ref.joint_positions - qj) + p.kd_posture * (ref.joint_velocities - dqj)
        g[6:nv] -= p.weight_posture * qdd_posture
        if not self._initialised:
            self.qp.init(h, g, a_eq, b_eq, c_in, lower, upper)
            self._initialised = True
        else:
            self.qp.update(H=h, g=g, A=a_eq, b=b_eq, C=c_in, l=lower, u=upper)
        self.qp.solve()
        if self.qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            # Warm-started from the last tick, proxsuite can call a feasible QP infeasible (10-25 % of the ticks
            # of a case1 plan were); a cold start solves it.
            cold_solve(self.qp, h, g, a_eq, b_eq, c_in, lower, upper)
        x = np.asarray(self.qp.results.x, dtype=float)
        status = str(self.qp.results.info.status).split(".")[-1]
        qdd, forces = x[:nv], x[self.forces]
        tau = np.clip(mass[6:] @ qdd + nle[6:] - jc[:, 6:].T @ forces, -tau_limit, tau_limit)
        dt = p.control_period_s
        velocity = dqj + qdd[6:] * dt
        tau = np.clip(tau + self.joint_friction_n_m * np.tanh(velocity / p.friction_velocity_scale_rad_s),
                      -tau_limit, tau_limit)
        swing_joint = (self.leg_of_joint >= 0) & ~contact[np.maximum(self.leg_of_joint, 0)]
        command = JointCommand(
            position=qj + dqj * dt + 0.5 * qdd[6:] * dt * dt, velocity=velocity, effort=tau,
            kp=np.where(swing_joint, p.joint_kp_swing, p.joint_kp_stance),
            kd=np.where(swing_joint, p.joint_kd_swing, p.joint_kd_stance))
        return WbcSolution(command=command, joint_accelerations=qdd, contact_forces=forces.reshape(4, 3),
                           status=status)
