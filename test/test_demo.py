"""`rebar demo` and its parts: the report (fast, hand-made inputs), the measured-run bookkeeping of
execution.py (fast, no ROS), and end to end through the harness (slow)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.grid import load_grid
from rebar_planner.report import Stage, accumulation_numbers, failure_line, render_report, write_report

REPO = Path(__file__).resolve().parents[1]
CASE1 = REPO / "config" / "grids" / "case1.yaml"


def record(index: int, reached: bool, search_s: float, to_min, to_mean, to_max, ok: int, failed: int,
           skipped: int, cost=None) -> dict:
    return {"index": index, "reached_goal": reached, "search_time_s": search_s,
            "to_time_s": {"min": to_min, "mean": to_mean, "max": to_max},
            "subproblems": {"succeeded": ok, "failed": failed, "not_attempted": skipped}, "path_cost": cost}


RECORDS = [
    record(5, False, 0.010, 0.5, 1.0, 1.5, 1, 1, 8),  # the run resumed an earlier one: indices start at 5
    record(6, False, 0.030, 0.4, 0.6, 0.8, 3, 1, 6),
    record(7, True, 0.020, 0.3, 0.7, 2.0, 10, 0, 0, cost=4.5),
    record(8, True, 0.050, None, None, None, 0, 0, 10, cost=4.0),  # nothing attempted: no TO time
]


def test_accumulation_numbers_count_trials_to_the_first_success_and_weight_to_means_by_attempts():
    n = accumulation_numbers(list(reversed(RECORDS)))  # order of arrival does not matter
    assert n["trials"] == 4 and n["reached_goal"] == 2
    assert n["trials_to_first_success"] == 3
    assert n["success_rate"] == pytest.approx(0.5)
    assert n["search_time_s"]["median"] == pytest.approx(0.025)
    assert n["search_time_s"]["max"] == pytest.approx(0.050)
    assert n["to_time_s"]["min"] == pytest.approx(0.3)
    assert n["to_time_s"]["max"] == pytest.approx(2.0)
    assert n["to_time_s"]["mean"] == pytest.approx((1.0 * 2 + 0.6 * 4 + 0.7 * 10) / 16)
    assert n["subproblems"] == {"succeeded": 14, "failed": 2, "not_attempted": 24}
    assert n["best_path_cost"] == pytest.approx(4.0)


def test_accumulation_numbers_without_success_or_trials_say_none():
    never = accumulation_numbers(RECORDS[:2])
    assert never["trials_to_first_success"] is None and never["success_rate"] == 0.0
    assert never["best_path_cost"] is None
    empty = accumulation_numbers([])
    assert empty["trials"] == 0 and empty["success_rate"] is None and empty["to_time_s"]["mean"] is None


def test_failure_line_names_the_first_failed_stage_with_its_reason():
    stages = [Stage("recorder", "ok"), Stage("plan", "failed", "no plan (status 1): goal unreachable\nmore"),
              Stage("execute", "failed", "later")]
    assert failure_line(stages) == "plan failed: no plan (status 1): goal unreachable"
    assert failure_line([Stage("recorder", "ok"), Stage("execute", "skipped", "no plan")]) is None
    with pytest.raises(ValueError, match="done"):
        Stage("plan", "done")


def summary_with_execution() -> dict:
    landing = {"leg": "RL", "planned_time_s": 1.8, "touchdown_time_s": 1.81, "bar_id": 6,
               "lateral_error_m": 0.0012, "position_error_m": 0.004}
    return {
        "scenario": "case1", "grid_name": "case1_low_obstacles", "trials_requested": 4,
        "accumulation": accumulation_numbers(RECORDS),
        "plan": {"success": True, "transitions": 12, "duration_s": 6.0, "cost": 4.0},
        "execution": {"success": True, "message": "trajectory tracked to its end", "base_position_rms_m": 0.0036,
                      "code": 1, "code_name": "SUCCEEDED", "fell": False, "measured_fall": None,
                      "start_foot_offset_m": 0.021,
                      "tracking": {"base_position_rms_m": 0.0035, "base_position_max_m": 0.0133,
                                   "max_landing_lateral_error_m": 0.0012, "landings": [landing]}},
        "bag": {"path": "out/bag", "message_count": 31352, "topics": {"/odom": 5945, "/rebar_grid": 1}},
        "stages": [Stage(n, "ok", "", 1.5).to_dict() for n in ("recorder", "planning stack", "accumulate", "plan",
                                                                "execute")],
    }


def test_report_of_a_successful_run_shows_the_key_numbers_and_relative_figures(tmp_path):
    figure = tmp_path / "tracking.png"
    figure.write_bytes(b"png")
    text = render_report(summary_with_execution(), {"tracking": figure}, tmp_path)
    assert "every stage succeeded" in text
    assert "| Trials to first success | 3 |" in text
    assert "| Success rate | 50 % (2 of 4) |" in text
    assert "3.5 mm / 3.6 mm" in text  # base RMS measured / controller
    assert "| Tracked to the end | yes (code SUCCEEDED) |" in text and "| Fell | no |" in text
    assert "1 landings, 1.2 mm" in text
    assert "| RL | 1.800 | 1.810 | 6 | 1.2 mm | 4 mm |" in text
    assert "![tracking](tracking.png)" in text
    assert "What failed" not in text
    assert "| Node parameters | n/a (not recorded) |" in text


def test_report_says_which_parameter_files_the_nodes_read(tmp_path):
    summary = {**summary_with_execution(), "params_dir": None, "params_overrides": [],
               "installed_params_dir": "/opt/share/rebar_planner/config/params"}
    assert "| Node parameters | installed (/opt/share/rebar_planner/config/params) |" in render_report(
        summary, {}, tmp_path)
    summary.update(params_dir="/home/me/mismatch", params_overrides=["sim.yaml"])
    assert ("| Node parameters | --params /home/me/mismatch (sim.yaml); the other nodes: installed "
            "(/opt/share/rebar_planner/config/params) |") in render_report(summary, {}, tmp_path)


def test_report_of_a_failed_run_says_which_part_failed_and_has_no_made_up_numbers(tmp_path):
    summary = {"scenario": "case2", "grid_name": "case2_pillar", "trials_requested": 5,
               "accumulation": accumulation_numbers(RECORDS[:2]),
               "plan": {"success": False, "status": 1, "message": "goal unreachable"},
               "stages": [Stage("planning stack", "ok", "", 3.0).to_dict(),
                          Stage("accumulate", "ok", "2 trials", 40.0).to_dict(),
                          Stage("plan", "failed", "no plan (status 1): goal unreachable", 2.0).to_dict(),
                          Stage("execute", "skipped", "no plan to execute").to_dict()]}
    path = write_report(tmp_path, summary, {})
    text = path.read_text()
    assert path == tmp_path / "report.md"
    assert "**Result: plan failed: no plan (status 1): goal unreachable.**" in text
    assert "- **execute** (skipped): no plan to execute" in text
    assert "| Trials to first success | n/a |" in text
    assert "| Plan | n/a (no plan) |" in text
    assert "| Tracked to the end | n/a (not executed) |" in text
    assert "| Fell | n/a (not executed) |" in text
    assert "No figure" in text


# ----------------------------------------------------------------------------- execution bookkeeping (no ROS)

@pytest.fixture(scope="module")
def grid():
    return load_grid(CASE1)


def test_measured_contacts_tell_a_foot_on_a_bar_from_one_in_the_air_or_on_the_floor(robot, grid):
    from rebar_planner.execution import measured_contacts

    bar = grid.bar(6)
    on_bar = robot.foot_target_above_bar(bar.point_at(0.34), bar.diameter_m)  # x = 0.68: no cross bar
    in_air = on_bar + np.array([0.0, 0.0, 0.03])
    beside = on_bar + np.array([0.0, 0.06, 0.0])  # between two bars, above the floor
    on_floor = np.array([0.07, 0.07, robot.config.foot_radius_m])
    feet = np.array([[on_bar, in_air, beside, on_floor]])
    assert measured_contacts(grid, feet, robot.config.foot_radius_m, 0.005).tolist() == [[True, False, False, True]]


def test_landing_bar_is_the_one_the_foot_rests_on_even_beside_a_crossing(robot, grid):
    from rebar_planner.execution import landing_bar

    lower, upper = grid.bar(6), grid.bar(15)  # along x at z = 0 (y = 0.9), along y on top (x = 0.6)
    r = robot.config.foot_radius_m
    near_crossing = robot.foot_target_above_bar(lower.point_at(lower.closest_coparameter(np.array([0.61, 0.9, 0]))),
                                                lower.diameter_m)
    assert grid.nearest_bar_point(near_crossing).bar_id == 15  # the naive choice is the crossing bar
    assert landing_bar(grid, near_crossing, r) == 6
    on_top = robot.foot_target_above_bar(upper.point_at(upper.closest_coparameter(np.array([0.6, 0.8, 0]))),
                                         upper.diameter_m)
    assert landing_bar(grid, on_top, r) == 15


def test_measured_run_puts_the_samples_on_the_reference_time_axis(robot, grid):
    from rebar_planner.core.control.reference import crawl_reference, two_bar_crawl_footholds
    from rebar_planner.execution import measured_run, report_of

    start, landings = two_bar_crawl_footholds(6, 4, 0.08, 0.27, 0.02)
    trajectory = crawl_reference(robot, grid, start, landings[:1], stand_up=False)
    start_s = 3.25  # the sim time at which the controller started the reference
    stride = 5
    sim_t = np.concatenate([[0.5, 1.0], trajectory.time_s[::stride] + start_s, [start_s + 99.0]])
    qs = np.vstack([np.tile(np.r_[trajectory.base_pose[0], trajectory.joint_positions[0]], (2, 1)),
                    np.hstack([trajectory.base_pose, trajectory.joint_positions])[::stride],
                    np.r_[trajectory.base_pose[-1], trajectory.joint_positions[-1]][None]])
    run = measured_run(trajectory, robot, grid, sim_t, qs, start_s, tolerance_m=0.005)
    assert run.time_s[0] == pytest.approx(0.0) and run.time_s[-1] <= trajectory.duration_s
    assert len(run.time_s) == len(trajectory.time_s[::stride])  # the samples before and after are dropped
    np.testing.assert_allclose(run.base_position, run.reference_base_position, atol=1e-9)
    np.testing.assert_allclose(run.foot_positions, run.reference_foot_positions, atol=1e-6)
    tracking = report_of(run, grid, robot.config.foot_radius_m)
    assert tracking.base_position_rms_m < 1e-9
    assert [landing.leg for landing in tracking.landings] == ["RL"]
    assert tracking.landings[0].position_error_m < 1e-3


def test_a_run_the_controller_called_tracked_but_whose_measured_base_fell_is_a_fall(robot, grid, tmp_path):
    from rebar_planner.core.control.outcome import StopCode
    from rebar_planner.core.control.reference import crawl_reference, two_bar_crawl_footholds
    from rebar_planner.execution import ExecutionResult, controller_fall_limits, judge_measured_fall, measured_run

    start, landings = two_bar_crawl_footholds(6, 4, 0.08, 0.27, 0.02)
    trajectory = crawl_reference(robot, grid, start, landings[:1], stand_up=False)
    qs = np.hstack([trajectory.base_pose, trajectory.joint_positions])
    limits = controller_fall_limits()
    healthy = measured_run(trajectory, robot, grid, trajectory.time_s, qs, 0.0, tolerance_m=0.005)
    result = ExecutionResult(True, "trajectory tracked to its end", code=StopCode.SUCCEEDED)
    judge_measured_fall(result, healthy, limits)
    assert result.success and not result.fell and result.code == StopCode.SUCCEEDED
    k = len(qs) // 2
    qs[k:, 2] -= 2.0 * limits.height_drop_m  # it dropped to the mat halfway
    fallen = measured_run(trajectory, robot, grid, trajectory.time_s, qs, 0.0, tolerance_m=0.005)
    judge_measured_fall(result, fallen, limits)
    assert not result.success and result.fell and result.code == StopCode.FELL
    assert result.measured_fall.time_s == pytest.approx(trajectory.time_s[k] - trajectory.time_s[0])
    assert "the measured base fell at" in result.message
    out = result.to_dict()
    assert (out["success"], out["code"], out["code_name"], out["fell"]) == (False, 2, "FELL", True)
    summary = {**summary_with_execution(), "execution": {**summary_with_execution()["execution"], **out}}
    text = render_report(summary, {}, tmp_path)
    assert "| Tracked to the end | no (code FELL) |" in text
    assert "| Fell | yes (measured base at " in text and "below the reference" in text
    stopped = ExecutionResult(False, "stopped", code=StopCode.STOP_REQUESTED)
    judge_measured_fall(stopped, fallen, limits)  # a run that ended otherwise keeps its code, and fell
    assert stopped.code == StopCode.STOP_REQUESTED and stopped.fell


def test_the_measured_base_is_judged_by_the_controllers_own_fall_limits(tmp_path):
    from rebar_planner.core.control.controller import ControllerParameters
    from rebar_planner.execution import controller_fall_limits

    assert controller_fall_limits() == ControllerParameters().fall_limits  # config/params/controller.yaml
    (tmp_path / "controller.yaml").write_text("/**:\n  ros__parameters:\n    fall_height_drop_m: 0.05\n")
    limits = controller_fall_limits(tmp_path)  # the file the controller is started with from that folder
    assert limits.height_drop_m == 0.05 and limits.tilt_rad == ControllerParameters().fall_tilt_rad


# ----------------------------------------------------------------------------- the command

def test_an_execution_that_misses_the_tracking_checks_is_a_shortfall():
    from rebar_planner.commands.demo import tracking_shortfalls
    from rebar_planner.core.tracking import Landing, TrackingReport

    def report(rms_m: float, lateral_m: tuple[float, ...]) -> TrackingReport:
        landings = tuple(Landing(leg="RL", bar_id=6, planned_time_s=0.5 * i, touchdown_time_s=0.5 * i,
                                 lateral_error_m=e, position_error_m=e) for i, e in enumerate(lateral_m))
        return TrackingReport(5.0, rms_m, 2 * rms_m, 0.01, (0.0,) * 4, (0.0,) * 4, landings)

    assert tracking_shortfalls(report(0.004, (0.001, 0.002))) == []
    missed = tracking_shortfalls(report(0.436, (0.001, 0.466, 0.03)))
    assert len(missed) == 2 and "436.0 mm exceeds 20 mm" in missed[0] and "2 of 3 landings" in missed[1]
    assert tracking_shortfalls(None) == ["nothing was measured"]


def test_demo_rejects_bad_arguments_with_one_line(capsys, tmp_path):
    from rebar_planner.cli import main

    assert main(["demo", "--trials", "0", "--out", str(tmp_path)]) == 1
    assert "--trials and --servers must be at least 1, got 0" in capsys.readouterr().err
    assert main(["demo", "--scenario", str(tmp_path / "nope.yaml"), "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("rebar demo: scenario") and "nope.yaml" in err and "\n" not in err


def test_demo_output_folder_drops_the_previous_bag_but_not_a_foreign_folder(tmp_path):
    from rebar_planner.commands import CommandError
    from rebar_planner.commands.demo import _prepare_out

    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (tmp_path / "summary.json").write_text("{}")
    (tmp_path / "notes.txt").write_text("mine")
    _prepare_out(tmp_path)
    assert not (tmp_path / "bag").exists() and not (tmp_path / "summary.json").exists()
    assert (tmp_path / "notes.txt").read_text() == "mine"
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "thesis.tex").write_text("keep")
    with pytest.raises(CommandError, match="is not a bag"):
        _prepare_out(tmp_path)
    assert (tmp_path / "bag" / "thesis.tex").exists()


def test_demo_stages_record_failures_without_raising_and_keep_a_bugs_traceback(tmp_path):
    from rebar_planner.commands.demo import _Run
    from rebar_planner.pipeline import PipelineError

    run = _Run(60.0, tmp_path / "logs" / "tb.txt")
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "contact_planner.log").write_text("Traceback ...\nImportError: no module x\n\n")

    def planner_down() -> str:
        raise PipelineError("contact_planner did not start: timeout\nits log ...")

    assert run.stage("start", lambda: "3 nodes", (PipelineError,))
    assert not run.stage("plan", planner_down, (PipelineError,))
    assert not run.stage("execute", lambda: {}["trajectory"], (PipelineError,))
    ok, planned, bug = run.stages
    assert (ok.status, ok.detail) == ("ok", "3 nodes") and ok.wall_time_s >= 0.0
    assert (planned.status, planned.detail) == ("failed", "contact_planner did not start: timeout; its log ends: "
                                                          "ImportError: no module x")
    assert bug.status == "failed" and bug.detail.startswith("unexpected KeyError: 'trajectory'")
    assert "KeyError" in (tmp_path / "logs" / "tb.txt").read_text()
    assert run.ok("start") and not run.ok("plan") and 59.0 < run.left_s() <= 60.0


def _demo(out: Path, *extra: str, timeout_s: float = 660.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rebar_planner.cli", "demo", "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=timeout_s, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)})


@pytest.mark.slow
def test_demo_that_cannot_finish_names_the_failed_part_and_still_writes_the_report(tmp_path):
    """A time budget too short for any accumulation: whichever part fails first is named, report and summary
    are written, strict JSON, the bag is closed."""
    out = tmp_path / "demo"
    done = _demo(out, "--trials", "1", "--time-budget", "1")
    assert done.returncode == 1, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    summary = json.loads((out / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert summary["failure"] and line.startswith(f"rebar demo: {summary['failure']}")
    failed = [s for s in summary["stages"] if s["status"] == "failed"]
    assert failed and failed[0]["detail"]
    assert {s["name"] for s in summary["stages"]} >= {"recorder", "planning stack", "accumulate", "plan", "execute"}
    assert next(s for s in summary["stages"] if s["name"] == "execute")["status"] == "skipped"
    text = (out / "report.md").read_text()
    assert f"**Result: {summary['failure']}.**" in text
    assert summary["bag"]["complete"] and summary["bag"]["topics"].get("/rebar_grid") == 1


def start_coparameters(robot, grid) -> tuple[float, float]:
    """Rear and front coparameters on the along-x bars 6 and 4 closest to where the sim's reset puts the feet."""
    feet = robot.foot_positions(robot.nominal_configuration(grid.start.x, grid.start.y, grid.start.yaw))
    chi = [grid.bar(6 if leg in ("FL", "RL") else 4).closest_coparameter(foot) for leg, foot in zip(
        ("FL", "FR", "RL", "RR"), feet, strict=True)]
    return float(np.mean(chi[2:])), float(np.mean(chi[:2]))


