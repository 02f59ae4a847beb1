"""The independent plan checker (core/plan_check.py, `rebar check-plan`).

A plan that passes is made from a short TO chain (straight case1 lead, each transition from
the previous one's end) and written as `rebar plan --out` writes it; corrupted copies must
each fail with the right check named.
"""

from __future__ import annotations

import itertools
import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from rebar_planner.cli import main as rebar
from rebar_planner.commands.plan import plan_document
from rebar_planner.core.grid import Bar, parse_grid
from rebar_planner.core.modes import Lead
from rebar_planner.core.plan_check import (
    CLEARANCE,
    FOOTHOLD,
    FRICTION,
    GRID,
    SEQUENCE,
    SWING_FORCE,
    PlanFileError,
    check_plan,
    foothold_error_m,
    read_plan,
    sequence_errors,
)
from rebar_planner.core.search import load_search_parameters
from rebar_planner.core.to.example_lead import straight_lead
from rebar_planner.core.trajectory import WholeBodyTrajectory

ROOT = Path(__file__).resolve().parents[1]
CASE1 = ROOT / "config" / "grids" / "case1.yaml"
TRANSITIONS = 3
MU = float(yaml.safe_load((ROOT / "config/params/to_server.yaml").read_text())["/**"]["ros__parameters"]
           ["friction_coefficient"])
FOOTFALL = tuple(load_search_parameters(ROOT / "config/params/contact_planner.yaml").mode_graph.footfall_sequence)


def write_plan_dir(out: Path, lead: Lead, grid, segments: list[WholeBodyTrajectory]) -> Path:
    """plan.json and trajectory.npz as `rebar plan` writes them (commands/plan.py: plan_document, save_npz)."""
    from rebar_planner.nodes.conversions import lead_to_msg

    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(plan_document(SimpleNamespace(plan=lead_to_msg(lead, grid))), indent=2))
    WholeBodyTrajectory.concatenate(segments).save_npz(out / "trajectory.npz")
    return out


@pytest.fixture(scope="session")
def solved_plan(robot, case1_grid, tmp_path_factory) -> Path:
    """A plan directory of TRANSITIONS transitions solved by the TO (as the contact_planner chains them)."""
    from rebar_planner.core.control.reference import stance_configuration
    from rebar_planner.core.to.example_lead import with_landing
    from rebar_planner.core.to.parameters import TOParameters
    from rebar_planner.core.to.solve import TransitionSolver

    solver = TransitionSolver(robot, TOParameters.from_yaml(ROOT / "config/params/to_server.yaml"))
    lead = straight_lead(robot, case1_grid, TRANSITIONS)
    at_rest = stance_configuration(robot, case1_grid, list(lead.start_footholds), case1_grid.start.yaw)
    modes, state, segments = list(lead.modes), np.concatenate([at_rest, np.zeros(6)]), []
    for i in range(TRANSITIONS):
        result = solver.solve(case1_grid, modes[i], modes[i + 1], state, seed=i)
        assert result.success, f"transition {i} of the straight lead: {result.message}"
        segments.append(result.trajectory)
        modes = with_landing(modes, i, modes[i].family.swing_leg, result.landing_coparameter)
        state = result.final_state
    # plan.json holds the searched lead's modes, as the contact_planner publishes them
    return write_plan_dir(tmp_path_factory.mktemp("plan"), lead, case1_grid, segments)


@pytest.fixture
def copy_of(solved_plan, tmp_path):
    """A fresh copy of the solved plan directory per call, to corrupt."""
    copies = iter(range(100))

    def copy() -> Path:
        return Path(shutil.copytree(solved_plan, tmp_path / f"plan_{next(copies)}"))
    return copy


def check(robot, grid, plan_dir: Path):
    return check_plan(read_plan(plan_dir), grid, robot, MU, FOOTFALL)


def edit_json(plan_dir: Path, edit) -> None:
    document = json.loads((plan_dir / "plan.json").read_text())
    edit(document)
    (plan_dir / "plan.json").write_text(json.dumps(document))


def edit_trajectory(plan_dir: Path, edit) -> None:
    path = plan_dir / "trajectory.npz"
    with np.load(path) as data:
        arrays = {name: np.array(data[name]) for name in data.files}
    edit(arrays)
    np.savez(path, **arrays)


