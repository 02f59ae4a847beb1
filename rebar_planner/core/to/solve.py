"""Solve one mode transition (paper section IV-C): projection, x_des, NLP solve, result.

``TransitionSolver`` owns one ``TransitionProblem`` per robot and one casadi solver per
method (``sqp``, ``ipopt``, ``fatrop``), compiled once and cached on disk. A solve
linearises the swing-foot clearance at the current iterate with coal, solves, and
re-linearises at the solution for a few rounds (the half-spaces are conservative, so any
feasible round is collision free).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import Mode
from rebar_planner.core.projection import ProjectionParameters
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.status import TransitionStatus
from rebar_planner.core.to.clearance import clearance_planes, path_is_clear, swing_foot_bodies
from rebar_planner.core.to.desired import (
    DesiredTrajectory,
    LandingClearance,
    StepShape,
    desired_trajectory,
    transition_geometry,
)
from rebar_planner.core.to.nlp_solvers import NlpSolvers
from rebar_planner.core.to.parameters import SOLVERS, TOParameters
from rebar_planner.core.to.symbolic import euler_zyx_from_quaternion, quaternion_from_euler_zyx
from rebar_planner.core.to.transcription import TransitionProblem
from rebar_planner.core.trajectory import WholeBodyTrajectory

# Outcome codes, as in rebar_msgs_py/srv/SolveTransition (core/status.py).
OK, INFEASIBLE, COST_ABOVE_MAX, SOLVER_FAILURE, INVALID_REQUEST = (
    TransitionStatus.OK, TransitionStatus.INFEASIBLE, TransitionStatus.COST_ABOVE_MAX, TransitionStatus.SOLVER_FAILURE,
    TransitionStatus.INVALID_REQUEST)
STANCE_MISMATCH_TOL_M = 1e-3
CLEARANCE_TOL_M = 1e-6
_SEED_STRIDE = 7919  # seeds of successive attempts, far apart


@dataclass
class TransitionResult:
    """Outcome of one transition TO; ``cost`` is J (inf on failure), ``final_state`` = [q, h]."""

    success: bool
    status: int
    cost: float
    landing_coparameter: float
    trajectory: WholeBodyTrajectory | None
    final_state: np.ndarray | None
    iterations: int
    solve_time_s: float
    message: str
    solver: str = ""
    landing_bar_id: int = -1
    decision: np.ndarray | None = field(default=None, repr=False)  # raw NLP solution, for warm starts


def state_from_configuration(q: np.ndarray, h: np.ndarray, chi: float) -> np.ndarray:
    """TO state [h, p_b, euler_zyx, q_j, chi] from a pinocchio configuration and momentum;
    stacks of them (K, nq) and (K, 6) give (K, nx)."""
    q, h = np.asarray(q, dtype=float), np.asarray(h, dtype=float)
    chi_column = np.full((*q.shape[:-1], 1), chi, dtype=float)
    return np.concatenate([h, q[..., :3], euler_zyx_from_quaternion(q[..., 3:7]), q[..., 7:], chi_column], axis=-1)


def configuration_from_state(x: np.ndarray, nj: int) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio configuration (nq) and momentum (6) of a TO state; of each row of a stack (K, nx)."""
    x = np.asarray(x, dtype=float)
    q = np.concatenate([x[..., 6:9], quaternion_from_euler_zyx(x[..., 9:12]), x[..., 12:12 + nj]], axis=-1)
    return q, np.array(x[..., 0:6])


def standing_bar_axes(grid: RebarGrid, geometry, stance_ids: list[int], swing_id: int, lift_off: np.ndarray,
                      foot_radius_m: float) -> np.ndarray:
    """(4, 3) unit axis of the bar under each foot at a transition's first knot, leg order: the stance feet's
    bars, and for the swing foot the bar its lift-off point rests on."""
    axes = np.zeros((4, 3))
    for leg, bar_id in zip(stance_ids, geometry.stance_bar_ids, strict=True):
        axes[leg] = grid.bar(bar_id).direction / np.linalg.norm(grid.bar(bar_id).direction)
    bar = grid.bar(grid.bar_under(lift_off, foot_radius_m))
    axes[swing_id] = bar.direction / np.linalg.norm(bar.direction)
    return axes


