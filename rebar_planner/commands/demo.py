"""`rebar demo`: the main job. Accumulate experience, plan, execute the plan in the simulator, record, report.

Every node runs as its own process through the launch-free harness: the planning stack
(grid_map, torso_planner, to_server x K, contact_planner; rebar_planner/pipeline.py), the
recorder (all project topics into DIR/bag), then sim + controller (rebar_planner/execution.py).
With ``--params PDIR`` a node reads PDIR/<executable>.yaml where there is one (the installed
config/params file otherwise); summary.json and report.md say which. DIR gets report.md,
summary.json, the figures and the node logs. A part that fails is named
with its reason (one line, exit code 1), and the report is still written with what there is.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rebar_planner.commands import CommandError, add_params_option, checked_params_dir, params_record

DEFAULT_TRIALS = 10
DEFAULT_TIME_BUDGET_S = 540.0  # the whole demo must finish within 10 minutes on a 2-core machine
PLAN_RESERVE_S = 60.0  # wall time kept back from accumulation for planning
EXECUTION_RESERVE_S = 150.0  # and for the execution in the simulator
# Issue #6's tracking checks: an execution that misses them is a failed stage, not a success.
MAX_BASE_RMS_M = 0.02
MAX_LANDING_LATERAL_ERROR_M = 0.005


def register(subparsers) -> None:
    parser = subparsers.add_parser("demo", help="accumulate experience, plan, execute in the simulator, report")
    parser.add_argument("--scenario", default="case1", help="scenario name (config/grids) or grid file (default case1)")
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory (default out/demo)")
    parser.add_argument("--trials", type=int, default=DEFAULT_TRIALS,
                        help=f"experience accumulation trials (default {DEFAULT_TRIALS})")
    parser.add_argument("--servers", type=int, default=1, help="to_server processes (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampled TO targets (default 0)")
    parser.add_argument("--time-budget", type=float, default=DEFAULT_TIME_BUDGET_S, dest="time_budget_s",
                        help=f"wall seconds for the whole run (default {DEFAULT_TIME_BUDGET_S:.0f})")
    add_params_option(parser)
    parser.set_defaults(func=run)


class _Run:
    """The stages of one demo run, each timed and recorded; a failed stage does not raise."""

    def __init__(self, budget_s: float, traceback_file: Path) -> None:
        from rebar_planner.report import Stage

        self.stages: list[Stage] = []
        self._stage = Stage
        self.deadline = time.monotonic() + budget_s
        self.traceback_file = traceback_file

    def left_s(self) -> float:
        return self.deadline - time.monotonic()

    def ok(self, name: str) -> bool:
        return any(s.name == name and s.status == "ok" for s in self.stages)

    def skip(self, name: str, reason: str) -> None:
        self.stages.append(self._stage(name, "skipped", reason))

    def stage(self, name: str, work: Callable[[], str | None], expected: tuple[type[Exception], ...]) -> bool:
        """Run ``work``; its return value is the stage's detail, an expected exception its failure reason."""
        started = time.monotonic()
        try:
            detail, status = work() or "", "ok"
        except expected as exc:
            detail, status = (str(exc).strip().splitlines() or [type(exc).__name__])[0], "failed"
            detail += _node_log_hint(self.traceback_file.parent, detail)
        except Exception as exc:  # a bug: still report what the run has, keep the traceback for the developer
            self.traceback_file.parent.mkdir(parents=True, exist_ok=True)
            with self.traceback_file.open("a") as f:
                f.write(f"stage {name}:\n{traceback.format_exc()}\n")
            first = (str(exc).strip().splitlines() or [""])[0]
            detail, status = f"unexpected {type(exc).__name__}: {first} (traceback in {self.traceback_file})", "failed"
        self.stages.append(self._stage(name, status, detail, time.monotonic() - started))
        return status == "ok"

    def fail(self, name: str, reason: str) -> None:
        self.stages.append(self._stage(name, "failed", reason))


def _node_log_hint(log_dir: Path, detail: str) -> str:
    """For "<node> did not start: ...": the last line of that node's log (usually the exception), else ""."""
    match = re.match(r"(\w+) did not start", detail)
    log = log_dir / f"{match.group(1)}.log" if match else None
    if log is None or not log.is_file():
        return ""
    lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    return f"; its log ends: {lines[-1][:200]}" if lines else ""


