"""A* lead search (paper section IV-B): optimality against Dijkstra, admissibility, leads."""

from __future__ import annotations

import heapq
import math
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rebar_planner.core.grid import load_grid, parse_grid
from rebar_planner.core.mode_graph import ModeGraph, ModeGraphParameters
from rebar_planner.core.search import (
    GoalUnreachable,
    SearchBudgetExceeded,
    SearchParameters,
    TransitionCost,
    distance_to_polyline,
    load_search_parameters,
    search_lead,
    uniform_edge_weight,
)
from rebar_planner.core.torso import plan_torso_path

GRIDS = Path(__file__).resolve().parents[1] / "config" / "grids"
EXACT = SearchParameters(heuristic_weight=1.0)


def small_grid(spacing_x: float, length_x: float, spacing_y: float, start_x: float, goal_x: float):
    """A two-layer mat of three along-x bars, start and goal on its centre line."""
    count_y = int(length_x / spacing_y) + 1
    y = spacing_x
    return parse_grid({
        "version": 1, "name": "small",
        "lattice": {"origin": [0.0, 0.0, 0.0],
                    "along_x": {"count": 3, "spacing": spacing_x, "length": length_x, "z": 0.0},
                    "along_y": {"count": count_y, "spacing": spacing_y, "length": 2 * spacing_x, "z": 0.0127}},
        "start": {"x": start_x, "y": y}, "goal": {"x": goal_x, "y": y},
    })


def random_edge_weight(seed: int):
    """A deterministic D >= 0 that varies with the family pair and the coparameters."""

    def weight(src, dst, chi_src, chi_dst):
        phase = (zlib.crc32(repr((src, dst, seed)).encode()) % 1000) / 1000.0
        return 0.05 * phase * (1.0 + np.sin(7.0 * chi_src.sum(axis=1) + 5.0 * chi_dst.sum(axis=1) + 6.28 * phase))

    return weight


def dijkstra_cost(graph: ModeGraph, costs: TransitionCost, start, max_nodes: int = 20000) -> float:
    """Uniform-cost search written independently of search_lead: the exact cost to a goal mode."""
    best = {start: 0.0}
    heap = [(0.0, 0, start)]
    done = set()
    counter = 1
    while heap:
        g, _, node = heapq.heappop(heap)
        if node in done:
            continue
        done.add(node)
        if graph.is_goal(node):
            return g
        if len(done) > max_nodes:
            raise RuntimeError("test graph too large for Dijkstra")
        succ = graph.successors(node)
        if not succ.nodes:
            continue
        tau = costs.torso_deviation(graph.com(node)[None, :])[0]
        edge = costs.edge_costs(node, tau, succ, costs.torso_deviation(succ.com))
        for dest, w in zip(succ.nodes, edge, strict=True):
            if g + w < best.get(dest, math.inf):
                best[dest] = g + w
                heapq.heappush(heap, (g + w, counter, dest))
                counter += 1
    return math.inf


