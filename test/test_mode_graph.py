"""Mode transition graph (paper sections IV-A, IV-B): slices, transitions, nominal CoM, goal."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rebar_planner.core.geometry import fit_planar_placement, stance_yaw, wrap_angle
from rebar_planner.core.grid import load_grid, parse_grid
from rebar_planner.core.mode_graph import ModeGraph, ModeGraphParameters, NominalStance, heading_offset, to_base_frame
from rebar_planner.core.modes import FOOT_ON_BAR_GAP_M, LEGS, Foothold, footholds_under_feet

GRIDS = __import__("pathlib").Path(__file__).resolve().parents[1] / "config" / "grids"


@pytest.fixture(scope="module")
def case1(robot_and_reach):
    robot, reach = robot_and_reach
    return ModeGraph.for_robot(load_grid(GRIDS / "case1.yaml"), robot, reach)


def test_planar_placement_recovers_a_rigid_motion():
    rng = np.random.default_rng(3)
    offsets = rng.normal(size=(4, 2))
    for _ in range(20):
        yaw, t = rng.uniform(-math.pi, math.pi), rng.normal(size=2)
        c, s = math.cos(yaw), math.sin(yaw)
        points = offsets @ np.array([[c, -s], [s, c]]).T + t
        base, fitted_yaw = fit_planar_placement(points, offsets)
        assert base == pytest.approx(t, abs=1e-12)
        assert math.remainder(float(fitted_yaw) - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert to_base_frame(points, base, fitted_yaw) == pytest.approx(offsets, abs=1e-12)


def test_slices_cover_every_bar_but_next_to_crossings_and_obstacles(case1):
    p = case1.params
    width = p.slice_width_m
    dropped_at_crossings = dropped_at_obstacles = 0
    for bar in case1.grid.bars:
        chis = case1.slice_chis[case1.slice_bar_ids == bar.id]
        n = math.ceil(bar.length_m / width - 1e-9)
        centres = (np.arange(n) + 0.5) / n
        points = bar.point_at(centres)
        beside_bar = case1.bar_clearance(np.full(n, bar.id), points) < p.min_bar_clearance_m
        foot = points + np.array([0.0, 0.0, case1.stance.foot_above_bar_m])
        radius = case1.stance.foot_above_bar_m - 0.5 * case1.grid.bar_diameter_m
        under_obstacle = np.array([case1.grid.obstacle_clearance(c, radius) for c in foot]) \
            < p.min_obstacle_clearance_m
        kept = ~beside_bar & ~under_obstacle
        assert chis == pytest.approx(centres[kept])
        assert [case1.slice_index(bar.id, c) for c in chis] == list(np.flatnonzero(kept))
        if bar.start[2] > 0.0:  # the upper layer rests on the lower one: no bar lies above it
            assert not beside_bar.any()
        dropped_at_crossings += int(beside_bar.sum())
        dropped_at_obstacles += int((under_obstacle & ~beside_bar).sum())
    assert dropped_at_crossings > 0  # the lower layer's slices beside each crossing
    assert dropped_at_obstacles > 0  # case 1's low obstacles rest on bars


def test_no_foothold_on_a_bar_under_a_barrier(robot_and_reach):
    robot, reach = robot_and_reach
    grid = load_grid(GRIDS / "case3.yaml")
    barrier = next(o for o in grid.obstacles if o.size[1] > 1.0)  # the low barrier across the mat
    covered = [b for b in grid.bars if abs(b.start[0] - barrier.center[0]) < 1e-6 and b.start[0] == b.end[0]]
    assert covered, "case 3's barrier lies along a bar"
    graph = ModeGraph.for_robot(grid, robot, reach)
    for bar in covered:
        chis = graph.slice_chis[graph.slice_bar_ids == bar.id]
        ys = bar.point_at(chis)[:, 1]
        half = 0.5 * barrier.size[1]
        assert not np.any((ys > barrier.center[1] - half) & (ys < barrier.center[1] + half))
        assert len(chis) < math.ceil(bar.length_m / graph.params.slice_width_m - 1e-9)


def test_bar_clearance_of_a_foot_beside_a_crossing(case1):
    lower = next(b for b in case1.grid.bars if b.start[2] == 0.0)
    upper = next(b for b in case1.grid.bars if b.start[2] > 0.0 and abs(b.direction @ lower.direction) < 1e-9
                 and b.distance_to(lower.point_at(0.5)) < 0.2)
    crossing = lower.point_at(lower.closest_coparameter(upper.point_at(upper.closest_coparameter(lower.start))))
    on_top = case1.bar_clearance(np.array([lower.id]), crossing[None])[0]
    far = case1.bar_clearance(np.array([lower.id]), (crossing + 0.075 * lower.direction)[None])[0]
    assert on_top < 0.0 < case1.params.min_bar_clearance_m < far


def test_nominal_com_of_the_nominal_stance_is_the_robots(robot_and_reach):
    robot, reach = robot_and_reach
    stance = NominalStance.from_robot(robot, 0.0127)
    x, y, yaw = 0.4, 0.3, 0.3
    q = robot.nominal_configuration(x, y, yaw)
    feet = robot.foot_positions(q)
    # A grid with one short bar under each nominal foot, the bar axis below the foot sphere.
    bars = [{"id": i, "start": [f[0] - 0.01, f[1], 0.0], "end": [f[0] + 0.01, f[1], 0.0]} for i, f in enumerate(feet)]
    grid = parse_grid({"version": 1, "name": "feet", "bars": bars, "start": {"x": x, "y": y, "yaw": yaw},
                       "goal": {"x": x, "y": y}})
    graph = ModeGraph(grid, stance, reach)
    lift = robot.config.foot_radius_m + 0.5 * 0.0127  # foot sphere centre above the bar axis
    expected = robot.com(q) + np.array([0.0, 0.0, lift - robot.config.foot_radius_m])
    assert graph.com(graph.start_node()) == pytest.approx(expected, abs=1e-9)
    assert graph.is_goal(graph.start_node())


def test_start_mode_is_the_snapped_nominal_stance(case1, robot_and_reach):
    robot, _ = robot_and_reach
    start = case1.start_node()
    assert LEGS[start.swing] == case1.params.footfall_sequence[0]
    pose = case1.grid.start
    targets = robot.foot_positions(robot.nominal_configuration(pose.x, pose.y, pose.yaw))
    for foothold, target in zip(case1.start_footholds, targets, strict=True):
        nearest = case1.grid.nearest_bar_point(np.array([target[0], target[1], 0.0]))
        point = case1.grid.point_on_bar(foothold.bar_id, foothold.coparameter)
        assert np.linalg.norm(point[:2] - target[:2]) == pytest.approx(np.linalg.norm(nearest.point[:2] - target[:2]),
                                                                       abs=1e-9)
    assert np.linalg.norm(case1.com(start)[:2] - pose.xy) < 0.05


def _touchdown_reachable(graph, reach, points_xy, swing: int, source_yaw: float):
    """Independent check: fit the base to four footholds, test each foot's superquadric, the
    landing foot's distance to the others, leg order (no crossing), the turn and the heading
    (case 1 starts and ends at yaw 0)."""
    p = graph.params
    base, yaw = fit_planar_placement(points_xy, graph.stance.foot_offsets_xy)
    local = to_base_frame(points_xy, base, yaw)
    if not all(bool(reach.regions[leg].contains(local[i])) for i, leg in enumerate(LEGS)):
        return False
    if any(np.hypot(*(points_xy[i] - points_xy[swing])) < p.min_foot_separation_m for i in range(4) if i != swing):
        return False
    fl, fr, rl, rr = (LEGS.index(leg) for leg in ("FL", "FR", "RL", "RR"))
    if min(local[fl, 0], local[fr, 0]) - max(local[rl, 0], local[rr, 0]) < p.min_front_rear_gap_m:
        return False
    if min(local[fl, 1], local[rl, 1]) - max(local[fr, 1], local[rr, 1]) < p.min_left_right_gap_m:
        return False
    turn = abs(float(wrap_angle(float(yaw) - source_yaw)))
    return turn <= p.max_yaw_step_rad and abs(float(yaw)) <= p.max_heading_offset_rad


def test_successors_are_exactly_the_reachable_landings(case1, robot_and_reach):
    _, reach = robot_and_reach
    graph = case1
    node = graph.start_node()
    for _ in range(4):  # one gait cycle: each leg swings once
        succ = graph.successors(node)
        assert succ.nodes, "the start of case 1 must have successors"
        src = graph.data(node)
        seq = graph.params.footfall_sequence
        nxt = LEGS.index(seq[(seq.index(LEGS[node.swing]) + 1) % 4])
        common = [i for i in range(4) if i not in (node.swing, nxt)]
        expected = set()
        for k in range(len(graph.slice_bar_ids)):
            bar, chi = int(graph.slice_bar_ids[k]), float(graph.slice_chis[k])
            if graph.params.distinct_stance_bars and bar in (node.bars[common[0]], node.bars[common[1]]):
                continue
            touch = src.points[:, :2].copy()
            touch[node.swing] = graph.slice_points[k, :2]
            if not _touchdown_reachable(graph, reach, touch, node.swing, float(src.yaw)):
                continue
            bars, chis = list(node.bars), list(node.chis)
            bars[node.swing], chis[node.swing] = bar, chi
            bars[nxt], chis[nxt] = -1, -1.0
            candidate = type(node)(nxt, tuple(bars), tuple(chis))
            if np.linalg.norm(graph.com(candidate)[:2] - src.com[:2]) <= graph.params.max_com_step_m:
                expected.add(candidate)
        assert set(succ.nodes) == expected
        for dest in succ.nodes:
            assert dest.swing == nxt  # the footfall sequence
            for i in common:  # the feet that stay keep bar and coparameter exactly
                assert dest.bars[i] == node.bars[i] and dest.chis[i] == node.chis[i]
        node = max(succ.nodes, key=lambda n: graph.com(n)[0])  # walk forward


def test_heading_offset_is_the_distance_outside_the_start_to_goal_arc():
    assert heading_offset(np.array([0.0, 0.3, -0.3]), 0.0, 0.0) == pytest.approx([0.0, 0.3, 0.3])
    # inside the arc from 0 to 1 rad there is no offset; outside, the distance to its nearer end
    assert heading_offset(np.array([0.5, 1.2, -0.2]), 0.0, 1.0) == pytest.approx([0.0, 0.2, 0.2])
    # the shorter arc across +-pi: from 3.0 to -3.0 rad passes through pi, not through 0
    assert heading_offset(np.array([np.pi, 0.0]), 3.0, -3.0) == pytest.approx([0.0, 3.0])


def test_a_wider_heading_window_lets_the_body_turn_further(case1):
    """The window bounds every touch-down yaw of a walk; widening it admits more landings."""
    wide = ModeGraph(case1.grid, case1.stance, case1.reachability,
                     dataclasses.replace(case1.params, max_heading_offset_rad=3.0))
    node, wide_node = case1.start_node(), wide.start_node()
    narrow_count, wide_count = 0, 0
    for _ in range(4):
        succ, wide_succ = case1.successors(node), wide.successors(wide_node)
        assert set(succ.nodes) <= set(wide_succ.nodes)
        narrow_count, wide_count = narrow_count + len(succ.nodes), wide_count + len(wide_succ.nodes)
        src = case1.data(node)
        for dest in succ.nodes:
            touch = src.points.copy()
            touch[node.swing] = case1.data(dest).points[node.swing]
            _, yaw = fit_planar_placement(touch[:, :2], case1.stance.foot_offsets_xy)
            assert abs(float(yaw)) <= case1.params.max_heading_offset_rad + 1e-9
        node = wide_node = max(succ.nodes, key=lambda n: case1.com(n)[0])
    assert wide_count > narrow_count


def test_successor_arrays_match_the_modes(case1):
    succ = case1.successors(case1.start_node())
    for k, dest in enumerate(succ.nodes):
        mode = case1.mode(dest)
        assert succ.families[succ.destination_family[k]] == mode.family
        assert tuple(succ.chi_destination[k]) == mode.coparameters
        assert succ.com[k] == pytest.approx(case1.com(dest))
        assert tuple(succ.chi_source[k]) == case1.mode(case1.start_node()).coparameters


def test_goal_test_uses_the_tolerance(case1):
    start = case1.start_node()
    distance = np.linalg.norm(case1.com(start)[:2] - case1.goal_com[:2])
    assert not case1.is_goal(start) and distance > 1.0
    loose = ModeGraph(case1.grid, case1.stance, case1.reachability,
                      ModeGraphParameters(goal_tolerance_m=distance + 1e-6))
    assert loose.is_goal(loose.start_node())


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="footfall_sequence"):
        ModeGraphParameters.from_dict({"footfall_sequence": ["RL", "FL", "RR", "RR"]})
    with pytest.raises(ValueError, match="slice_width_m"):
        ModeGraphParameters.from_dict({"slice_width_m": -0.05})
    with pytest.raises(ValueError, match="unknown parameter 'width'"):
        ModeGraphParameters.from_dict({"width": 0.05})
    assert ModeGraphParameters.from_dict({"footfall_sequence": "FL FR RL RR"}).footfall_sequence == LEGS


def test_start_and_goal_poses_can_differ_from_the_grids(case1):
    from rebar_planner.core.grid import Pose2D

    graph = ModeGraph(case1.grid, case1.stance, case1.reachability, case1.params,
                      start_pose=Pose2D(0.6, 0.75, 0.0), goal_pose=Pose2D(1.2, 0.6, 0.0))
    assert np.linalg.norm(graph.com(graph.start_node())[:2] - [0.6, 0.75]) < 0.05
    assert np.linalg.norm(graph.goal_com[:2] - [1.2, 0.6]) < 0.05
    with pytest.raises(ValueError, match="start pose must be finite"):
        ModeGraph(case1.grid, case1.stance, case1.reachability, start_pose=Pose2D(float("nan"), 0.0, 0.0))



# ----------------------------------------------------------------------------- explicit start footholds
SLIP_M = {"FL": 0.04, "FR": 0.04, "RL": -0.04, "RR": -0.04}  # along each foot's bar, clear of the crossings


def slipped(graph: ModeGraph, shift_m: dict[str, float] = SLIP_M) -> tuple[Foothold, ...]:
    """The grid start's footholds, each moved ``shift_m[leg]`` along its bar (a stance after slips)."""
    return tuple(Foothold(f.leg, f.bar_id, f.coparameter + shift_m.get(f.leg, 0.0) / graph.grid.bar(f.bar_id).length_m)
                 for f in graph.start_footholds)


