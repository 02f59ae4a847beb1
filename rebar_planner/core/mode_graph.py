"""The mode transition graph over coparameter slices (paper sections IV-A and IV-B).

Vertices are modes: a mode family (three stance feet on bars, one swing foot) with the
stance feet's coparameters. Coparameters are discretised into slices of a bar (width
``slice_width_m`` along the bar); a landing foot is placed at a slice centre, the feet that
stay keep their coparameters exactly. A transition from mode i to mode i + 1 exists only
where the swing legs follow the user's footfall sequence and the touch-down stance (the
three stance feet of mode i and the landing foot) is kinematically reachable: with the
torso at its nominal placement over those four footholds, every foot lies inside its
superquadric (section IV-A); and the nominal CoM moves at most ``max_com_step_m``
(which bounds the step, and lets the search's torso heuristic stay admissible).
Successors are generated lazily, all candidates of one expansion in one vectorised batch.

Nominal torso placement: the planar rigid motion (least squares, Kabsch in 2D) that best
maps the robot's nominal foot offsets onto the footholds; the base height follows the
footholds' height. The nominal CoM of a mode is the robot's nominal CoM carried by the
placement fitted to its three stance footholds.

Start: the nominal stance at the start pose snapped onto the bars, or the robot's own stance
(``start_footholds``, e.g. after a slip), held to the slices' clearances and the reachability;
its centroid and rear-to-front yaw then stand for the start pose.

Goal test: a mode is a goal when its nominal CoM lies within ``goal_tolerance_m`` (in xy)
of the goal CoM, the nominal CoM of the goal pose's stance snapped onto the bars.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from rebar_planner.core.geometry import closest_on_segment, fit_planar_placement, stance_yaw, wrap_angle
from rebar_planner.core.grid import Pose2D, RebarGrid
from rebar_planner.core.modes import LEGS, Foothold, Mode, ModeFamily, stance_footholds
from rebar_planner.core.params_doc import param
from rebar_planner.core.params_file import parameters_from_mapping
from rebar_planner.core.reachability import ReachabilityModel, inside_regions
from rebar_planner.core.robot import RobotModel


@dataclass(frozen=True)
class ModeGraphParameters:
    """Graph construction parameters (config/params/contact_planner.yaml, group ``mode_graph``)."""

    footfall_sequence: tuple[str, ...] = param(("RL", "FL", "RR", "FR"), "which foot swings after which")
    slice_width_m: float = param(0.05, "coparameter slice length along a bar, m", low=0.0)
    goal_tolerance_m: float = param(0.05, "goal: nominal CoM within this (xy) of the goal CoM, m", low=0.0)
    distinct_stance_bars: bool = param(True, "a landing foot does not share a bar with the other stance feet")
    max_com_step_m: float = param(0.15, "a transition moves the nominal CoM at most this far, m", low=0.0)
    min_foot_separation_m: float = param(0.12, "a landing foot keeps this far (xy) from the feet on the ground, m",
                                         low=0.0)
    min_front_rear_gap_m: float = param(0.2, "at touch-down, front feet stay this far ahead of the rear feet, m",
                                        low=0.0)
    min_left_right_gap_m: float = param(0.15, "at touch-down, left feet stay this far left of the right feet, m",
                                        low=0.0)
    max_yaw_step_rad: float = param(0.25, "the fitted torso yaw turns at most this much per transition, rad", low=0.0)
    max_heading_offset_rad: float = param(
        0.35, "the torso yaw stays this close to the arc from the start to the goal yaw, rad", low=0.0)
    min_bar_clearance_m: float = param(0.005, "a foothold's foot sphere keeps this far from every other bar, m",
                                       low=0.0)
    min_obstacle_clearance_m: float = param(0.003, "a foothold's foot sphere keeps this far from every obstacle, m",
                                            low=0.0)
    # A given start foothold (the robot's stance after a slip) too close to another bar slides along its bar,
    # at most this far, to the nearest point clear of it: the robot re-steps there (rebar_planner/recovery.py).
    start_slide_m: float = param(0.01, "a given start foothold near a crossing slides along its bar up to this, m",
                                 low=0.0)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> ModeGraphParameters:
        """Build from a mapping (validated; a footfall sequence may be one string, "RL FL RR FR"); a key that is
        not a field is an error naming it."""
        data = dict(data or {})
        if isinstance(data.get("footfall_sequence"), str):
            data["footfall_sequence"] = tuple(data["footfall_sequence"].split())
        return parameters_from_mapping(cls, data)

    def validate(self) -> None:
        seq = self.footfall_sequence
        if sorted(seq) != sorted(LEGS):
            raise ValueError(f"footfall_sequence must name each of {LEGS} once, got {seq}")
        for name in ("slice_width_m", "goal_tolerance_m", "max_com_step_m", "min_foot_separation_m",
                     "min_front_rear_gap_m", "min_left_right_gap_m", "max_yaw_step_rad", "max_heading_offset_rad",
                     "min_bar_clearance_m", "min_obstacle_clearance_m", "start_slide_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"mode_graph.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class NominalStance:
    """The robot's nominal stance, as the graph needs it (base frame, m)."""

    foot_offsets_xy: np.ndarray  # (4, 2) nominal foot positions relative to the base
    base_height_m: float  # base above the foot-sphere centres' plane at the nominal stance
    com_offset: np.ndarray  # (3,) nominal CoM relative to the base
    foot_above_bar_m: float  # foot-sphere centre above the bar axis (bar radius + foot radius)

    @classmethod
    def from_robot(cls, robot: RobotModel, bar_diameter_m: float) -> NominalStance:
        q = robot.nominal_configuration(0.0, 0.0, 0.0)
        com = robot.com(q) - q[:3]
        offsets = robot.nominal_foot_offsets
        return cls(
            foot_offsets_xy=np.array(offsets[:, :2]),
            base_height_m=float(-offsets[:, 2].mean()),
            com_offset=np.array(com),
            foot_above_bar_m=float(robot.foot_target_above_bar(np.zeros(3), bar_diameter_m)[2]),
        )


