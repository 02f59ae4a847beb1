"""Procedural grids (issue #15): determinism, each family's property, validation, the CLI, and leads on them."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from rebar_planner.cli import main as rebar_main
from rebar_planner.core.grid import load_grid, parse_grid, save_grid
from rebar_planner.core.grid_generator import (
    FAMILIES,
    GeneratorParameters,
    generate_grid,
    resolve_families,
)
from rebar_planner.core.grid_generator import generation_info as _generation_info
from rebar_planner.core.mode_graph import ModeGraph, wrap_angle
from rebar_planner.core.planar_geometry import clip_line_to_rect, polygon_distance, polyline_point
from rebar_planner.core.search import load_search_parameters, search_lead
from rebar_planner.core.stance_placement import (
    BarArrays,
    StanceRules,
    foot_bar_clearance,
    place_stance,
    snap_to_bars,
    stance_feet_xy,
)

P = GeneratorParameters()
SEEDS = range(12)
TALL_M = 0.15  # the grid_map node's tall-obstacle height


@cache
def generation_info(seed: int, family: str) -> dict:
    """What the generator drew (cached: a grid takes ~0.1 s, the torso-path check included)."""
    return _generation_info(seed, family)


def _in(value: float, bounds: tuple[float, float], tol: float = 1e-9) -> bool:
    return bounds[0] - tol <= value <= bounds[1] + tol


def _heading_frame(grid) -> np.ndarray:
    """Bar end points (2n, 2) in the start pose's frame (x along the start heading)."""
    c, s = math.cos(grid.start.yaw), math.sin(grid.start.yaw)
    pts = np.array([p[:2] for b in grid.bars for p in (b.start, b.end)])
    return (pts - grid.start.xy) @ np.array([[c, -s], [s, c]])


def _bar_angles(grid) -> np.ndarray:
    """Each bar's direction relative to the start heading, folded into [0, pi/2), rad."""
    d = np.array([b.end[:2] - b.start[:2] for b in grid.bars])
    return np.mod(np.arctan2(d[:, 1], d[:, 0]) - grid.start.yaw, math.pi / 2.0)


def _total_length(grid) -> float:
    return sum(b.length_m for b in grid.bars)


def test_default_ranges_are_the_issues():
    assert P.spacing_range_m == (0.12, 0.25) and P.length_range_m == (1.5, 4.0)
    assert P.diameter_range_m == (0.010, 0.016) and P.level_count_range == (2, 3)
    assert P.turn_range_rad == (0.0, math.pi) and P.step_height_range_m[1] <= 0.05


def test_same_seed_same_grid_and_seeds_differ():
    for family in ("mixed", "all", "holes,turn"):
        a, b = generate_grid(3, family), generate_grid(3, family)
        assert a.to_dict() == b.to_dict()
    assert generate_grid(3, "all").fingerprint() != generate_grid(4, "all").fingerprint()


def test_families_resolve_aliases_mixed_and_reject_unknown():
    assert resolve_families("obstacles", 0) == ("pillars", "barriers", "debris")
    assert resolve_families("turn,holes", 0) == ("holes", "turn")
    assert resolve_families("all", 0) == FAMILIES
    subsets = {resolve_families("mixed", seed) for seed in range(20)}
    assert len(subsets) > 5 and all(set(s) <= set(FAMILIES) for s in subsets)
    with pytest.raises(ValueError, match="unknown grid family 'holez'"):
        resolve_families("holes,holez", 0)


def test_plain_grid_is_case1_like():
    grid = generate_grid(0, [])
    lo, hi = grid.extent()
    assert hi[0] - lo[0] == pytest.approx(P.length_m) and hi[1] - lo[1] == pytest.approx(P.width_m)
    assert {b.diameter_m for b in grid.bars} == {P.diameter_m} and not grid.obstacles
    assert grid.goal.yaw == grid.start.yaw == 0.0
    assert sorted({round(b.start[2], 6) for b in grid.bars}) == [0.0, round(P.diameter_m, 6)]


@pytest.mark.parametrize("seed", SEEDS)
def test_lattice_spacing_length_and_width_in_range(seed):
    grid, info = generate_grid(seed, "lattice"), generation_info(seed, "lattice")
    local = _heading_frame(grid)
    length, width = np.ptp(local[:, 0]), np.ptp(local[:, 1])
    assert _in(length, P.length_range_m, 1e-4) and length == pytest.approx(info["length_m"], abs=1e-4)
    assert _in(width, P.width_range_m, 1e-4)
    for layer, axis in ((0, 1), (1, 0)):  # bars along x are spaced in y, and the other way round
        along = [b for b in grid.bars if abs(b.direction[axis]) < 1e-9]
        offsets = np.unique(np.round([b.start[axis] for b in along], 6))
        gaps = np.diff(offsets)
        assert _in(info["spacing_m"][layer], P.spacing_range_m)
        np.testing.assert_allclose(gaps, info["spacing_m"][layer], atol=1e-4)