def moved(footholds: tuple[Foothold, ...], leg: str, **change) -> tuple[Foothold, ...]:
    return tuple(dataclasses.replace(f, **change) if f.leg == leg else f for f in footholds)


def test_start_footholds_are_the_start_mode_and_imply_the_start_pose(case1):
    start = slipped(case1)
    graph = ModeGraph(case1.grid, case1.stance, case1.reachability, case1.params,
                      start_footholds=tuple(reversed(start)))  # any order: kept in leg order
    assert graph.start_footholds == start
    node = graph.start_node()
    assert LEGS[node.swing] == graph.params.footfall_sequence[0]
    for i, f in enumerate(start):
        if i != node.swing:
            assert (node.bars[i], node.chis[i]) == (f.bar_id, f.coparameter)
    points = np.array([case1.grid.point_on_bar(f.bar_id, f.coparameter) for f in start])
    assert graph.torso_start.xy == pytest.approx(points[:, :2].mean(axis=0), abs=1e-12)
    assert graph.torso_start.yaw == pytest.approx(0.0, abs=1e-12)  # case 1's start faces +x
    assert graph.successors(node).nodes, "a slipped stance still has somewhere to step"


def test_stance_yaw_points_from_the_rear_feet_to_the_front_feet():
    c, s = math.cos(0.3), math.sin(0.3)
    local = np.array([[0.2, 0.1], [0.2, -0.1], [-0.2, 0.1], [-0.2, -0.1]])  # FL FR RL RR
    assert stance_yaw(local @ np.array([[c, -s], [s, c]]).T + [1.0, 2.0]) == pytest.approx(0.3, abs=1e-12)


