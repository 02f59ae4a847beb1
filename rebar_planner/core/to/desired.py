"""The TO's reference x_des (paper section IV-C): contact projection, then swing-foot splines.

A transition may open with a support phase (``StepShape.support_knots``): the swing foot stays
on its lift-off point while the body starts to move, then follows its spline, the last
``StepShape.approach_knots`` of it straight down onto the landing point.

A sampled configuration is projected onto the source mode (stance feet on their bar
points, the swing foot at its lift-off point) and onto the destination mode (the landing
foot anywhere on its bar). Between them the swing foot follows a cubic spline from
lift-off to landing over an apex; the rest of the body is interpolated and each knot is
pulled back onto its contacts, which gives a kinematically consistent x_des. The
destination projection also places the CoM over both this step's and the next step's
support triangles (core/balance.py), so x_des stays statically balanced. Where that
projection slides the landing foot against another bar or an obstacle, the foot is moved
to the nearest free point of its bar: the TO linearises its clearance at x_des and could
not get out of such a touch-down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rebar_planner.core.balance import balance_point, polygon_centroid
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import Mode
from rebar_planner.core.projection import (
    BarConstraint,
    ProjectionParameters,
    ProjectionResult,
    nominal_base_pose,
    project_to_contacts,
    sample_configuration,
)
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.clearance import CollisionBody, clear_along_segment, path_is_clear


@dataclass
class TransitionGeometry:
    """Which feet do what in one transition, with their foot-frame targets (m)."""

    swing_leg: str
    stance_legs: tuple[str, ...]
    stance_targets: np.ndarray  # (3, 3)
    landing_bar_id: int
    landing_start: np.ndarray  # foot-frame target at chi = 0 on the landing bar
    landing_end: np.ndarray  # ... at chi = 1
    landing_guess: float  # the destination mode's coparameter of the landing foot
    next_swing_leg: str  # the destination mode's swing leg: it lifts off right after this transition
    stance_bar_ids: tuple[int, ...] = ()  # the bar under each stance foot, in stance_legs order

    def landing_target(self, chi: float) -> np.ndarray:
        return self.landing_start + chi * (self.landing_end - self.landing_start)

    def balance_point(self, chi: float, diagonal_margin_m: float = 0.0) -> np.ndarray:
        """CoM ground point (m) balanced on this transition's stance and the next one's (core/balance.py)."""
        shared = [t for leg, t in zip(self.stance_legs, self.stance_targets, strict=True) if leg != self.next_swing_leg]
        return balance_point(self.stance_targets, np.array(shared), self.landing_target(chi), diagonal_margin_m)


@dataclass(frozen=True)
class LandingClearance:
    """Where the swing foot (a ``radius_m`` sphere) may touch down: ``clearance_m`` (m) from every
    one of ``bodies``, searched every ``step_m`` (m) along the landing bar."""

    bodies: list[CollisionBody]
    radius_m: float
    clearance_m: float
    step_m: float


@dataclass(frozen=True)
class StepShape:
    """How x_des spends a transition's knots: the first ``support_knots`` with the swing foot still
    down, the last ``approach_knots`` straight down onto the landing point, and at a diagonal
    switch the CoM ``diagonal_margin_m`` (m) inside the stance (core/balance.py)."""

    support_knots: int = 0
    approach_knots: int = 0
    diagonal_margin_m: float = 0.0


@dataclass
class DesiredTrajectory:
    """x_des as configurations (N+1, nq) and momenta (N+1, 6), the spline and the projections' outcome."""

    success: bool
    message: str
    configurations: np.ndarray | None = None
    momenta: np.ndarray | None = None
    swing_path: np.ndarray | None = None  # (N+1, 3)
    landing_coparameter: float = float("nan")
    initial_configuration: np.ndarray | None = None


def transition_geometry(robot: RobotModel, grid: RebarGrid, source: Mode, destination: Mode) -> TransitionGeometry:
    """Stance targets of the source mode and the landing segment of the swing foot."""
    swing = source.family.swing_leg
    targets = np.array([
        robot.foot_target_above_bar(grid.point_on_bar(bar_id, chi), grid.bar(bar_id).diameter_m)
        for (_, bar_id), chi in zip(source.family.stance, source.coparameters, strict=True)
    ])
    bar_id = destination.family.bar_of(swing)
    bar = grid.bar(bar_id)
    return TransitionGeometry(
        swing_leg=swing, stance_legs=source.family.stance_legs, stance_targets=targets, landing_bar_id=bar_id,
        landing_start=robot.foot_target_above_bar(bar.start, bar.diameter_m),
        landing_end=robot.foot_target_above_bar(bar.end, bar.diameter_m),
        landing_guess=destination.coparameter_of(swing), next_swing_leg=destination.family.swing_leg,
        stance_bar_ids=tuple(bar_id for _, bar_id in source.family.stance))