def _prepare_out(out: Path) -> None:
    """A fresh output folder content: the previous run's bag and experience would mix with this run's."""
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "bag"
    if bag.exists():
        if not (bag / "metadata.yaml").exists() and not any(bag.glob("*.mcap")):
            raise CommandError(f"{bag} exists and is not a bag; not overwriting it")
        shutil.rmtree(bag)
    for stale in ("experience.sqlite", "trials.jsonl", "summary.json", "report.md"):
        (out / stale).unlink(missing_ok=True)


def _plan_summary(response, grid) -> dict:
    from rebar_planner.nodes.conversions import trajectory_from_msg

    summary: dict[str, Any] = {"success": bool(response.success), "status": int(response.status),
                               "message": response.message}
    if response.success:
        trajectory = trajectory_from_msg(response.trajectory)
        modes = len(response.plan.modes)
        summary.update(modes=modes, transitions=max(modes - 1, 0), cost=float(response.plan.cost),
                       search_time_s=float(response.plan.search_time), knots=trajectory.knots,
                       duration_s=trajectory.duration_s, used_torso_path=bool(response.plan.used_torso_path),
                       footholds=[{"mode": i, "leg": f.leg, "bar_id": int(f.bar_id),
                                   "coparameter": float(f.coparameter)}
                                  for i, mode in enumerate(response.plan.modes) for f in mode.stance])
    return summary


def _foothold_points(response) -> list[tuple[str, Any]]:
    import numpy as np

    feet = [(f.leg, np.array([f.position.x, f.position.y, f.position.z])) for f in response.plan.start_footholds]
    feet += [(f.leg, np.array([f.position.x, f.position.y, f.position.z]))
             for mode in response.plan.modes for f in mode.stance]
    return feet


def _bag_figures(bag_dir: Path, out: Path, figures: dict, summary: dict) -> None:
    """Top view and joint states from what the recorder wrote (as `rebar bag plot` draws them)."""
    from rebar_planner.bag import BagError, BagReader
    from rebar_planner.bag import series as s
    from rebar_planner.bag.plots import plot_joint_states, plot_top_view

    try:
        reader = BagReader(bag_dir)
        info = reader.summary()
    except BagError as exc:
        summary["bag"] = {"path": str(bag_dir), "error": str(exc)}
        return
    counts = {t["name"]: t["message_count"] for t in info["topics"]}
    summary["bag"] = {"path": str(bag_dir), "message_count": info["message_count"], "complete": info["complete"],
                      "topics": counts}

    def series(topic: str, read):
        return read(reader, topic) if counts.get(topic, 0) > 0 else None

    try:
        odom = series("/odom", s.odometry)
        reference = series("/whole_body_trajectory", s.reference_trajectory)
        torso = series("/torso_path", s.path_xy)
        grid = series("/rebar_grid", s.grid_geometry)
        if odom is not None or reference is not None:
            figures["base_top_view_from_the_bag"] = plot_top_view(out / "base_top_view.png", odom, reference, torso,
                                                                  grid)
        joints = series("/joint_states", s.joint_states)
        if joints is not None:
            figures["joint_states_from_the_bag"] = plot_joint_states(out / "joint_states.png", joints)
        if torso is not None:
            summary["torso_path_xy"] = torso.tolist()
    except BagError as exc:
        summary["bag"]["error"] = str(exc)


