"""Independent re-check of a written plan (``rebar plan --out DIR``: plan.json + trajectory.npz).

It re-derives every constraint of the contact plan and of eq. 9 from the written files with
pinocchio (kinematics, CoM, centroidal map) and coal (signed distances), never with the
casadi expressions that produced the plan. Per transition i (mode i -> mode i+1, trajectory
knots ``segment_starts[i] .. segment_starts[i+1]``) it checks:

- ``foothold``: every stance foot, at every knot, rests on the bar its mode names, and the
  landing foot on its new bar at the last knot. The error is the distance of the foot
  sphere's contact point (the sphere point nearest the bar axis) from the bar axis minus
  the bar radius, i.e. ``|dist(centre, axis segment) - r_foot - r_bar|``; stance feet must
  also not slide (displacement over the transition). plan.json's own foothold points must
  lie on their bars at their coparameters.
- ``clearance``: every foot sphere keeps a coal signed distance >= 0 (up to the NLP's
  constraint tolerance) to every obstacle at every knot, and the swing foot to every bar from
  lift-off, its landing bar too until the knot where it touches down.
- ``mode_sequence``: consecutive modes follow the footfall sequence and core/modes.py's
  semantics (the swing foot lands, the next swing foot was in stance, the other feet stay
  on the same bars at the same coparameters), and the trajectory's contact flags match: the
  stance feet, and the swing foot through the support phase a transition may open with.
- ``dynamics``: the explicit-Euler defect of the centroidal dynamics (eq. 10) per step.
- ``friction_cone`` and ``swing_force``: ``||f_t|| <= mu f_z``, ``f_z >= 0`` on the feet in
  contact, zero force on the swing foot from lift-off, on every knot whose input the file
  holds; in the support phase the swing foot does not slide either.

At the knot two transitions share, the trajectory holds the later transition's inputs
(``WholeBodyTrajectory.concatenate``), so every step of every transition is checked.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import coal
import numpy as np

from rebar_planner.core.grid import Bar, RebarGrid
from rebar_planner.core.modes import LEGS, Foothold, Mode, ModeFamily
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.check import dynamics_defect, support_knots
from rebar_planner.core.to.clearance import bar_body
from rebar_planner.core.trajectory import ARRAYS, WholeBodyTrajectory

PLAN_FILE = "plan.json"
TRAJECTORY_FILE = "trajectory.npz"

FOOTHOLD, CLEARANCE, SEQUENCE = "foothold", "clearance", "mode_sequence"
DYNAMICS, FRICTION, SWING_FORCE = "dynamics", "friction_cone", "swing_force"
GRID = "grid"
CHECKS: tuple[str, ...] = (FOOTHOLD, CLEARANCE, SEQUENCE, DYNAMICS, FRICTION, SWING_FORCE)

_BAR_SEARCH_MARGIN_M = 0.05  # bars farther than this from the swing foot are not passed to coal


class PlanFileError(ValueError):
    """A plan directory is missing a file or holds malformed data; the message names which."""


@dataclass(frozen=True)
class PlanCheckTolerances:
    """Acceptance thresholds (m, N, and per-step defect units of eq. 10: N s, m, rad)."""

    foothold_m: float = 1e-3
    coparameter: float = 1e-9  # shared stance feet keep their coparameter between modes
    obstacle_clearance_m: float = 1e-6  # the NLP's constraint tolerance (to_server.yaml tolerance)
    bar_clearance_m: float = 1e-5  # the lift-off foot touches its bar at the first knot: round-off
    dynamics: float = 1e-4
    force_n: float = 1e-4


@dataclass(frozen=True)
class WrittenPlan:
    """What ``rebar plan --out DIR`` wrote: the start footholds, the modes and the trajectory."""

    document: dict[str, Any]
    start_footholds: tuple[Foothold, ...]
    modes: tuple[Mode, ...]
    trajectory: WholeBodyTrajectory
    mode_errors: tuple[str, ...] = ()  # modes of plan.json that core/modes.py rejects

    @property
    def grid_fingerprint(self) -> str:
        return str(self.document.get("grid_fingerprint", ""))


@dataclass
class TransitionCheck:
    """The largest violation of each check on one transition, and the failures named by check."""

    index: int
    swing_leg: str
    landing_bar_id: int
    foothold_error_m: float = 0.0
    landing_offset_m: float = 0.0  # landed foot vs plan.json's foothold, along the bar (information only)
    min_obstacle_clearance_m: float = np.inf
    min_bar_clearance_m: float = np.inf
    dynamics_residual: float = 0.0
    friction_violation_n: float = 0.0
    swing_force_n: float = 0.0
    steps_checked: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)  # (check, detail)

    def fail(self, check: str, detail: str) -> None:
        self.failures.append((check, detail))

    @property
    def failed_checks(self) -> set[str]:
        return {check for check, _ in self.failures}


@dataclass
class PlanCheckReport:
    """Per-transition checks plus failures of the plan as a whole."""

    transitions: list[TransitionCheck]
    plan_failures: list[tuple[str, str]] = field(default_factory=list)

    @property
    def failures(self) -> list[tuple[str, str]]:
        """Every failure as (check, detail), the transition named in the detail."""
        return list(self.plan_failures) + [(c, f"transition {t.index}: {d}") for t in self.transitions
                                           for c, d in t.failures]

    @property
    def failed_checks(self) -> list[str]:
        return sorted({check for check, _ in self.failures})

    @property
    def ok(self) -> bool:
        return not self.failures

    def table(self) -> str:
        """One row per transition: the worst value of each check and the checks that failed."""
        header = (f"{'#':>3} {'swing':>5} {'bar':>4} {'foothold mm':>11} {'land d mm':>9} {'obst mm':>8} "
                  f"{'bar mm':>7} {'dyn resid':>9} {'cone N':>8} {'swing N':>8} {'steps':>7}  result")
        rows = [header, "-" * len(header)]
        for t in self.transitions:
            result = "ok" if not t.failures else "FAIL " + ",".join(sorted(t.failed_checks))
            rows.append(f"{t.index:>3} {t.swing_leg:>5} {t.landing_bar_id:>4} {1e3 * t.foothold_error_m:>11.4f} "
                        f"{1e3 * t.landing_offset_m:>9.2f} {_mm(t.min_obstacle_clearance_m):>8} "
                        f"{_mm(t.min_bar_clearance_m):>7} {t.dynamics_residual:>9.2e} "
                        f"{t.friction_violation_n:>8.1e} {t.swing_force_n:>8.1e} "
                        f"{t.steps_checked:>7}  {result}")
        return "\n".join(rows)


def _mm(value_m: float) -> str:
    return "inf" if not np.isfinite(value_m) else f"{1e3 * value_m:.2f}"


# ---------------------------------------------------------------------------------- reading

def read_plan(plan_dir: str | Path) -> WrittenPlan:
    """Read plan.json and trajectory.npz of ``plan_dir``; raise PlanFileError naming what is wrong."""
    plan_dir = Path(plan_dir)
    plan_path, trajectory_path = plan_dir / PLAN_FILE, plan_dir / TRAJECTORY_FILE
    try:
        document = json.loads(plan_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise PlanFileError(f"{plan_path}: cannot read the plan ({exc})") from None
    try:
        start = tuple(_foothold(f) for f in document["start_footholds"])
        raw_modes = [(m["swing_leg"], [_foothold(f) for f in m["stance"]]) for m in document["modes"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise PlanFileError(f"{plan_path}: malformed plan ({type(exc).__name__}: {exc})") from None
    modes, errors = [], []
    for i, (swing, stance) in enumerate(raw_modes):
        try:
            family = ModeFamily(tuple((f.leg, f.bar_id) for f in stance), swing)
            modes.append(Mode(family, tuple(f.coparameter for f in stance)))
        except ValueError as exc:
            errors.append(f"mode {i}: {exc}")
    return WrittenPlan(document, start, tuple(modes) if not errors else (), read_trajectory(trajectory_path),
                       tuple(errors))


def _foothold(entry: dict[str, Any]) -> Foothold:
    return Foothold(str(entry["leg"]), int(entry["bar_id"]), float(entry["coparameter"]))


def read_trajectory(path: str | Path) -> WholeBodyTrajectory:
    """The whole-body trajectory of ``rebar plan`` (np.savez arrays, one per field)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [name for name in (*ARRAYS, "segment_starts") if name not in data]
            if missing:
                raise PlanFileError(f"{path}: missing arrays {missing}")
            arrays = {name: np.asarray(data[name]) for name in ARRAYS}
            segment_starts = [int(s) for s in data["segment_starts"]]
            joint_names = [str(n) for n in data["joint_names"]] if "joint_names" in data else []
    except (OSError, ValueError) as exc:
        if isinstance(exc, PlanFileError):
            raise
        raise PlanFileError(f"{path}: cannot read the trajectory ({exc})") from None
    try:
        return WholeBodyTrajectory(**arrays, joint_names=joint_names, segment_starts=segment_starts)
    except ValueError as exc:
        raise PlanFileError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------------------- geometry

