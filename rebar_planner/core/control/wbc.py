"""Hierarchical whole-body controller (paper section VI-D, 500 Hz).

Decision variables ``x = [qdd (nv), f (4 x 3)]``, three levels in strict priority:

1. floating-base rows of the dynamics ``M_b qdd + h_b = J_b^T f``; the stance feet's contact points do not
   accelerate (but for a stiff pull back onto their foothold if they creep, never up off it); swing feet
   carry no force; stance forces in friction polygons (core/control/friction.py); joint torques
   ``M_j qdd + h_j - J_j^T f`` within the effort limits. When the stance rows cannot all hold with the
   friction and torque limits, their least violation (slack, m/s^2) is found first and frozen; beyond
   ``max_contact_slack_m_s2`` the tick is infeasible (CONTACTS_INFEASIBLE) and the controller falls back.
2. the swing feet follow their reference arcs (the end-effector constraint that matters on bars) and the
   base its pose reference: one weighted least-squares level, optimal within level 1.
3. a posture PD, the MPC's contact forces and a light regularisation, optimal within levels 1 and 2.

``hierarchy: "strict"`` (the default) solves them as such (core/control/hqp.py): in closed form when no
inequality binds (the crawl of bench/control.py: every tick; case1 plans: about half of them), else each
level as a proxsuite QP in the null space of the equalities above (``x = x_k + N_k z``), on a working set
of inequality rows; a lower level never degrades a higher one. ``hierarchy: "weighted"`` is the earlier
single proxsuite QP: level 1 as constraints with the stance rows' slack weighted ``weight_contact_slack``,
levels 2 and 3 summed by their weights, so the posture and force tasks trade against the swing foot and
the base. The torques ``tau = M_j qdd + h_j - J_j^T f``, plus the URDF's Coulomb joint friction in the
direction of the commanded joint velocity (unmodelled, it made swing feet land ~3 mm behind their target),
go out with PD targets integrated from ``qdd``. Dynamics from pinocchio (crba/nle, frame Jacobians,
classical frame accelerations).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import proxsuite

from rebar_planner.core.control.friction import friction_bounds, friction_polygon
from rebar_planner.core.control.hqp import SOLVED, HierarchicalQp, Hierarchy, HqpSettings
from rebar_planner.core.control.qp import cold_solve
from rebar_planner.core.control.reference import ReferenceSample
from rebar_planner.core.params_doc import param
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.robot_io import JointCommand

LWA = pin.LOCAL_WORLD_ALIGNED
_SKEW_Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # [z]x: z cross (.)


@dataclass
class ModelTerms:
    """Pinocchio terms at one state (world-aligned frames), the four feet stacked in leg order."""

    mass: np.ndarray  # (nv, nv)
    nle: np.ndarray  # (nv,)
    foot_positions: np.ndarray  # (4, 3) m, sphere centres
    foot_jacobian: np.ndarray  # (12, nv), sphere centres
    foot_drift: np.ndarray  # (12,) J-dot v of the centres, m/s^2
    contact_jacobian: np.ndarray  # (12, nv), contact points (the centres unless rolling_contact)
    contact_drift: np.ndarray  # (12,)
    base_jacobian: np.ndarray  # (6, nv)
    base_drift: np.ndarray  # (6,)


@dataclass(frozen=True)
class WbcParameters:
    """Gains, task weights and limits of the whole-body QP."""

    control_period_s: float = param(0.002, "WBC period, s (the controller's wbc_period_s)", low=0.0)
    # Cone of the inscribed friction polygon, below the foot-bar friction of the sim (0.6): a foot sphere rolls
    # across a thin bar as its calf turns, and the contact normal tilts with it (by ~13 degrees 6 mm off the
    # axis), so the vertical cone needs a margin. A TO plan uses up to its own mu (friction_coefficient, 0.4
    # in to_server.yaml), which a rolled contact normal can push past 0.4 here: the controller widens
    # this per reference (ControllerParameters.max_reference_friction; set_friction).
    friction: float = param(0.4, "WBC friction cone coefficient (widened per reference)", low=0.0)
    # at 4, the TO's pyramid, plans fell
    friction_sides: int = param(8, "sides of the friction polygon inscribed in the cone", low=3)
    min_normal_force_n: float = param(0.0, "least normal force of a stance foot, N", low=0.0, live=True)
    max_normal_force_n: float = param(200.0, "largest normal force of a stance foot, N", low=0.0, live=True)
    kp_base_position: float = param(400.0, "base position task stiffness, 1/s^2", low=0.0, live=True)
    kd_base_position: float = param(40.0, "base position task damping, 1/s", low=0.0, live=True)
    kp_base_orientation: float = param(400.0, "base orientation task stiffness, 1/s^2", low=0.0, live=True)
    kd_base_orientation: float = param(40.0, "base orientation task damping, 1/s", low=0.0, live=True)
    # Stiff: on bars a swing foot that sags a few mm behind its arc hits the landing bar's flank (at 900 it sagged
    # 6-9 mm in a fast descent), and a stance foot that floats or creeps must go back onto its foothold at once.
    kp_swing: float = param(2500.0, "swing foot task stiffness, 1/s^2", low=0.0, live=True)
    kd_swing: float = param(100.0, "swing foot task damping, 1/s", low=0.0, live=True)
    # 1/s^2: a stance foot that creeps is pulled back to its foothold
    kp_stance: float = param(900.0, "stance foot pull-back stiffness, 1/s^2", low=0.0, live=True)
    kd_stance: float = param(60.0, "stance foot damping, 1/s", low=0.0, live=True)
    stance_pull_limit_m: float = param(0.01, "the stance pull acts on at most this much foot error, m",
                                       low=0.0, live=True)
    kp_posture: float = param(100.0, "joint posture task stiffness, 1/s^2", low=0.0, live=True)
    kd_posture: float = param(20.0, "joint posture task damping, 1/s", low=0.0, live=True)
    weight_swing: float = param(100.0, "weight of the swing foot task", low=0.0, live=True)
    weight_base: float = param(1.0, "weight of the base task", low=0.0, live=True)
    weight_force: float = param(1e-3, "weight on the deviation from the MPC forces, per N^2", low=0.0, live=True)
    weight_posture: float = param(1e-3, "weight of the posture task", low=0.0, live=True)
    weight_regularisation: float = param(1e-6, "regularisation weight of every QP variable", low=0.0, live=True)
    # weighted: per (m/s^2)^2 on the stance feet's acceleration rows: a slack there keeps the QP feasible when torque
    # limits and friction cannot hold every foot still (as hard rows it went infeasible for 10-25 % of a plan).
    weight_contact_slack: float = param(
        1e4, "weighted hierarchy: weight of the stance feet's acceleration slack, per (m/s^2)^2", low=0.0, live=True)
    joint_kp_stance: float = param(0.0, "stance leg joint PD stiffness around the WBC targets, N m/rad",
                                   low=0.0, live=True)
    joint_kd_stance: float = param(1.0, "stance leg joint PD damping, N m s/rad", low=0.0, live=True)
    joint_kp_swing: float = param(10.0, "swing leg joint PD stiffness around the WBC targets, N m/rad",
                                  low=0.0, live=True)
    joint_kd_swing: float = param(1.0, "swing leg joint PD damping, N m s/rad", low=0.0, live=True)
    base_frame: str = param("base", "robot model frame of the base task")
    rolling_contact: bool = param(False, "true: the foot sphere rolls (contact point still); false: its centre stays")
    # Fraction of the model's Coulomb joint friction (URDF <dynamics friction>, N m) added to the torque in
    # the direction of the commanded joint velocity, smoothed over friction_velocity_scale_rad_s.
    joint_friction_compensation: float = param(
        1.0, "fraction of the model's Coulomb joint friction added to the torque", low=0.0, live=True)
    friction_velocity_scale_rad_s: float = param(
        0.05, "joint velocity over which the friction compensation is smoothed, rad/s", low=0.0, live=True)
    max_iterations: int = param(200, "weighted hierarchy: proxsuite iterations", low=1, live=True)
    eps_abs: float = param(1e-6, "proxsuite absolute tolerance", low=0.0, live=True)
    # "strict": the levels as a strict hierarchy (core/control/hqp.py), each optimal over the optimal set of those
    # above; "weighted": one QP, level 1 as constraints with a slack weighted weight_contact_slack, levels 2-3 summed.
    hierarchy: str = param("strict", "strict: the levels as a strict hierarchy; weighted: one weighted QP",
                           choices=("strict", "weighted"))
    rank_tolerance: float = param(1e-9, "strict: relative singular value below which a direction is null",
                                  low=0.0, live=True)
    # strict: proxsuite's per level QP (core/control/hqp.py HqpSettings)
    level_max_iterations: int = param(30, "strict: proxsuite iterations per level QP", low=1, live=True)
    # strict: proxsuite's (at its 1e-4, feasible level QPs were refused)
    primal_infeasibility_eps: float = param(1e-8, "strict: proxsuite's primal infeasibility tolerance of the level QPs",
                                            low=0.0, live=True)
    # strict: level 1 holds every stance foot still when it can; when it cannot (torque limits, friction), the least
    # violation is taken up to this, beyond it the tick is infeasible (CONTACTS_INFEASIBLE: the controller holds the
    # reference joints). In case1 plans the slack stayed below 1e-6.
    max_contact_slack_m_s2: float = param(
        10.0, "strict: a larger least slack of the stance feet is an infeasible tick, m/s^2", low=0.0, live=True)

    def __post_init__(self) -> None:
        """Refuse an unknown hierarchy."""
        if self.hierarchy not in HIERARCHIES:
            raise ValueError(f"WBC hierarchy must be one of {HIERARCHIES}, got {self.hierarchy!r}")


HIERARCHIES = ("strict", "weighted")
CONTACTS_INFEASIBLE = "CONTACTS_INFEASIBLE"  # strict: the stance feet cannot be held within max_contact_slack_m_s2


@dataclass
class WbcProblem:
    """One tick's levels over x = [qdd (nv), f (4 x 3)] and the joint rows of the dynamics (tau = T x + h_j)."""

    hierarchy: Hierarchy
    torque_matrix: np.ndarray  # (nj, nx)
    torque_bias: np.ndarray  # (nj,) h_j, N m


