"""Kinematic reachability of each foot as a superquadric (paper section IV-A, Fig. 3).

Each foot's contactable region in the base frame is the superquadric
``|(x - x0)/A|^a + |(y - y0)/B|^b <= 1`` around its nominal hip position ``(x0, y0)``.
The parameters are fitted, not hand-typed: joint configurations of each leg are sampled
uniformly within the joint limits with the base level at its nominal height; samples whose
foot sphere is within ``epsilon`` of the ground plane are kept, outliers that give unstable
or self-colliding stances are dropped (rules in :class:`OutlierRules`), and ``A, B, a, b``
are chosen (scipy.optimize) to give the smallest area that still encloses a fraction
``coverage`` of the kept samples. Fits are cached per robot in a JSON file keyed by a hash
of the URDF and the parameters.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq, differential_evolution
from scipy.special import gammaln

from rebar_planner.core.params_doc import param
from rebar_planner.core.params_file import parameters_from_mapping
from rebar_planner.core.robot import RobotModel

DEFAULT_CACHE_DIR = Path("~/.cache/rebar_planner")
CACHE_FORMAT_VERSION = 1


@dataclass(frozen=True)
class OutlierRules:
    """Which ground-touching samples are rejected as unstable or self-colliding stances.

    A kept foot stays on its own side of the body centre line by ``lateral_margin_m``
    (outward of ``y = 0`` for left legs, of ``-y`` for right legs), in its own half of the
    body by ``longitudinal_margin_m`` (front feet at ``x >= margin``, rear feet at
    ``x <= -margin``, so it never enters a neighbouring leg's region), its knee (the
    foot's parent joint) is at least ``min_knee_height_m`` above the ground, and the leg is
    not stretched near its singularity: the hip-to-foot distance is at most
    ``max_extension_fraction`` of the leg's longest sampled hip-to-foot distance.
    """

    lateral_margin_m: float = param(0.03, "a kept foot stays this far on its own side of the body centre line, m")
    longitudinal_margin_m: float = param(
        0.05, "a kept foot stays this far in its own (front / rear) half of the body, m")
    min_knee_height_m: float = param(0.03, "a kept sample's knee is this far above the ground, m")
    # 0.85 let leads stretch stances until the TO sank the base
    max_extension_fraction: float = param(0.75, "hip-to-foot distance / the longest sampled one, at most",
                                          low=0.0, high=1.0)


@dataclass(frozen=True)
class ReachabilityParameters:
    """Sampling and fitting parameters; defaults follow the paper (epsilon = 1 cm)."""

    epsilon_m: float = param(0.01, "samples with the foot within this of the ground are kept, m", low=0.0)
    samples_per_leg: int = param(40000, "uniform joint samples per leg", low=100)
    coverage: float = param(0.99, "the superquadric encloses at least this fraction of the kept samples",
                            low=0.5, high=1.0)
    exponent_bounds: tuple[float, float] = param((1.0, 8.0), "bounds on the superquadric exponents a, b")
    seed: int = param(0, "joint sampling seed", low=0)
    outliers: OutlierRules = field(default_factory=OutlierRules)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> ReachabilityParameters:
        """Build from a YAML mapping (validated); unknown keys are errors that name the key."""
        return parameters_from_mapping(cls, data)

    def validate(self) -> None:
        if not self.epsilon_m > 0.0:
            raise ValueError(f"reachability.epsilon_m must be positive, got {self.epsilon_m}")
        if self.samples_per_leg < 100:
            raise ValueError(f"reachability.samples_per_leg must be at least 100, got {self.samples_per_leg}")
        if not 0.5 < self.coverage <= 1.0:
            raise ValueError(f"reachability.coverage must be in (0.5, 1], got {self.coverage}")
        lo, hi = self.exponent_bounds
        if not 0.0 < lo < hi:
            raise ValueError(f"reachability.exponent_bounds must satisfy 0 < low < high, got {self.exponent_bounds}")


@dataclass(frozen=True)
class Superquadric:
    """The region ``|(x - x0)/A|^a + |(y - y0)/B|^b <= 1`` in the base frame (m)."""

    x0: float
    y0: float
    A: float
    B: float
    a: float
    b: float

    def value(self, xy: np.ndarray) -> np.ndarray:
        """The left-hand side for points ``xy`` (..., 2); <= 1 inside."""
        xy = np.asarray(xy, dtype=float)
        return np.abs((xy[..., 0] - self.x0) / self.A) ** self.a + np.abs((xy[..., 1] - self.y0) / self.B) ** self.b

    def contains(self, xy: np.ndarray) -> np.ndarray:
        return self.value(xy) <= 1.0

    @property
    def area_m2(self) -> float:
        return superquadric_area(self.A, self.B, self.a, self.b)

    def boundary(self, n: int = 200) -> np.ndarray:
        """Points (n, 2) on the boundary curve, for plotting."""
        t = np.linspace(0.0, 2.0 * np.pi, n)
        c, s = np.cos(t), np.sin(t)
        x = self.x0 + self.A * np.sign(c) * np.abs(c) ** (2.0 / self.a)
        y = self.y0 + self.B * np.sign(s) * np.abs(s) ** (2.0 / self.b)
        return np.column_stack([x, y])


def superquadric_area(A: float, B: float, a: float, b: float) -> float:
    """Area (m^2) of ``|x/A|^a + |y/B|^b <= 1``: 4AB G(1+1/a) G(1+1/b) / G(1+1/a+1/b)."""
    log_gamma = gammaln(1.0 + 1.0 / a) + gammaln(1.0 + 1.0 / b) - gammaln(1.0 + 1.0 / a + 1.0 / b)
    return float(4.0 * A * B * math.exp(log_gamma))


@dataclass
class LegSamples:
    """The sampled foot positions of one leg in the base frame (m), and which were kept."""

    leg: str
    foot_xyz: np.ndarray  # (n, 3) foot-sphere centres of the ground-touching samples
    joints: np.ndarray  # (n, 3) the leg joint angles of those samples, rad
    outlier: np.ndarray  # (n,) bool: dropped by the outlier rules


@dataclass
class ReachabilityModel:
    """The fitted superquadric of every foot, in leg order, plus how it was obtained."""

    legs: tuple[str, ...]
    regions: dict[str, Superquadric]
    key: str
    samples: dict[str, LegSamples] | None = None  # present right after sampling, not from cache

    def region_arrays(self) -> np.ndarray:
        """Parameters (4, 6) as rows [x0, y0, A, B, a, b] in leg order, for vectorised checks."""
        return np.array([[r.x0, r.y0, r.A, r.B, r.a, r.b] for r in (self.regions[leg] for leg in self.legs)])

    def to_dict(self) -> dict[str, Any]:
        return {
            "version": CACHE_FORMAT_VERSION,
            "key": self.key,
            "legs": list(self.legs),
            "regions": {leg: asdict(r) for leg, r in self.regions.items()},
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ReachabilityModel:
        legs = tuple(data["legs"])
        return cls(legs, {leg: Superquadric(**data["regions"][leg]) for leg in legs}, str(data["key"]))


def inside_regions(region_rows: np.ndarray, feet_base_xy: np.ndarray) -> np.ndarray:
    """Whether every foot lies in its superquadric: rows (4, 6), feet (..., 4, 2) -> (...,) bool."""
    x0, y0, A, B, a, b = (region_rows[:, k] for k in range(6))
    value = np.abs((feet_base_xy[..., 0] - x0) / A) ** a + np.abs((feet_base_xy[..., 1] - y0) / B) ** b
    return np.all(value <= 1.0, axis=-1)


# ----------------------------------------------------------------------------- sampling


def leg_joint_indices(robot: RobotModel, leg_index: int) -> tuple[list[int], int]:
    """Pinocchio joint ids of the leg (root excluded) and of the foot's parent joint (the knee)."""
    frame = robot.model.frames[robot.foot_frame_ids[leg_index]]
    knee = frame.parentJoint
    joints = [j for j in robot.model.supports[knee] if j > 1]  # 0 universe, 1 free flyer
    return joints, knee


def sample_leg(
    robot: RobotModel, leg_index: int, params: ReachabilityParameters, rng: np.random.Generator
) -> LegSamples:
    """Sample one leg's joints within limits (base level at nominal height) and keep ground contacts."""
    model, data = robot.model, robot.data
    joints, knee = leg_joint_indices(robot, leg_index)
    iq = [model.joints[j].idx_q for j in joints]
    lower, upper = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
    q = robot.nominal_configuration(0.0, 0.0, 0.0)
    foot_id = robot.foot_frame_ids[leg_index]
    radius = robot.config.foot_radius_m
    draws = rng.uniform(lower, upper, size=(params.samples_per_leg, len(iq)))
    hip = robot.nominal_hip_offsets[leg_index] + np.array([0.0, 0.0, robot.nominal_base_height_m])
    kept_feet, kept_joints, knee_z = [], [], []
    longest_m = 0.0
    for angles in draws:
        q[iq] = angles
        pin.forwardKinematics(model, data, q)
        foot = pin.updateFramePlacement(model, data, foot_id).translation
        longest_m = max(longest_m, float(np.linalg.norm(foot - hip)))
        if abs(foot[2] - radius) <= params.epsilon_m:
            kept_feet.append(foot.copy())
            kept_joints.append(angles.copy())
            knee_z.append(data.oMi[knee].translation[2])
    feet = np.array(kept_feet).reshape(-1, 3)
    outlier = _outliers(robot, leg_index, feet, np.array(knee_z), longest_m, params.outliers)
    return LegSamples(robot.legs[leg_index], feet, np.array(kept_joints).reshape(-1, len(iq)), outlier)


def _outliers(
    robot: RobotModel, leg_index: int, feet: np.ndarray, knee_z: np.ndarray, longest_m: float, rules: OutlierRules
) -> np.ndarray:
    """The explicit outlier rules of :class:`OutlierRules`, on base-frame foot positions."""
    hip = robot.nominal_hip_offsets[leg_index]
    side, fore = np.sign(hip[1]), np.sign(hip[0])
    crosses_centre_line = side * feet[:, 1] < rules.lateral_margin_m
    enters_neighbour = fore * feet[:, 0] < rules.longitudinal_margin_m
    knee_too_low = knee_z < rules.min_knee_height_m
    hip_world = hip + np.array([0.0, 0.0, robot.nominal_base_height_m])
    overstretched = np.linalg.norm(feet - hip_world, axis=1) > rules.max_extension_fraction * longest_m
    return crosses_centre_line | enters_neighbour | knee_too_low | overstretched


# ----------------------------------------------------------------------------- fitting


def fit_superquadric(points_xy: np.ndarray, center_xy: np.ndarray, params: ReachabilityParameters) -> Superquadric:
    """Smallest-area superquadric around ``center_xy`` enclosing ``coverage`` of ``points_xy``.

    For exponents (a, b) and aspect ratio r = B / A, the smallest A whose region encloses the
    required fraction is found by root finding (each point's value falls monotonically with
    A); differential evolution then searches (a, b, log r) for the least area.
    """
    if len(points_xy) < 10:
        raise ValueError(f"too few kept samples to fit a superquadric: {len(points_xy)}")
    d = np.abs(np.asarray(points_xy, dtype=float) - center_xy)
    k = math.ceil(params.coverage * len(d)) - 1  # index of the enclosing order statistic

    def smallest_major_axis(a: float, b: float, r: float) -> float:
        def excess(log_A: float) -> float:
            A = math.exp(log_A)
            return float(np.partition((d[:, 0] / A) ** a + (d[:, 1] / (r * A)) ** b, k)[k] - 1.0)

        hi = math.log(max(d[:, 0].max(), d[:, 1].max() / r) * 4.0 + 1e-6)
        lo = hi - 12.0
        return math.exp(brentq(excess, lo, hi, xtol=1e-10))

    def area(x: np.ndarray) -> float:
        a, b, r = x[0], x[1], math.exp(x[2])
        A = smallest_major_axis(a, b, r)
        return superquadric_area(A, r * A, a, b)

    spread = max(float(np.percentile(d[:, 1], 99) / max(np.percentile(d[:, 0], 99), 1e-9)), 1e-3)
    bounds = [params.exponent_bounds, params.exponent_bounds, (math.log(spread) - 1.5, math.log(spread) + 1.5)]
    result = differential_evolution(area, bounds, seed=params.seed, tol=1e-4, maxiter=80, popsize=10, polish=False)
    a, b, r = float(result.x[0]), float(result.x[1]), math.exp(float(result.x[2]))
    A = smallest_major_axis(a, b, r) * (1.0 + 1e-9)  # boundary samples stay inside despite rounding
    return Superquadric(float(center_xy[0]), float(center_xy[1]), A, r * A, a, b)


def cache_key(robot: RobotModel, params: ReachabilityParameters) -> str:
    """SHA-256 of the URDF bytes, the robot configuration and the parameters."""
    config = robot.config
    payload = {
        "urdf": hashlib.sha256(Path(config.urdf_path).read_bytes()).hexdigest(),
        "legs": list(config.legs),
        "foot_frames": config.foot_frames,
        "hip_frames": config.hip_frames,
        "foot_radius_m": config.foot_radius_m,
        "nominal_joint_positions": list(config.nominal_joint_positions),
        "params": asdict(params),
        "format": CACHE_FORMAT_VERSION,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=float).encode()).hexdigest()