def foothold_error_m(foot_center: np.ndarray, bar: Bar, foot_radius_m: float) -> float:
    """Distance (m) of the foot sphere's contact point from the bar axis, minus the bar radius.

    The contact point is the sphere point nearest the axis segment, so the error is
    ``|dist(centre, axis) - r_foot - r_bar|``: 0 for a foot resting on the bar.
    """
    return abs(bar.distance_to(foot_center) - foot_radius_m - 0.5 * bar.diameter_m)


class BarBodies:
    """The grid's bars as coal cylinders, for signed distances of foot spheres (m)."""

    def __init__(self, grid: RebarGrid) -> None:
        self.grid = grid
        self._bodies: dict[int, tuple[coal.CollisionGeometry, coal.Transform3s]] = {}
        for bar in grid.bars:
            body = bar_body(grid, bar.id)  # the coal cylinder of the bar, nothing of the TO's NLP
            self._bodies[bar.id] = (body.shape, body.placement)

    def min_distance(self, center: np.ndarray, radius_m: float, excluded: set[int]) -> float:
        """Smallest signed distance of the sphere to any bar not in ``excluded`` (+inf if none near)."""
        sphere = coal.Sphere(radius_m)
        at = coal.Transform3s()
        at.setTranslation(np.asarray(center, dtype=float))
        best = np.inf
        for bar in self.grid.bars:
            if bar.id in excluded or bar.distance_to(center) > radius_m + bar.diameter_m + _BAR_SEARCH_MARGIN_M:
                continue
            shape, placement = self._bodies[bar.id]
            distance = coal.distance(shape, placement, sphere, at, coal.DistanceRequest(), coal.DistanceResult())
            best = min(best, float(distance))
        return best