@pytest.mark.slow  # 20 examples, each running Dijkstra several times
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    spacing_x=st.sampled_from([0.13, 0.15, 0.17]),
    spacing_y=st.sampled_from([0.1, 0.15]),
    advance=st.floats(0.08, 0.2),
    slice_width=st.sampled_from([0.1, 0.15]),
    seed=st.integers(0, 10_000),
    torso=st.booleans(),
)
def test_astar_cost_equals_dijkstra_and_h_is_admissible(robot_and_reach, spacing_x, spacing_y, advance, slice_width,
                                                        seed, torso):
    robot, reach = robot_and_reach
    grid = small_grid(spacing_x, 0.75, spacing_y, 0.3, 0.3 + advance)
    params = ModeGraphParameters(slice_width_m=slice_width)
    weight = random_edge_weight(seed)
    path = None
    if torso:
        path = np.array([[0.3, spacing_x], [0.3 + advance / 2, spacing_x + 0.08], [0.3 + advance, spacing_x]])
    graph = ModeGraph.for_robot(grid, robot, reach, params)
    costs = TransitionCost(graph, EXACT, weight, path)
    expected = dijkstra_cost(graph, costs, graph.start_node())
    astar_graph = ModeGraph.for_robot(grid, robot, reach, params)
    if math.isinf(expected):
        with pytest.raises(GoalUnreachable):
            search_lead(astar_graph, EXACT, weight, path)
        return
    result = search_lead(astar_graph, EXACT, weight, path, record_expansions=True)
    assert result.statistics.cost == pytest.approx(expected, abs=1e-9)
    assert len(set(result.expansion_order)) == len(result.expansion_order), "a mode was expanded twice"
    # Admissibility: h never exceeds the true cost to go, on the optimal lead and off it.
    probes = list(result.path) + result.expansion_order[:: max(1, len(result.expansion_order) // 3)]
    for node in probes:
        h = costs.heuristic(graph.com(node)[None, :])[0]
        assert h <= dijkstra_cost(graph, costs, node) + 1e-9


def test_dijkstra_mode_matches_astar(robot_and_reach):
    robot, reach = robot_and_reach
    grid = small_grid(0.15, 0.75, 0.15, 0.3, 0.4)
    a = search_lead(ModeGraph.for_robot(grid, robot, reach), EXACT)
    d = search_lead(ModeGraph.for_robot(grid, robot, reach), EXACT, use_heuristic=False)
    assert a.statistics.cost == pytest.approx(d.statistics.cost, abs=1e-12)
    assert a.statistics.expanded_nodes <= d.statistics.expanded_nodes


def test_lead_follows_the_mode_semantics(robot_and_reach):
    robot, reach = robot_and_reach
    graph = ModeGraph.for_robot(load_grid(GRIDS / "case1.yaml"), robot, reach)
    result = search_lead(graph)
    lead = result.lead
    seq = graph.params.footfall_sequence
    assert len(lead.start_footholds) == 4 and lead.modes[0].family.swing_leg == seq[0]
    assert graph.is_goal(result.path[-1]) and lead.cost == pytest.approx(result.statistics.cost)
    for a, b in zip(lead.modes, lead.modes[1:], strict=False):
        assert seq.index(b.family.swing_leg) == (seq.index(a.family.swing_leg) + 1) % 4
        common = set(a.family.stance_legs) - {b.family.swing_leg}
        assert common == set(b.family.stance_legs) - {a.family.swing_leg}
        for leg in common:
            assert a.family.bar_of(leg) == b.family.bar_of(leg)
            assert a.coparameter_of(leg) == b.coparameter_of(leg)
    assert np.linalg.norm(graph.com(result.path[-1])[:2] - graph.goal_com[:2]) <= graph.params.goal_tolerance_m


def test_edge_weight_is_called_with_arrays_per_destination_family(robot_and_reach):
    robot, reach = robot_and_reach
    graph = ModeGraph.for_robot(small_grid(0.15, 0.75, 0.15, 0.3, 0.45), robot, reach)
    calls = []

    def weight(src, dst, chi_src, chi_dst):
        calls.append((src, dst, chi_src.shape, chi_dst.shape))
        assert src.swing_leg != dst.swing_leg
        return np.full(len(chi_src), 0.01)

    search_lead(graph, EXACT, weight)
    assert calls and all(s[1] == 3 and s == d for _, _, s, d in calls)
    per_expansion = {}
    for src, dst, _, _ in calls:
        per_expansion.setdefault(src, set()).add(dst)
    assert all(len(v) >= 1 for v in per_expansion.values())


def test_negative_edge_weight_is_an_error(robot_and_reach):
    robot, reach = robot_and_reach
    graph = ModeGraph.for_robot(small_grid(0.15, 0.75, 0.15, 0.3, 0.45), robot, reach)
    with pytest.raises(ValueError, match="edge weight D"):
        search_lead(graph, EXACT, lambda s, d, a, b: -np.ones(len(a)))


def test_unreachable_goal_raises(robot_and_reach):
    robot, reach = robot_and_reach
    # Two islands of one short bar under each nominal foot, too far apart to step between.
    bars = []
    for x in (0.3, 1.5):
        feet = robot.foot_positions(robot.nominal_configuration(x, 0.15, 0.0))
        bars += [{"id": len(bars) + i, "start": [f[0] - 0.02, f[1], 0.0], "end": [f[0] + 0.02, f[1], 0.0]}
                 for i, f in enumerate(feet)]
    grid = parse_grid({"version": 1, "name": "islands", "bars": bars, "start": {"x": 0.3, "y": 0.15},
                       "goal": {"x": 1.5, "y": 0.15}})
    with pytest.raises(GoalUnreachable, match="no lead"):
        search_lead(ModeGraph.for_robot(grid, robot, reach), EXACT)


def test_budget_exhaustion_raises(robot_and_reach):
    robot, reach = robot_and_reach
    graph = ModeGraph.for_robot(load_grid(GRIDS / "case1.yaml"), robot, reach)
    with pytest.raises(SearchBudgetExceeded, match="max_expansions = 3"):
        search_lead(graph, SearchParameters(max_expansions=3))
    assert issubclass(SearchBudgetExceeded, GoalUnreachable) and issubclass(GoalUnreachable, ValueError)


def _inside_footprint(points_xy, obstacle) -> np.ndarray:
    c, s = math.cos(obstacle.yaw_rad), math.sin(obstacle.yaw_rad)
    d = points_xy - obstacle.center[:2]
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    return np.all(np.abs(local) <= 0.5 * obstacle.size[:2], axis=1)


def test_case2_torso_path_leads_around_the_pillar(robot_and_reach):
    robot, reach = robot_and_reach
    grid = load_grid(GRIDS / "case2.yaml")
    pillar = grid.obstacles[0]
    straight = search_lead(ModeGraph.for_robot(grid, robot, reach))
    graph = ModeGraph.for_robot(grid, robot, reach)
    guided = search_lead(graph, torso_path=plan_torso_path(grid).points_xy)
    straight_coms = np.array([c for c in (ModeGraph.for_robot(grid, robot, reach).com(n) for n in straight.path)])
    guided_coms = np.array([graph.com(n) for n in guided.path])
    assert _inside_footprint(straight_coms[:, :2], pillar).any(), "the unguided lead should cross the pillar"
    assert not _inside_footprint(guided_coms[:, :2], pillar).any(), "the guided lead should go around it"


def test_distance_to_polyline():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    points = np.array([[0.5, 0.2], [2.0, 0.5], [-1.0, 0.0], [1.0, 1.5]])
    assert distance_to_polyline(points, path) == pytest.approx([0.2, 1.0, 1.0, 0.5])


def test_parameters_from_the_yaml_file():
    params = load_search_parameters()
    assert params.mode_graph.footfall_sequence == ("RL", "FL", "RR", "FR")
    assert params.search.w_d > 0 and params.reachability.epsilon_m == 0.01
    with pytest.raises(ValueError, match="heuristic_weight"):
        SearchParameters.from_dict({"heuristic_weight": 0.5})
    with pytest.raises(ValueError, match="w_D"):
        SearchParameters.from_dict({"w_D": -1.0})
    with pytest.raises(ValueError, match="uniform edge weight"):
        uniform_edge_weight(float("nan"))


def test_bad_torso_path_is_rejected(robot_and_reach):
    robot, reach = robot_and_reach
    graph = ModeGraph.for_robot(small_grid(0.15, 0.75, 0.15, 0.3, 0.4), robot, reach)
    for bad in (np.zeros((0, 2)), np.array([1.0, 2.0]), np.array([[0.0, np.nan]])):
        with pytest.raises(ValueError, match="torso path"):
            search_lead(graph, torso_path=bad)
