"""Guiding torso path (paper section VI-B): A* over bar points around tall obstacles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from rebar_planner.core.grid import load_grid, parse_grid
from rebar_planner.core.torso import (
    TorsoPathUnreachable,
    TorsoPlanner,
    TorsoPlannerParameters,
    footprint_clearance,
    plan_torso_path,
)

GRIDS = Path(__file__).resolve().parents[1] / "config" / "grids"


def mat(obstacles, start=(0.2, 0.6), goal=(1.6, 0.6)):
    return parse_grid({
        "version": 1, "name": "mat",
        "lattice": {"origin": [0.0, 0.0, 0.0], "along_x": {"count": 9, "spacing": 0.15, "length": 1.8},
                    "along_y": {"count": 13, "spacing": 0.15, "length": 1.2, "z": 0.0127}},
        "obstacles": obstacles, "start": {"x": start[0], "y": start[1]}, "goal": {"x": goal[0], "y": goal[1]},
    })


def test_case2_path_goes_around_the_inflated_pillar():
    grid = load_grid(GRIDS / "case2.yaml")
    params = TorsoPlannerParameters()
    path = plan_torso_path(grid, params)
    pillar = grid.obstacles[0]
    assert np.all(footprint_clearance(path.points_xy, pillar) > params.body_half_width_m)
    steps = np.linalg.norm(np.diff(path.points_xy, axis=0), axis=1)
    assert np.all(steps < params.tau_m)
    assert np.linalg.norm(path.points_xy[0] - grid.start.xy) < 0.05
    assert np.linalg.norm(path.points_xy[-1] - grid.goal.xy) < 0.05
    # it really detours: some point is well off the straight start-goal line y = 0.75
    assert np.max(np.abs(path.points_xy[:, 1] - 0.75)) > 0.3


def test_low_obstacles_do_not_block_the_torso():
    grid = mat([{"id": 0, "center": [0.9, 0.6, 0.03], "size": [0.1, 1.2, 0.06]}])  # a low barrier across the mat
    path = plan_torso_path(grid)
    length = np.sum(np.linalg.norm(np.diff(path.points_xy, axis=0), axis=1))
    assert length < 1.1 * np.linalg.norm(grid.goal.xy - grid.start.xy)


def test_a_tall_wall_across_the_mat_is_unreachable():
    grid = mat([{"id": 0, "center": [0.9, 0.6, 0.5], "size": [0.1, 1.6, 1.0]}])
    with pytest.raises(TorsoPathUnreachable, match="no torso path"):
        plan_torso_path(grid)


def test_weights_grow_near_obstacles():
    free = plan_torso_path(mat([]))
    near = plan_torso_path(mat([{"id": 0, "center": [0.9, 0.85, 0.5], "size": [0.1, 0.1, 1.0]}]))
    assert near.cost > free.cost
    assert free.cost == pytest.approx(np.sum(np.linalg.norm(np.diff(free.points_xy, axis=0), axis=1)))


def test_astar_cost_equals_scipy_dijkstra_on_the_same_graph():
    grid = load_grid(GRIDS / "case3.yaml")
    planner = TorsoPlanner(grid)
    rows, cols, weights = [], [], []
    for i, neighbours in enumerate(planner._neighbours):
        for j, w in neighbours:
            rows.append(i)
            cols.append(j)
            weights.append(w)
    graph = coo_matrix((weights, (rows, cols)), shape=(len(planner.points),) * 2).tocsr()
    start, goal = planner.nearest_free_point(grid.start.xy), planner.nearest_free_point(grid.goal.xy)
    expected = dijkstra(graph, indices=start)[goal]
    assert planner.plan().cost == pytest.approx(expected, rel=1e-12)


def test_start_and_goal_snap_to_free_points():
    grid = load_grid(GRIDS / "case2.yaml")
    planner = TorsoPlanner(grid)
    inside = grid.obstacles[0].center[:2]  # a goal inside the pillar snaps outside it
    path = planner.plan(goal_xy=inside)
    assert footprint_clearance(path.points_xy[-1:], grid.obstacles[0])[0] > planner.params.body_half_width_m
    with pytest.raises(ValueError, match="finite"):
        planner.plan(start_xy=np.array([np.nan, 0.0]))


def test_footprint_clearance_of_a_yawed_box():
    grid = mat([{"id": 0, "center": [0.5, 0.5, 0.5], "size": [0.2, 0.4, 1.0], "yaw": np.pi / 2}])
    box = grid.obstacles[0]
    points = np.array([[0.5, 0.5], [0.5, 0.65], [0.8, 0.5], [0.5, 0.75]])
    assert footprint_clearance(points, box) == pytest.approx([-0.1, 0.05, 0.1, 0.15])


def test_parameters_are_validated():
    with pytest.raises(ValueError, match="tau_m"):
        TorsoPlannerParameters.from_dict({"tau_m": 0.0})
    with pytest.raises(ValueError, match="unknown parameter 'tau'"):
        TorsoPlannerParameters.from_dict({"tau": 0.15})