def swing_spline(lift_off: np.ndarray, landing: np.ndarray, apex_height_m: float, knots: int,
                 approach_knots: int = 0) -> np.ndarray:
    """Cubic swing-foot path (knots+1, 3): smooth-step in the plane, up to an apex and down in z; the
    planar part arrives ``approach_knots`` early, so that the foot comes straight down at the end."""
    s = np.linspace(0.0, 1.0, knots + 1)
    planar = np.clip(s * knots / max(knots - approach_knots, 1), 0.0, 1.0)
    blend = 3.0 * planar ** 2 - 2.0 * planar ** 3
    path = lift_off + blend[:, None] * (landing - lift_off)
    apex = max(lift_off[2], landing[2]) + apex_height_m
    up, down = np.clip(2.0 * s, 0.0, 1.0), np.clip(2.0 * s - 1.0, 0.0, 1.0)
    z_up = lift_off[2] + (3.0 * up ** 2 - 2.0 * up ** 3) * (apex - lift_off[2])
    z_down = apex + (3.0 * down ** 2 - 2.0 * down ** 3) * (landing[2] - apex)
    path[:, 2] = np.where(s <= 0.5, z_up, z_down)
    return path


def default_lift_off(robot: RobotModel, grid: RebarGrid, geometry: TransitionGeometry) -> np.ndarray:
    """Where the swing foot stands when no initial state is given: the bar point nearest to the
    mirror image of its landing point about its nominal position (a step of the same length)."""
    legs = list(robot.legs)
    feet = np.zeros((4, 3))
    for leg, target in zip(geometry.stance_legs, geometry.stance_targets, strict=True):
        feet[legs.index(leg)] = target
    landing = geometry.landing_target(geometry.landing_guess)
    feet[legs.index(geometry.swing_leg)] = landing
    base, yaw = nominal_base_pose(robot, feet)
    q = robot.configuration(base, yaw)
    nominal = robot.foot_positions(q)[legs.index(geometry.swing_leg)]
    nearest = grid.nearest_bar_point(2.0 * nominal - landing)
    return robot.foot_target_above_bar(nearest.point, grid.bar(nearest.bar_id).diameter_m)


def desired_trajectory(robot: RobotModel, grid: RebarGrid, geometry: TransitionGeometry,
                       initial_configuration: np.ndarray | None, knots: int, dt_s: float, apex_height_m: float,
                       rng: np.random.Generator, params: ProjectionParameters,
                       balance: bool = True, landing: LandingClearance | None = None,
                       shape: StepShape = StepShape()) -> DesiredTrajectory:
    """Project sampled configurations onto both modes and build x_des between them; with
    ``balance`` the projections also put the CoM over the stance (TransitionGeometry.balance_point),
    with ``landing`` the swing foot lands clear of other bars and obstacles where its bar allows.
    ``shape`` says when the swing foot lifts off and when the body arrives."""
    legs = list(robot.legs)
    swing = legs.index(geometry.swing_leg)
    fixed = dict(zip(geometry.stance_legs, geometry.stance_targets, strict=True))
    if initial_configuration is None:
        lift_off = default_lift_off(robot, grid, geometry)
    else:
        lift_off = robot.foot_positions(initial_configuration)[swing]

    feet = np.zeros((4, 3))
    for leg, target in fixed.items():
        feet[legs.index(leg)] = target
    if initial_configuration is None:
        feet[swing] = lift_off
        base, yaw = nominal_base_pose(robot, feet)
        source = _project_balanced(robot, sample_configuration(robot, rng, base, yaw, params),
                                   {**fixed, geometry.swing_leg: lift_off}, None, params,
                                   polygon_centroid(geometry.stance_targets[:, :2])[0] if balance else None)
        if not source.success:
            return DesiredTrajectory(False, f"source mode: {source.message}")
        q_start = source.configuration
    else:
        q_start = np.asarray(initial_configuration, float)

    feet[swing] = geometry.landing_target(geometry.landing_guess)
    base, yaw = nominal_base_pose(robot, feet)
    on_bar = BarConstraint(geometry.swing_leg, geometry.landing_start, geometry.landing_end, geometry.landing_guess)
    sample = sample_configuration(robot, rng, base, yaw, params)
    margin = shape.diagonal_margin_m
    destination = _project_balanced(robot, sample, fixed, on_bar, params,
                                    geometry.balance_point(geometry.landing_guess, margin) if balance else None)
    if not destination.success:
        return DesiredTrajectory(False, f"destination mode: {destination.message}")
    chi = float(destination.coparameter)
    if landing is not None:
        destination, chi = _land_clear(robot, geometry, destination, chi, sample, fixed, params,
                                       margin if balance else None, landing)

    support = shape.support_knots
    path = np.vstack([np.tile(lift_off, (support, 1)),
                      swing_spline(lift_off, geometry.landing_target(chi), apex_height_m, knots - support,
                                   shape.approach_knots)])
    interp = ProjectionParameters(**{**params.__dict__, "max_iterations": 15, "tolerance_m": 1e-6})
    qs = [q_start]
    for k in range(1, knots + 1):
        s = k / knots
        blend = 3.0 * s ** 2 - 2.0 * s ** 3
        guess = pin.interpolate(robot.model, q_start, destination.configuration, blend)
        guess[7:] = 0.5 * (guess[7:] + qs[-1][7:])  # keep the previous knot's leg posture as a seed
        knot = project_to_contacts(robot, guess, {**fixed, geometry.swing_leg: path[k]}, None, interp)
        qs.append(knot.configuration)
    qs = np.array(qs)
    momenta = centroidal_momenta(robot, qs, dt_s)
    return DesiredTrajectory(True, "projected", qs, momenta, path, chi, q_start)