def fit_reachability(
    robot: RobotModel,
    params: ReachabilityParameters | None = None,
    on_leg_done: Callable[[str], None] | None = None,
) -> ReachabilityModel:
    """Sample, drop outliers and fit the superquadric of every foot (no cache); ``on_leg_done`` reports progress."""
    params = params or ReachabilityParameters()
    params.validate()
    rng = np.random.default_rng(params.seed)
    regions, samples = {}, {}
    for i, leg in enumerate(robot.legs):
        leg_samples = sample_leg(robot, i, params, rng)
        inliers = leg_samples.foot_xyz[~leg_samples.outlier, :2]
        try:
            regions[leg] = fit_superquadric(inliers, robot.nominal_hip_offsets[i, :2], params)
        except ValueError as exc:
            raise ValueError(f"leg {leg}: {exc} (of {len(leg_samples.foot_xyz)} ground-touching samples)") from None
        samples[leg] = leg_samples
        if on_leg_done is not None:
            on_leg_done(leg)
    return ReachabilityModel(tuple(robot.legs), regions, cache_key(robot, params), samples)


def cache_file(robot: RobotModel, params: ReachabilityParameters, cache_dir: str | Path) -> Path:
    """Where the fit of ``robot`` with ``params`` is cached."""
    return Path(cache_dir).expanduser() / f"reachability_{robot.config.name}_{cache_key(robot, params)[:16]}.json"