# ------------------------------------------------------------------ fast: geometry and mode semantics

def test_foothold_error_is_the_contact_point_distance_minus_the_bar_radius():
    bar = Bar(0, np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 0.0127)
    resting = np.array([0.3, 0.0, 0.00635 + 0.02])
    assert foothold_error_m(resting, bar, 0.02) == pytest.approx(0.0, abs=1e-12)
    assert foothold_error_m(resting + np.array([0.0, 0.0, 0.004]), bar, 0.02) == pytest.approx(0.004)
    beside = np.array([0.3, 0.00635 + 0.02, 0.0])  # touching the side counts as on the bar's surface
    assert foothold_error_m(beside, bar, 0.02) == pytest.approx(0.0, abs=1e-12)
    past_the_end = np.array([1.01, 0.0, 0.00635 + 0.02])
    assert foothold_error_m(past_the_end, bar, 0.02) > 1e-3


def test_sequence_errors_name_the_footfall_order_and_moved_feet(robot, case1_grid):
    modes = straight_lead(robot, case1_grid, 3).modes
    assert all(not sequence_errors(a, b, FOOTFALL) for a, b in itertools.pairwise(modes))
    skipped = sequence_errors(modes[0], modes[2], FOOTFALL)
    assert any("footfall sequence" in e for e in skipped)
    moved = type(modes[1])(modes[1].family, (modes[1].coparameters[0] + 0.1, *modes[1].coparameters[1:]))
    assert any("moves from bar" in e for e in sequence_errors(modes[0], moved, FOOTFALL))


def test_a_missing_trajectory_file_is_named(tmp_path):
    (tmp_path / "plan.json").write_text(json.dumps({"grid_fingerprint": "x", "start_footholds": [], "modes": []}))
    with pytest.raises(PlanFileError, match=r"trajectory\.npz"):
        read_plan(tmp_path)
    with pytest.raises(PlanFileError, match=r"plan\.json"):
        read_plan(tmp_path / "nowhere")


# ------------------------------------------------------------------ slow: a TO-made plan and its corruptions

@pytest.mark.slow
def test_the_solved_plan_passes_every_check(robot, case1_grid, solved_plan):
    report = check(robot, case1_grid, solved_plan)
    assert report.ok, report.failures
    assert len(report.transitions) == TRANSITIONS
    for t in report.transitions:
        assert t.steps_checked == 50 and t.foothold_error_m < 1e-3 and t.dynamics_residual < 1e-4
        assert np.isfinite(t.min_obstacle_clearance_m) and t.min_obstacle_clearance_m >= 0.0


@pytest.mark.slow
def test_command_prints_the_table_and_exits_0_or_1_naming_the_check(solved_plan, copy_of, capsys):
    assert rebar(["check-plan", str(solved_plan)]) == 0  # the grid found by fingerprint: case1
    out = capsys.readouterr().out
    assert "case1_low_obstacles" in out and out.count(" ok") >= TRANSITIONS
    assert json.loads(out.strip().splitlines()[-1])["ok"] is True

    broken = copy_of()
    edit_trajectory(broken, lambda a: a["contact_forces"].__setitem__((60, 0, 2), 5.0 + a["contact_forces"][60, 0, 2]))
    assert rebar(["check-plan", str(broken), "--grid", str(CASE1)]) == 1
    captured = capsys.readouterr()
    assert "dynamics" in captured.err
    assert "FAIL" in captured.out


@pytest.mark.slow
def test_a_foothold_moved_off_its_bar_fails_the_foothold_check(robot, case1_grid, copy_of):
    moved_point = copy_of()

    def off_axis(document):
        document["modes"][1]["stance"][0]["position_m"][0] += 0.005  # across a bar running along y
    edit_json(moved_point, off_axis)
    report = check(robot, case1_grid, moved_point)
    assert report.failed_checks == [FOOTHOLD], report.failures

    other_bar = copy_of()
    plan = read_plan(other_bar)
    leg, bar_id = plan.modes[0].family.stance[0]
    neighbour = min((b for b in case1_grid.bars if b.id != bar_id and abs(b.direction[0]) < 1e-9),
                    key=lambda b: abs(b.start[0] - case1_grid.bar(bar_id).start[0]))

    def on_the_neighbour(document):  # consistently, in every mode and the start: only the trajectory disagrees
        for entry in [*document["start_footholds"], *(f for m in document["modes"] for f in m["stance"])]:
            if entry["leg"] == leg and entry["bar_id"] == bar_id:
                entry["bar_id"] = neighbour.id
                entry["position_m"] = neighbour.point_at(entry["coparameter"]).tolist()
    edit_json(other_bar, on_the_neighbour)
    report = check(robot, case1_grid, other_bar)
    assert FOOTHOLD in report.failed_checks
    assert any(f"off bar {neighbour.id}" in d for _, d in report.failures)


