"""The guiding torso path: A* over points along the bars (paper section VI-B).

Graph nodes are points sampled along every bar at ``point_spacing_m``; edges join points
closer than ``tau_m`` (the paper's tau = 0.15 m). Points the torso cannot pass are removed:
those within ``body_half_width_m`` (the robot body's footprint half-width) of a tall
obstacle, one whose top is at or above ``tall_obstacle_height_m``; an edge is also removed when
its midpoint is blocked. Edge weights grow near obstacles of any height:
``length * (1 + mean(p(a), p(b)))`` with ``p = gain * max(0, 1 - clearance / influence_m)``
(clearance in xy to the obstacle's footprint; ``proximity_gain`` for tall obstacles,
``low_obstacle_gain`` for foot-level ones, which the footholds avoid rather than the torso). The A* heuristic is the
Euclidean distance to the goal point, admissible since every weight is at least the
edge's length. Start and goal poses snap to the nearest free points.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from rebar_planner.core.grid import Obstacle, RebarGrid
from rebar_planner.core.params_doc import param
from rebar_planner.core.params_file import parameters_from_mapping


class TorsoPathUnreachable(ValueError):
    """No torso path joins the start and the goal (or one of them has no free point)."""


@dataclass(frozen=True)
class TorsoPlannerParameters:
    """Torso planner parameters (config/params/torso_planner.yaml)."""

    point_spacing_m: float = param(0.05, "spacing of the points sampled along each bar, m", low=0.0)
    tau_m: float = param(0.15, "edges join points closer than this, m (paper: tau = 0.15)", low=0.0)
    tall_obstacle_height_m: float = param(0.15, "obstacles whose top is above this block the torso, m", low=0.0)
    body_half_width_m: float = param(0.15, "inflation of tall obstacles by the body footprint half-width, m", low=0.0)
    influence_m: float = param(0.3, "clearance below which an edge's weight grows, m", low=0.0)
    proximity_gain: float = param(2.0, "weight growth at zero clearance from a tall obstacle", low=0.0)
    # the same near a low (foot-level) obstacle: the feet, not the torso, avoid those
    low_obstacle_gain: float = param(0.2, "weight growth at zero clearance from a foot-level obstacle", low=0.0)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> TorsoPlannerParameters:
        """Build from a mapping (validated); a key that is not a field is an error naming it."""
        return parameters_from_mapping(cls, data)

    def validate(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"torso planner: {name} must be a finite number >= 0, got {value!r}")
        for name in ("point_spacing_m", "tau_m", "influence_m"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"torso planner: {name} must be positive, got {getattr(self, name)!r}")


@dataclass
class TorsoPath:
    """A torso path: xy points (M, 2) from start to goal, m, and its A* cost."""

    points_xy: np.ndarray
    cost: float
    expanded_nodes: int

    def headings(self) -> np.ndarray:
        """Yaw (M,) along the path, rad: the direction to the next point (the last repeats)."""
        if len(self.points_xy) < 2:
            return np.zeros(len(self.points_xy))
        d = np.diff(self.points_xy, axis=0)
        yaw = np.arctan2(d[:, 1], d[:, 0])
        return np.append(yaw, yaw[-1])


def footprint_clearance(points_xy: np.ndarray, obstacle: Obstacle) -> np.ndarray:
    """Signed xy distance (n,) from points to the obstacle's rectangular footprint, m (< 0 inside)."""
    c, s = math.cos(obstacle.yaw_rad), math.sin(obstacle.yaw_rad)
    d = points_xy - obstacle.center[:2]
    local = np.abs(np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]]))
    excess = local - 0.5 * obstacle.size[:2]
    outside = np.linalg.norm(np.maximum(excess, 0.0), axis=1)
    inside = np.minimum(np.max(excess, axis=1), 0.0)
    return outside + inside


def sample_bar_points(grid: RebarGrid, spacing_m: float) -> np.ndarray:
    """Points (n, 2) along every bar, both ends included, at most ``spacing_m`` apart."""
    points = []
    for bar in grid.bars:
        n = max(1, math.ceil(bar.length_m / spacing_m - 1e-9))
        points.append(bar.point_at(np.linspace(0.0, 1.0, n + 1))[:, :2])
    unique = np.unique(np.round(np.concatenate(points), 9), axis=0)  # crossing bars share points
    return unique