def heading_offset(yaw: np.ndarray, start_yaw: float, goal_yaw: float) -> np.ndarray:
    """How far (rad) each yaw lies outside the shorter arc from ``start_yaw`` to ``goal_yaw``."""
    span = float(wrap_angle(goal_yaw - start_yaw))
    along = wrap_angle(np.asarray(yaw, dtype=float) - start_yaw)
    inside = (along >= min(0.0, span)) & (along <= max(0.0, span))
    to_ends = np.minimum(np.abs(along), np.abs(wrap_angle(along - span)))
    return np.where(inside, 0.0, to_ends)


def to_base_frame(points_xy: np.ndarray, base_xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """World points (..., k, 2) in the frame of a planar base (..., 2), (...,)."""
    d = points_xy - base_xy[..., None, :]
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


class ModeNode(NamedTuple):
    """A search vertex: the swing leg and, per leg in leg order, bar id and coparameter.

    The swing leg's entries are -1 (it is in the air). A named tuple: hashing is fast.
    """

    swing: int
    bars: tuple[int, int, int, int]
    chis: tuple[float, float, float, float]


@dataclass
class Successors:
    """All successors of one mode, as parallel arrays (one row per destination mode)."""

    nodes: list[ModeNode]
    com: np.ndarray  # (n, 3) destination nominal CoMs, m
    chi_source: np.ndarray  # (n, 3) source stance coparameters (source leg order)
    chi_destination: np.ndarray  # (n, 3) destination stance coparameters (destination leg order)
    destination_family: np.ndarray  # (n,) int: index into ``families``
    families: list[ModeFamily]  # the distinct destination families


@dataclass
class _NodeData:
    com: np.ndarray  # (3,)
    base_xy: np.ndarray  # (2,)
    yaw: float
    points: np.ndarray  # (4, 3) bar-axis points of the stance feet; NaN for the swing leg


@dataclass
class ModeGraph:
    """The lazily expanded mode transition graph of one grid, robot and footfall sequence."""

    grid: RebarGrid
    stance: NominalStance
    reachability: ReachabilityModel
    params: ModeGraphParameters = field(default_factory=ModeGraphParameters)
    start_pose: Pose2D | None = None  # torso start pose; None: the grid's
    goal_pose: Pose2D | None = None  # torso goal pose; None: the grid's
    # The four feet's start footholds (the robot's stance), overriding start_pose; None: the start
    # pose's nominal stance snapped onto the bars. After construction: the start footholds in use.
    start_footholds: tuple[Foothold, ...] | None = None

    @classmethod
    def for_robot(cls, grid: RebarGrid, robot: RobotModel, reachability: ReachabilityModel,
                  params: ModeGraphParameters | None = None, start_pose: Pose2D | None = None,
                  goal_pose: Pose2D | None = None,
                  start_footholds: tuple[Foothold, ...] | None = None) -> ModeGraph:
        """The graph of ``grid`` for ``robot`` (its nominal stance) and its fitted reachability."""
        return cls(grid, NominalStance.from_robot(robot, grid.bar_diameter_m), reachability,
                   params or ModeGraphParameters(), start_pose, goal_pose, start_footholds)

    def __post_init__(self) -> None:
        self.params.validate()
        if tuple(self.reachability.legs) != LEGS:
            raise ValueError(f"reachability legs {self.reachability.legs} do not follow leg order {LEGS}")
        self._regions = self.reachability.region_arrays()
        # Landing candidates: slices near the swing foot's nominal spot. A landing spot in its
        # superquadric is within hypot(A, B) of the hip in the touch-down base frame; the CoM
        # step is the margin for that base's shift from the source's (checked in the tests
        # against every slice).
        self._landing_radius_m = float(np.hypot(self._regions[:, 2], self._regions[:, 3]).max()
                                       + self.params.max_com_step_m)
        seq = [LEGS.index(leg) for leg in self.params.footfall_sequence]
        self._next_swing = {seq[i]: seq[(i + 1) % 4] for i in range(4)}
        self._build_slices()
        self._data: dict[ModeNode, _NodeData] = {}
        self._pending: dict[ModeNode, tuple[tuple[np.ndarray, ...], int]] = {}  # generated, not yet looked at
        self._families: dict[tuple[int, tuple[int, ...]], ModeFamily] = {}
        given = None if self.start_footholds is None else self.checked_start_footholds(self.start_footholds)
        start = self.stance_pose(given) if given is not None else self.start_pose or self.grid.start
        goal = self.goal_pose or self.grid.goal
        for name, pose in (("start", start), ("goal", goal)):
            if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw)):
                raise ValueError(f"{name} pose must be finite, got ({pose.x}, {pose.y}, {pose.yaw})")
        self.torso_start = start  # the torso start pose: given, the grid's, or implied by the start footholds
        self._heading_arc = (start.yaw, goal.yaw)  # rad; a lead's torso yaw stays near this arc
        self.start_footholds = given or self.snap_stance(start.x, start.y, start.yaw)
        self._given_start = given is not None
        self._start_node: ModeNode | None = None
        self.goal_footholds = self.snap_stance(goal.x, goal.y, goal.yaw)
        self.goal_com = self._com_of(self._foothold_points(self.goal_footholds), np.ones(4, dtype=bool))[0]

    # ------------------------------------------------------------------ slices
    def _build_slices(self) -> None:
        bar_ids, chis, points = [], [], []
        for bar in self.grid.bars:
            n = max(1, math.ceil(bar.length_m / self.params.slice_width_m - 1e-9))
            centres = (np.arange(n) + 0.5) / n
            bar_ids.append(np.full(n, bar.id))
            chis.append(centres)
            points.append(bar.point_at(centres))
        bar_ids, chis, points = np.concatenate(bar_ids).astype(int), np.concatenate(chis), np.concatenate(points)
        clear = ((self.bar_clearance(bar_ids, points) >= self.params.min_bar_clearance_m)
                 & (self.obstacle_clearance(points) >= self.params.min_obstacle_clearance_m))
        self.slice_bar_ids, self.slice_chis, self.slice_points = bar_ids[clear], chis[clear], points[clear]
        self._bar_start = np.array([bar.start for bar in self.grid.bars])
        self._bar_end = np.array([bar.end for bar in self.grid.bars])
        self._bar_ids = np.array([bar.id for bar in self.grid.bars])
        self._slice_tree = cKDTree(self.slice_points[:, :2])

    def bar_clearance(self, bar_ids: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Gap (m) between the foot sphere resting on each bar-axis point and the nearest other bar.

        Near a crossing a foot on the lower bar would touch the upper one: such slices are no
        footholds (the TO could not land or lift off there without touching it).
        """
        centres = points + np.array([0.0, 0.0, self.stance.foot_above_bar_m])
        gap = np.full(len(points), np.inf)
        foot_radius = self.stance.foot_above_bar_m - 0.5 * self.grid.bar_diameter_m
        for bar in self.grid.bars:
            distance = bar.distance_to(centres) - 0.5 * bar.diameter_m - foot_radius
            gap = np.where(bar_ids == bar.id, gap, np.minimum(gap, distance))
        return gap

    def obstacle_clearance(self, points: np.ndarray) -> np.ndarray:
        """Gap (m) between the foot sphere resting on each bar-axis point and the nearest obstacle.

        A bar under an obstacle (a barrier laid across the mat) is no foothold: no swing can
        land there, and the experience would only learn that one failed attempt at a time.
        """
        foot_radius = self.stance.foot_above_bar_m - 0.5 * self.grid.bar_diameter_m
        centres = points + np.array([0.0, 0.0, self.stance.foot_above_bar_m])
        return np.array([self.grid.obstacle_clearance(c, foot_radius) for c in centres])

    def slice_index(self, bar_id: int, coparameter: float) -> int:
        """Index of the slice of bar ``bar_id`` that holds ``coparameter``."""
        n = max(1, math.ceil(self.grid.bar(bar_id).length_m / self.params.slice_width_m - 1e-9))
        return min(n - 1, int(coparameter * n))

    # ------------------------------------------------------------------ nominal placement
    def _com_of(self, points: np.ndarray, legs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nominal CoM (..., 3), base xy (..., 2) and yaw (...) for foothold points (..., k, 3) of ``legs``."""
        base, yaw = fit_planar_placement(points[..., :2], self.stance.foot_offsets_xy[legs])
        foot_z = points[..., 2].mean(axis=-1) + self.stance.foot_above_bar_m
        return self._com_from_placement(base, yaw, foot_z), base, yaw

    def _com_from_placement(self, base: np.ndarray, yaw: np.ndarray, foot_z: np.ndarray) -> np.ndarray:
        """Nominal CoM (..., 3) of the base placed at xy ``base``, ``yaw``, over feet at height ``foot_z``."""
        c, s = np.cos(yaw), np.sin(yaw)
        off = self.stance.com_offset
        return np.stack(
            [base[..., 0] + c * off[0] - s * off[1], base[..., 1] + s * off[0] + c * off[1],
             foot_z + self.stance.base_height_m + off[2]],
            axis=-1,
        )

    def snap_stance(self, x: float, y: float, yaw: float) -> tuple[Foothold, ...]:
        """The nominal stance at torso pose (x, y, yaw), each foot snapped to its nearest bar point."""
        c, s = math.cos(yaw), math.sin(yaw)
        off = self.stance.foot_offsets_xy
        targets = np.column_stack([x + c * off[:, 0] - s * off[:, 1], y + s * off[:, 0] + c * off[:, 1]])
        chi, closest = closest_on_segment(targets[:, None, :], self._bar_start[None, :, :2], self._bar_end[None, :, :2])
        distance = np.linalg.norm(targets[:, None, :] - closest, axis=-1)
        nearest = np.argmin(distance, axis=1)  # in xy: the bar heights differ by a bar diameter only
        return tuple(
            Foothold(leg, int(self._bar_ids[b]), float(chi[i, b]))
            for i, (leg, b) in enumerate(zip(LEGS, nearest, strict=True))
        )

    def _foothold_points(self, footholds: tuple[Foothold, ...]) -> np.ndarray:
        return np.array([self.grid.point_on_bar(f.bar_id, f.coparameter) for f in footholds])

    # ------------------------------------------------------------------ explicit start footholds
    def stance_pose(self, footholds: tuple[Foothold, ...]) -> Pose2D:
        """The torso pose a four-foot stance implies: the feet's centroid, yawed from rear to front feet."""
        points = self._foothold_points(stance_footholds(footholds))
        centroid = points[:, :2].mean(axis=0)
        return Pose2D(float(centroid[0]), float(centroid[1]), stance_yaw(points))

    def checked_start_footholds(self, footholds: tuple[Foothold, ...]) -> tuple[Foothold, ...]:
        """``footholds`` in leg order once each is a foothold the graph's own rules allow; ValueError naming the leg."""
        ordered = stance_footholds(footholds)
        for f in ordered:
            if not self.grid.has_bar(f.bar_id):
                raise ValueError(f"start foothold {f.leg}: unknown bar id {f.bar_id}")
            if not 0.0 <= f.coparameter <= 1.0:  # also rejects NaN
                raise ValueError(f"start foothold {f.leg}: coparameter {f.coparameter!r} is outside [0, 1]")
        ordered = tuple(self._slid_clear_of_other_bars(f) for f in ordered)
        points = self._foothold_points(ordered)
        bar_ids = np.array([f.bar_id for f in ordered])
        p = self.params
        for name, gap, least in (("another bar", self.bar_clearance(bar_ids, points), p.min_bar_clearance_m),
                                 ("an obstacle", self.obstacle_clearance(points), p.min_obstacle_clearance_m)):
            for f, gap_m in zip(ordered, gap, strict=True):
                if gap_m < least:
                    raise ValueError(f"start foothold {f.leg} (bar {f.bar_id}, chi {f.coparameter:.4f}): its foot "
                                     f"is {gap_m * 1000.0:.1f} mm from {name}, less than {least * 1000.0:.1f} mm")
        base, yaw = fit_planar_placement(points[:, :2], self.stance.foot_offsets_xy)
        local = to_base_frame(points[:, :2], base, yaw)
        for i, f in enumerate(ordered):
            if not inside_regions(self._regions[i:i + 1], local[i:i + 1]):
                raise ValueError(f"start foothold {f.leg} (bar {f.bar_id}, chi {f.coparameter:.4f}) is out of its "
                                 "leg's reach with the torso at its nominal placement over the four footholds")
        return ordered

    def _slid_clear_of_other_bars(self, foothold: Foothold) -> Foothold:
        """``foothold``, or the nearest point of its bar within ``start_slide_m`` clear of every other bar."""
        least = self.params.min_bar_clearance_m
        bar = self.grid.bar(foothold.bar_id)
        shifts = np.linspace(-self.params.start_slide_m, self.params.start_slide_m, 41) / bar.length_m
        shifts = shifts[np.argsort(np.abs(shifts), kind="stable")]
        chis = np.clip(foothold.coparameter + shifts, 0.0, 1.0)
        points = np.array([self.grid.point_on_bar(bar.id, float(chi)) for chi in chis])
        clear = self.bar_clearance(np.full(len(chis), bar.id), points) >= least
        if clear[0] or not clear.any():
            return foothold  # already clear, or no clear point near: the check below names it
        return Foothold(foothold.leg, foothold.bar_id, float(chis[int(np.argmax(clear))]))

    # ------------------------------------------------------------------ modes
    def start_node(self) -> ModeNode:
        """The start mode: the start footholds with the first leg of the sequence swinging. From given start
        footholds (a stance the robot ended up in) the crawl goes on with the first leg, in footfall order
        from the sequence's first, whose swing leads somewhere."""
        if self._start_node is None:
            sequence = self.params.footfall_sequence
            candidates = [self._stance_node(LEGS.index(leg)) for leg in sequence]
            if self._given_start:
                self._start_node = next((n for n in candidates if self.successors(n).nodes), candidates[0])
            else:
                self._start_node = candidates[0]
        return self._start_node

    def _stance_node(self, swing: int) -> ModeNode:
        """The start footholds with leg ``swing`` about to swing."""
        bars = tuple(-1 if i == swing else f.bar_id for i, f in enumerate(self.start_footholds))
        chis = tuple(-1.0 if i == swing else f.coparameter for i, f in enumerate(self.start_footholds))
        return ModeNode(swing, bars, chis)

    def data(self, node: ModeNode) -> _NodeData:
        cached = self._data.get(node)
        if cached is None and node in self._pending:
            (com, base, yaw, points), k = self._pending.pop(node)
            cached = _NodeData(com[k], base[k], float(yaw[k]), points[k])
            self._data[node] = cached
        if cached is None:
            points = np.full((4, 3), np.nan)
            for i in range(4):
                if i != node.swing:
                    points[i] = self.grid.point_on_bar(node.bars[i], node.chis[i])
            legs = np.arange(4) != node.swing
            com, base, yaw = self._com_of(points[legs], legs)
            cached = _NodeData(com, base, float(yaw), points)
            self._data[node] = cached
        return cached

    def com(self, node: ModeNode) -> np.ndarray:
        """Nominal CoM (3,) of a mode, m."""
        return self.data(node).com

    def is_goal(self, node: ModeNode) -> bool:
        return bool(np.linalg.norm(self.com(node)[:2] - self.goal_com[:2]) <= self.params.goal_tolerance_m)

    def family(self, node: ModeNode) -> ModeFamily:
        key = (node.swing, node.bars)
        family = self._families.get(key)
        if family is None:
            stance = tuple((LEGS[i], node.bars[i]) for i in range(4) if i != node.swing)
            family = ModeFamily(stance, LEGS[node.swing])
            self._families[key] = family
        return family

    def mode(self, node: ModeNode) -> Mode:
        return Mode(self.family(node), tuple(node.chis[i] for i in range(4) if i != node.swing))

    def stance_coparameters(self, node: ModeNode) -> np.ndarray:
        return np.array([node.chis[i] for i in range(4) if i != node.swing])

    # ------------------------------------------------------------------ transitions
    def _stance_is_sound(self, touch: np.ndarray, local: np.ndarray, swing: int) -> np.ndarray:
        """Touch-downs (n,) whose landing foot clears the others and whose legs do not cross."""
        others = [i for i in range(4) if i != swing]
        gap = np.linalg.norm(touch[:, others, :2] - touch[:, swing:swing + 1, :2], axis=2).min(axis=1)
        front, rear = [LEGS.index("FL"), LEGS.index("FR")], [LEGS.index("RL"), LEGS.index("RR")]
        left, right = [LEGS.index("FL"), LEGS.index("RL")], [LEGS.index("FR"), LEGS.index("RR")]
        ahead = local[:, front, 0].min(axis=1) - local[:, rear, 0].max(axis=1)
        beside = local[:, left, 1].min(axis=1) - local[:, right, 1].max(axis=1)
        p = self.params
        return (gap >= p.min_foot_separation_m) & (ahead >= p.min_front_rear_gap_m) & (beside >= p.min_left_right_gap_m)

    def successors(self, node: ModeNode) -> Successors:
        """Every mode reachable from ``node`` by landing its swing foot (vectorised)."""
        src = self.data(node)
        swing, nxt = node.swing, self._next_swing[node.swing]
        c, s = math.cos(src.yaw), math.sin(src.yaw)
        ox, oy = self.stance.foot_offsets_xy[swing]
        spot = src.base_xy + np.array([c * ox - s * oy, s * ox + c * oy])
        candidates = np.asarray(self._slice_tree.query_ball_point(spot, self._landing_radius_m), dtype=int)
        common = [i for i in range(4) if i not in (swing, nxt)]
        if self.params.distinct_stance_bars and len(candidates):
            bars = self.slice_bar_ids[candidates]
            candidates = candidates[(bars != node.bars[common[0]]) & (bars != node.bars[common[1]])]
        if len(candidates) == 0:
            return self._empty()

        # Touch-down: the three stance feet of the source and the landing foot.
        touch = np.broadcast_to(src.points, (len(candidates), 4, 3)).copy()
        touch[:, swing] = self.slice_points[candidates]
        base, yaw = fit_planar_placement(touch[..., :2], self.stance.foot_offsets_xy)
        local = to_base_frame(touch[..., :2], base, yaw)
        turn = np.abs(wrap_angle(yaw - src.yaw))
        reachable = (inside_regions(self._regions, local) & self._stance_is_sound(touch, local, swing)
                     & (turn <= self.params.max_yaw_step_rad)
                     & (heading_offset(yaw, *self._heading_arc) <= self.params.max_heading_offset_rad))
        candidates, touch = candidates[reachable], touch[reachable]
        if len(candidates) == 0:
            return self._empty()

        # Destination: the two feet that stay and the landed foot.
        dest_legs = np.arange(4) != nxt
        com, dest_base, dest_yaw = self._com_of(touch[:, dest_legs], dest_legs)
        short = np.linalg.norm(com[:, :2] - src.com[:2], axis=1) <= self.params.max_com_step_m
        if not np.all(short):
            candidates, touch, com, dest_base, dest_yaw = (
                candidates[short], touch[short], com[short], dest_base[short], dest_yaw[short])
            if len(candidates) == 0:
                return self._empty()
        touch[:, nxt] = np.nan
        landing_bars, family_index = np.unique(self.slice_bar_ids[candidates], return_inverse=True)
        bars, chis = list(node.bars), list(node.chis)
        bars[nxt], chis[nxt] = -1, -1.0
        bars_before, bars_after = tuple(bars[:swing]), tuple(bars[swing + 1:])
        chis_before, chis_after = tuple(chis[:swing]), tuple(chis[swing + 1:])
        landing_chis = self.slice_chis[candidates]
        nodes = [
            ModeNode(nxt, (*bars_before, b, *bars_after), (*chis_before, c, *chis_after))
            for b, c in zip(self.slice_bar_ids[candidates].tolist(), landing_chis.tolist(), strict=True)
        ]
        families = [self.family(ModeNode(nxt, (*bars_before, b, *bars_after), ())) for b in landing_bars.tolist()]
        batch = (com, dest_base, dest_yaw, touch)
        pending = self._pending
        for k, dest in enumerate(nodes):
            pending[dest] = (batch, k)
        kept = [i for i in range(4) if i != nxt]
        chi_source = np.broadcast_to(np.array([node.chis[i] for i in range(4) if i != swing]), (len(nodes), 3))
        chi_destination = np.empty((len(nodes), 3))
        for column, leg in enumerate(kept):
            chi_destination[:, column] = landing_chis if leg == swing else node.chis[leg]
        return Successors(nodes, com, chi_source, chi_destination, family_index.astype(int), families)

    def _empty(self) -> Successors:
        return Successors([], np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int), [])

    def lead_modes(self, path: list[ModeNode]) -> tuple[Mode, ...]:
        return tuple(self.mode(node) for node in path)