def _land_clear(robot: RobotModel, geometry: TransitionGeometry, destination: ProjectionResult, chi: float,
                sample: np.ndarray, fixed: dict[str, np.ndarray], params: ProjectionParameters,
                diagonal_margin_m: float | None, landing: LandingClearance) -> tuple[ProjectionResult, float]:
    """The destination projection, or one with the landing foot fixed at the nearest free point of
    its bar (on either side) where the sliding projection put it against another bar or an obstacle:
    there the TO's clearance half-spaces and the landing constraint leave no feasible touch-down.
    ``diagonal_margin_m`` None: the CoM is not balanced."""
    target = geometry.landing_target(chi)
    if path_is_clear(target[None], landing.radius_m, landing.bodies, -landing.clearance_m):
        return destination, chi
    # One search step of margin, so that the TO may still slide the landing a little.
    chis, clear = clear_along_segment(geometry.landing_start, geometry.landing_end, landing.radius_m,
                                      landing.bodies, landing.clearance_m + landing.step_m, landing.step_m)
    below, above = chis[clear & (chis < chi)], chis[clear & (chis > chi)]
    candidates = sorted([*below[-1:], *above[:1]], key=lambda c: abs(c - chi))
    for free in candidates:
        moved = _project_balanced(robot, sample, {**fixed, geometry.swing_leg: geometry.landing_target(free)}, None,
                                  params, None if diagonal_margin_m is None
                                  else geometry.balance_point(free, diagonal_margin_m))
        if moved.success:
            return ProjectionResult(True, moved.configuration, float(free), moved.residual_m, moved.iterations,
                                    moved.message), float(free)
    return destination, chi


def _project_balanced(robot: RobotModel, q: np.ndarray, fixed: dict[str, np.ndarray], on_bar: BarConstraint | None,
                      params: ProjectionParameters, com_xy: np.ndarray | None) -> ProjectionResult:
    """Contact projection with the CoM over ``com_xy``; without that target where it cannot be met."""
    result = project_to_contacts(robot, q, fixed, on_bar, params, com_xy=com_xy)
    if com_xy is not None and not result.success:
        result = project_to_contacts(robot, q, fixed, on_bar, params)
    return result


def centroidal_momenta(robot: RobotModel, configurations: np.ndarray, dt_s: float) -> np.ndarray:
    """h = A(q) v at each knot with v from finite differences of the configurations (last repeats)."""
    out = np.zeros((len(configurations), 6))
    for k in range(len(configurations) - 1):
        v = pin.difference(robot.model, configurations[k], configurations[k + 1]) / dt_s
        out[k] = pin.computeCentroidalMap(robot.model, robot.data, configurations[k]) @ v
    out[-1] = 0.0
    return out