class TorsoPlanner:
    """The point graph of one grid, built once; :meth:`plan` answers start-goal queries."""

    def __init__(self, grid: RebarGrid, params: TorsoPlannerParameters | None = None) -> None:
        self.grid = grid
        self.params = params or TorsoPlannerParameters()
        self.params.validate()
        p = self.params
        points = sample_bar_points(grid, p.point_spacing_m)
        free = self._free(points)
        self.points = points[free]
        self.blocked_points = points[~free]
        self._tree = cKDTree(self.points) if len(self.points) else None
        proximity = self._proximity(self.points)
        pairs = self._tree.query_pairs(p.tau_m, output_type="ndarray") if self._tree is not None else np.zeros((0, 2))
        pairs = pairs.astype(int).reshape(-1, 2)
        if len(pairs):
            pairs = pairs[self._free(0.5 * (self.points[pairs[:, 0]] + self.points[pairs[:, 1]]))]
        length = np.linalg.norm(self.points[pairs[:, 0]] - self.points[pairs[:, 1]], axis=1)
        weight = length * (1.0 + 0.5 * (proximity[pairs[:, 0]] + proximity[pairs[:, 1]]))
        self._neighbours: list[list[tuple[int, float]]] = [[] for _ in range(len(self.points))]
        for (i, j), w in zip(pairs.tolist(), weight.tolist(), strict=True):
            self._neighbours[i].append((j, w))
            self._neighbours[j].append((i, w))
        self.edge_count = len(pairs)

    def _tall(self) -> list[Obstacle]:
        return [o for o in self.grid.obstacles if o.top_z >= self.params.tall_obstacle_height_m]

    def _free(self, points_xy: np.ndarray) -> np.ndarray:
        free = np.ones(len(points_xy), dtype=bool)
        for obstacle in self._tall():
            free &= footprint_clearance(points_xy, obstacle) > self.params.body_half_width_m
        return free

    def _proximity(self, points_xy: np.ndarray) -> np.ndarray:
        """Proximity cost (n,): the gain at an obstacle, 0 beyond ``influence_m``."""
        proximity = np.zeros(len(points_xy))
        p = self.params
        for obstacle in self.grid.obstacles:
            gain = p.proximity_gain if obstacle.top_z >= p.tall_obstacle_height_m else p.low_obstacle_gain
            clearance = footprint_clearance(points_xy, obstacle)
            proximity = np.maximum(proximity, gain * np.clip(1.0 - clearance / p.influence_m, 0.0, 1.0))
        return proximity

    def nearest_free_point(self, xy: np.ndarray) -> int:
        if self._tree is None:
            raise TorsoPathUnreachable(f"grid {self.grid.name!r}: no free torso point on the mat")
        return int(self._tree.query(np.asarray(xy, dtype=float)[:2])[1])

    def plan(self, start_xy: np.ndarray | None = None, goal_xy: np.ndarray | None = None) -> TorsoPath:
        """A* from the free point nearest ``start_xy`` to the one nearest ``goal_xy`` (default: the grid's)."""
        start_xy = self.grid.start.xy if start_xy is None else np.asarray(start_xy, dtype=float)[:2]
        goal_xy = self.grid.goal.xy if goal_xy is None else np.asarray(goal_xy, dtype=float)[:2]
        for name, xy in (("start", start_xy), ("goal", goal_xy)):
            if not np.all(np.isfinite(xy)):
                raise ValueError(f"torso planner: {name} must be finite, got {xy.tolist()}")
        start, goal = self.nearest_free_point(start_xy), self.nearest_free_point(goal_xy)
        goal_point = self.points[goal]
        heuristic = np.linalg.norm(self.points - goal_point, axis=1)
        g = {start: 0.0}
        parent = {start: -1}
        closed = set()
        heap = [(heuristic[start], 0.0, start)]
        while heap:
            _, cost, node = heapq.heappop(heap)
            if node in closed:
                continue
            closed.add(node)
            if node == goal:
                path = [node]
                while parent[path[-1]] >= 0:
                    path.append(parent[path[-1]])
                return TorsoPath(self.points[path[::-1]].copy(), float(cost), len(closed))
            for neighbour, weight in self._neighbours[node]:
                new = cost + weight
                if neighbour not in closed and new < g.get(neighbour, math.inf):
                    g[neighbour] = new
                    parent[neighbour] = node
                    heapq.heappush(heap, (new + heuristic[neighbour], new, neighbour))
        raise TorsoPathUnreachable(
            f"grid {self.grid.name!r}: no torso path from {start_xy.tolist()} to {goal_xy.tolist()} "
            f"around the tall obstacles ({len(closed)} points reachable from the start)"
        )


def plan_torso_path(grid: RebarGrid, params: TorsoPlannerParameters | None = None) -> TorsoPath:
    """The torso path from the grid's start to its goal."""
    return TorsoPlanner(grid, params).plan()