@pytest.mark.parametrize("seed", SEEDS)
def test_rotated_lattice_turns_against_the_heading(seed):
    grid, info = generate_grid(seed, "rotated"), generation_info(seed, "rotated")
    assert _in(info["lattice_angle_rad"], P.lattice_angle_range_rad)
    assert _in(info["world_yaw_rad"], P.world_yaw_range_rad)
    expected = info["lattice_angle_rad"] % (math.pi / 2.0)
    folded = np.abs(wrap_angle(4.0 * (_bar_angles(grid) - expected))) / 4.0  # distance modulo pi/2
    assert folded.max() < 1e-3
    assert grid.start.yaw == pytest.approx(float(wrap_angle(info["world_yaw_rad"])), abs=1e-8)


@pytest.mark.parametrize("seed", SEEDS)
def test_holes_remove_bars_away_from_the_stances(seed):
    holes, plain = generate_grid(seed, "holes"), generate_grid(seed, [])
    info = generation_info(seed, "holes")
    assert info["holes"] >= P.hole_count_range[0] and info["missing_bars"] >= P.missing_bar_count_range[0]
    assert _total_length(holes) < _total_length(plain) - P.hole_size_range_m[0]


@pytest.mark.parametrize("seed", SEEDS)
def test_steps_put_the_bars_at_two_or_three_levels_a_few_cm_apart(seed):
    grid, info = generate_grid(seed, "steps"), generation_info(seed, "steps")
    bottom = sorted({round(float(b.start[2]), 5) for b in grid.bars if abs(b.direction[0]) > 0.5})
    assert _in(len(bottom), P.level_count_range) and len(bottom) == len(info["levels_m"])
    steps = np.abs(np.diff(info["levels_m"]))
    assert all(_in(s, P.step_height_range_m) for s in steps)
    assert all(abs(b.start[2] - b.end[2]) < 1e-9 for b in grid.bars)


@pytest.mark.parametrize("seed", SEEDS)
def test_mixed_diameters_in_range(seed):
    grid = generate_grid(seed, "mixed_diameter")
    diameters = np.array([b.diameter_m for b in grid.bars])
    assert np.all(diameters >= P.diameter_range_m[0] - 1e-9) and np.all(diameters <= P.diameter_range_m[1] + 1e-9)
    assert len(np.unique(diameters)) > 3
    top = [b for b in grid.bars if abs(b.direction[1]) > 0.5]  # on the bottom layer: axis above its top
    bottom_top = max(b.start[2] + 0.5 * b.diameter_m for b in grid.bars if abs(b.direction[0]) > 0.5)
    assert all(b.start[2] - 0.5 * b.diameter_m == pytest.approx(bottom_top, abs=1e-4) for b in top)


@pytest.mark.parametrize("seed", SEEDS)
def test_obstacles_present_and_off_the_stances(seed):
    grid = generate_grid(seed, "obstacles")
    kinds = generation_info(seed, "obstacles")["obstacle_kinds"]
    assert {"pillar", "barrier", "debris"} <= set(kinds) and len(kinds) == len(grid.obstacles)
    tall = [o for o in grid.obstacles if o.top_z >= TALL_M]
    assert len(tall) == kinds.count("pillar")
    for obstacle in grid.obstacles:
        for pose in (grid.start, grid.goal):
            assert _footprint_distance(obstacle, pose.xy) >= P.keepout_radius_m - 1e-4