@dataclass
class WbcSolution:
    """Torques and the PD command, plus what the QP decided."""

    command: JointCommand
    joint_accelerations: np.ndarray  # (nv,)
    contact_forces: np.ndarray  # (4, 3) N
    status: str  # proxsuite's status name of the worst level (SOLVED), or CONTACTS_INFEASIBLE; for logs
    contact_slack: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))  # m/s^2, stance feet's slack
    qp_levels: tuple[int, ...] = ()  # the levels solved by a proxsuite QP (weighted: (1,), its one QP)

    @property
    def solved(self) -> bool:
        """The torques are a solution of every level (the controller falls back otherwise)."""
        return self.status == SOLVED


@dataclass(frozen=True)
class _StancePattern:
    """What depends only on which feet stand (16 patterns at most, each built once)."""

    stance: np.ndarray  # (12,) bool, the stance feet's rows of the foot terms
    slack_rows: np.ndarray  # (18,) bool, the stance rows of level 1's equalities
    swing_forces: np.ndarray  # (12, 12) selects the swing feet's forces (the rows that hold them at zero)
    n_swing_rows: int
    friction_lower: np.ndarray  # (4 (sides + 1),) bounds of the friction-polygon rows
    friction_upper: np.ndarray
    joint_kp: np.ndarray  # (nj,) N m/rad, PD around the integrated WBC targets
    joint_kd: np.ndarray