def write_cache(model: ReachabilityModel, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(model.to_dict(), indent=2))
    tmp.replace(path)  # atomic: concurrent readers never see half a file


def load_or_fit_reachability(
    robot: RobotModel,
    params: ReachabilityParameters | None = None,
    cache_dir: str | Path | None = DEFAULT_CACHE_DIR,
) -> ReachabilityModel:
    """The robot's reachability regions from the cache, fitted and cached when missing."""
    params = params or ReachabilityParameters()
    key = cache_key(robot, params)
    path = None
    if cache_dir is not None:
        path = cache_file(robot, params, cache_dir)
        try:
            data = json.loads(path.read_text())
            if data.get("key") == key and data.get("version") == CACHE_FORMAT_VERSION:
                return ReachabilityModel.from_dict(data)
        except (OSError, ValueError, KeyError, TypeError):
            pass  # missing or stale cache: fit again
    model = fit_reachability(robot, params)
    if path is not None:
        write_cache(model, path)
    return model


def solve_leg_ik(
    robot: RobotModel,
    leg_index: int,
    q: np.ndarray,
    target_m: np.ndarray,
    damping: float = 1e-3,
    tolerance_m: float = 1e-4,
    max_iterations: int = 200,
) -> tuple[np.ndarray, float]:
    """Damped least squares on one leg's joints, base fixed, joints clipped to their limits.

    Moves the foot frame of ``leg_index`` to ``target_m`` (world, m) from configuration ``q``;
    returns the configuration and the remaining position error (m).
    """
    model, data = robot.model, robot.data
    joints, _ = leg_joint_indices(robot, leg_index)
    iq = np.array([model.joints[j].idx_q for j in joints])
    iv = np.array([model.joints[j].idx_v for j in joints])
    lower, upper = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
    foot_id = robot.foot_frame_ids[leg_index]
    q = np.array(q, dtype=float)
    error = np.inf
    for _ in range(max_iterations):
        pin.forwardKinematics(model, data, q)
        residual = np.asarray(target_m) - pin.updateFramePlacement(model, data, foot_id).translation
        error = float(np.linalg.norm(residual))
        if error < tolerance_m:
            break
        J = pin.computeFrameJacobian(model, data, q, foot_id, pin.LOCAL_WORLD_ALIGNED)[:3, iv]
        step = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(3), residual)
        q[iq] = np.clip(q[iq] + step, lower, upper)
    return q, error