# ---------------------------------------------------------------------------------- checks

def sequence_errors(source: Mode, destination: Mode, footfall_sequence: tuple[str, ...],
                    coparameter_tol: float = 1e-9) -> list[str]:
    """Why ``destination`` cannot follow ``source`` (footfall order, core/modes.py semantics); [] if it can."""
    swing, next_swing = source.family.swing_leg, destination.family.swing_leg
    errors = []
    expected = footfall_sequence[(footfall_sequence.index(swing) + 1) % len(footfall_sequence)]
    if next_swing != expected:
        errors.append(f"swing {swing} is followed by {next_swing}, the footfall sequence "
                      f"{' '.join(footfall_sequence)} says {expected}")
    expected_stance = sorted((set(source.family.stance_legs) - {next_swing}) | {swing}, key=LEGS.index)
    if list(destination.family.stance_legs) != expected_stance:
        errors.append(f"stance {list(destination.family.stance_legs)} after {list(source.family.stance_legs)} "
                      f"with {swing} landing should be {expected_stance}")
    for leg in set(source.family.stance_legs) & set(destination.family.stance_legs):
        bars = source.family.bar_of(leg), destination.family.bar_of(leg)
        chis = source.coparameter_of(leg), destination.coparameter_of(leg)
        if bars[0] != bars[1] or abs(chis[0] - chis[1]) > coparameter_tol:
            errors.append(f"stance foot {leg} moves from bar {bars[0]} chi {chis[0]:.6g} to bar {bars[1]} "
                          f"chi {chis[1]:.6g}")
    return errors


