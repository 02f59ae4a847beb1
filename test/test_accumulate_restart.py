"""A contact_planner killed (SIGKILL) during accumulation resumes from its experience store.

Real nodes over DDS through the harness: grid_map, torso_planner, one to_server and the
contact_planner on case1. The store is the truth: after the crash and a restart, trial
indices continue after the last committed trial, and everything committed before the kill
is still there, in a sound SQLite file. The TO gets a small iteration budget so that
trials are short; nothing here needs a trial to reach the goal.
"""

from __future__ import annotations

import signal
import sqlite3
from contextlib import closing
from pathlib import Path

import pytest

from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore
from rebar_planner.core.grid import load_grid
from rebar_planner.pipeline import (
    ACCUMULATE_ACTION,
    StackOptions,
    accumulate,
    restart_contact_planner,
    start_planning_stack,
    trial_record,
)

ROBOT = "go1"  # config/robot/go1.yaml's name, the key the contact_planner stores experience under
RUN = "torso"  # the run name of an AccumulateExperience goal with use_torso_path
TRIALS_BEFORE_KILL = 2
FIRST_GOAL_TRIALS = 8  # more than are run before the kill
MORE_TRIALS = 2  # the second goal runs the run up to (last committed + 1 + MORE_TRIALS) trials
SMALL_TO_BUDGET = {"max_iterations": 15, "attempts": 1, "clearance_rounds": 1}
PLANNER_PARAMETERS = {"server_discovery_timeout": 60.0, "transition_timeout": 120.0}


def run_until_feedback(harness, trials: int, count: int, timeout_s: float) -> list[dict]:
    """Send an AccumulateExperience goal and return once ``count`` trial feedbacks arrived (goal left running)."""
    from rclpy.action import ActionClient
    from rebar_msgs_py.action import AccumulateExperience

    client = ActionClient(harness.node, AccumulateExperience, ACCUMULATE_ACTION)
    records: list[dict] = []
    try:
        harness.spin_until(client.server_is_ready, 60.0, "the accumulate_experience action")
        sent = client.send_goal_async(AccumulateExperience.Goal(trials=trials, seed=0, use_torso_path=True),
                                      feedback_callback=lambda f: records.append(trial_record(f.feedback.report)))
        harness.spin_until(sent.done, 60.0, "the accumulation goal to be accepted")
        assert sent.result().accepted, "contact_planner rejected the accumulation goal"
        harness.spin_until(lambda: len(records) >= count, timeout_s, f"{count} trial feedbacks")
        return list(records)
    finally:
        client.destroy()


def committed(db: Path, key: ExperienceKey) -> tuple[list[dict], list[tuple]]:
    """(trial records, updates as comparable tuples) read straight from the SQLite store."""
    with ExperienceStore(db) as store:
        trials = store.trials(key, RUN)
        updates = [(u.id, u.source, u.destination, u.cost, u.run, u.trial_index) for u in store.updates(key)]
    return trials, updates


@pytest.mark.slow
def test_killed_contact_planner_resumes_trials_from_the_store(harness, grid_file, tmp_path):
    db = tmp_path / "experience.sqlite"
    key = ExperienceKey.of(ROBOT, load_grid(grid_file("case1")))
    start_planning_stack(harness, StackOptions(grid_file("case1"), db, servers=1, start_timeout_s=300.0,
                                               to_server_parameters=SMALL_TO_BUDGET,
                                               contact_planner_parameters=PLANNER_PARAMETERS))

    before = run_until_feedback(harness, FIRST_GOAL_TRIALS, TRIALS_BEFORE_KILL, timeout_s=600.0)
    assert [r["index"] for r in before] == list(range(len(before)))
    seen_trials, seen_updates = committed(db, key)  # read while the node is still writing (WAL)
    planner = next(p for p in harness.processes if p.name == "contact_planner")
    planner.send_signal(signal.SIGKILL)
    planner.process.wait(10.0)
    assert planner.process.returncode == -signal.SIGKILL

    trials_at_kill, updates_at_kill = committed(db, key)
    last = trials_at_kill[-1]["index"]
    assert [t["index"] for t in trials_at_kill] == list(range(last + 1))
    assert last + 1 < FIRST_GOAL_TRIALS, "the first goal finished before the kill: nothing was interrupted"
    assert trials_at_kill[:len(seen_trials)] == seen_trials
    assert updates_at_kill[:len(seen_updates)] == seen_updates
    for record in before:  # every attempt a reported trial made was committed with it
        attempts = record["subproblems"]["succeeded"] + record["subproblems"]["failed"]
        assert sum(1 for u in updates_at_kill if u[5] == record["index"]) == attempts, record
    assert all(u[4] == RUN and 0 <= u[5] <= last for u in updates_at_kill)

    restart_contact_planner(harness, db, timeout_s=300.0, parameters=PLANNER_PARAMETERS)
    total = last + 1 + MORE_TRIALS
    after: list[dict] = []
    summary = accumulate(harness, trials=total, seed=1, use_torso_path=True, on_report=after.append,
                         timeout_s=600.0)
    assert not summary["stopped_by_time_budget"], summary
    assert [r["index"] for r in after] == list(range(last + 1, total)), summary["message"]
    assert summary["trials_completed"] == total, summary["message"]

    trials_now, updates_now = committed(db, key)
    assert [t["index"] for t in trials_now] == list(range(total))  # nothing repeated, nothing skipped
    assert trials_now[:last + 1] == trials_at_kill
    assert updates_now[:len(updates_at_kill)] == updates_at_kill
    assert all(u[5] > last for u in updates_now[len(updates_at_kill):])
    with closing(sqlite3.connect(db)) as raw:
        assert raw.execute("PRAGMA integrity_check").fetchall() == [("ok",)]


@pytest.mark.slow
@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGINT])
def test_contact_planner_stops_promptly_in_the_middle_of_accumulation(harness, grid_file, tmp_path, stop_signal):
    """The to_server dies mid-solve, then the contact_planner gets a stop signal while its trial waits
    on that answer: it ends in seconds, not after the request's timeout, committed trials intact."""
    db = tmp_path / "experience.sqlite"
    key = ExperienceKey.of(ROBOT, load_grid(grid_file("case1")))
    start_planning_stack(harness, StackOptions(grid_file("case1"), db, servers=1, start_timeout_s=300.0,
                                               contact_planner_parameters=PLANNER_PARAMETERS))
    run_until_feedback(harness, FIRST_GOAL_TRIALS, 1, timeout_s=600.0)
    planner = next(p for p in harness.processes if p.name == "contact_planner")
    server = next(p for p in harness.processes if p.name.startswith("to_server"))
    server.send_signal(signal.SIGKILL)
    server.process.wait(10.0)
    planner.send_signal(stop_signal)
    planner.process.wait(15.0)  # raises TimeoutExpired if the unanswered solve holds the node up
    trials, _ = committed(db, key)
    assert [t["index"] for t in trials] == list(range(len(trials))) and trials
    with closing(sqlite3.connect(db)) as raw:
        assert raw.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