@pytest.mark.parametrize(("change", "message"), [
    (lambda f: f[:3], "one foothold for each of FL, FR, RL, RR"),
    (lambda f: (*f[:3], dataclasses.replace(f[0], coparameter=0.5)), "got legs"),
    (lambda f: moved(f, "FR", bar_id=999), "start foothold FR: unknown bar id 999"),
    (lambda f: moved(f, "RL", coparameter=math.nan), "start foothold RL: coparameter nan is outside"),
    (lambda f: moved(f, "RR", coparameter=1.2), "start foothold RR: coparameter 1.2 is outside"),
])
def test_malformed_start_footholds_are_rejected_naming_the_leg(case1, change, message):
    with pytest.raises(ValueError, match=message):
        ModeGraph(case1.grid, case1.stance, case1.reachability, case1.params,
                  start_footholds=change(case1.start_footholds))


def test_a_start_foothold_beside_a_crossing_slides_along_its_bar_clear_of_it_within_the_limit(case1):
    beside_crossing = slipped(case1, {"RL": 0.0125})  # its foot sphere 2.7 mm from the cross bar above
    rl = LEGS.index("RL")
    asked = beside_crossing[rl]
    bar = case1.grid.bar(asked.bar_id)
    point = case1.grid.point_on_bar(asked.bar_id, asked.coparameter)[None]
    assert case1.bar_clearance(np.array([bar.id]), point)[0] < case1.params.min_bar_clearance_m
    graph = ModeGraph(case1.grid, case1.stance, case1.reachability, case1.params, start_footholds=beside_crossing)
    slid = graph.start_footholds[rl]
    assert slid.bar_id == asked.bar_id and slid != asked
    assert abs(slid.coparameter - asked.coparameter) * bar.length_m <= case1.params.start_slide_m + 1e-12
    point = case1.grid.point_on_bar(slid.bar_id, slid.coparameter)[None]
    assert case1.bar_clearance(np.array([bar.id]), point)[0] >= case1.params.min_bar_clearance_m
    assert graph.start_footholds[:rl] == beside_crossing[:rl]  # the others stay where they are
    no_slide = dataclasses.replace(case1.params, start_slide_m=0.0005)
    with pytest.raises(ValueError, match=r"start foothold RL .* from another bar"):
        ModeGraph(case1.grid, case1.stance, case1.reachability, no_slide, start_footholds=beside_crossing)