def _segment_bounds(trajectory: WholeBodyTrajectory, transitions: int) -> list[tuple[int, int]]:
    starts = list(trajectory.segment_starts)
    ends = [*starts[1:], trajectory.knots - 1]
    return list(zip(starts, ends, strict=True))[:transitions]


def check_plan(plan: WrittenPlan, grid: RebarGrid, robot: RobotModel, friction_coefficient: float,
               footfall_sequence: tuple[str, ...], gravity_mps2: float = 9.81,
               tol: PlanCheckTolerances = PlanCheckTolerances()) -> PlanCheckReport:
    """Re-check a written plan against ``grid``; ``report.ok`` when every check of every transition holds."""
    report = PlanCheckReport([])
    if plan.grid_fingerprint != grid.fingerprint():
        report.plan_failures.append((GRID, f"plan is for grid {plan.grid_fingerprint[:12]!r}, the grid "
                                           f"{grid.name!r} is {grid.fingerprint()[:12]!r}"))
    for error in plan.mode_errors:
        report.plan_failures.append((SEQUENCE, error))
    modes = list(plan.modes)
    if len(modes) < 2:
        if not plan.mode_errors:
            report.plan_failures.append((SEQUENCE, f"a plan needs at least two modes, got {len(modes)}"))
        return report
    trajectory = plan.trajectory
    if len(trajectory.segment_starts) != len(modes) - 1:
        report.plan_failures.append((SEQUENCE, f"{len(modes)} modes need {len(modes) - 1} trajectory segments, "
                                               f"the trajectory has {len(trajectory.segment_starts)}"))
    missing = [f"bar {f.bar_id}" for f in plan.start_footholds if not grid.has_bar(f.bar_id)]
    missing += [f"bar {b}" for m in modes for _, b in m.family.stance if not grid.has_bar(b)]
    if missing:
        report.plan_failures.append((FOOTHOLD, f"the grid has no {', '.join(sorted(set(missing)))}"))
        return report
    report.plan_failures += _start_failures(plan, grid, modes[0], tol)
    report.plan_failures += _document_foothold_failures(plan.document, grid, tol)
    bars = BarBodies(grid)
    qs = np.hstack([trajectory.base_pose, trajectory.joint_positions])
    feet = np.array([robot.foot_positions(q) for q in qs])  # pinocchio, not the file's foot_positions
    bounds = _segment_bounds(trajectory, len(modes) - 1)
    for i, (start, end) in enumerate(bounds):
        report.transitions.append(_check_transition(
            i, modes[i], modes[i + 1], trajectory, qs, feet, start, end, grid, bars, robot, friction_coefficient,
            footfall_sequence, gravity_mps2, tol))
    return report