def _footprint_distance(obstacle, xy: np.ndarray) -> float:
    """xy distance (m) from a point to an obstacle's yawed footprint."""
    c, s = math.cos(obstacle.yaw_rad), math.sin(obstacle.yaw_rad)
    d = xy - obstacle.center[:2]
    local = np.abs([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    return float(np.hypot(*np.maximum(local - 0.5 * obstacle.size[:2], 0.0)))


@pytest.mark.parametrize("seed", range(20))
def test_turn_angle_up_to_180_deg(seed):
    grid, info = generate_grid(seed, "turn"), generation_info(seed, "turn")
    turn = float(wrap_angle(grid.goal.yaw - grid.start.yaw))
    assert abs(info["turn_rad"]) <= P.turn_range_rad[1] + 1e-9
    assert turn == pytest.approx(float(wrap_angle(info["turn_rad"])), abs=1e-8)


def test_turns_span_the_range():
    turns = [abs(generation_info(seed, "turn")["turn_rad"]) for seed in range(40)]
    assert min(turns) < math.pi / 4.0 and max(turns) > 3.0 * math.pi / 4.0


def test_yaml_round_trip(tmp_path):
    for seed in range(5):
        grid = generate_grid(seed, "all")
        save_grid(grid, tmp_path / "g.yaml")
        loaded = load_grid(tmp_path / "g.yaml")
        assert loaded.to_dict() == grid.to_dict() and loaded.fingerprint() == grid.fingerprint()


@pytest.mark.parametrize("family", ["mixed", "all"])
def test_fifty_seeds_validate_and_a_go1_stands_at_start_and_goal(robot_and_reach, family):
    robot, reach = robot_and_reach
    params = load_search_parameters().mode_graph
    for seed in range(50):
        grid = generate_grid(seed, family)
        parse_grid(grid.to_dict())
        graph = ModeGraph.for_robot(grid, robot, reach, params)
        # the snapped start and goal stances pass the graph's own foothold rules: bars, obstacles, reach
        graph.checked_start_footholds(graph.start_footholds)
        graph.checked_start_footholds(graph.goal_footholds)
        assert len(graph.successors(graph.start_node()).nodes) > 0, grid.name


@pytest.mark.parametrize("family", FAMILIES)
def test_the_lead_search_finds_a_lead_on_each_family(robot_and_reach, family):
    """The discrete planner alone (no TO, no torso path) reaches each family's goal; every family together
    is harder: bench/generated_leads.py --family all."""
    robot, reach = robot_and_reach
    params = load_search_parameters()
    for seed in range(2):
        grid = generate_grid(seed, family)
        graph = ModeGraph.for_robot(grid, robot, reach, params.mode_graph)
        result = search_lead(graph, params.search)
        assert graph.is_goal(result.path[-1]) and result.statistics.lead_length > 4


def test_cli_generate_writes_the_grid_files_and_show_draws_a_sheet(tmp_path, capsys):
    out = tmp_path / "gen"
    assert rebar_main(["grid", "generate", "--seed", "7", "--count", "3", "--family", "holes,turn",
                       "--out", str(out)]) == 0
    files = sorted(out.glob("*.yaml"))
    assert len(files) == 3
    for seed, path in zip(range(7, 10), files, strict=True):
        assert load_grid(path).to_dict() == generate_grid(seed, "holes,turn").to_dict()
    assert rebar_main(["grid", "show", str(out), "--out", str(tmp_path / "sheet")]) == 0
    assert (tmp_path / "sheet" / "sheet.png").stat().st_size > 10_000
    assert rebar_main(["grid", "generate", "--seed", "0", "--family", "nope", "--out", str(out)]) != 0


def test_cli_show_of_one_grid_still_writes_its_top_view(tmp_path):
    assert rebar_main(["grid", "show", "case1", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "case1_low_obstacles.png").is_file() and (tmp_path / "case1_low_obstacles.json").is_file()
    assert rebar_main(["grid", "show", "case1", "case2", "--out", str(tmp_path / "two")]) == 0
    assert (tmp_path / "two" / "sheet.png").is_file()


def test_planar_geometry_helpers():
    square_cw = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])
    d = polygon_distance(square_cw, np.array([[0.5, 0.5], [2.0, 0.5], [2.0, 2.0]]))
    np.testing.assert_allclose(d, [0.0, 1.0, math.sqrt(2.0)])
    assert clip_line_to_rect(np.array([-1.0, 0.5]), np.array([1.0, 0.0]), (0.0, 0.0, 2.0, 1.0)) == (1.0, 3.0)
    assert clip_line_to_rect(np.array([-1.0, 1.5]), np.array([1.0, 0.0]), (0.0, 0.0, 2.0, 1.0)) is None
    point, tangent = polyline_point(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.75)
    np.testing.assert_allclose(point, [1.0, 0.5])
    np.testing.assert_allclose(tangent, [0.0, 1.0])


def test_place_stance_shifts_off_a_crossing_and_gives_up_far_from_bars():
    rules = StanceRules()
    lift = 0.5 * P.diameter_m + rules.foot_radius_m
    grid = generate_grid(0, [])
    bars = BarArrays(np.array([b.start for b in grid.bars]), np.array([b.end for b in grid.bars]),
                     np.array([b.diameter_m for b in grid.bars]))
    on_crossing = np.array([0.432, 0.773, 0.0])  # FL at (0.62, 0.9): on a bottom bar 2 cm from a crossing
    assert place_stance(on_crossing, bars, rules, 0.0, lift) is None
    pose = place_stance(on_crossing, bars, rules, 0.075, lift)
    assert pose is not None and np.linalg.norm(pose[:2] - on_crossing[:2]) > 0.0
    on_bar, points, snap = snap_to_bars(stance_feet_xy(pose, np.array(rules.foot_offsets_xy_m)), bars)
    assert snap.max() <= rules.max_snap_m
    assert np.all(foot_bar_clearance(points, on_bar, bars, lift, rules.foot_radius_m) >= rules.bar_clearance_m)
    assert place_stance(np.array([5.0, 5.0, 0.0]), bars, rules, 0.075, lift) is None