def test_start_footholds_the_graph_would_not_step_on_are_rejected_naming_the_leg(case1):
    beside_crossing = slipped(case1, {"RL": 0.03})  # against the cross bar above, 19 mm from a clear point
    obstacle = case1.grid.obstacles[0]
    fr = case1.grid.bar(case1.start_footholds[LEGS.index("FR")].bar_id)
    under_obstacle = moved(case1.start_footholds, "FR", coparameter=fr.closest_coparameter(obstacle.center))
    fl = case1.start_footholds[LEGS.index("FL")]
    too_far = moved(case1.start_footholds, "FL", bar_id=fl.bar_id + 2)  # two bars (0.3 m) out to the left
    for footholds, message in ((beside_crossing, "start foothold RL .* from another bar"),
                               (under_obstacle, "start foothold FR .* from an obstacle"),
                               (too_far, "start foothold FL .* out of its leg's reach")):
        with pytest.raises(ValueError, match=message):
            ModeGraph(case1.grid, case1.stance, case1.reachability, case1.params, start_footholds=footholds)


def test_measured_feet_give_the_footholds_they_stand_on(case1):
    grid, lift_m = case1.grid, case1.stance.foot_above_bar_m
    foot_radius_m = lift_m - 0.5 * grid.bar_diameter_m
    start = slipped(case1)
    up_m = np.array([0.0, 0.0, lift_m])  # foot-sphere centre above the bar axis
    feet = np.array([grid.point_on_bar(f.bar_id, f.coparameter) + up_m for f in start])
    footholds = footholds_under_feet(grid, feet, foot_radius_m)
    assert [(f.leg, f.bar_id) for f in footholds] == [(f.leg, f.bar_id) for f in start]
    assert [f.coparameter for f in footholds] == pytest.approx([f.coparameter for f in start], abs=1e-12)
    near = feet + np.array([0.002, 0.0, 0.5 * FOOT_ON_BAR_GAP_M])  # estimate error within the tolerance: on its bar
    assert [f.bar_id for f in footholds_under_feet(grid, near, foot_radius_m)] == [f.bar_id for f in start]
    lifted = feet.copy()
    lifted[LEGS.index("RR"), 2] += 0.03
    with pytest.raises(ValueError, match=r"foot RR .* stands on no bar: the nearest, bar 4, is 30.0 mm away"):
        footholds_under_feet(grid, lifted, foot_radius_m)
    with pytest.raises(ValueError, match="4 finite points"):
        footholds_under_feet(grid, feet[:3], foot_radius_m)


def test_from_a_stance_a_slip_left_the_crawl_goes_on_with_the_first_leg_that_can_step(case1):
    """Where a robot stood after its FR foot slid off (through the nodes): the sequence's first leg (RL) has
    nowhere to step from there, so the crawl goes on with the next leg in footfall order that has."""
    stance = (Foothold("FL", 20, 0.5384), Foothold("FR", 5, 0.6232), Foothold("RL", 6, 0.3886),
              Foothold("RR", 16, 0.4779))
    graph = ModeGraph(case1.grid, case1.stance, case1.reachability, case1.params, start_footholds=stance)
    first = LEGS.index(case1.params.footfall_sequence[0])
    assert not graph.successors(graph._stance_node(first)).nodes
    node = graph.start_node()
    assert node.swing != first and graph.successors(node).nodes
    order = [LEGS.index(leg) for leg in case1.params.footfall_sequence]
    assert all(not graph.successors(graph._stance_node(leg)).nodes for leg in order[:order.index(node.swing)])
