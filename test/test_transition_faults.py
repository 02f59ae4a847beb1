"""Issue #21: a TO server killed (SIGKILL) in the middle of a solve costs the trial nothing but time.

The contact planner is the real node process; the two SolveTransition servers are test peers
(test/support/fake_to_server.py) that answer a standing-still success, so that the kill lands
on a call only the killed server holds: ``victim`` answers its first request at once and hangs
on its second, ``worker`` answers every request after 0.5 s, so the second transition finds
the worker still busy with the first and goes to the victim alone. The victim is killed while
it hangs. The planner notices that its server left the graph (the DDS lease, about 20 s),
moves the transition to the worker, and the trial reaches the goal with no TO failure
recorded: without that handling the call waits out ``transition_timeout`` and the
accumulation aborts with no trial.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore
from rebar_planner.core.grid import load_grid
from rebar_planner.pipeline import accumulate

FAKE = Path(__file__).parent / "support" / "fake_to_server.py"
TRANSITION_TIMEOUT_S = 240.0  # longer than the test waits: only the loss handling can save the trial


def start_fake(harness, name: str, *options: str):
    service = f"/{name}/solve_transition"
    return harness.start_command([sys.executable, str(FAKE), service, *options], name, ready_service=service,
                                 timeout_s=60.0)


def kill_when_hanging(process, timeout_s: float) -> threading.Thread:
    """A thread that SIGKILLs ``process`` once its log says it hangs on a request."""
    def watch() -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if "hanging on request" in process.log():
                process.send_signal(signal.SIGKILL)
                return
            time.sleep(0.05)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


@pytest.mark.slow
def test_a_to_server_killed_mid_solve_is_retried_elsewhere_and_recorded_honestly(harness, grid_file, tmp_path):
    db = tmp_path / "exp.sqlite"
    harness.start("grid_map", parameters={"grid_file": str(grid_file("case1"))}, ready_service="/grid_map/load_grid")
    harness.start("torso_planner", ready_topic="/torso_path")
    victim = start_fake(harness, "victim", "--delay-s", "0.0", "--hang-from", "2")
    worker = start_fake(harness, "worker", "--delay-s", "0.5")
    planner = harness.start("contact_planner", parameters={"experience_db": str(db),
                                                           "transition_timeout": TRANSITION_TIMEOUT_S},
                            ready_service="/plan", timeout_s=120.0)
    killer = kill_when_hanging(victim, timeout_s=120.0)
    reports: list[dict] = []
    summary = accumulate(harness, trials=1, seed=0, use_torso_path=True, on_report=reports.append, timeout_s=120.0,
                         cancel_grace_s=30.0)
    killer.join(timeout=1.0)

    assert not victim.alive(), f"the victim never hung on a request; its log:\n{victim.log()}"
    assert "hanging on request 2" in victim.log()
    assert not summary["stopped_by_time_budget"], summary
    assert summary["trials_completed"] == 1 and summary["success"], (summary, planner.log())
    assert len(reports) == 1 and reports[0]["reached_goal"], reports
    assert reports[0]["subproblems"]["failed"] == 0
    assert "left the graph before answering" in planner.log()
    assert "request" in worker.log()

    key = ExperienceKey.of("go1", load_grid(grid_file("case1")))
    with ExperienceStore(db) as store:
        updates = store.updates(key)
        trials = store.trials(key, "torso")
    assert len(trials) == 1 and trials[0]["reached_goal"]
    assert updates and all(u.cost == 1.0 for u in updates), [u.cost for u in updates]  # no +inf: no TO failure
    assert len(updates) == trials[0]["lead_length"]  # the killed call left no attempt of its own