def _start_failures(plan: WrittenPlan, grid: RebarGrid, first: Mode, tol: PlanCheckTolerances) -> list[tuple[str, str]]:
    """The first mode's stance feet stand where the start footholds put them."""
    start = {f.leg: f for f in plan.start_footholds}
    named = [f.leg for f in plan.start_footholds]
    if sorted(named) != sorted(LEGS):
        return [(SEQUENCE, f"start footholds must name each of {LEGS} once, got {named}")]
    failures = []
    for (leg, bar_id), chi in zip(first.family.stance, first.coparameters, strict=True):
        if start[leg].bar_id != bar_id or abs(start[leg].coparameter - chi) > tol.coparameter:
            failures.append((SEQUENCE, f"mode 0 puts {leg} on bar {bar_id} chi {chi:.6g}, the start footholds on "
                                       f"bar {start[leg].bar_id} chi {start[leg].coparameter:.6g}"))
    return failures


def _document_foothold_failures(document: dict[str, Any], grid: RebarGrid,
                                tol: PlanCheckTolerances) -> list[tuple[str, str]]:
    """plan.json's foothold points lie on their bars' axes at their coparameters."""
    failures = []
    entries = [("start", f) for f in document["start_footholds"]]
    entries += [(f"mode {i}", f) for i, m in enumerate(document["modes"]) for f in m["stance"]]
    for where, f in entries:
        if "position_m" not in f:
            continue
        bar = grid.bar(int(f["bar_id"]))
        point = np.asarray(f["position_m"], dtype=float)
        off_axis = bar.distance_to(point)
        off_coparameter = float(np.linalg.norm(point - bar.point_at(float(f["coparameter"]))))
        if max(off_axis, off_coparameter) > tol.foothold_m:
            failures.append((FOOTHOLD, f"{where}: {f['leg']} foothold {point.round(4).tolist()} is "
                                       f"{1e3 * off_axis:.2f} mm off bar {bar.id}'s axis and "
                                       f"{1e3 * off_coparameter:.2f} mm from its point at chi {f['coparameter']:.6g}"))
    return failures