def _execution_video(bag_dir: Path, grid, path: Path, figures: dict, summary: dict) -> None:
    """The execution as an animated GIF from the bag (`rebar bag render`); a rendering failure is reported, not
    fatal (a machine without OpenGL still gets the rest of the report)."""
    from rebar_planner.bag import BagError, BagReader
    from rebar_planner.commands.bag import render_bag

    started = time.monotonic()
    try:
        figures["execution_video"] = render_bag(BagReader(bag_dir), grid, path)
        summary["video"] = {"path": str(path), "render_s": round(time.monotonic() - started, 1)}
    except (BagError, CommandError) as exc:
        summary["video"] = {"error": str(exc)}


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from rebar_planner import execution as ex
    from rebar_planner.core.grid import GridError, load_grid
    from rebar_planner.core.robot import RobotModel
    from rebar_planner.harness import Harness, HarnessError
    from rebar_planner.nodes.conversions import MessageError
    from rebar_planner.paths import grid_path
    from rebar_planner.pipeline import PipelineError, StackOptions, accumulate, plan, start_planning_stack

    if args.trials < 1 or args.servers < 1:
        raise CommandError(f"--trials and --servers must be at least 1, got {args.trials} and {args.servers}")
    if not args.time_budget_s > 0:
        raise CommandError(f"--time-budget must be positive, got {args.time_budget_s}")
    params_dir = checked_params_dir(args.params_dir)
    grid_file = grid_path(args.scenario)
    try:
        grid = load_grid(grid_file)
    except (GridError, OSError) as exc:
        raise CommandError(f"scenario {args.scenario!r}: {exc}") from None
    out: Path = args.out
    _prepare_out(out)
    robot = RobotModel.from_yaml()
    run_ = _Run(args.time_budget_s, out / "logs" / "demo_traceback.txt")
    records: list[dict] = []
    summary: dict[str, Any] = {"scenario": args.scenario, "grid_name": grid.name, "grid_file": str(grid_file),
                               "trials_requested": args.trials, "servers": args.servers, "seed": args.seed,
                               **params_record(params_dir)}
    state: dict[str, Any] = {}
    expected = (PipelineError, HarnessError, ex.ExecutionError, MessageError)
    jsonl = out / "trials.jsonl"
    jsonl.write_text("")

    def on_report(record: dict) -> None:
        records.append(record)
        with jsonl.open("a") as f:
            f.write(json.dumps(record) + "\n")
        bar.n = len(records)
        bar.set_postfix(goal=sum(r["reached_goal"] for r in records), refresh=True)

    def do_accumulate() -> str:
        timeout = run_.left_s() - PLAN_RESERVE_S - EXECUTION_RESERVE_S
        if timeout <= 0:
            raise PipelineError(f"no time left for accumulation ({run_.left_s():.0f} s of the budget remain)")
        result = accumulate(harness, args.trials, args.seed, True, on_report, timeout_s=timeout)
        summary["accumulation_result"] = result
        cut = f"stopped by the time budget ({timeout:.0f} s) after {len(records)} of {args.trials} trials; " \
            if result["stopped_by_time_budget"] else ""
        if not result["success"]:
            raise PipelineError(f"{cut}no trial reached the goal: {result['message']}")
        return f"{cut}{result['message']}"

    def do_plan() -> str:
        response = plan(harness, True, timeout_s=max(min(PLAN_RESERVE_S, run_.left_s() - EXECUTION_RESERVE_S), 10.0))
        state["plan"] = response
        summary["plan"] = _plan_summary(response, grid)
        if not response.success:
            raise PipelineError(f"no plan (status {response.status}): {response.message}")
        return f"{len(response.plan.modes)} modes, cost {response.plan.cost:.3f}"

    def do_execute() -> str:
        from rebar_planner.nodes.conversions import trajectory_from_msg

        trajectory = trajectory_from_msg(state["plan"].trajectory)
        ex.start_execution_nodes(harness, None if run_.ok("planning stack") else grid_file, params_dir=params_dir)
        params = ex.ExecutionParameters(max_run_timeout_wall_s=max(run_.left_s() - 30.0, 30.0))
        held_s = (params.first_knot_hold_s if params.start_at_first_knot else 0.0) + params.last_knot_hold_s
        run_s = trajectory.duration_s + held_s  # the executed goal: the plan with its holds
        with tqdm(total=round(run_s, 2), desc="executing in the simulator", unit="sim s") as pbar:
            def on_feedback(time_from_start_s: float, error_m: float) -> None:
                pbar.n = round(time_from_start_s, 2)
                pbar.set_postfix(error_mm=f"{1e3 * error_m:.1f}", refresh=True)

            result = ex.execute_trajectory(harness, trajectory, grid, robot, params, on_feedback,
                                           fall_limits=ex.controller_fall_limits(params_dir))
        state["execution"] = result
        summary["execution"] = result.to_dict()
        if result.fell:
            raise ex.ExecutionError(f"the robot fell ({result.code.name}): {result.message}")
        if not result.success:
            raise ex.ExecutionError(f"the controller did not track the plan to its end ({result.code.name}): "
                                    f"{result.message}")
        missed = tracking_shortfalls(result.tracking)
        if missed:
            raise ex.ExecutionError(f"tracked to its end, but {' and '.join(missed)}")
        return result.message

    def start_recorder() -> str:
        state["recorder"] = ex.start_recorder(harness, out / "bag", params_dir=params_dir)
        return f"recording into {out / 'bag'}"

    bar = tqdm(total=args.trials, desc=f"accumulating experience on {grid.name}", unit="trial")
    try:
        with Harness(log_dir=out / "logs", env={"PYTHONPATH": str(ex.package_source_root())}) as harness:
            run_.stage("recorder", start_recorder, expected)
            options = StackOptions(grid_file, out / "experience.sqlite", servers=args.servers, params_dir=params_dir)
            run_.stage("planning stack", lambda: start_planning_stack(harness, options), expected)
            if run_.ok("planning stack"):
                run_.stage("accumulate", do_accumulate, expected)
                run_.stage("plan", do_plan, expected)
            else:
                run_.skip("accumulate", "the planning stack did not start")
                run_.skip("plan", "the planning stack did not start")
            bar.close()
            if run_.ok("plan"):
                run_.stage("execute", do_execute, expected)
            else:
                run_.skip("execute", "no plan to execute")
            if "recorder" in state:
                code = ex.stop_node(harness, state["recorder"])
                if code != 0:
                    run_.fail("recording", f"the recorder exited with code {code} (log in {out / 'logs'})")
    except HarnessError as exc:  # no free ROS domain: nothing could start
        run_.fail("harness", str(exc).splitlines()[0])
    finally:
        bar.close()

    summary["stages"] = [s.to_dict() for s in run_.stages]
    summary["wall_time_s"] = args.time_budget_s - run_.left_s()
    path = finish(out, grid, summary, records, state)
    print(f"report: {path}")
    if summary.get("failure"):
        raise CommandError(f"{summary['failure']} (report in {path})")
    return 0