@pytest.mark.slow
def test_a_force_outside_the_cone_fails_the_friction_check(robot, case1_grid, copy_of):
    plan_dir = copy_of()
    plan = read_plan(plan_dir)
    stance_leg = next(i for i, leg in enumerate(robot.legs) if leg in plan.modes[0].family.stance_legs)

    def sideways(arrays):
        f = arrays["contact_forces"][20, stance_leg]
        f[0] = 2.0 * MU * f[2]
    edit_trajectory(plan_dir, sideways)
    report = check(robot, case1_grid, plan_dir)
    assert FRICTION in report.failed_checks
    assert report.transitions[0].friction_violation_n > 1.0
    assert FRICTION not in report.transitions[1].failed_checks


@pytest.mark.slow
def test_a_force_on_the_swing_foot_fails_the_swing_force_check(robot, case1_grid, copy_of):
    plan_dir = copy_of()
    swing = list(robot.legs).index(read_plan(plan_dir).modes[1].family.swing_leg)
    edit_trajectory(plan_dir, lambda a: a["contact_forces"].__setitem__((75, swing, 2), 1.0))
    report = check(robot, case1_grid, plan_dir)
    assert SWING_FORCE in report.transitions[1].failed_checks


@pytest.mark.slow
def test_a_swing_foot_moving_before_lift_off_fails_the_foothold_check(robot, case1_grid, copy_of):
    """In the support phase the swing foot bears weight: it must stand still until it lifts off."""
    plan_dir = copy_of()
    plan = read_plan(plan_dir)
    swing_leg = plan.modes[1].family.swing_leg
    start = int(plan.trajectory.segment_starts[1])
    assert plan.trajectory.contact[start + 5, list(robot.legs).index(swing_leg)]  # still in its support phase
    hip = list(robot.joint_names).index(f"{swing_leg}_hip_joint")
    edit_trajectory(plan_dir, lambda a: a["joint_positions"].__setitem__((start + 5, hip),
                                                                         a["joint_positions"][start + 5, hip] + 0.05))
    report = check(robot, case1_grid, plan_dir)
    assert FOOTHOLD in report.transitions[1].failed_checks
    assert any("before it lifts off" in d for c, d in report.failures if c == FOOTHOLD)


@pytest.mark.slow
def test_a_broken_footfall_order_fails_the_mode_sequence_check(robot, case1_grid, copy_of):
    plan_dir = copy_of()

    def swap(document):
        document["modes"][1], document["modes"][2] = document["modes"][2], document["modes"][1]
    edit_json(plan_dir, swap)
    report = check(robot, case1_grid, plan_dir)
    assert SEQUENCE in report.failed_checks
    assert any("footfall sequence" in d for c, d in report.failures if c == SEQUENCE)


@pytest.mark.slow
def test_an_obstacle_on_the_swing_path_fails_the_clearance_check(robot, case1_grid, solved_plan):
    plan = read_plan(solved_plan)
    t = plan.trajectory
    start, end = t.segment_starts[1], t.segment_starts[2]
    swing = list(robot.legs).index(plan.modes[1].family.swing_leg)
    apex = t.foot_positions[start + int(np.argmax(t.foot_positions[start:end, swing, 2])), swing]
    data = yaml.safe_load(CASE1.read_text())
    data["obstacles"].append({"id": 99, "center": apex.tolist(), "size": [0.03, 0.03, 0.03], "yaw": 0.0})
    blocked = parse_grid(data, "case1 with an obstacle on the swing path")
    report = check(robot, blocked, solved_plan)
    assert CLEARANCE in report.transitions[1].failed_checks
    assert report.transitions[1].min_obstacle_clearance_m < -0.01
    assert report.failed_checks == sorted({CLEARANCE, GRID})  # and it says the plan was made on another grid

