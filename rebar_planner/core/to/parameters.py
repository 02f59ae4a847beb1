"""Parameters of the whole-body TO of one mode transition (paper section IV-C, eq. 9).

Defaults are the paper's values where it gives them (T = 0.5 s, N = 50, at most 250
iterations); weights, friction and clearance settings are ours. Loadable from the
``to_server`` YAML file (``/**: ros__parameters: to: ...``) or a plain mapping.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

SOLVERS = ("sqp", "ipopt", "fatrop")


@dataclass(frozen=True)
class TOParameters:
    """Horizon, model, cost weights of eq. 9, solver choice and acceptance thresholds."""

    horizon_s: float = 0.5  # T
    knots: int = 50  # N
    # The first support_knots of a transition keep the swing foot down and bearing weight before it lifts off:
    # with three-foot modes alone the CoM must stand on the diagonal between two feet at every diagonal switch
    # of a crawl, with the third foot unloaded, and tracking controllers tip there. 0: lift off at once.
    support_knots: int = 15
    # The last approach_knots of the flight come straight down onto the landing point (x, y held): a touch-down
    # a few ms early or late then still lands where planned.
    approach_knots: int = 5
    # Each stance foot carries at least this normal force (N): keeps the centre of pressure off the support
    # polygon's edges, where the plans tipped as soon as tracking drifted. 0: the friction cone's f_z >= 0 only.
    min_stance_force_n: float = 10.0
    diagonal_margin_m: float = 0.02  # at a diagonal switch x_des ends this far inside the stance from the diagonal
    # Base roll and pitch stay within this (rad) at every knot: without it ipopt could return a "success"
    # rolled by 0.5 rad with the momentum still high, and the next transition failed from there.
    max_base_tilt_rad: float = 0.25
    max_iterations: int = 250  # in all, over every attempt and clearance round
    attempts: int = 3  # sampled target configurations tried before giving up
    attempt_iterations: int = 60  # iteration budget of each attempt but the last
    friction_coefficient: float = 0.4  # mu; the pyramid is inscribed in the cone (the controller plans with 0.4)
    gravity_mps2: float = 9.81
    swing_apex_height_m: float = 0.08  # spline apex above the higher of lift-off and landing
    warm_start_cache: int = 256  # solutions kept (per solver) to warm-start the same edge again; 0: none
    warm_start_coparameter_digits: int = 4  # coparameters rounded to this many digits to name an edge
    balance_com: bool = True  # x_des keeps the CoM over the stance triangles (core/balance.py)
    clearance_slots: int = 4  # supporting half-spaces per knot for the swing foot
    clearance_activation_m: float = 0.15  # objects farther than this from the swing foot are skipped
    clearance_rounds: int = 2  # re-linearisations of the clearance constraints
    landing_clearance_m: float = 0.003  # touch-down keeps this gap to other bars and obstacles (next lift-off)
    # Between its first and last swing_clearance_knots knots the swing foot keeps this gap to every bar and
    # obstacle, its landing bar included: at 0 the plans grazed the landing bar's flank, and a few mm of
    # tracking error hit it.
    swing_clearance_m: float = 0.005
    swing_clearance_knots: int = 3
    # A rigid ball foot rolls with its calf: turning about the axis of the bar under it moves the sphere's centre
    # across that bar by foot radius x angle (a 12.7 mm bar walks off under 6 mm). Within a transition each foot
    # that stands (stance feet, and the swing foot until lift-off) rolls across its bar by at most this (m), from
    # its orientation at the transition's first knot. A stance spans about three transitions of a crawl. 0: free.
    max_stance_roll_m: float = 0.0
    landing_search_step_m: float = 0.005  # x_des moves a blocked landing to a free bar point found at this spacing
    cost_max: float = 1.0e4  # J_max: a larger optimal cost is reported COST_ABOVE_MAX
    solver: str = "ipopt"  # sqp | ipopt | fatrop
    hessian_regularization: float = 0.0  # added to the Lagrangian Hessian's diagonal
    hessian: str = "exact"  # exact (compiled per-stage curvature) | gauss-newton (cost Hessian only)
    tolerance: float = 1e-6  # NLP primal feasibility tolerance
    dual_tolerance: float = 1e-2  # stationarity tolerance (Gauss-Newton converges slowly in the duals)
    # Weights of eq. 9 (diagonal Q, R, Q_f), per state / input block.
    weight_momentum: float = 0.1
    weight_base_position: float = 1.0
    weight_base_orientation: float = 1.0
    weight_joints: float = 0.1
    weight_coparameter: float = 1.0
    weight_force: float = 1e-5
    weight_joint_velocity: float = 1e-3
    terminal_weight_factor: float = 10.0  # Q_f = factor * Q
    terminal_weight_momentum: float = 10.0  # Q_f on h, so that a transition ends near rest

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"solver {self.solver!r} is not one of {SOLVERS}")
        if self.hessian not in ("exact", "gauss-newton"):
            raise ValueError(f"hessian {self.hessian!r} is not 'exact' or 'gauss-newton'")
        if self.knots < 2 or not self.horizon_s > 0.0:
            raise ValueError(f"bad horizon: knots {self.knots}, horizon_s {self.horizon_s}")
        if self.swing_clearance_m < 0.0 or self.swing_clearance_knots < 1:
            raise ValueError(f"swing clearance needs a gap >= 0 m and >= 1 knot, got {self.swing_clearance_m}, "
                             f"{self.swing_clearance_knots}")
        if not 0 <= self.support_knots < self.knots:
            raise ValueError(f"support_knots must be in 0 .. {self.knots - 1} (the foot lifts off before the "
                             f"last knot), got {self.support_knots}")
        if self.diagonal_margin_m < 0.0 or (self.diagonal_margin_m > 0.0 and self.support_knots == 0):
            raise ValueError(f"diagonal_margin_m must be >= 0 m, and 0 without a support phase (the next "
                             f"transition would lift off with the CoM outside its stance), got "
                             f"{self.diagonal_margin_m} with support_knots {self.support_knots}")
        if not 0.0 < self.max_base_tilt_rad < 1.5:
            raise ValueError(f"max_base_tilt_rad must be in (0, 1.5) rad, got {self.max_base_tilt_rad}")
        if not 0 <= self.approach_knots < self.knots - self.support_knots:
            raise ValueError(f"approach_knots must be in 0 .. {self.knots - self.support_knots - 1} (within the "
                             f"flight), got {self.approach_knots}")
        if self.min_stance_force_n < 0.0:
            raise ValueError(f"min_stance_force_n must be >= 0 N, got {self.min_stance_force_n}")
        if self.max_stance_roll_m < 0.0:
            raise ValueError(f"max_stance_roll_m must be >= 0 m (0: unbounded), got {self.max_stance_roll_m}")
        if self.clearance_slots < 1:
            raise ValueError(f"clearance_slots must be >= 1, got {self.clearance_slots}")

    @property
    def dt_s(self) -> float:
        return self.horizon_s / self.knots

    def replace(self, **changes: Any) -> TOParameters:
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data.update(changes)
        return TOParameters(**data)

    @classmethod
    def from_dict(cls, data: dict[str, Any], strict: bool = True) -> TOParameters:
        """Build from a mapping; ``strict`` rejects keys that are not TO parameters."""
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown and strict:
            raise ValueError(f"unknown TO parameter(s) {sorted(unknown)}")
        return cls(**{k: type(getattr(cls, k))(v) for k, v in data.items() if k in known})

    @classmethod
    def from_yaml(cls, path: str | Path) -> TOParameters:
        """Read the TO parameters of a ROS parameter file (``/**: ros__parameters:``) or a plain mapping."""
        data = yaml.safe_load(Path(path).read_text()) or {}
        if "/**" in data:
            data = data["/**"].get("ros__parameters", {})
        return cls.from_dict(data, strict=False)
