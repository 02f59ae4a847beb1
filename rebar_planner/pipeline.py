"""The planning stack started through the harness: what `rebar accumulate`, `plan` and `demo` run.

grid_map, torso_planner, one or more to_server processes and the contact_planner, each a
separate node process in the harness's isolated domain; the caller talks to them over DDS.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rebar_planner import stacks
from rebar_planner.harness import Harness, HarnessError, process_name

ACCUMULATE_ACTION_NAME = "accumulate_experience"  # relative to the stack's namespace
ACCUMULATE_ACTION = stacks.qualified("", ACCUMULATE_ACTION_NAME)  # /accumulate_experience at the root
PLAN_SERVICE = stacks.qualified("", stacks.CONTACT_PLANNER_READY_SERVICE)  # /plan at the root


class PipelineError(RuntimeError):
    """A part of the planning stack failed; the message names the part and the reason."""


@dataclass
class StackOptions:
    """What to start: the grid, how many TO servers, where experience is kept."""

    grid_file: Path
    experience_db: Path
    servers: int = 1
    start_timeout_s: float = 120.0
    solver: str = ""
    to_server_parameters: dict[str, Any] = field(default_factory=dict)  # ROS parameters of every to_server
    contact_planner_parameters: dict[str, Any] = field(default_factory=dict)  # of the contact_planner
    params_dir: Path | None = None  # <executable>.yaml files used in place of the installed config/params ones
    namespace: str = ""  # every node's namespace ("" the root, else e.g. /robotA)


def to_server_service(index: int, namespace: str = "") -> str:
    """The graph name of the ``index``-th TO server's SolveTransition service."""
    return stacks.qualified(namespace, stacks.to_server_service_name(index))


def planning_node_specs(options: StackOptions) -> list[stacks.NodeSpec]:
    """The nodes start_planning_stack starts, in order (the launch files describe the same list)."""
    return stacks.planning_nodes(options.grid_file, options.experience_db, options.servers, options.params_dir,
                                 options.namespace, options.solver, options.to_server_parameters,
                                 options.contact_planner_parameters)


def start_planning_stack(harness: Harness, options: StackOptions) -> None:
    """Start every planning node and wait until each serves; raise PipelineError naming the one that did not."""
    for spec in planning_node_specs(options):
        try:
            stacks.start(harness, spec, options.start_timeout_s)
        except HarnessError as exc:
            reason = str(exc).splitlines()[0]
            raise PipelineError(f"{spec.name} did not start: {reason} (log in {harness.log_dir})") from None


def accumulate(harness: Harness, trials: int, seed: int, use_torso_path: bool,
               on_report: Callable[[dict], None], timeout_s: float = 3600.0,
               stop_when: Callable[[list[dict]], bool] | None = None, cancel_grace_s: float = 180.0,
               namespace: str = "") -> dict:
    """Run the AccumulateExperience action of the stack in ``namespace``; ``on_report`` gets each trial's record
    as it arrives.

    When ``stop_when(records)`` turns true or ``timeout_s`` wall seconds are up, the goal is
    cancelled: the node stops after its current transition and the trials done so far count.
    """
    from rclpy.action import ActionClient
    from rebar_msgs_py.action import AccumulateExperience

    client = ActionClient(harness.node, AccumulateExperience, stacks.qualified(namespace, ACCUMULATE_ACTION_NAME))
    try:
        harness.spin_until(client.server_is_ready, 60.0, "the accumulate_experience action")
        goal = AccumulateExperience.Goal(trials=trials, seed=seed, use_torso_path=use_torso_path)
        records: list[dict] = []

        def on_feedback(feedback) -> None:
            records.append(trial_record(feedback.feedback.report))
            on_report(records[-1])

        sent = client.send_goal_async(goal, feedback_callback=on_feedback)
        harness.spin_until(sent.done, 60.0, "the accumulation goal to be accepted")
        handle = sent.result()
        if not handle.accepted:
            raise PipelineError("contact_planner rejected the accumulation goal")
        result = handle.get_result_async()
        cancelled = False

        def finished() -> bool:
            nonlocal cancelled
            if stop_when is not None and not cancelled and stop_when(records):
                handle.cancel_goal_async()
                cancelled = True
            return result.done()

        out_of_time = False
        try:
            harness.spin_until(finished, timeout_s, "experience accumulation")
        except HarnessError:
            out_of_time = True
            handle.cancel_goal_async()
            harness.spin_until(result.done, cancel_grace_s, "the contact planner to stop after the cancel")
        r = result.result().result
        return {"success": bool(r.success), "message": r.message, "trials_completed": int(r.trials_completed),
                "first_success_trial": None if r.first_success_trial < 0 else int(r.first_success_trial),
                "stopped_by_time_budget": out_of_time, "budget_s": timeout_s}
    finally:
        client.destroy()


def trial_record(report) -> dict:
    """A TrialReport message as a trials.jsonl record (docs/interfaces.md)."""
    def time_or_none(value: float) -> float | None:
        return None if value != value else value  # NaN: no transition attempted

    return {
        "index": report.index,
        "reached_goal": report.reached_goal,
        "search_time_s": report.search_time,
        "to_time_s": {"min": time_or_none(report.to_time_min), "mean": time_or_none(report.to_time_mean),
                      "max": time_or_none(report.to_time_max)},
        "subproblems": {"succeeded": report.succeeded, "failed": report.failed,
                        "not_attempted": report.not_attempted},
        "path_cost": None if report.path_cost != report.path_cost else report.path_cost,
        "lead_length": report.lead_length,
    }


def plan(harness: Harness, use_torso_path: bool, timeout_s: float = 600.0, namespace: str = ""):
    """Call the PlanTraversal service of the stack in ``namespace`` between the grid's start and goal; returns
    the response."""
    from rebar_msgs_py.srv import PlanTraversal

    request = PlanTraversal.Request(use_grid_poses=True, use_torso_path=use_torso_path, timeout=timeout_s)
    service = stacks.qualified(namespace, stacks.CONTACT_PLANNER_READY_SERVICE)
    return harness.call(PlanTraversal, service, request, timeout_s=timeout_s + 30.0)


def restart_contact_planner(harness: Harness, experience_db: Path, timeout_s: float = 120.0,
                            parameters: dict[str, Any] | None = None, params_dir: Path | None = None,
                            namespace: str = "") -> None:
    """Replace the running (or crashed) contact_planner by one on ``experience_db``, with ``parameters`` over its
    parameter file (``params_dir``'s contact_planner.yaml if there is one, else config/params)."""
    spec = stacks.contact_planner_node(experience_db, params_dir, namespace, parameters)
    for process in list(harness.processes):
        if process.name == process_name(spec.name, spec.namespace):
            harness.stop(process)
    # A killed node never says goodbye: its plan service lingers in the DDS graph until its lease runs
    # out, and would pass for the new node's readiness (requests sent then are lost).
    service = spec.ready_service_name
    harness.spin_until(lambda: harness.node.count_services(service) == 0, timeout_s,
                       f"the old contact_planner's {service} to leave the graph")
    stacks.start(harness, spec, timeout_s)


def trials_until(records: list[dict], consecutive: int) -> int | None:
    """Trials run until ``consecutive`` trials in a row reached the goal (1-based), or None."""
    streak = 0
    for count, record in enumerate(sorted(records, key=lambda r: r["index"]), start=1):
        streak = streak + 1 if record["reached_goal"] else 0
        if streak >= consecutive:
            return count
    return None
