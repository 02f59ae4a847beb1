"""Parameters of the whole-body TO of one mode transition (paper section IV-C, eq. 9).

Defaults are the paper's values where it gives them (T = 0.5 s, N = 50, at most 250
iterations); weights, friction and clearance settings are ours. Loadable from the
``to_server`` YAML file (``/**: ros__parameters: to: ...``) or a plain mapping.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from rebar_planner.core.params_doc import param
from rebar_planner.core.params_file import load_parameters, parameters_from_mapping

SOLVERS = ("sqp", "ipopt", "fatrop")
TO_NODE_PARAMETERS = ("service_name", "robot_file", "service_queue_depth", "projection", "use_sim_time")


@dataclass(frozen=True)
class TOParameters:
    """Horizon, model, cost weights of eq. 9, solver choice and acceptance thresholds."""

    horizon_s: float = param(0.5, "transition duration T, s", low=0.0)
    knots: int = param(50, "knots N of the transition", low=2)
    # The first support_knots of a transition keep the swing foot down and bearing weight before it lifts off:
    # with three-foot modes alone the CoM must stand on the diagonal between two feet at every diagonal switch
    # of a crawl, with the third foot unloaded, and tracking controllers tip there. 0: lift off at once.
    support_knots: int = param(15, "first knots with the swing foot still down and bearing weight", low=0)
    # The last approach_knots of the flight come straight down onto the landing point (x, y held): a touch-down
    # a few ms early or late then still lands where planned.
    approach_knots: int = param(5, "last knots of the flight straight down onto the landing point", low=0)
    # Each stance foot carries at least this normal force (N): keeps the centre of pressure off the support
    # polygon's edges, where the plans tipped as soon as tracking drifted. 0: the friction cone's f_z >= 0 only.
    min_stance_force_n: float = param(10.0, "least normal force of every stance foot, N", low=0.0)
    diagonal_margin_m: float = param(0.02, "at a diagonal switch x_des stops this far inside the stance, m", low=0.0)
    # Base roll and pitch stay within this (rad) at every knot: without it ipopt could return a "success"
    # rolled by 0.5 rad with the momentum still high, and the next transition failed from there.
    max_base_tilt_rad: float = param(0.25, "base roll and pitch bound at every knot, rad", low=0.0, high=1.5)
    max_iterations: int = param(250, "solver iterations in all, over every attempt and clearance round", low=1)
    attempts: int = param(3, "sampled target configurations tried before giving up", low=1)
    attempt_iterations: int = param(60, "iteration budget of each attempt but the last", low=1)
    # mu; the pyramid is inscribed in the cone (the controller plans with 0.4)
    friction_coefficient: float = param(0.4, "friction coefficient mu of the contact pyramid", low=0.0)
    gravity_mps2: float = param(9.81, "gravity, m/s^2", low=0.0)
    swing_apex_height_m: float = param(0.08, "swing spline apex above the higher of lift-off and landing, m", low=0.0)
    warm_start_cache: int = param(256, "solutions kept per solver to warm-start the same edge (0: none)", low=0)
    # coparameters rounded to this many digits to name an edge
    warm_start_coparameter_digits: int = param(4, "coparameter digits that name an edge in the warm-start cache", low=0)
    balance_com: bool = param(True, "x_des keeps the CoM over the stance triangles")
    clearance_slots: int = param(4, "supporting half-spaces per knot for the swing foot", low=1)
    clearance_activation_m: float = param(0.15, "objects farther than this from the swing foot are skipped, m", low=0.0)
    clearance_rounds: int = param(2, "re-linearisations of the clearance constraints", low=0)
    landing_clearance_m: float = param(0.003, "touch-down gap to other bars and obstacles, m", low=0.0)
    # Between its first and last swing_clearance_knots knots the swing foot keeps this gap to every bar and
    # obstacle, its landing bar included: at 0 the plans grazed the landing bar's flank, and a few mm of
    # tracking error hit it.
    swing_clearance_m: float = param(0.005, "swing gap to every bar and obstacle, m", low=0.0)
    swing_clearance_knots: int = param(3, "knots after lift-off and before touch-down without the swing gap", low=1)
    # A rigid ball foot rolls with its calf: turning about the axis of the bar under it moves the sphere's centre
    # across that bar by foot radius x angle (a 12.7 mm bar walks off under 6 mm). Within a transition each foot
    # that stands (stance feet, and the swing foot until lift-off) rolls across its bar by at most this (m), from
    # its orientation at the transition's first knot. A stance spans about three transitions of a crawl. 0: free.
    max_stance_roll_m: float = param(
        0.0, "a standing ball foot rolls across its bar at most this per transition, m (0: free)", low=0.0)
    # x_des moves a blocked landing to a free bar point found at this spacing
    landing_search_step_m: float = param(0.005, "spacing of the search for a free landing point, m", low=0.0)
    # the trial loop's J_max too (AccumulateParameters.cost_max): one threshold, 1000
    cost_max: float = param(1000.0, "J_max: a larger optimal cost is reported COST_ABOVE_MAX", low=0.0)
    solver: str = param("ipopt", "NLP method", choices=("sqp", "ipopt", "fatrop"))
    hessian_regularization: float = param(0.0, "added to the Lagrangian Hessian's diagonal", low=0.0)
    hessian: str = param("exact", "exact: compiled curvature; gauss-newton: the cost Hessian only",
                         choices=("exact", "gauss-newton"))
    tolerance: float = param(1e-6, "NLP primal feasibility tolerance", low=0.0)
    # stationarity tolerance (Gauss-Newton converges slowly in the duals)
    dual_tolerance: float = param(1e-2, "NLP stationarity tolerance", low=0.0)
    # Weights of eq. 9 (diagonal Q, R, Q_f), per state / input block.
    weight_momentum: float = param(0.1, "eq. 9 weight Q on the centroidal momentum", low=0.0)
    weight_base_position: float = param(1.0, "eq. 9 weight Q on the base position", low=0.0)
    weight_base_orientation: float = param(1.0, "eq. 9 weight Q on the base orientation", low=0.0)
    weight_joints: float = param(0.1, "eq. 9 weight Q on the joint positions", low=0.0)
    weight_coparameter: float = param(1.0, "eq. 9 weight on the landing coparameter", low=0.0)
    weight_force: float = param(1e-5, "eq. 9 weight R on the contact forces", low=0.0)
    weight_joint_velocity: float = param(1e-3, "eq. 9 weight R on the joint velocities", low=0.0)
    terminal_weight_factor: float = param(10.0, "Q_f = factor * Q", low=0.0)
    terminal_weight_momentum: float = param(10.0, "Q_f on the momentum, so that a transition ends near rest", low=0.0)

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
    def from_dict(cls, data: dict[str, Any]) -> TOParameters:
        """Build from a mapping; a key that is not a TO parameter is an error naming it."""
        return parameters_from_mapping(cls, data)

    @classmethod
    def from_yaml(cls, path: str | Path) -> TOParameters:
        """Read the to_server node's parameter file (config/params/to_server.yaml); its node-only keys are skipped."""
        return load_parameters(cls, path, ignore=TO_NODE_PARAMETERS)
