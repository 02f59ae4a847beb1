"""Convex centroidal MPC over the planned, fixed contact sequence (paper section VI-D, 100 Hz).

A single-rigid-body model linearised about the reference yaw: state
``x = [rpy, com, omega, com_velocity, g]`` (13), input the four feet's contact forces (12,
world frame). Swing feet carry zero force, stance feet stay in the friction polygon inscribed in
the cone ``|f_t| <= mu f_z`` (core/control/friction.py) with ``f_min <= f_z <= f_max``. The
horizon is condensed into a dense QP over the forces and solved with proxsuite, warm-started
from the previous solve.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import proxsuite

from rebar_planner.core.control.friction import friction_bounds, friction_polygon
from rebar_planner.core.control.qp import cold_solve
from rebar_planner.core.control.reference import GRAVITY_M_S2, Reference
from rebar_planner.core.params_doc import param

NX = 13  # rpy, com, omega, com velocity, gravity
NF = 12  # four feet x 3 force components


@dataclass(frozen=True)
class MpcParameters:
    """Horizon, weights and contact limits of the centroidal MPC."""

    horizon_steps: int = param(10, "MPC horizon, steps", low=1)
    step_dt_s: float = param(0.02, "MPC step length, s", low=0.0)
    # cone, as the WBC's: a margin below the foot-bar friction (0.6); widened per reference
    friction: float = param(0.4, "MPC friction cone coefficient (widened per reference)", low=0.0)
    # 4 is the TO's own pyramid
    friction_sides: int = param(4, "sides of the friction polygon inscribed in the cone", low=3)
    min_normal_force_n: float = param(1.0, "least normal force of a stance foot, N", low=0.0, live=True)
    max_normal_force_n: float = param(150.0, "largest normal force of a stance foot, N", low=0.0, live=True)
    weight_orientation: tuple[float, float, float] = param((50.0, 50.0, 20.0), "MPC state weight on roll, pitch, yaw",
                                                           live=True)
    weight_position: tuple[float, float, float] = param(
        (200.0, 200.0, 300.0), "MPC state weight on the CoM position x, y, z", live=True)
    weight_angular_velocity: tuple[float, float, float] = param(
        (1.0, 1.0, 1.0), "MPC state weight on the angular velocity", live=True)
    weight_velocity: tuple[float, float, float] = param((10.0, 10.0, 10.0), "MPC state weight on the CoM velocity",
                                                        live=True)
    weight_force: float = param(1e-4, "MPC weight on the deviation from the reference forces, per N^2",
                                low=0.0, live=True)
    max_iterations: int = param(100, "proxsuite iterations of the MPC QP", low=1, live=True)
    eps_abs: float = param(1e-6, "proxsuite absolute tolerance of the MPC QP", low=0.0, live=True)

    def __post_init__(self) -> None:
        if self.horizon_steps < 1 or self.step_dt_s <= 0.0:
            raise ValueError(f"MPC horizon must be >= 1 step of positive length, got {self.horizon_steps} x "
                             f"{self.step_dt_s} s")


@dataclass
class CentroidalState:
    """The single-rigid-body state the MPC starts from (world frame)."""

    rpy: np.ndarray  # rad
    com: np.ndarray  # m
    angular_velocity: np.ndarray  # rad/s, world
    com_velocity: np.ndarray  # m/s

    def vector(self) -> np.ndarray:
        return np.concatenate([self.rpy, self.com, self.angular_velocity, self.com_velocity, [-GRAVITY_M_S2]])


@dataclass
class MpcSolution:
    """First-step forces for the WBC, the whole force plan and the predicted states."""

    forces: np.ndarray  # (4, 3) N, world, first step
    force_plan: np.ndarray  # (N, 4, 3)
    predicted_states: np.ndarray  # (N, 13)
    status: str
    iterations: int
    info: dict = field(default_factory=dict)


class CentroidalMpc:
    """Builds and solves the condensed MPC QP for a robot of mass ``mass_kg`` and body inertia ``inertia``."""

    def __init__(self, mass_kg: float, inertia_body: np.ndarray, params: MpcParameters | None = None) -> None:
        self.p = params or MpcParameters()
        self.mass_kg = float(mass_kg)
        self.inertia_body = np.asarray(inertia_body, dtype=float)
        n = self.p.horizon_steps
        self.nu = NF * n
        self._qp: proxsuite.proxqp.dense.QP | None = None
        self._structure: tuple[bool, ...] = ()
        self._warm = False
        q_diag = np.concatenate([self.p.weight_orientation, self.p.weight_position, self.p.weight_angular_velocity,
                                 self.p.weight_velocity, [0.0]])
        self.q_weights = np.tile(q_diag, n)
        self.set_friction(self.p.friction)

    def set_friction(self, mu: float) -> None:
        """Use the friction polygon of the cone ``|f_t| <= mu f_z`` from the next solve on (a new, cold QP)."""
        if not mu > 0.0:
            raise ValueError(f"MPC friction must be positive, got {mu}")
        self.friction = float(mu)
        self._polygon = friction_polygon(mu, self.p.friction_sides)
        self._polygons: dict[int, np.ndarray] = {}
        self._qp = None

    def _qp_for(self, structure: tuple[bool, ...]) -> proxsuite.proxqp.dense.QP:
        """The QP for this contact pattern over the horizon; a new pattern gets a new (cold) QP."""
        if self._qp is None or structure != self._structure:
            n = int(sum(structure))
            self._qp = proxsuite.proxqp.dense.QP(n, 0, (self.p.friction_sides + 1) * (n // 3))
            self._qp.settings.eps_abs = self.p.eps_abs
            self._qp.settings.max_iter = self.p.max_iterations
            self._qp.settings.verbose = False
            self._qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._structure = structure
            self._warm = False
        return self._qp

    def solve(self, state: CentroidalState, reference: Reference, time_s: float) -> MpcSolution:
        """Plan forces over the horizon starting at ``time_s`` (s, reference time)."""
        p, n, dt = self.p, self.p.horizon_steps, self.p.step_dt_s
        x0 = state.vector()
        if not np.all(np.isfinite(x0)):
            raise ValueError(f"MPC state must be finite, got {x0}")
        knots = reference.sample_many(time_s + dt * np.arange(n + 1))
        contacts = knots["contact"][:n]  # (n, 4): stance flags at the start of each step
        yaw = float(np.mean(knots["rpy"][1:, 2]))
        rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        inv_inertia = np.linalg.inv(rz @ self.inertia_body @ rz.T)
        a = np.eye(NX)
        a[0:3, 6:9] = rz.T * dt
        a[3:6, 9:12] = np.eye(3) * dt
        a[11, 12] = dt
        # b_k: forces at the feet about the CoM (angular) and on the CoM (linear), per step and foot.
        r = knots["foot_positions"][:n] - knots["com"][:n, None, :]  # (n, 4, 3)
        skew = np.zeros((n, 4, 3, 3))
        skew[..., 0, 1], skew[..., 0, 2], skew[..., 1, 2] = -r[..., 2], r[..., 1], -r[..., 0]
        skew[..., 1, 0], skew[..., 2, 0], skew[..., 2, 1] = r[..., 2], -r[..., 1], r[..., 0]
        b_steps = np.zeros((n, NX, NF))
        b_steps[:, 6:9, :] = (np.einsum("ij,nfjk->nifk", inv_inertia, skew) * dt).reshape(n, 3, NF)
        b_steps[:, 9:12, :] = np.tile(np.eye(3) * dt / self.mass_kg, (1, 4))
        # Condensed prediction X = aqp x0 + bqp U, built row block by row block.
        aqp = np.empty((NX * n, NX))
        bqp = np.zeros((NX * n, self.nu))
        power = np.eye(NX)
        for k in range(n):
            power = a @ power
            aqp[NX * k:NX * (k + 1)] = power
            if k:
                bqp[NX * k:NX * (k + 1), :NF * k] = a @ bqp[NX * (k - 1):NX * k, :NF * k]
            bqp[NX * k:NX * (k + 1), NF * k:NF * (k + 1)] = b_steps[k]
        x_ref = np.hstack([knots["rpy"][1:], knots["com"][1:], knots["base_angular_velocity"][1:],
                           knots["com_velocity"][1:], np.full((n, 1), -GRAVITY_M_S2)])
        # Keep the reference yaw continuous with the measured yaw.
        x_ref[:, 2] = x0[2] + np.angle(np.exp(1j * (x_ref[:, 2] - x0[2])))
        x_ref = x_ref.ravel()
        u_ref = knots["contact_forces"][:n].reshape(-1)
        stance = np.repeat(contacts.ravel(), 3)
        free = np.flatnonzero(stance)  # swing feet carry no force: their variables are dropped
        bs = bqp[:, free]
        qb = bs * self.q_weights[:, None]
        h = bs.T @ qb + p.weight_force * np.eye(len(free))
        h = 0.5 * (h + h.T)
        g = qb.T @ (aqp @ x0 - x_ref) - p.weight_force * u_ref[free]
        n_feet = len(free) // 3
        c = self._polygons.get(n_feet)
        if c is None:
            c = self._polygons[n_feet] = np.kron(np.eye(n_feet), self._polygon)
        lower, upper = (np.tile(b, n_feet) for b in friction_bounds(p.friction_sides, True, p.min_normal_force_n,
                                                                     p.max_normal_force_n))
        qp = self._qp_for(tuple(stance))
        if qp.results.x.size == len(free) and self._warm:
            qp.update(H=h, g=g)
        else:
            qp.init(h, g, None, None, c, lower, upper)
        self._warm = True
        qp.solve()
        if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            cold_solve(qp, h, g, None, None, c, lower, upper)  # a warm start can fail where a cold one solves
        u = np.zeros(self.nu)
        u[free] = qp.results.x
        info = qp.results.info
        status = str(info.status).split(".")[-1]
        if not np.all(np.isfinite(u)):
            u = u_ref.copy()
            status = "NONFINITE"
        forces = u.reshape(n, 4, 3)
        predicted = (aqp @ x0 + bqp @ u).reshape(n, NX)
        return MpcSolution(forces=forces[0].copy(), force_plan=forces, predicted_states=predicted, status=status,
                           iterations=int(info.iter), info={"solve_time_us": float(info.solve_time)})