@pytest.mark.slow
def test_execution_tracks_a_hand_built_crawl_in_the_simulator_and_records_it(tmp_path, robot, grid):
    """sim + controller + recorder through the harness, a crawl reference (one foot at a time) as the plan."""
    from rebar_planner import execution as ex
    from rebar_planner.bag import BagReader
    from rebar_planner.core.control.reference import crawl_reference, two_bar_crawl_footholds
    from rebar_planner.harness import Harness

    start, landings = two_bar_crawl_footholds(6, 4, *start_coparameters(robot, grid), 0.025)
    trajectory = crawl_reference(robot, grid, start, landings, stand_up=False)
    feedback = []
    with Harness(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(ex.package_source_root())}) as harness:
        recorder = ex.start_recorder(harness, tmp_path / "bag")
        ex.start_execution_nodes(harness, CASE1)
        result = ex.execute_trajectory(harness, trajectory, grid, robot, on_feedback=lambda t, e: feedback.append(t))
        assert ex.stop_node(harness, recorder) == 0
    assert result.success, result.message
    assert feedback and max(feedback) > 0.9 * trajectory.duration_s
    assert result.tracking is not None
    assert result.tracking.base_position_rms_m < 0.02
    held = ex.ExecutionParameters().last_knot_hold_s  # the last knot is held, and tracked, after the plan
    assert result.tracking.duration_s == pytest.approx(trajectory.duration_s + held, abs=0.05)
    assert [landing.leg for landing in result.tracking.landings] == ["RL", "FL", "RR", "FR"]
    assert [landing.bar_id for landing in result.tracking.landings] == [6, 6, 4, 4]
    assert result.tracking.max_landing_lateral_error_m < 0.02
    assert math.isclose(result.base_position_rms_m, result.tracking.base_position_rms_m, abs_tol=0.005)
    topics = BagReader(tmp_path / "bag").summary()["topics"]
    counts = {t["name"]: t["message_count"] for t in topics}
    assert counts.get("/odom", 0) > 0.5 * trajectory.duration_s / 0.002 and counts.get("/rebar_grid") == 1

    # The demo's report of this run (no planning stages ran: they are not in it).
    from rebar_planner.commands.demo import finish

    summary = {"scenario": "case1", "grid_name": grid.name, "trials_requested": 0,
               "execution": result.to_dict(), "stages": [Stage("execute", "ok", result.message).to_dict()]}
    text = finish(tmp_path, grid, summary, [], {"execution": result, "recorder": recorder}).read_text()
    assert f"{1e3 * result.tracking.base_position_rms_m:.3g} mm / " in text
    assert "![tracking](tracking.png)" in text and "![joint_states_from_the_bag](joint_states.png)" in text
    for name in ("tracking", "joint_states_from_the_bag", "base_top_view_from_the_bag", "scenario_top_view"):
        assert Path(summary["figures"][name]).stat().st_size > 10_000, name
    # The execution as an animated image, replayed from the bag (issue #17).
    from PIL import Image

    assert "![execution_video](execution.gif)" in text, summary.get("video")
    with Image.open(summary["figures"]["execution_video"]) as gif:
        assert gif.n_frames >= 0.9 * trajectory.duration_s * 10, gif.n_frames  # 10 frames per run second
    assert json.loads((tmp_path / "summary.json").read_text())["bag"]["topics"]["/odom"] == counts["/odom"]


@pytest.mark.slow
def test_demo_end_to_end_accumulates_plans_executes_and_reports(tmp_path):
    out = tmp_path / "demo"
    done = _demo(out, "--trials", "10")
    summary = json.loads((out / "summary.json").read_text())
    assert done.returncode == 0, f"{done.stderr.strip().splitlines()[-1]}\n{json.dumps(summary['stages'])}"
    assert all(s["status"] == "ok" for s in summary["stages"])
    assert summary["accumulation"]["trials"] == 10
    assert summary["plan"]["success"] and summary["plan"]["transitions"] > 0
    assert summary["execution"]["success"] and summary["execution"]["tracking"]["landings"]
    for name in ("trials", "tracking", "plan_top_view", "base_top_view_from_the_bag", "execution_video"):
        assert Path(summary["figures"][name]).is_file(), name
    text = (out / "report.md").read_text()
    assert "every stage succeeded" in text and "![tracking](tracking.png)" in text
    assert summary["bag"]["topics"].get("/whole_body_trajectory") == 1