def validate_transition(source: Mode, destination: Mode) -> None:
    """Raise ValueError unless ``destination`` follows ``source`` (core/modes.py semantics).

    The destination's stance is the source's minus its swing foot plus the source's swing
    foot, and the feet both share stand on the same bars at the same coparameters.
    """
    swing, next_swing = source.family.swing_leg, destination.family.swing_leg
    if next_swing == swing:
        raise ValueError(f"inconsistent modes: both swing {swing}")
    if next_swing not in source.family.stance_legs:
        raise ValueError(f"inconsistent modes: destination swing leg {next_swing} is not in the source stance")
    if swing not in destination.family.stance_legs:
        raise ValueError(f"inconsistent modes: the source swing leg {swing} does not land in the destination")
    for leg in source.family.stance_legs:
        if leg == next_swing:
            continue
        bars = (source.family.bar_of(leg), destination.family.bar_of(leg))
        chis = (source.coparameter_of(leg), destination.coparameter_of(leg))
        if bars[0] != bars[1] or abs(chis[0] - chis[1]) > 1e-9:
            raise ValueError(f"inconsistent modes: stance foot {leg} moves from bar {bars[0]} chi {chis[0]:.6g} "
                             f"to bar {bars[1]} chi {chis[1]:.6g}")


class TransitionSolver:
    """Solves transitions for one robot; reusable across grids, modes and seeds."""

    def __init__(self, robot: RobotModel, params: TOParameters | None = None,
                 projection: ProjectionParameters | None = None,
                 problem: TransitionProblem | None = None) -> None:
        self.robot = robot
        self.params = params = params if params is not None else TOParameters()
        self.projection = projection if projection is not None else ProjectionParameters()
        self.problem = problem if problem is not None else TransitionProblem(robot, params)
        self.solvers = NlpSolvers(self.problem, params)
        self._bodies_cache: dict[str, list] = {}
        self._solved: OrderedDict[tuple, TransitionResult] = OrderedDict()  # last solution per edge, LRU
        layout = self.problem.layout
        nx, nu = layout.nx, layout.nu
        Q = np.zeros(nx)
        Q[layout.momentum] = params.weight_momentum
        Q[layout.base_position] = params.weight_base_position
        Q[layout.base_euler] = params.weight_base_orientation
        Q[layout.joints] = params.weight_joints
        Q[layout.coparameter] = params.weight_coparameter
        R = np.zeros(nu)
        R[layout.forces] = params.weight_force
        R[layout.joint_velocities] = params.weight_joint_velocity
        Qf = params.terminal_weight_factor * Q
        Qf[layout.momentum] = params.terminal_weight_momentum  # end near rest: the next transition starts here
        self.weights = (Q, R, Qf)

    def _edge_key(self, grid: RebarGrid, source: Mode, destination: Mode) -> tuple:
        """Which edge a request solves; coparameters rounded so a re-measured foothold is the same edge."""
        digits = self.params.warm_start_coparameter_digits
        return (grid.fingerprint(), source.family, tuple(round(c, digits) for c in source.coparameters),
                destination.family, tuple(round(c, digits) for c in destination.coparameters))

    def _remember(self, key: tuple, result: TransitionResult) -> None:
        if self.params.warm_start_cache <= 0 or not result.success:
            return
        self._solved[key] = result
        self._solved.move_to_end(key)
        while len(self._solved) > self.params.warm_start_cache:
            self._solved.popitem(last=False)

    def _bodies(self, grid: RebarGrid, landing_bar_id: int) -> tuple[list, list]:
        """``swing_foot_bodies`` of the grid (coal shapes built once per grid): every body but the
        landing bar, and the landing bar."""
        key = grid.fingerprint()
        if key not in self._bodies_cache:
            self._bodies_cache[key] = swing_foot_bodies(grid, None)
        bodies = self._bodies_cache[key]
        return ([body for body in bodies if body.bar_id != landing_bar_id],
                [body for body in bodies if body.bar_id == landing_bar_id])

    def solve(self, grid: RebarGrid, source: Mode, destination: Mode, initial_state: np.ndarray | None = None,
              seed: int = 0, solver: str | None = None, warm_start: TransitionResult | None = None) -> TransitionResult:
        """Trajectory from ``initial_state`` ([q, h]; None: projected) in ``source`` to ``destination``.

        Without ``warm_start`` the first attempt starts from the last solution of the same edge,
        if this solver has one (later attempts start from a fresh x_des).
        """
        started = time.perf_counter()
        method = solver or self.params.solver
        if method not in SOLVERS:
            raise ValueError(f"unknown solver {method!r}; expected one of {SOLVERS}")
        robot, p = self.robot, self.params
        validate_transition(source, destination)
        geometry = transition_geometry(robot, grid, source, destination)  # unknown bars raise GridError
        q0 = None
        if initial_state is not None:
            initial_state = np.asarray(initial_state, dtype=float).ravel()
            if initial_state.shape != (robot.nq + 6,) or not np.all(np.isfinite(initial_state)):
                raise ValueError(f"initial state must hold {robot.nq + 6} finite values [q, h], got "
                                 f"{initial_state.size} values" + ("" if np.all(np.isfinite(initial_state))
                                                                   else " with NaN or inf"))
            if np.linalg.norm(initial_state[3:7]) < 1e-6:
                raise ValueError(f"initial state quaternion {initial_state[3:7]} has zero norm")
            q0 = initial_state[:robot.nq].copy()
            q0[3:7] /= np.linalg.norm(q0[3:7])
            feet = robot.foot_positions(q0)
            legs = list(robot.legs)
            for j, ((leg, bar_id), target) in enumerate(zip(source.family.stance, geometry.stance_targets,
                                                            strict=True)):
                foot = feet[legs.index(leg)]
                if np.linalg.norm(foot - target) <= STANCE_MISMATCH_TOL_M:
                    continue
                # The foot landed elsewhere on the same bar (the previous TO chose its coparameter):
                # it stays where it stands.
                bar = grid.bar(bar_id)
                on_bar = robot.foot_target_above_bar(bar.point_at(bar.closest_coparameter(foot)), bar.diameter_m)
                gap = float(np.linalg.norm(foot - on_bar))
                if gap > STANCE_MISMATCH_TOL_M:
                    return self._failure(INFEASIBLE, f"initial state: stance foot {leg} is {gap:.4f} m off its bar "
                                         f"{bar_id} in the source mode", started, method, geometry.landing_bar_id)
                geometry.stance_targets[j] = on_bar
        key = self._edge_key(grid, source, destination)
        if warm_start is None:
            warm_start = self._solved.get(key)
        iterations, outcome, desired = 0, None, None
        attempts = max(1, p.attempts)
        for attempt in range(attempts):
            # A fresh sampled target for each attempt (paper: a randomly sampled configuration);
            # early attempts get a short budget, the last one what is left of max_iterations.
            remaining = p.max_iterations - iterations
            budget = remaining if attempt == attempts - 1 else min(p.attempt_iterations, remaining)
            if budget <= 0:
                break
            desired, outcome, used, stance_ids, swing_id = self._attempt(
                grid, geometry, q0, initial_state, seed + _SEED_STRIDE * attempt, method, budget,
                warm_start if attempt == 0 else None)
            iterations += used
            if desired.success is False:
                return self._failure(INFEASIBLE, f"contact projection failed: {desired.message}", started, method,
                                     geometry.landing_bar_id)
            if outcome.converged or outcome.infeasible:
                break
        result = self._result(outcome, desired, geometry, stance_ids, swing_id, iterations, started, method)
        self._remember(key, result)
        return result

    def _attempt(self, grid: RebarGrid, geometry, q0: np.ndarray | None, initial_state: np.ndarray | None, seed: int,
                 method: str, budget: int, warm_start: TransitionResult | None):
        """One projection + NLP solve within ``budget`` iterations."""
        robot, p, problem = self.robot, self.params, self.problem
        rng = np.random.default_rng(seed)
        bodies, landing_bar = self._bodies(grid, geometry.landing_bar_id)
        en_route = bodies + landing_bar  # the swing must not pass through its own bar before it touches down
        radius = robot.config.foot_radius_m
        landing = LandingClearance(bodies, radius, p.landing_clearance_m, p.landing_search_step_m)
        shape = StepShape(p.support_knots, p.approach_knots, p.diagonal_margin_m)
        desired = desired_trajectory(robot, grid, geometry, q0, p.knots, p.dt_s, p.swing_apex_height_m, rng,
                                     self.projection, balance=p.balance_com, landing=landing, shape=shape)
        if not desired.success:
            return desired, None, 0, [], -1
        h0 = initial_state[robot.nq:robot.nq + 6] if initial_state is not None else np.zeros(6)
        x0 = state_from_configuration(desired.initial_configuration, h0, desired.landing_coparameter)
        xdes = state_from_configuration(desired.configurations, desired.momenta, desired.landing_coparameter)
        xdes[0] = x0
        w0 = self._initial_guess(xdes, geometry, warm_start)
        bounds = self._bounds(x0, geometry)
        legs = list(robot.legs)
        stance_ids = [legs.index(leg) for leg in geometry.stance_legs]
        swing_id = legs.index(geometry.swing_leg)
        path = desired.swing_path  # path[0]: the lift-off point, held through the support phase
        roll_axes = standing_bar_axes(grid, geometry, stance_ids, swing_id, path[0], robot.config.foot_radius_m)
        rest_rotations = robot.foot_rotations(desired.initial_configuration)
        iterations, outcome = 0, None
        for _ in range(max(1, p.clearance_rounds)):
            planes = clearance_planes(path, radius, en_route, p.clearance_slots, p.clearance_activation_m)
            planes[-1] = clearance_planes(path[-1:], radius, bodies, p.clearance_slots, p.clearance_activation_m)[0]
            pv = problem.parameter_vector(xdes, planes, stance_ids, swing_id, geometry.stance_targets,
                                          geometry.landing_start, geometry.landing_end, path[0], self.weights,
                                          rest_rotations, roll_axes)
            outcome = self.solvers.solve(method, w0, pv, bounds, budget - iterations, previous=outcome)
            iterations += outcome.iterations
            if not outcome.converged or iterations >= budget:
                break
            xs, _ = problem.unpack(outcome.w)
            path = np.array([robot.foot_positions(q)[swing_id] for q in configuration_from_state(xs, robot.nj)[0]])
            if path_is_clear(path[:-1], radius, en_route, CLEARANCE_TOL_M) \
                    and path_is_clear(path[-1:], radius, bodies, CLEARANCE_TOL_M):
                break
            w0 = outcome.w  # a body outside the linearised slots came close: re-linearise here
        return desired, outcome, iterations, stance_ids, swing_id

    def _initial_guess(self, xdes: np.ndarray, geometry, warm_start: TransitionResult | None) -> np.ndarray:
        problem, layout = self.problem, self.problem.layout
        if warm_start is not None and warm_start.decision is not None and len(warm_start.decision) == problem.n_w:
            w = np.array(warm_start.decision)
            xs, us = problem.unpack(w)
            xs[0] = xdes[0]
            return problem.pack(xs, us)
        legs = list(self.robot.legs)
        stance = [legs.index(leg) for leg in geometry.stance_legs]
        forces = self._momentum_rate_forces(xdes, stance, legs.index(geometry.swing_leg))
        us = np.zeros((problem.N, layout.nu))
        us[:, layout.forces] = forces.reshape(problem.N, -1)
        us[:, layout.joint_velocities] = np.diff(xdes[:, layout.joints], axis=0) / self.params.dt_s
        return problem.pack(xdes, us)

    def _momentum_rate_forces(self, xdes: np.ndarray, stance: list[int], swing: int) -> np.ndarray:
        """Foot forces (N, 4, 3) that produce x_des's momentum rate (eq. 10), least-norm per knot,
        on the stance feet and, through the support phase, the swing foot.

        A guess that already satisfies the centroidal dynamics leaves the solver only the
        kinematics to fix; equal thirds of the weight would not carry x_des's accelerations.
        """
        robot, p = self.robot, self.params
        mass = self.problem.sym.mass_kg
        foot_drop = np.array([0.0, 0.0, robot.config.foot_radius_m])
        qs = configuration_from_state(xdes[:-1], robot.nj)[0]
        rate = np.diff(xdes[:, :6], axis=0) / p.dt_s
        rate[:, 2] += mass * p.gravity_mps2
        forces = np.zeros((len(qs), 4, 3))
        for k, q in enumerate(qs):
            feet = [*stance, swing] if k < p.support_knots else stance
            arms = robot.foot_positions(q)[feet] - foot_drop - robot.com(q)
            A = np.vstack([np.hstack([np.eye(3)] * len(feet)), np.hstack([pin.skew(a) for a in arms])])
            forces[k, feet] = (np.linalg.pinv(A) @ rate[k]).reshape(len(feet), 3)
        return forces

    def _bounds(self, x0: np.ndarray, geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        problem, layout, robot = self.problem, self.problem.layout, self.robot
        nx, nu = layout.nx, layout.nu
        x_lo, x_hi = np.full(nx, -np.inf), np.full(nx, np.inf)
        x_lo[layout.joints], x_hi[layout.joints] = robot.lower_joint_limits, robot.upper_joint_limits
        x_lo[layout.coparameter], x_hi[layout.coparameter] = 0.0, 1.0
        tilt = slice(layout.base_euler.start + 1, layout.base_euler.stop)  # euler zyx: pitch, roll
        x_lo[tilt], x_hi[tilt] = -self.params.max_base_tilt_rad, self.params.max_base_tilt_rad
        u_lo, u_hi = np.full((problem.N, nu), -np.inf), np.full((problem.N, nu), np.inf)
        u_lo[:, layout.joint_velocities], u_hi[:, layout.joint_velocities] = (-robot.velocity_limits,
                                                                               robot.velocity_limits)
        legs = list(robot.legs)
        swing = legs.index(geometry.swing_leg)
        for leg in geometry.stance_legs:
            u_lo[:, 3 * legs.index(leg) + 2] = self.params.min_stance_force_n
        lift_off = self.params.support_knots
        u_lo[:lift_off, 3 * swing + 2] = 0.0  # it pushes, never pulls, while it still stands
        u_lo[lift_off:, 3 * swing:3 * swing + 3] = u_hi[lift_off:, 3 * swing:3 * swing + 3] = 0.0
        x0_lo, x0_hi = x0.copy(), x0.copy()
        x0_lo[layout.coparameter], x0_hi[layout.coparameter] = 0.0, 1.0
        lbw = problem.pack(np.vstack([x0_lo] + [x_lo] * problem.N), u_lo)
        ubw = problem.pack(np.vstack([x0_hi] + [x_hi] * problem.N), u_hi)
        lbg, ubg = problem.constraint_bounds()
        return lbw, ubw, lbg, ubg

    def _failure(self, status: int, message: str, started: float, method: str, bar_id: int) -> TransitionResult:
        return TransitionResult(False, status, math.inf, float("nan"), None, None, 0,
                                time.perf_counter() - started, message, method, bar_id)

    def _result(self, outcome, desired: DesiredTrajectory, geometry, stance_ids: list[int], swing_id: int,
                iterations: int, started: float, method: str) -> TransitionResult:
        elapsed = time.perf_counter() - started
        if outcome is None or not outcome.converged:
            reason = outcome.status if outcome is not None else "not run"
            status = INFEASIBLE if outcome is not None and outcome.infeasible else SOLVER_FAILURE
            return TransitionResult(False, status, math.inf, float("nan"), None, None, iterations, elapsed,
                                    f"{method} did not converge ({reason}) after {iterations} iterations", method,
                                    geometry.landing_bar_id)
        trajectory, final_state, chi = self.trajectory_from_solution(outcome.w, stance_ids, swing_id)
        cost = float(outcome.cost)
        if cost > self.params.cost_max:
            return TransitionResult(False, COST_ABOVE_MAX, cost, chi, trajectory, final_state, iterations, elapsed,
                                    f"optimal cost J = {cost:.4g} exceeds J_max = {self.params.cost_max:.4g}",
                                    method, geometry.landing_bar_id, outcome.w)
        return TransitionResult(True, OK, cost, chi, trajectory, final_state, iterations, elapsed,
                                f"solved by {method} in {iterations} iterations", method, geometry.landing_bar_id,
                                outcome.w)

    def trajectory_from_solution(self, w: np.ndarray, stance_ids: list[int],
                                 swing_id: int) -> tuple[WholeBodyTrajectory, np.ndarray, float]:
        """The N+1-knot trajectory, the final state [q, h] and the landing coparameter of a solution."""
        robot, problem, layout = self.robot, self.problem, self.problem.layout
        xs, us = problem.unpack(w)
        N = problem.N
        qs, hs = configuration_from_state(xs, robot.nj)
        forces = np.zeros((N + 1, 4, 3))
        forces[:N] = us[:, layout.forces].reshape(N, 4, 3)
        forces[N] = forces[N - 1]
        vj = np.vstack([us[:, layout.joint_velocities], us[-1:, layout.joint_velocities]])
        contact = np.zeros((N + 1, 4), dtype=bool)
        contact[:, stance_ids] = True
        contact[:self.params.support_knots, swing_id] = True  # the support phase: it lifts off after it
        contact[N, swing_id] = True
        trajectory = WholeBodyTrajectory(
            time_s=np.arange(N + 1) * self.params.dt_s, base_pose=qs[:, :7], joint_positions=qs[:, 7:],
            momentum=hs, joint_velocities=vj, contact_forces=forces,
            foot_positions=np.array([robot.foot_positions(q) for q in qs]), contact=contact,
            joint_names=list(robot.joint_names))
        chi = float(np.clip(xs[N, layout.coparameter], 0.0, 1.0))
        return trajectory, np.concatenate([qs[N], hs[N]]), chi