def _check_transition(index: int, source: Mode, destination: Mode, trajectory: WholeBodyTrajectory, qs: np.ndarray,
                      feet: np.ndarray, start: int, end: int, grid: RebarGrid, bars: BarBodies, robot: RobotModel,
                      mu: float, footfall_sequence: tuple[str, ...], gravity_mps2: float,
                      tol: PlanCheckTolerances) -> TransitionCheck:
    legs = list(robot.legs)
    swing_leg = source.family.swing_leg
    swing = legs.index(swing_leg)
    landing_bar_id = destination.family.bar_of(swing_leg) if swing_leg in destination.family.stance_legs else -1
    check = TransitionCheck(index, swing_leg, landing_bar_id)
    for error in sequence_errors(source, destination, footfall_sequence, tol.coparameter):
        check.fail(SEQUENCE, error)
    radius = robot.config.foot_radius_m
    stance = {legs.index(leg): grid.bar(bar_id) for leg, bar_id in source.family.stance}

    input_knots = range(start, end)  # knots whose inputs (forces, joint velocities) are this transition's
    check.steps_checked = len(input_knots)
    lift_off = start + support_knots(trajectory.contact[start:end], swing)  # the swing foot stands until here
    expected_contact = np.zeros((end - start, 4), dtype=bool)
    expected_contact[:, list(stance)] = True
    expected_contact[:lift_off - start, swing] = True
    wrong_flags = [k for k in input_knots if not np.array_equal(trajectory.contact[k], expected_contact[k - start])]
    if wrong_flags:
        check.fail(SEQUENCE, f"contact flags at knots {wrong_flags[:5]} are not mode {index}'s stance "
                             f"{list(source.family.stance_legs)}")

    # foothold: stance feet on their bars and not sliding; the landing foot on its bar at the end
    for leg, bar in stance.items():
        errors = [foothold_error_m(feet[k, leg], bar, radius) for k in range(start, end + 1)]
        slide = float(np.linalg.norm(feet[start:end + 1, leg] - feet[start, leg], axis=1).max())
        check.foothold_error_m = max(check.foothold_error_m, max(errors), slide)
        if max(errors) > tol.foothold_m:
            check.fail(FOOTHOLD, f"stance foot {legs[leg]} is {1e3 * max(errors):.3f} mm off bar {bar.id}")
        if slide > tol.foothold_m:
            check.fail(FOOTHOLD, f"stance foot {legs[leg]} slides {1e3 * slide:.3f} mm along bar {bar.id}")
    support_slide = float(np.linalg.norm(feet[start:lift_off + 1, swing] - feet[start, swing], axis=1).max())
    check.foothold_error_m = max(check.foothold_error_m, support_slide)
    if support_slide > tol.foothold_m:
        check.fail(FOOTHOLD, f"swing foot {swing_leg} slides {1e3 * support_slide:.3f} mm before it lifts off")
    if landing_bar_id >= 0:
        landing_bar = grid.bar(landing_bar_id)
        landing_error = foothold_error_m(feet[end, swing], landing_bar, radius)
        check.foothold_error_m = max(check.foothold_error_m, landing_error)
        planned = landing_bar.point_at(destination.coparameter_of(swing_leg))
        check.landing_offset_m = float(np.linalg.norm(landing_bar.point_at(
            landing_bar.closest_coparameter(feet[end, swing])) - planned))
        if landing_error > tol.foothold_m:
            check.fail(FOOTHOLD, f"landing foot {swing_leg} is {1e3 * landing_error:.3f} mm off bar {landing_bar_id}")

    # clearance: every foot to every obstacle, the swing foot to every bar (its landing bar but at touch-down)
    for k in range(start, end + 1):
        for leg in range(4):
            check.min_obstacle_clearance_m = min(check.min_obstacle_clearance_m,
                                                 grid.obstacle_clearance(feet[k, leg], radius))
        if k > lift_off:  # before, it stands on its lift-off bar
            check.min_bar_clearance_m = min(check.min_bar_clearance_m,
                                            bars.min_distance(feet[k, swing], radius,
                                                              {landing_bar_id} if k == end else set()))
    if check.min_obstacle_clearance_m < -tol.obstacle_clearance_m:
        check.fail(CLEARANCE, f"a foot penetrates an obstacle by {1e3 * -check.min_obstacle_clearance_m:.3f} mm")
    if check.min_bar_clearance_m < -tol.bar_clearance_m:
        check.fail(CLEARANCE, f"swing foot {swing_leg} penetrates a bar by {1e3 * -check.min_bar_clearance_m:.3f} mm")

    # dynamics, friction cones, zero swing force on the knots that hold this transition's inputs
    dt = np.diff(trajectory.time_s)
    contacts = feet - np.array([0.0, 0.0, radius])  # sphere bottoms: where the forces act
    for k in input_knots:
        f = trajectory.contact_forces[k]
        for leg in [*stance, swing] if k < lift_off else stance:
            tangential = float(np.hypot(f[leg, 0], f[leg, 1]))
            check.friction_violation_n = max(check.friction_violation_n, tangential - mu * f[leg, 2], -f[leg, 2])
        if k >= lift_off:
            check.swing_force_n = max(check.swing_force_n, float(np.abs(f[swing]).max()))
        check.dynamics_residual = max(check.dynamics_residual, dynamics_defect(
            robot, qs[k], qs[k + 1], trajectory.momentum[k], trajectory.momentum[k + 1], f,
            trajectory.joint_velocities[k], contacts[k], float(dt[k]), gravity_mps2))
    if check.dynamics_residual > tol.dynamics:
        check.fail(DYNAMICS, f"centroidal dynamics residual {check.dynamics_residual:.2e} > {tol.dynamics:.0e}")
    if check.friction_violation_n > tol.force_n:
        check.fail(FRICTION, f"a stance force leaves the friction cone (mu {mu}) by {check.friction_violation_n:.2e} N")
    if check.swing_force_n > tol.force_n:
        check.fail(SWING_FORCE, f"swing foot {swing_leg} carries {check.swing_force_n:.2e} N")
    return check
