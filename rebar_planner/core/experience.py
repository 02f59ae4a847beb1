"""Planning with experience: penalties and per-edge weight distributions (paper section V).

A transition attempt's optimal cost J (eq. 9; +inf when contact projection fails) is mapped
to a finite penalty ``delta = w1 tanh(w2 J + w3)`` (eq. 10). Each edge of the mode graph,
a pair of mode families (Xi_i, Xi_i+1), carries a distribution D(chi_i, chi_i+1) over its
edge coparameter ``z = (chi_i, chi_i+1) in [0, 1]^6``: a prior plus one radial basis
function per attempt, ``w_e exp(-|z - z_e|^2 / (2 sigma^2))`` (eq. 11), centred at the
attempted coparameter z_e and weighted by the attempt's deviation from the edge's mean
(eq. 12). The graph search (core/search.py) queries D through ``Experience.edge_weight``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import coal
import numpy as np

from rebar_planner.core.geometry import fit_planar_placement
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import LEGS, Mode, ModeFamily
from rebar_planner.core.params_doc import param
from rebar_planner.core.params_file import load_parameters

EdgeKey = tuple[ModeFamily, ModeFamily]


@dataclass(frozen=True)
class ExperienceParameters:
    """Experience settings. The paper gives the form of eqs. 10-12 and the uniform prior
    0.01 (section VI-A) but not w1, w2, w3 or sigma; those defaults are ours."""

    penalty_w1: float = param(1.0, "penalty of an infinite cost: delta = w1 tanh(w2 J + w3) (eq. 10)", low=0.0)
    penalty_w2: float = param(0.01, "cost scale of the penalty's tanh, 1/J (eq. 10)", low=0.0)
    penalty_w3: float = param(0.1, "offset inside the penalty's tanh (eq. 10)", low=0.0)
    # 0.05 generalised a success to untried neighbouring footholds, which the next search then picked and failed on
    rbf_sigma: float = param(0.02, "RBF standard deviation, coparameter units (eq. 11)", low=0.0)
    initial_mean_penalty: float = param(
        0.5, "mean penalty an RBF weight is measured against before any attempt (eq. 12)", low=0.0)
    # the paper's uniform prior found no path in 500 trials, this one did
    prior: str = param("obstacle", "prior of D: uniform (uniform_prior everywhere) or obstacle (near obstacles)",
                       choices=("uniform", "obstacle"))
    uniform_prior: float = param(0.01, "D's prior everywhere (paper: 0.01)", low=0.0)
    obstacle_prior_scale: float = param(0.5, "prior added where a transition touches an obstacle", low=0.0)
    obstacle_prior_range_m: float = param(0.10, "clearance beyond which an obstacle adds nothing, m", low=0.0)
    foot_radius_m: float = param(0.02, "foot sphere radius, m", low=0.0)
    clearance_resolution_m: float = param(0.01, "spacing of the precomputed clearances, m", low=0.0)

    def __post_init__(self) -> None:
        for name in ("penalty_w1", "penalty_w2", "penalty_w3", "rbf_sigma", "obstacle_prior_range_m",
                     "clearance_resolution_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"experience parameter {name} must be positive and finite, got {value!r}")
        for name in ("uniform_prior", "obstacle_prior_scale", "foot_radius_m", "initial_mean_penalty"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"experience parameter {name} must be non-negative and finite, got {value!r}")
        if self.prior not in ("uniform", "obstacle"):
            raise ValueError(f"experience parameter prior must be 'uniform' or 'obstacle', got {self.prior!r}")

    @classmethod
    def from_yaml(cls, path: str | Path) -> ExperienceParameters:
        """Read the ``experience`` group of config/params/contact_planner.yaml (the contact planner's file)."""
        return load_parameters(cls, path, "experience")


def penalty(cost_j: float | np.ndarray, params: ExperienceParameters | None = None) -> np.ndarray:
    """Eq. 10: ``delta = w1 tanh(w2 J + w3)``; J = +inf (failed projection) gives w1."""
    params = params or ExperienceParameters()
    j = np.asarray(cost_j, dtype=float)
    if np.any(np.isnan(j)) or np.any(j < 0.0):
        raise ValueError(f"a transition cost must be >= 0 or +inf, got {cost_j!r}")
    return params.penalty_w1 * np.tanh(params.penalty_w2 * j + params.penalty_w3)


def edge_coparameter(source: Mode, destination: Mode) -> np.ndarray:
    """The edge coparameter z = (chi_i, chi_i+1), shape (6,)."""
    return np.concatenate([np.asarray(source.coparameters, float), np.asarray(destination.coparameters, float)])


class EdgePrior(Protocol):
    """The prior of D on one edge, evaluated at n edge coparameters."""

    def __call__(self, source: ModeFamily, destination: ModeFamily, z: np.ndarray) -> np.ndarray: ...


class UniformPrior:
    """D's prior is the same everywhere (paper section VI-A: 0.01)."""

    def __init__(self, value: float) -> None:
        self.value = float(value)

    def __call__(self, source: ModeFamily, destination: ModeFamily, z: np.ndarray) -> np.ndarray:
        return np.full(len(z), self.value)


class ObstacleProximityPrior:
    """A prior that grows as a transition comes close to obstacles (paper section VI-A).

    For an edge coparameter it looks at the four footholds the transition uses (the source
    mode's stance plus the landing foot of the destination) and the landing foot's straight
    swing path, takes their smallest obstacle clearance c (GJK via coal, for the foot
    sphere), and returns ``uniform + scale * (1 - c / range)^2`` for ``0 <= c < range``
    (``uniform + scale`` when touching, ``uniform`` beyond ``range``).

    The lift-off point is not part of the edge: it is estimated as the landing point
    mirrored about the swing foot's nominal position under the torso fitted to the source
    stance (this needs the robot's nominal foot offsets; without them only the footholds
    count). The swing path is taken straight at foot level, the conservative path that
    steps through whatever lies between. For speed, foothold clearances are precomputed
    along each bar and swing paths are sampled in a clearance field on the mat plane, both
    at ``clearance_resolution_m`` and computed once with ``RebarGrid.obstacle_clearance``;
    clearances are capped at ``range`` (beyond it they do not change the prior).
    """

    def __init__(self, grid: RebarGrid, params: ExperienceParameters,
                 nominal_foot_offsets_m: np.ndarray | None = None) -> None:
        self.grid = grid
        self.params = params
        self.nominal_xy = None if nominal_foot_offsets_m is None else np.asarray(nominal_foot_offsets_m, float)[:, :2]
        if self.nominal_xy is not None and self.nominal_xy.shape != (len(LEGS), 2):
            raise ValueError(f"nominal foot offsets must be ({len(LEGS)}, 2 or 3), got {self.nominal_xy.shape}")
        self._obstacles = [o.collision_object() for o in grid.obstacles]
        self._bar_profiles: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._field: tuple[np.ndarray, np.ndarray] | None = None  # (origin xy, clearance grid)

    def proximity(self, clearance_m: np.ndarray) -> np.ndarray:
        """Prior increase for a clearance (m): ``scale (1 - c/range)^2`` clamped to [0, scale]."""
        closeness = np.clip(1.0 - np.asarray(clearance_m, float) / self.params.obstacle_prior_range_m, 0.0, 1.0)
        return self.params.obstacle_prior_scale * closeness**2

    def foot_centre(self, bar_id: int, chi: np.ndarray) -> np.ndarray:
        """Foot-sphere centre(s) resting on bar ``bar_id`` at coparameter(s) chi, m."""
        bar = self.grid.bar(bar_id)
        return bar.point_at(chi) + np.array([0.0, 0.0, 0.5 * bar.diameter_m + self.params.foot_radius_m])

    def clearances(self, points: np.ndarray) -> np.ndarray:
        """Obstacle clearance (m) of foot spheres at points (n, 3), capped at the prior's range.

        Points whose horizontal distance to every obstacle's bounding circle exceeds the range
        skip the GJK query: their clearance is at least the range anyway.
        """
        cap = self.params.obstacle_prior_range_m
        out = np.full(len(points), cap)
        if not self.grid.obstacles:
            return out
        centres = np.array([o.center[:2] for o in self.grid.obstacles])
        radii = np.array([0.5 * np.linalg.norm(o.size[:2]) for o in self.grid.obstacles])
        horizontal = np.linalg.norm(points[:, None, :2] - centres[None], axis=2) - radii[None]
        near = np.flatnonzero(np.min(horizontal, axis=1) < cap + self.params.foot_radius_m)
        for i in near:
            out[i] = min(cap, self.grid.obstacle_clearance(points[i], self.params.foot_radius_m))
        return out

    def foothold_clearance(self, bar_id: int, chi: np.ndarray) -> np.ndarray:
        """Obstacle clearance (m) of a foot resting on a bar, interpolated from a per-bar profile."""
        if bar_id not in self._bar_profiles:
            bar = self.grid.bar(bar_id)
            chis = np.linspace(0.0, 1.0, max(2, math.ceil(bar.length_m / self.params.clearance_resolution_m) + 1))
            self._bar_profiles[bar_id] = (chis, self.clearances(self.foot_centre(bar_id, chis)))
        chis, clearance = self._bar_profiles[bar_id]
        return np.interp(chi, chis, clearance)

    def swing_paths(self, source: ModeFamily, destination: ModeFamily, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Estimated lift-off and the landing foot-centre points (n, 3) of the landing foot."""
        if self.nominal_xy is None:
            raise ValueError("swing paths need the robot's nominal foot offsets")
        swing = source.swing_leg
        landing = self.foot_centre(destination.bar_of(swing), z[:, 3 + destination.stance_legs.index(swing)])
        # The search asks for all successors of one source mode at once: fit its torso once.
        stance_chi = z[:1, :3] if np.all(z[:, :3] == z[:1, :3]) else z[:, :3]
        stance_xy = np.stack([self.foot_centre(bar, stance_chi[:, k])[:, :2]
                              for k, (_, bar) in enumerate(source.stance)], axis=1)
        offsets = self.nominal_xy[[LEGS.index(leg) for leg in source.stance_legs]]
        base_xy, yaw = fit_planar_placement(stance_xy, offsets)
        o = self.nominal_xy[LEGS.index(swing)]
        c, s = np.cos(yaw), np.sin(yaw)
        nominal = base_xy + np.stack([c * o[0] - s * o[1], s * o[0] + c * o[1]], axis=-1)
        lift_off = landing.copy()
        lift_off[:, :2] = 2.0 * nominal - landing[:, :2]
        return lift_off, landing

    def swing_clearance(self, source: ModeFamily, destination: ModeFamily, z: np.ndarray) -> np.ndarray:
        """Clearance (m) of each straight swing path (n,), sampled in the clearance field."""
        lift_off, landing = self.swing_paths(source, destination, np.atleast_2d(z))
        if len(lift_off) == 0:
            return np.empty(0)
        step = self.params.clearance_resolution_m
        length = np.maximum(np.linalg.norm(landing[:, :2] - lift_off[:, :2], axis=1), 1e-12)
        # Samples every `step` along each path (the tail clamped to its landing point), so that a
        # row's value does not depend on the other rows of the batch.
        count = math.ceil(float(length.max()) / step) + 1
        t = np.minimum(np.arange(count)[None, :] * step / length[:, None], 1.0)
        samples = lift_off[:, None, :2] + t[:, :, None] * (landing - lift_off)[:, None, :2]
        return self._field_at(samples).min(axis=1)

    def _field_at(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear interpolation of the foot-level clearance field at points (..., 2)."""
        from scipy.ndimage import map_coordinates  # here: a heavy import only this prior needs

        if self._field is None:
            self._field = self._build_field()
        origin, field = self._field
        index = (xy - origin) / self.params.clearance_resolution_m
        return map_coordinates(field, [index[..., 0], index[..., 1]], order=1, mode="nearest")

    def _build_field(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.grid.extent()
        margin = 2.0 * self.params.obstacle_prior_range_m + 0.2  # mirrored lift-off points may fall off the mat
        step = self.params.clearance_resolution_m
        xs = np.arange(lo[0] - margin, hi[0] + margin + step, step)
        ys = np.arange(lo[1] - margin, hi[1] + margin + step, step)
        foot_z = min(min(b.start[2], b.end[2]) + 0.5 * b.diameter_m for b in self.grid.bars) + self.params.foot_radius_m
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        points = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, foot_z)])
        return np.array([xs[0], ys[0]]), self.clearances(points).reshape(gx.shape)

    def segment_clearance(self, a: np.ndarray, b: np.ndarray) -> float:
        """Exact signed clearance (m) of a foot-radius capsule from a to b (GJK), uncapped."""
        length = float(np.linalg.norm(b - a))
        if length < 1e-9 or not self._obstacles:
            return self.grid.obstacle_clearance(b, self.params.foot_radius_m)
        capsule = coal.Capsule(max(self.params.foot_radius_m, 1e-9), length)
        tf = coal.Transform3s()
        tf.setRotation(_rotation_z_to(np.asarray(b - a) / length))
        tf.setTranslation(0.5 * (a + b))
        return min(float(coal.distance(box, box_tf, capsule, tf, coal.DistanceRequest(), coal.DistanceResult()))
                   for box, box_tf in self._obstacles)

    def __call__(self, source: ModeFamily, destination: ModeFamily, z: np.ndarray) -> np.ndarray:
        z = np.atleast_2d(z)
        clearance = np.full(len(z), math.inf)
        for column, (_, bar_id) in enumerate(source.stance):
            clearance = np.minimum(clearance, self.foothold_clearance(bar_id, z[:, column]))
        swing = source.swing_leg
        column = 3 + destination.stance_legs.index(swing)
        clearance = np.minimum(clearance, self.foothold_clearance(destination.bar_of(swing), z[:, column]))
        if self.nominal_xy is not None and len(z):
            clearance = np.minimum(clearance, self.swing_clearance(source, destination, z))
        return self.params.uniform_prior + self.proximity(clearance)


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z axis is the unit vector ``direction``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, direction)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(direction, x), direction])