def tracking_shortfalls(tracking) -> list[str]:
    """Which of issue #6's tracking checks a run missed (base RMS, landing distance from the bar axis)."""
    if tracking is None:
        return ["nothing was measured"]
    missed = []
    if tracking.base_position_rms_m > MAX_BASE_RMS_M:
        missed.append(f"the base position RMS error {1e3 * tracking.base_position_rms_m:.1f} mm exceeds "
                      f"{1e3 * MAX_BASE_RMS_M:.0f} mm")
    worst = tracking.max_landing_lateral_error_m
    if worst > MAX_LANDING_LATERAL_ERROR_M:
        bad = sum(landing.lateral_error_m > MAX_LANDING_LATERAL_ERROR_M for landing in tracking.landings)
        missed.append(f"{bad} of {len(tracking.landings)} landings are more than "
                      f"{1e3 * MAX_LANDING_LATERAL_ERROR_M:.0f} mm off their bar axis (worst {1e3 * worst:.1f} mm)")
    return missed


def finish(out: Path, grid, summary: dict, records: list[dict], state: dict) -> Path:
    """Figures, summary.json and report.md from what the run produced (``state``: plan response, execution
    result, whether a bag was recorded into ``out/bag``); ``summary["stages"]`` must be set. Returns the report."""
    import numpy as np

    from rebar_planner import report
    from rebar_planner.figures import save_top_view, save_trial_figures

    figures: dict[str, Path] = {}
    summary["accumulation"] = report.accumulation_numbers(records)
    for path in save_trial_figures(records, out, title=f"{grid.name}: experience accumulation"):
        figures["trials"] = path
    if state.get("recorder") is not None:
        _bag_figures(out / "bag", out, figures, summary)
        if state.get("execution") is not None:
            _execution_video(out / "bag", grid, out / "execution.gif", figures, summary)
    torso = summary.pop("torso_path_xy", None)
    torso_xy = np.asarray(torso) if torso else None
    if state.get("plan") is not None and state["plan"].success:
        figures["plan_top_view"] = save_top_view(grid, out / "plan_top_view.png", torso_xy,
                                                 _foothold_points(state["plan"]),
                                                 title=f"{grid.name}: planned footholds and torso path")
    else:
        figures["scenario_top_view"] = save_top_view(grid, out / "scenario_top_view.png", torso_xy,
                                                     title=f"{grid.name}: scenario (no plan)")
    execution = state.get("execution")
    if execution is not None and execution.measured is not None:
        from rebar_planner.core.tracking import plot_tracking

        m = execution.measured
        figures["tracking"] = plot_tracking(out / "tracking.png", m.time_s, m.base_position,
                                            m.reference_base_position, m.foot_positions, m.reference_foot_positions,
                                            execution.tracking)
    stages = [report.Stage(**s) for s in summary["stages"]]
    summary["figures"] = {name: str(path) for name, path in figures.items()}
    summary["failure"] = report.failure_line(stages)
    (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2) + "\n")
    return report.write_report(out, summary, figures)


def _json_safe(value: Any) -> Any:
    """NaN and infinity as null, tuples as lists: summary.json stays strict JSON."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