class WholeBodyController:
    """The 500 Hz whole-body controller: builds the three levels from pinocchio terms and solves them, as a strict
    hierarchy (core/control/hqp.py) or as one weighted proxsuite QP."""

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
        self.nx = self.nv + 12  # x = [qdd, f]; the weighted QP appends the stance rows' slack (4 x 3)
        self.n_eq = 6 + 12
        self.n_friction = 4 * (self.p.friction_sides + 1)
        self.n_in = self.n_friction + self.nj
        self.qp = proxsuite.proxqp.dense.QP(self.nx + 12, self.n_eq, self.n_in)
        self.qp.settings.eps_abs = self.p.eps_abs
        self.qp.settings.max_iter = self.p.max_iterations
        self.qp.settings.verbose = False
        self.qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialised = False
        self.hqp = HierarchicalQp(HqpSettings(eps_abs=self.p.eps_abs, max_iterations=self.p.level_max_iterations,
                                              rank_tolerance=self.p.rank_tolerance,
                                              eps_primal_infeasibility=self.p.primal_infeasibility_eps))
        self._inequality_template = np.zeros((self.n_in, self.nx))
        # A foot's polygon rows bind together, each joint's torque row alone.
        self._inequality_groups = np.concatenate([np.repeat(np.arange(4), self.p.friction_sides + 1),
                                                  4 + np.arange(self.nj)])
        self.set_friction(self.p.friction)
        self.leg_of_joint = self._leg_of_joint()
        self.joint_friction_n_m = self.p.joint_friction_compensation * np.asarray(self.model.friction[6:], dtype=float)
        # Per tick only the terms that change are written: the constant cost and bound pieces are built once.
        self._level3_diagonal = np.full(self.nx, self.p.weight_regularisation)
        self._level3_diagonal[self.forces] += self.p.weight_force
        self._level3_diagonal[6:self.nv] += self.p.weight_posture
        self._weighted_hessian = self.p.weight_regularisation * np.eye(self.nx + 12)
        self._weighted_hessian[np.diag_indices(self.nx)] = self._level3_diagonal
        self._weighted_hessian[self.nx:, self.nx:] += self.p.weight_contact_slack * np.eye(12)
        self._sqrt_weight_swing = float(np.sqrt(self.p.weight_swing))
        self._sqrt_weight_base = float(np.sqrt(self.p.weight_base))
        self._patterns: dict[bytes, _StancePattern] = {}
        self._mass_lower = np.tril_indices(self.nv, -1)
        self._eye12 = np.eye(12)
        self._linear_rows = (6 * np.arange(4)[:, None] + np.arange(3)).ravel()  # of the stacked 6-row frame terms
        self._angular_rows = self._linear_rows + 3
        self._rolling = (np.kron(np.eye(4), self.robot.config.foot_radius_m * _SKEW_Z) if self.p.rolling_contact
                         else None)

    def set_friction(self, mu: float) -> None:
        """Keep stance forces in the polygon inscribed in the cone ``|f_t| <= mu f_z`` from the next solve on."""
        if not mu > 0.0:
            raise ValueError(f"WBC friction must be positive, got {mu}")
        self.friction = float(mu)
        self.friction_rows = np.kron(np.eye(4), friction_polygon(mu, self.p.friction_sides))
        self._inequality_template[:self.n_friction, self.forces] = self.friction_rows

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
        pin.computeAllTerms(model, data, q, v)  # its kinematics have qdd = 0: the frame accelerations are J-dot v
        pin.updateFramePlacements(model, data)
        mass = data.M.copy()
        mass[self._mass_lower] = mass.T[self._mass_lower]  # pinocchio fills the upper triangle
        feet = self.robot.foot_frame_ids
        jacobians = np.vstack([pin.getFrameJacobian(model, data, fid, LWA) for fid in feet])  # (24, nv)
        accelerations = np.concatenate([pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
                                        for fid in feet])
        jacobian, drift = jacobians[self._linear_rows], accelerations[self._linear_rows]
        contact_jacobian, contact_drift = jacobian, drift
        if self._rolling is not None:  # the sphere rolls, so the point r below its centre stands still instead
            contact_jacobian = jacobian + self._rolling @ jacobians[self._angular_rows]
            contact_drift = drift + self._rolling @ accelerations[self._angular_rows]
        positions = np.array([data.oMf[fid].translation for fid in feet])
        jb = pin.getFrameJacobian(model, data, self.base_frame_id, LWA)
        db = pin.getFrameClassicalAcceleration(model, data, self.base_frame_id, LWA).vector
        return ModelTerms(mass, data.nle.copy(), positions, jacobian, drift, contact_jacobian, contact_drift, jb, db)

    def solve(self, q: np.ndarray, v: np.ndarray, ref: ReferenceSample, mpc_forces: np.ndarray,
              contact: np.ndarray | None = None) -> WbcSolution:
        """Torques and PD targets tracking ``ref`` from state (q, v) with the given stance flags."""
        contact = ref.contact if contact is None else np.asarray(contact, dtype=bool)
        problem = self.problem(q, v, ref, mpc_forces, contact)
        if self.p.hierarchy == "strict":
            solution = self.hqp.solve(problem.hierarchy)
            x, status, slack = solution.x, solution.status, solution.slack
            qp_levels = solution.qp_levels
            if status == SOLVED and np.max(np.abs(slack)) > self.p.max_contact_slack_m_s2:
                status = CONTACTS_INFEASIBLE
        else:
            x, status, slack = self._solve_weighted(problem.hierarchy, contact)
            qp_levels = (1,)
        return self._command(problem, q, v, x, contact, status, slack[6:].reshape(4, 3), qp_levels)

    def problem(self, q: np.ndarray, v: np.ndarray, ref: ReferenceSample, mpc_forces: np.ndarray,
                contact: np.ndarray) -> WbcProblem:
        """The three levels at state (q, v) over x = [qdd, f]."""
        terms = self.update_model(q, v)
        pattern = self._pattern(contact)
        e, e_target = self._level1_equalities(terms, ref, v, pattern)
        c, lower, upper = self._level1_inequalities(terms, pattern)
        tasks = self._level2_tasks(terms, ref, v, pattern)
        gradient = self._level3_gradient(q, v, ref, mpc_forces, pattern)
        hierarchy = Hierarchy(e, e_target, pattern.slack_rows, c, lower, upper, tasks, self._level3_diagonal,
                              gradient, self._inequality_groups)
        return WbcProblem(hierarchy, c[self.n_friction:], terms.nle[6:])

    def _level1_equalities(self, terms: ModelTerms, ref: ReferenceSample, v: np.ndarray, pattern: _StancePattern
                           ) -> tuple[np.ndarray, np.ndarray]:
        """Floating-base dynamics ``M_b qdd - J_b^T f = -h_b``; a stance foot's contact point does not accelerate
        (but for the pull back onto its foothold, never up off it), a swing foot carries no force."""
        p, nv, jc = self.p, self.nv, terms.contact_jacobian
        a_eq = np.zeros((self.n_eq, self.nx))
        b_eq = np.empty(self.n_eq)
        a_eq[0:6, :nv] = terms.mass[0:6]
        a_eq[0:6, nv:] = -jc[:, 0:6].T
        b_eq[0:6] = -terms.nle[0:6]
        creep = np.minimum(np.maximum(ref.foot_positions - terms.foot_positions, -p.stance_pull_limit_m),
                           p.stance_pull_limit_m)
        creep[:, 2] = np.minimum(creep[:, 2], 0.0)  # never pull a stance foot up off its support
        pull = p.kp_stance * creep.ravel() - p.kd_stance * (jc @ v) - terms.contact_drift
        a_eq[6:, :nv] = jc * pattern.stance[:, None]
        a_eq[6:, nv:] = pattern.swing_forces
        b_eq[6:] = pull * pattern.stance
        return a_eq, b_eq

    def _level1_inequalities(self, terms: ModelTerms, pattern: _StancePattern
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stance forces in their friction polygons (swing feet unbounded: they carry none), joint torques
        ``M_j qdd + h_j - J_j^T f`` within the effort limits."""
        nv, nf = self.nv, self.n_friction
        c_in = self._inequality_template.copy()
        c_in[nf:, :nv] = terms.mass[6:]
        c_in[nf:, nv:] = -terms.contact_jacobian[:, 6:].T
        tau_limit = self.robot.effort_limits
        return (c_in, np.concatenate([pattern.friction_lower, -tau_limit - terms.nle[6:]]),
                np.concatenate([pattern.friction_upper, tau_limit - terms.nle[6:]]))

    def _pattern(self, contact: np.ndarray) -> _StancePattern:
        """The masks, friction bounds and joint gains of one stance pattern (built on its first tick)."""
        contact = np.asarray(contact, dtype=bool)
        key = contact.tobytes()
        pattern = self._patterns.get(key)
        if pattern is None:
            p = self.p
            stance = np.repeat(contact, 3)
            bounds = [friction_bounds(p.friction_sides, bool(loaded), p.min_normal_force_n, p.max_normal_force_n)
                      for loaded in contact]
            swing_joint = (self.leg_of_joint >= 0) & ~contact[np.maximum(self.leg_of_joint, 0)]
            pattern = self._patterns[key] = _StancePattern(
                stance, np.concatenate([np.zeros(6, dtype=bool), stance]), np.diag((~stance).astype(float)),
                int(np.count_nonzero(~stance)), np.concatenate([low for low, _ in bounds]),
                np.concatenate([high for _, high in bounds]),
                np.where(swing_joint, p.joint_kp_swing, p.joint_kp_stance),
                np.where(swing_joint, p.joint_kd_swing, p.joint_kd_stance))
        return pattern

    def _level2_tasks(self, terms: ModelTerms, ref: ReferenceSample, v: np.ndarray, pattern: _StancePattern
                      ) -> list[tuple[np.ndarray, np.ndarray]]:
        """One level: each swing foot's sphere centre follows its arc, the base its pose; rows scaled by sqrt(weight)
        so that ``|A x - b|^2`` is the weighted sum."""
        p, nv = self.p, self.nv
        swing, n_swing = ~pattern.stance, pattern.n_swing_rows
        foot_velocity = (terms.foot_jacobian @ v).reshape(4, 3)
        foot_acc = (ref.foot_accelerations + p.kp_swing * (ref.foot_positions - terms.foot_positions)
                    + p.kd_swing * (ref.foot_velocities - foot_velocity)).ravel()
        base = self.data.oMf[self.base_frame_id]
        rotation = base.rotation
        twist = terms.base_jacobian @ v
        acc = np.empty(6)
        acc[0:3] = (ref.base_linear_acceleration + p.kp_base_position * (ref.base_position - base.translation)
                    + p.kd_base_position * (ref.base_linear_velocity - twist[0:3]))
        acc[3:6] = (ref.base_angular_acceleration
                    + p.kp_base_orientation * (rotation @ pin.log3(rotation.T @ ref.base_rotation))
                    + p.kd_base_orientation * (ref.base_angular_velocity - twist[3:6]))
        matrix = np.zeros((n_swing + 6, self.nx))
        matrix[:n_swing, :nv] = self._sqrt_weight_swing * terms.foot_jacobian[swing]
        matrix[n_swing:, :nv] = self._sqrt_weight_base * terms.base_jacobian
        target = np.empty(n_swing + 6)
        target[:n_swing] = self._sqrt_weight_swing * (foot_acc[swing] - terms.foot_drift[swing])
        target[n_swing:] = self._sqrt_weight_base * (acc - terms.base_drift)
        return [(matrix, target)]

    def _level3_gradient(self, q: np.ndarray, v: np.ndarray, ref: ReferenceSample, mpc_forces: np.ndarray,
                         pattern: _StancePattern) -> np.ndarray:
        """g of ``0.5 x^T diag(d) x + g^T x``: the posture PD and the MPC's stance forces (d: their weights plus a
        light regularisation, constant)."""
        p, nv = self.p, self.nv
        gradient = np.zeros(self.nx)
        gradient[nv:] = -p.weight_force * np.asarray(mpc_forces, dtype=float).ravel() * pattern.stance
        qdd_posture = p.kp_posture * (ref.joint_positions - q[7:]) + p.kd_posture * (ref.joint_velocities - v[6:])
        gradient[6:nv] = -p.weight_posture * qdd_posture
        return gradient

    def _solve_weighted(self, h: Hierarchy, contact: np.ndarray) -> tuple[np.ndarray, str, np.ndarray]:
        """The single weighted QP over ``[x, s]``: level 1 as constraints with the stance rows' slack weighted far
        above the tasks, levels 2 and 3 summed into one cost."""
        nx, nv = self.nx, self.nv
        a_eq = np.zeros((self.n_eq, nx + 12))
        a_eq[:, :nx] = h.equality_matrix
        a_eq[6:, nx:] = -self._eye12 * h.slack_rows[6:]
        c_in = np.zeros((self.n_in, nx + 12))
        c_in[:, :nx] = h.inequality_matrix
        hessian = self._weighted_hessian.copy()
        gradient = np.zeros(nx + 12)
        gradient[:nx] = h.last_gradient
        for matrix, target in h.tasks:
            hessian[:nv, :nv] += matrix[:, :nv].T @ matrix[:, :nv]
            gradient[:nv] -= matrix[:, :nv].T @ target
        b_eq, lower, upper = h.equality_target, h.lower, h.upper
        if not self._initialised:
            self.qp.init(hessian, gradient, a_eq, b_eq, c_in, lower, upper)
            self._initialised = True
        else:
            self.qp.update(H=hessian, g=gradient, A=a_eq, b=b_eq, C=c_in, l=lower, u=upper)
        self.qp.solve()
        if self.qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            # Warm-started from the last tick, proxsuite can call a feasible QP infeasible (10-25 % of the ticks
            # of a case1 plan were); a cold start solves it.
            cold_solve(self.qp, hessian, gradient, a_eq, b_eq, c_in, lower, upper)
        xs = np.asarray(self.qp.results.x, dtype=float)
        slack = np.concatenate([np.zeros(6), xs[nx:]])
        return xs[:nx], str(self.qp.results.info.status).split(".")[-1], slack

    def _command(self, problem: WbcProblem, q: np.ndarray, v: np.ndarray, x: np.ndarray, contact: np.ndarray,
                 status: str, slack: np.ndarray, qp_levels: tuple[int, ...]) -> WbcSolution:
        """Torques from the dynamics' joint rows plus the Coulomb feed-forward, PD targets integrated from qdd."""
        p, nv = self.p, self.nv
        qdd, forces = x[:nv], x[self.forces]
        tau_limit = self.robot.effort_limits
        qj, dqj = q[7:], v[6:]
        dt = p.control_period_s
        velocity = dqj + qdd[6:] * dt
        tau = np.minimum(np.maximum(problem.torque_matrix @ x + problem.torque_bias, -tau_limit), tau_limit)
        tau += self.joint_friction_n_m * np.tanh(velocity / p.friction_velocity_scale_rad_s)
        tau = np.minimum(np.maximum(tau, -tau_limit), tau_limit)
        pattern = self._pattern(contact)
        command = JointCommand(position=qj + dqj * dt + 0.5 * qdd[6:] * dt * dt, velocity=velocity, effort=tau,
                               kp=pattern.joint_kp.copy(), kd=pattern.joint_kd.copy())
        return WbcSolution(command=command, joint_accelerations=qdd, contact_forces=forces.reshape(4, 3),
                           status=status, contact_slack=slack, qp_levels=qp_levels)