@dataclass(frozen=True)
class Attempt:
    """One attempted transition as experience: where (z), its cost J and penalty, its RBF weight."""

    source: Mode
    destination: Mode
    cost: float
    penalty: float
    rbf_weight: float


class _EdgeRbfs:
    """The RBF centres (m, 6) and weights (m,) of one edge, kept as arrays for vectorised queries."""

    def __init__(self) -> None:
        self.centres = np.empty((0, 6))
        self.centre_sq_norms = np.empty(0)
        self.weights = np.empty(0)
        self.penalty_sum = 0.0

    def add(self, centre: np.ndarray, weight: float, penalty_value: float) -> None:
        self.centres = np.vstack([self.centres, centre])
        self.centre_sq_norms = np.append(self.centre_sq_norms, centre @ centre)
        self.weights = np.append(self.weights, weight)
        self.penalty_sum += penalty_value


class Experience:
    """The per-edge distributions D of one grid and robot (paper section V)."""

    def __init__(self, params: ExperienceParameters | None = None, prior: EdgePrior | None = None) -> None:
        params = params or ExperienceParameters()
        self.params = params
        self.prior = prior if prior is not None else UniformPrior(params.uniform_prior)
        self._edges: dict[EdgeKey, _EdgeRbfs] = {}
        self._penalty_sum = 0.0
        self.attempts: list[Attempt] = []
        self._inv_two_sigma_sq = 1.0 / (2.0 * params.rbf_sigma**2)

    @classmethod
    def for_grid(cls, grid: RebarGrid, params: ExperienceParameters | None = None,
                 nominal_foot_offsets_m: np.ndarray | None = None) -> Experience:
        """An empty experience with the prior that ``params.prior`` names.

        ``nominal_foot_offsets_m`` (4, 3), base frame (``RobotModel.nominal_foot_offsets``), lets
        the obstacle prior estimate swing paths; without it only the footholds count.
        """
        params = params or ExperienceParameters()
        if params.prior == "obstacle":
            return cls(params, ObstacleProximityPrior(grid, params, nominal_foot_offsets_m))
        return cls(params)

    def penalty(self, cost_j: float) -> float:
        return float(penalty(cost_j, self.params))

    def mean_penalty(self, source: ModeFamily, destination: ModeFamily) -> float:
        """The edge's mean penalty over its attempts (J-bar of eq. 12, as a penalty).

        An edge not yet attempted takes the mean over every attempt on the grid, or
        ``initial_mean_penalty`` before the first one: with the edge's own mean a first
        attempt would be its own mean and carry no weight.
        """
        edge = self._edges.get((source, destination))
        if edge is not None and len(edge.weights):
            return edge.penalty_sum / len(edge.weights)
        if self.attempts:
            return self._penalty_sum / len(self.attempts)
        return self.params.initial_mean_penalty

    def update(self, source_mode: Mode, destination_mode: Mode, cost_j: float) -> Attempt:
        """Add the RBF of one attempted transition (eqs. 11-12).

        The weight is the attempt's penalty minus the edge's mean penalty so far: eq. 12
        writes it with raw costs, but J is +inf for a failed projection, so penalties
        (finite by eq. 10) stand in for costs.
        """
        key = (source_mode.family, destination_mode.family)
        delta = self.penalty(cost_j)
        weight = delta - self.mean_penalty(*key)
        self._edges.setdefault(key, _EdgeRbfs()).add(edge_coparameter(source_mode, destination_mode), weight, delta)
        self._penalty_sum += delta
        attempt = Attempt(source_mode, destination_mode, float(cost_j), delta, weight)
        self.attempts.append(attempt)
        return attempt

    def edge_weight(self, source_family: ModeFamily, destination_family: ModeFamily,
                    chi_source: np.ndarray, chi_destination: np.ndarray) -> np.ndarray:
        """D(chi_i, chi_i+1) at n edge coparameters: rows of chi_source (n, 3), chi_destination (n, 3).

        Clamped at 0: RBFs of low-cost attempts carry negative weights, and a negative edge
        weight would break A*'s optimality (it assumes non-negative edge costs).
        """
        z = np.hstack([np.atleast_2d(np.asarray(chi_source, float)), np.atleast_2d(np.asarray(chi_destination, float))])
        if z.shape[1] != 6:
            raise ValueError(f"edge coparameters must be (n, 3) and (n, 3), got {np.shape(chi_source)} "
                             f"and {np.shape(chi_destination)}")
        if not np.all(np.isfinite(z)):
            raise ValueError(f"edge coparameters must be finite, got rows {z[~np.all(np.isfinite(z), axis=1)]}")
        value = self.prior(source_family, destination_family, z)
        edge = self._edges.get((source_family, destination_family))
        if edge is not None and len(edge.weights):
            # |z - c|^2 = |z|^2 + |c|^2 - 2 z.c, as one matrix product over all centres
            sq = np.einsum("ij,ij->i", z, z)[:, None] + edge.centre_sq_norms[None, :] - 2.0 * (z @ edge.centres.T)
            value = value + np.exp(-np.maximum(sq, 0.0) * self._inv_two_sigma_sq) @ edge.weights
        return np.maximum(value, 0.0)

    def edges(self) -> list[EdgeKey]:
        return list(self._edges)

    def attempt_count(self, source: ModeFamily, destination: ModeFamily) -> int:
        edge = self._edges.get((source, destination))
        return 0 if edge is None else len(edge.weights)


# ----------------------------------------------------------------------------- serialisation

def mode_to_dict(mode: Mode) -> dict[str, Any]:
    """A JSON-able form of a mode (stance legs, bars and coparameters, swing leg)."""
    return {
        "stance": [[leg, int(bar)] for leg, bar in mode.family.stance],
        "swing_leg": mode.family.swing_leg,
        "coparameters": [float(c) for c in mode.coparameters],
    }


def mode_from_dict(data: dict[str, Any]) -> Mode:
    """The inverse of ``mode_to_dict``; raises ValueError on a malformed mapping."""
    try:
        family = ModeFamily(tuple((str(leg), int(bar)) for leg, bar in data["stance"]), str(data["swing_leg"]))
        return Mode(family, tuple(float(c) for c in data["coparameters"]))
    except (KeyError, TypeError) as exc:
        raise ValueError(f"malformed mode {data!r}: {exc}") from None
