"""The grid planner's bookkeeping (core/planning.py): start state and the executed lead."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from rebar_planner.core.balance import polygon_centroid
from rebar_planner.core.experience import Experience
from rebar_planner.core.modes import Foothold, Lead, footholds_under_feet
from rebar_planner.core.planning import GridPlanner, plan_from_store
from rebar_planner.core.search import load_search_parameters
from rebar_planner.core.to.solve import TransitionSolver
from rebar_planner.core.trajectory import WholeBodyTrajectory


@pytest.fixture(scope="module")
def planner(robot_and_reach, case1_grid):
    robot, reach = robot_and_reach
    return GridPlanner(case1_grid, robot, load_search_parameters(), reach)


@pytest.fixture(scope="module")
def lead(planner):
    return planner.search(Experience.for_grid(planner.grid).edge_weight, None).lead


def test_start_state_stands_on_the_start_footholds_balanced_for_the_first_swing(planner, lead):
    state = planner.start_state(lead)
    robot = planner.robot
    q = state[:robot.nq]
    targets = planner.foot_targets(lead.start_footholds)
    feet = robot.foot_positions(q)
    for leg, foot in zip(robot.legs, feet, strict=True):
        assert np.linalg.norm(foot - targets[leg]) < 1e-6
    support = np.array([targets[leg] for leg in lead.modes[0].family.stance_legs])[:, :2]
    assert robot.com(q)[:2] == pytest.approx(polygon_centroid(support)[0], abs=1e-6)
    assert np.all(state[robot.nq:] == 0.0)


@pytest.mark.slow
def test_executed_lead_puts_each_landed_foot_where_the_to_landed_it(planner, lead):
    """Two solved transitions: the landed foot's coparameter is the TO's, shared feet keep theirs."""
    robot, grid = planner.robot, planner.grid
    solver = TransitionSolver(robot)
    short = Lead(lead.start_footholds, lead.modes[:3], lead.cost)
    solve = planner.consistent_solver(lambda s, d, x: solver.solve(grid, s, d, x))
    state, segments, landings = planner.start_state(short), [], []
    for source, destination in zip(short.modes[:-1], short.modes[1:], strict=True):
        result = solve(source, destination, state)
        assert result.success, result.message
        segments.append(result.trajectory)
        landings.append(result.landing_coparameter)
        state = result.final_state
    executed = planner.executed_lead(short, segments)
    assert executed.modes[0] == short.modes[0]
    for i, (before, after) in enumerate(zip(executed.modes[:-1], executed.modes[1:], strict=True)):
        landed = before.family.swing_leg
        assert after.family == short.modes[i + 1].family
        assert after.coparameter_of(landed) == pytest.approx(landings[i], abs=1e-5)
        for leg in after.family.stance_legs:
            if leg != landed:
                assert after.coparameter_of(leg) == before.coparameter_of(leg)
    with pytest.raises(ValueError, match="segments"):
        planner.executed_lead(short, segments[:1])

    # What the store keeps of such a trial gives back the executed lead and the trajectory.
    trial = SimpleNamespace(record=SimpleNamespace(path_cost=12.5), lead=short, segments=segments)
    stored = planner.stored_plan(trial, use_torso_path=False)
    assert stored.cost == 12.5 and stored.query == planner.plan_query(False) != planner.plan_query(True)
    back, coms, trajectory = plan_from_store(stored)
    assert back == executed and len(coms) == len(planner.nominal_coms())
    joined = WholeBodyTrajectory.concatenate(segments)
    assert np.array_equal(trajectory.base_pose, joined.base_pose) and trajectory.segment_starts == joined.segment_starts


SLIP_M = {"FL": 0.04, "FR": 0.04, "RL": -0.04, "RR": -0.04}  # along each foot's bar, clear of the crossings


def slipped(planner: GridPlanner, shift_m: dict[str, float]) -> tuple[Foothold, ...]:
    """The grid start's footholds, each moved ``shift_m[leg]`` along its bar."""
    bar_length_m = {f.leg: planner.grid.bar(f.bar_id).length_m for f in planner.graph.start_footholds}
    return tuple(Foothold(f.leg, f.bar_id, f.coparameter + shift_m.get(f.leg, 0.0) / bar_length_m[f.leg])
                 for f in planner.graph.start_footholds)


@pytest.fixture(scope="module")
def replanner(planner):
    """A planner from the robot's stance after its feet slipped 4 cm along their bars."""
    return GridPlanner(planner.grid, planner.robot, planner.params, planner.reachability,
                       start_footholds=slipped(planner, SLIP_M))


def test_a_lead_from_start_footholds_starts_on_them_and_so_does_its_start_state(replanner):
    start = replanner.start_footholds
    lead = replanner.search(Experience.for_grid(replanner.grid).edge_weight, None).lead
    assert lead.start_footholds == start
    first = lead.modes[0]
    assert first.family.stance == tuple((f.leg, f.bar_id) for f in start if f.leg != first.family.swing_leg)
    assert first.coparameters == tuple(f.coparameter for f in start if f.leg != first.family.swing_leg)
    robot = replanner.robot
    feet = robot.foot_positions(replanner.start_state(lead)[:robot.nq])
    targets = replanner.foot_targets(start)
    assert max(np.linalg.norm(foot - targets[leg]) for leg, foot in zip(robot.legs, feet, strict=True)) < 1e-6
    # The measured feet of that state give back the footholds it stands on.
    measured = footholds_under_feet(replanner.grid, feet, robot.config.foot_radius_m)
    assert [(f.leg, f.bar_id) for f in measured] == [(f.leg, f.bar_id) for f in start]
    assert [f.coparameter for f in measured] == pytest.approx([f.coparameter for f in start], abs=1e-6)


def test_a_stored_plan_answers_only_the_same_start_footholds(planner, replanner):
    again = GridPlanner(planner.grid, planner.robot, planner.params, planner.reachability,
                        start_footholds=tuple(reversed(replanner.start_footholds)))
    nudged = GridPlanner(planner.grid, planner.robot, planner.params, planner.reachability,
                         start_footholds=slipped(planner, {**SLIP_M, "RR": SLIP_M["RR"] + 0.002}))
    assert again.plan_query(False) == replanner.plan_query(False)
    assert len({planner.plan_query(False), replanner.plan_query(False), nudged.plan_query(False),
                replanner.plan_query(True)}) == 4
