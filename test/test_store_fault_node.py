"""Issue #21 over DDS: the contact planner on an experience store that is full or read-only.

The real contact planner, grid_map and torso_planner, with the fake TO server of
test/support/fake_to_server.py (a trial reaches the goal in seconds), on a store that already
holds a plan (test/support/stored_plan.py). The store is full (``experience_db_max_mb`` caps it
at the size it has: SQLite answers SQLITE_FULL, as on a full disk) or its file or directory is read-only.
An accumulation is aborted with a message naming the store and reports no trial, a re-plan
is answered STORE_ERROR naming it, the stored plan is still served, and the file holds
exactly what it held, sound.
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import pytest

from rebar_planner.core.grid import load_grid
from rebar_planner.pipeline import accumulate
from test.support.stored_plan import seed_store
from test.test_contact_planner_node import plan
from test.test_store_faults import counts, integrity, read_only

pytest.importorskip("rebar_msgs_py.srv")
from rebar_msgs_py.srv import PlanTraversal

FAKE_TO_SERVER = Path(__file__).parent / "support" / "fake_to_server.py"
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def harness(tmp_path):
    """A harness whose nodes run this source tree (PYTHONPATH), not an installed copy that may be older."""
    from rebar_planner.harness import Harness

    with Harness(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(REPO)}) as h:
        yield h


def start_stack(harness, grid_file, db: Path, parameters: dict) -> None:
    harness.start("grid_map", parameters={"grid_file": str(grid_file("case1"))}, ready_service="/grid_map/load_grid")
    harness.start("torso_planner", ready_topic="/torso_path")
    service = "/fake_to/solve_transition"
    harness.start_command([sys.executable, str(FAKE_TO_SERVER), service, "--delay-s", "0.05"], "fake_to",
                          ready_service=service, timeout_s=60.0)
    harness.start("contact_planner", parameters={"experience_db": str(db), **parameters}, ready_service="/plan",
                  timeout_s=120.0)


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["disk_full", "read_only_file", "read_only_directory"])
def test_a_store_that_refuses_writes_fails_the_trial_by_name_and_still_serves_plans(harness, grid_file, tmp_path,
                                                                                  fault):
    db = tmp_path / "store" / "exp.sqlite"
    db.parent.mkdir()
    seed_store(db, load_grid(grid_file("case1")))
    before = counts(db)
    reason = "disk full" if fault == "disk_full" else "read-only"
    parameters = {"experience_db_max_mb": db.stat().st_size / 1e6} if fault == "disk_full" else {}
    fixed = {"read_only_file": db, "read_only_directory": db.parent}.get(fault)
    assert not db.with_name("exp.sqlite-wal").exists()  # closed cleanly: nothing in the directory to write into
    with read_only(fixed) if fixed is not None else contextlib.nullcontext():
        start_stack(harness, grid_file, db, parameters)
        harness.spin_until(lambda: plan(harness, use_grid_poses=True, use_torso_path=True).status
                           != PlanTraversal.Response.NO_GRID, 60.0, "the grid and torso path at the planner")

        reports: list[dict] = []
        summary = accumulate(harness, trials=3, seed=0, use_torso_path=True, on_report=reports.append,
                             timeout_s=180.0)
        assert not summary["success"] and not summary["stopped_by_time_budget"], summary
        assert str(db) in summary["message"] and reason in summary["message"], summary
        assert "trial not recorded" in summary["message"], summary
        assert reports == []  # the trial that could not be kept was not reported either

        replan = plan(harness, use_grid_poses=True, use_torso_path=False, timeout=120.0)  # no stored plan for it
        assert replan.status == PlanTraversal.Response.STORE_ERROR, (replan.status, replan.message)
        assert not replan.success and str(db) in replan.message and reason in replan.message

        lookup = plan(harness, use_grid_poses=True, use_torso_path=True)  # the seeded plan
        assert lookup.success and lookup.status == PlanTraversal.Response.OK, lookup.message
        assert "stored plan" in lookup.message
        planner = next(p for p in harness.processes if p.name == "contact_planner")
        assert planner.alive(), planner.log()
        for process in list(harness.processes):
            harness.stop(process)
    assert counts(db) == before
    assert integrity(db) == "ok"
