"""Issue #6: accumulated case1 plans executed by MPC + WBC in the lockstep sim.

Each plan (test/data/plans/case1_seed<S>, written by test/support/accumulated_plan.py: trial 1 of an
in-process accumulation on case1, 21 modes, 20 transitions, 10.0 s) runs in process from its first knot
after a 0.5 s hold, to its end. Issue #6 asks: no fall, every landing on its planned bar within 5 mm of the
bar axis at touchdown, base position RMS below 2 cm. The plans' transitions open with a four-foot support
phase and keep every stance foot loaded (TOParameters.support_knots, min_stance_force_n); before they did,
three of six such plans fell at a diagonal switch. Their forces keep to the controller's friction cone
(mu 0.4): with the TO at mu 0.5, three of six plans had a stance foot slide off its bar.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.control.controller import LocomotionController
from rebar_planner.core.control.friction import friction_demand
from rebar_planner.core.control.reference import Reference
from rebar_planner.core.plan_check import check_plan, read_plan
from rebar_planner.core.rolling import stance_roll_m
from rebar_planner.core.search import load_search_parameters
from rebar_planner.core.to.check import CheckTolerances
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.paths import config_path
from test.support.lockstep_plan import Profile, run_plan_in_process

PLANS = Path(__file__).resolve().parent / "data" / "plans"
HOLD_S = 0.5
MAX_SAG_M = 0.03  # no fall: the base never sinks this far below its lowest planned height
MAX_BASE_RMS_M = 0.02
MAX_LANDING_LATERAL_M = 0.005


@pytest.fixture(scope="module", params=["case1_seed0", "case1_seed3"])
def written_plan(request):
    return read_plan(PLANS / request.param)


def _no_fall(record: dict, plan) -> None:
    assert record["base_position"][:, 2].min() > plan.base_pose[:, 2].min() - MAX_SAG_M


def test_plan_data_is_a_checked_case1_plan(robot, case1_grid, written_plan):
    plan = written_plan.trajectory
    assert not written_plan.mode_errors
    assert len(written_plan.modes) == 21 and len(plan.segment_starts) == 20
    assert plan.duration_s == pytest.approx(10.0)
    report = check_plan(written_plan, case1_grid, robot, TOParameters().friction_coefficient,
                        load_search_parameters().mode_graph.footfall_sequence)
    assert report.ok, report.failures
    # Its forces use the TO's whole cone (mu 0.4, pyramid inscribed), which is the controller's own.
    assert 0.35 < friction_demand(plan.contact_forces) <= TOParameters().friction_coefficient + 1e-3


@pytest.mark.slow
def test_plan_walks_to_its_end_with_every_landing_on_its_bar(robot, case1_grid, written_plan):
    plan = written_plan.trajectory
    record, _, report = run_plan_in_process(robot, case1_grid, plan, HOLD_S, settle_s=0.3)
    _no_fall(record, plan)
    assert set(record["mode"]) == {"tracking"}  # the fall detector never fired on a healthy run
    assert len(report.landings) == 20
    for landing in report.landings:
        assert landing.lateral_error_m < MAX_LANDING_LATERAL_M, landing
    assert report.base_position_rms_m < MAX_BASE_RMS_M, report


def test_execute_widens_the_friction_cones_to_the_reference_and_stand_restores_them(robot, written_plan):
    plan = written_plan.trajectory
    greedy = plan.contact_forces.copy()
    greedy[..., :2] *= 1.2  # a reference that asks for more friction than the controller's own cone
    plan = type(plan)(**{**plan.__dict__, "contact_forces": greedy})
    controller = LocomotionController(robot)
    base = controller.wbc.p.friction
    controller.execute(Reference(plan, robot), 0.0)
    demand = friction_demand(plan.contact_forces)
    assert demand > base
    widened = min(demand + controller.p.reference_friction_headroom, controller.p.max_reference_friction)
    assert controller.wbc.friction == pytest.approx(widened) and controller.mpc.friction == pytest.approx(widened)
    still = plan.contact_forces.copy()
    still[..., :2] = 0.0  # a reference asking for no friction keeps the controller's own margin
    controller.execute(Reference(type(plan)(**{**plan.__dict__, "contact_forces": still}), robot), 0.0)
    assert controller.wbc.friction == base and controller.mpc.friction == controller.mpc.p.friction


# ------------------------------------------------------------------ rolling ball feet (issue #14)

ROLL_PLANS = ("case1_seed0_roll5mm", "case1_seed3_roll5mm")  # accumulated_plan --to max_stance_roll_m=0.005
ROLL_BOUND_M = 0.005


def _largest_roll_per_transition(robot, grid, written) -> float:
    """The largest roll (m) of a stance foot across its bar within a transition, from the transition's first
    knot (core/rolling.py: what TOParameters.max_stance_roll_m bounds); bars from plan.json's modes."""
    plan = written.trajectory
    qs = np.hstack([plan.base_pose, plan.joint_positions])
    starts = list(plan.segment_starts)
    legs = list(robot.legs)
    largest = 0.0
    for mode, start, end in zip(written.modes, starts, [*starts[1:], plan.knots - 1], strict=False):
        for leg, bar_id in mode.family.stance:
            rolled = stance_roll_m(robot, grid, qs[start:end + 1], legs.index(leg), bar_id)
            largest = max(largest, float(np.abs(rolled).max()))
    return largest


@pytest.mark.parametrize("name", ROLL_PLANS)
def test_roll_bounded_plans_are_checked_and_roll_their_feet_far_less(robot, case1_grid, name):
    written = read_plan(PLANS / name)
    report = check_plan(written, case1_grid, robot, TOParameters().friction_coefficient,
                        load_search_parameters().mode_graph.footfall_sequence)
    assert report.ok, report.failures
    tol = CheckTolerances()  # the TO bounds a small-angle form that reads low where the calf turns far
    assert _largest_roll_per_transition(robot, case1_grid, written) <= ROLL_BOUND_M * (1.0 + tol.roll_relative)
    free = read_plan(PLANS / "case1_seed0")  # planned without the bound: 16 mm in a transition
    assert _largest_roll_per_transition(robot, case1_grid, free) > 2.5 * ROLL_BOUND_M


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue #14, open: on the realistic profile a stance foot slides off its "
                   "bar (seed 0: RL at 3.9 s, 50 mm, down 36 mm onto the mat; seed 3: 37-44 mm per leg), which "
                   "the slip detector now sees: the controller leaves the plan for its safe stance. Landings and "
                   "RMS alone had passed")
@pytest.mark.parametrize("name", ROLL_PLANS)
def test_roll_bounded_plans_walk_on_the_realistic_profile(robot, case1_grid, name):
    """Rigid ball feet that roll, sensor noise, 3 ms latency, the rolling-contact controller
    (config/profiles/realistic): no fall, no stance foot slipping (the controller tracks to the end), every
    landing within 5 mm of its bar axis, base RMS below 2 cm."""
    plan = read_plan(PLANS / name).trajectory
    profile = Profile.from_dir(config_path("profiles", "realistic"))
    assert profile.sim.foot_joint == "fixed" and profile.sim.latency_s > 0.0 and profile.wbc.rolling_contact
    record, _, report = run_plan_in_process(robot, case1_grid, plan, HOLD_S, settle_s=0.3, profile=profile)
    _no_fall(record, plan)
    assert set(record["mode"]) == {"tracking"}
    assert len(report.landings) == len(plan.segment_starts)
    for landing in report.landings:
        assert landing.lateral_error_m < MAX_LANDING_LATERAL_M, landing
    assert report.base_position_rms_m < MAX_BASE_RMS_M, report
