"""Issue #21: the experience store on a full disk or a read-only file or directory.

A refused write raises ExperienceStoreWriteError naming the store and the reason, rolls the
whole trial back (its record, attempts and plan go in one transaction), and leaves the file
sound (``PRAGMA integrity_check``); a store that cannot be written still answers lookups.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.accumulate import AccumulateParameters, ExperienceAccumulator
from rebar_planner.core.experience_store import (
    ExperienceKey,
    ExperienceStore,
    ExperienceStoreWriteError,
    StoredPlan,
    write_failure,
)
from rebar_planner.core.grid import load_grid
from test.test_accumulate import CASE1, OutcomeTable, ToySearch, solved, table_for, walking_lead

BLOB_BYTES = 256 * 1024  # a plan's trajectory: far more than the pages a capped store has left


@pytest.fixture
def grid():
    return load_grid(CASE1)


def counts(path: Path) -> dict[str, int]:
    """Rows per table, read on a connection of its own (what another process would see). Not a read-only one: that
    would leave the -wal and -shm files behind, and a read-only directory holding them is no longer read-only for
    the store (SQLite writes into the existing files)."""
    with contextlib.closing(sqlite3.connect(path)) as db:
        return {t: db.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0] for t in ("trials", "updates", "plans")}


def integrity(path: Path) -> str:
    with contextlib.closing(sqlite3.connect(path)) as db:
        return db.execute("PRAGMA integrity_check").fetchone()[0]


def big_plan(rng: np.random.Generator, cost: float) -> StoredPlan:
    return StoredPlan("query", cost, {"modes": 3}, rng.bytes(BLOB_BYTES))


def seeded_store(path: Path, grid, trials: int = 2) -> ExperienceKey:
    """A store holding ``trials`` goal trials, each with two attempts and a small plan."""
    key = ExperienceKey.of("go1", grid)
    lead = walking_lead(2, 0.1)
    attempts = [(s, d, 5.0) for s, d in zip(lead.modes[:-1], lead.modes[1:], strict=True)]
    with ExperienceStore(path) as store:
        for i in range(trials):
            store.record_trial(key, "torso", {"index": i, "reached_goal": True}, attempts,
                               StoredPlan("query", 10.0 + i, {"modes": 3}, b"npz"))
    return key


def capped(path: Path) -> ExperienceStore:
    """The store reopened with its size capped at what it holds now plus two pages: SQLITE_FULL, as a full disk."""
    page_size = 4096
    return ExperienceStore(path, max_size_bytes=path.stat().st_size + 2 * page_size)


@contextlib.contextmanager
def read_only(path: Path) -> Iterator[None]:
    """``path`` (a file or a directory) cannot be written, also by root: chmod, or chattr +i for root."""
    if os.geteuid() != 0:
        mode = path.stat().st_mode
        path.chmod(mode & ~0o222)
        try:
            yield
        finally:
            path.chmod(mode)
        return
    if subprocess.run(["chattr", "+i", str(path)], capture_output=True).returncode != 0:
        pytest.skip(f"running as root and chattr +i is not supported on {path}'s file system")
    try:
        yield
    finally:
        subprocess.run(["chattr", "-i", str(path)], check=True)


def test_a_full_store_refuses_a_trial_whole_names_itself_and_stays_sound(tmp_path, grid):
    db = tmp_path / "exp.sqlite"
    key = seeded_store(db, grid)
    before = counts(db)
    lead = walking_lead(3, 0.2)
    attempts = [(s, d, 7.0) for s, d in zip(lead.modes[:-1], lead.modes[1:], strict=True)]
    with capped(db) as store:
        with pytest.raises(ExperienceStoreWriteError) as error:
            # The record and the attempts fit; the plan's blob does not: the failure lands mid-transaction.
            store.record_trial(key, "torso", {"index": 2, "reached_goal": True}, attempts,
                               big_plan(np.random.default_rng(0), 3.0))
        message = str(error.value)
        assert str(db) in message and "disk full" in message and "nothing of it was committed" in message
        assert store.next_trial_index(key, "torso") == 2  # the trial is not counted
        assert store.best_plan(key, "query").cost == 10.0  # the refused plan (cost 3) answers nothing
        # The store goes on: a write that fits still commits.
        store.record_trial(key, "torso", {"index": 2, "reached_goal": False}, attempts[:1])
    assert counts(db) == {"trials": before["trials"] + 1, "updates": before["updates"] + 1, "plans": before["plans"]}
    assert integrity(db) == "ok"


def test_an_accumulation_on_a_full_store_neither_counts_nor_learns_the_trial(tmp_path, grid):
    db = tmp_path / "exp.sqlite"
    key = seeded_store(db, grid)
    before = counts(db)
    lead = walking_lead(2, 0.1)
    table = OutcomeTable(table_for(lead, [solved(10.0, 0.5), solved(20.0, 0.7)]))
    reported = []
    rng = np.random.default_rng(1)
    with capped(db) as store:
        experience = store.load(grid, "go1")
        learned = len(experience.attempts)
        accumulator = ExperienceAccumulator(grid, experience, ToySearch([lead]), table,
                                            AccumulateParameters(run_name="torso"), store=store, key=key,
                                            on_trial=reported.append,
                                            plan_of=lambda trial: big_plan(rng, trial.record.path_cost))
        with pytest.raises(ExperienceStoreWriteError, match="disk full"):
            accumulator.run(5)
        assert len(table.calls) == 2  # the trial ran ...
        assert reported == [] and len(experience.attempts) == learned  # ... but was neither reported nor learned
        assert accumulator.next_index() == 2
    assert counts(db) == before
    assert integrity(db) == "ok"


@pytest.mark.parametrize("what", ["file", "directory"])
def test_a_read_only_store_answers_lookups_and_refuses_writes_by_name(tmp_path, grid, what):
    db = tmp_path / "store" / "exp.sqlite"
    db.parent.mkdir()
    key = seeded_store(db, grid)
    assert not (db.parent / "exp.sqlite-wal").exists()  # closed cleanly: a read-only directory cannot make one
    lead = walking_lead(2, 0.1)
    attempts = [(s, d, 5.0) for s, d in zip(lead.modes[:-1], lead.modes[1:], strict=True)]
    with read_only(db if what == "file" else db.parent), ExperienceStore(db) as store:
        assert store.next_trial_index(key, "torso") == 2
        assert store.best_plan(key, "query").cost == 10.0
        assert store.has_experience(key)
        with pytest.raises(ExperienceStoreWriteError) as error:
            store.record_trial(key, "torso", {"index": 2, "reached_goal": True}, attempts)
        assert str(db) in str(error.value) and "read-only" in str(error.value)
        with pytest.raises(ExperienceStoreWriteError):
            store.record_update(key, *attempts[0])
        assert store.integrity_check() == "ok"
    assert counts(db) == {"trials": 2, "updates": 4, "plans": 2}  # what seeded_store wrote, and nothing else
    assert integrity(db) == "ok"


def test_write_failures_are_told_apart_from_other_sqlite_errors():
    full = sqlite3.OperationalError("database or disk is full")
    assert write_failure(full) == "disk full"
    assert write_failure(sqlite3.OperationalError("attempt to write a readonly database")) == "read-only"
    assert write_failure(sqlite3.OperationalError('near "SELEC": syntax error')) is None


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tiny file system needs root (the capped store above "
                                              "gives the same SQLITE_FULL without it)")
def test_a_really_full_file_system_refuses_a_trial_whole(tmp_path, grid):
    mount = tmp_path / "tiny"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(mount)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (no CAP_SYS_ADMIN)")
    try:
        db = mount / "exp.sqlite"
        key = seeded_store(db, grid)
        lead = walking_lead(2, 0.1)
        attempts = [(s, d, 5.0) for s, d in zip(lead.modes[:-1], lead.modes[1:], strict=True)]
        rng = np.random.default_rng(2)
        committed = 2
        with ExperienceStore(db) as store:
            with pytest.raises(ExperienceStoreWriteError, match="disk full"):  # a few trials fit, then the disk is full
                for index in range(2, 40):
                    store.record_trial(key, "torso", {"index": index, "reached_goal": True}, attempts,
                                       StoredPlan("query", 1.0, {}, rng.bytes(64 * 1024)))
                    committed += 1
            assert store.next_trial_index(key, "torso") == committed
        assert counts(db) == {"trials": committed, "updates": 2 * committed, "plans": committed}
        assert integrity(db) == "ok"
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)
