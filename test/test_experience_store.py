"""The SQLite experience store: persistence, crash safety, trial records, JSON export/import."""

from __future__ import annotations

import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.experience import Experience, ExperienceParameters
from rebar_planner.core.experience_store import (
    SCHEMA_VERSION,
    ExperienceKey,
    ExperienceStore,
    ExperienceStoreError,
    StoredPlan,
    TrialExistsError,
)
from rebar_planner.core.grid import load_grid
from rebar_planner.core.modes import Mode, ModeFamily

ROOT = Path(__file__).resolve().parents[1]
CASE1 = ROOT / "config" / "grids" / "case1.yaml"
CASE2 = ROOT / "config" / "grids" / "case2.yaml"
SOURCE = ModeFamily((("FR", 4), ("RL", 6), ("RR", 4)), "FL")
DESTINATION = ModeFamily((("FL", 6), ("FR", 4), ("RL", 6)), "RR")


def attempt(rng: np.random.Generator) -> tuple[Mode, Mode, float]:
    cost = float(rng.choice([math.inf, rng.uniform(0.0, 300.0)]))
    return Mode(SOURCE, tuple(rng.random(3))), Mode(DESTINATION, tuple(rng.random(3))), cost


@pytest.fixture
def grid():
    return load_grid(CASE1)


def test_experience_survives_a_restart_and_replays_identically(tmp_path, grid):
    rng = np.random.default_rng(0)
    live = Experience()
    key = ExperienceKey.of("go1", grid)
    with ExperienceStore(tmp_path / "exp.db") as store:
        for _ in range(15):
            s, d, c = attempt(rng)
            store.record_update(key, s, d, c)
            live.update(s, d, c)
    with ExperienceStore(tmp_path / "exp.db") as store:
        assert store.schema_version == SCHEMA_VERSION
        stored = store.updates(key)
        loaded = store.load(grid, "go1", ExperienceParameters(prior="uniform"))  # the live one's (it has no grid)
    assert [u.cost for u in stored] == [a.cost for a in live.attempts]
    assert any(math.isinf(u.cost) for u in stored)
    q_s, q_d = rng.random((30, 3)), rng.random((30, 3))
    np.testing.assert_array_equal(loaded.edge_weight(SOURCE, DESTINATION, q_s, q_d),
                                  live.edge_weight(SOURCE, DESTINATION, q_s, q_d))


def test_experience_is_keyed_by_robot_and_grid(tmp_path, grid):
    rng = np.random.default_rng(1)
    other_grid = load_grid(CASE2)
    with ExperienceStore(tmp_path / "exp.db") as store:
        store.record_update(ExperienceKey.of("go1", grid), *attempt(rng))
        store.record_update(ExperienceKey.of("go1", other_grid), *attempt(rng))
        store.record_update(ExperienceKey.of("a1", grid), *attempt(rng))
        store.record_update(ExperienceKey.of("go1", grid), *attempt(rng))
        assert len(store.load(grid, "go1").attempts) == 2
        assert len(store.load(other_grid, "go1").attempts) == 1
        assert len(store.load(grid, "spot").attempts) == 0
        info = store.info()
    assert {(e["robot"], e["grid_name"], e["attempts"]) for e in info["experiences"]} == {
        ("go1", grid.name, 2), ("go1", other_grid.name, 1), ("a1", grid.name, 1)}


def test_replay_uses_the_current_parameters(tmp_path, grid):
    key = ExperienceKey.of("go1", grid)
    s, d = Mode(SOURCE, (0.2, 0.2, 0.2)), Mode(DESTINATION, (0.3, 0.2, 0.2))
    with ExperienceStore(tmp_path / "exp.db") as store:
        store.record_update(key, s, d, math.inf)
        wide = store.load(grid, "go1", ExperienceParameters(penalty_w1=3.0))
        narrow = store.load(grid, "go1")
    assert wide.attempts[0].penalty == 3.0 and narrow.attempts[0].penalty == 1.0


def test_trials_are_unique_append_only_and_committed_with_their_updates(tmp_path, grid):
    rng = np.random.default_rng(2)
    key = ExperienceKey.of("go1", grid)
    with ExperienceStore(tmp_path / "exp.db") as store:
        assert store.next_trial_index(key, "run-a") == 0
        ids = store.record_trial(key, "run-a", {"index": 0, "reached_goal": False}, [attempt(rng), attempt(rng)])
        assert len(ids) == 2
        store.record_trial(key, "run-b", {"index": 0, "reached_goal": True}, [attempt(rng)])
        with pytest.raises(TrialExistsError, match="trial 0 of run 'run-a'"):
            store.record_trial(key, "run-a", {"index": 0, "reached_goal": True}, [attempt(rng)])
        assert len(store.updates(key)) == 3  # the refused trial wrote none of its updates
        assert store.next_trial_index(key, "run-a") == 1
        assert store.trials(key, "run-a") == [{"index": 0, "reached_goal": False}]
        with pytest.raises(sqlite3.DatabaseError, match="append-only"):
            store._db.execute("UPDATE trials SET record = '{}'")
        with pytest.raises(sqlite3.DatabaseError, match="append-only"):
            store._db.execute("DELETE FROM trials")
        assert [u.trial_index for u in store.updates(key)] == [0, 0, 0]


def test_a_cost_that_is_nan_or_negative_is_refused(tmp_path, grid):
    s, d = Mode(SOURCE, (0.2, 0.2, 0.2)), Mode(DESTINATION, (0.3, 0.2, 0.2))
    with ExperienceStore(tmp_path / "exp.db") as store:
        for bad in (math.nan, -1.0):
            with pytest.raises(ValueError, match="cost"):
                store.record_update(ExperienceKey.of("go1", grid), s, d, bad)
        assert store.update_ids() == []


def test_a_goal_trial_keeps_its_plan_and_the_cheapest_answers_its_query(tmp_path, grid):
    rng = np.random.default_rng(5)
    key = ExperienceKey.of("go1", grid)
    path = tmp_path / "exp.db"

    def plan(query: str, cost: float) -> StoredPlan:
        return StoredPlan(query, cost, {"modes": [cost]}, bytes(range(256)) * 4)

    with ExperienceStore(path) as store:
        assert store.best_plan(key, "q") is None
        store.record_trial(key, "run", {"index": 0, "reached_goal": True}, [attempt(rng)], plan("q", 5.0))
        store.record_trial(key, "run", {"index": 1, "reached_goal": True}, [attempt(rng)], plan("q", 3.0))
        store.record_trial(key, "run", {"index": 2, "reached_goal": True}, [attempt(rng)], plan("other", 1.0))
        with pytest.raises(TrialExistsError):  # refused whole: neither its updates nor its plan are written
            store.record_trial(key, "run", {"index": 1, "reached_goal": True}, [attempt(rng)], plan("q", 0.5))
    with ExperienceStore(path) as store:
        assert store.best_plan(key, "q") == StoredPlan("q", 3.0, {"modes": [3.0]}, bytes(range(256)) * 4, "run", 1)
        assert store.best_plan(key, "other").cost == 1.0
        assert store.best_plan(ExperienceKey("go1", "another grid"), "q") is None
        assert len(store.updates(key)) == 3


def test_a_version_1_store_gains_the_plans_table(tmp_path, grid):
    path = tmp_path / "exp.db"
    ExperienceStore(path).close()
    db = sqlite3.connect(path)
    db.execute("DROP TABLE plans")
    db.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    db.commit()
    db.close()
    with ExperienceStore(path) as store:
        assert store.schema_version == SCHEMA_VERSION == 2
        key = ExperienceKey.of("go1", grid)
        store.record_trial(key, "run", {"index": 0, "reached_goal": True}, [], StoredPlan("q", 1.0, {}, b"x"))
        assert store.best_plan(key, "q").trial_index == 0


def test_a_newer_schema_is_refused(tmp_path):
    path = tmp_path / "exp.db"
    ExperienceStore(path).close()
    db = sqlite3.connect(path)
    db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION + 1),))
    db.commit()
    db.close()
    with pytest.raises(ExperienceStoreError, match="newer"):
        ExperienceStore(path)


def test_export_and_import_round_trip_without_duplicates(tmp_path, grid):
    rng = np.random.default_rng(4)
    key = ExperienceKey.of("go1", grid)
    with ExperienceStore(tmp_path / "a.db") as store:
        for _ in range(4):
            store.record_update(key, *attempt(rng))
        store.record_trial(key, "default", {"index": 0, "path_cost": None}, [attempt(rng)])
        plan = StoredPlan("q", 2.5, {"modes": [1, 2]}, bytes(range(256)) * 3)
        store.record_trial(key, "default", {"index": 1, "path_cost": 2.5}, [attempt(rng)], plan)
        exported = store.export_json()
    text = json.dumps(exported, allow_nan=False)  # costs of +inf are written as null
    with ExperienceStore(tmp_path / "b.db") as store:
        assert store.import_json(json.loads(text)) == {"updates": 6, "trials": 2, "plans": 1}
        assert store.import_json(json.loads(text)) == {"updates": 0, "trials": 0, "plans": 0}
        assert store.export_json() == exported
        assert store.best_plan(key, "q") == StoredPlan("q", 2.5, {"modes": [1, 2]}, bytes(range(256)) * 3,
                                                       "default", 1)
        with pytest.raises(ExperienceStoreError, match="format"):
            store.import_json({"format": "something else"})
        with pytest.raises(ExperienceStoreError, match="malformed"):
            store.import_json({"format": exported["format"], "experiences": [{"robot": "go1"}]})
        broken = json.loads(text)
        scope = broken["experiences"][0]
        scope["trials"].append({"run": "default", "index": 9, "record": {"index": 9}})  # new, read before the plans
        scope["plans"][0].update(index=7, trajectory_npz_base64="not base64!")
        with pytest.raises(ExperienceStoreError, match="malformed"):
            store.import_json(broken)
        assert len(store.trials(key, "default")) == 2  # the refused import wrote nothing, not even trial 9


WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore
    from rebar_planner.core.modes import Mode, ModeFamily
    source = ModeFamily((("FR", 4), ("RL", 6), ("RR", 4)), "FL")
    destination = ModeFamily((("FL", 6), ("FR", 4), ("RL", 6)), "RR")
    rng = np.random.default_rng(int(sys.argv[2]))
    key = ExperienceKey("go1", "f" * 64, "crash-test")
    store = ExperienceStore(sys.argv[1])
    while True:
        uid = store.record_update(key, Mode(source, tuple(rng.random(3))), Mode(destination, tuple(rng.random(3))),
                                  float(rng.uniform(0, 100)))
        print(uid, flush=True)
""")


def test_kill_9_mid_write_loses_nothing_committed(tmp_path):
    path = tmp_path / "exp.db"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    printed: list[int] = []
    for round_ in range(2):  # the second writer also proves the store reopens and appends after a crash
        writer = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(round_)], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, env=env)
        try:
            for _ in range(40):
                line = writer.stdout.readline()
                assert line, f"writer ended early: {writer.stderr.read()}"
                printed.append(int(line))
        finally:
            writer.send_signal(signal.SIGKILL)
            rest, _ = writer.communicate(timeout=10)
        assert writer.returncode == -signal.SIGKILL
        printed.extend(int(x) for x in rest.split())
    with ExperienceStore(path) as store:
        assert store.integrity_check() == "ok"
        stored = store.update_ids()
    assert set(printed) <= set(stored)
    assert len(set(stored) - set(printed)) <= 2  # at most the one committed-but-unprinted update per kill
    assert len(printed) == len(set(printed)) >= 80


def test_rebar_experience_info_export_import(tmp_path, grid, capsys):
    from rebar_planner.cli import main

    rng = np.random.default_rng(5)
    key = ExperienceKey.of("go1", grid)
    with ExperienceStore(tmp_path / "a.db") as store:
        store.record_trial(key, "default", {"index": 0}, [attempt(rng) for _ in range(3)])
    assert main(["experience", "export", "--experience", str(tmp_path / "a.db"), "--out",
                 str(tmp_path / "out" / "exp.json")]) == 0
    assert main(["experience", "import", str(tmp_path / "out" / "exp.json"), "--experience",
                 str(tmp_path / "b.db")]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["updates"] == 3
    assert main(["experience", "info", "--json", "--experience", str(tmp_path / "b.db")]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["experiences"][0]["attempts"] == 3
    assert info["experiences"][0]["trials_by_run"] == {"default": 1}
    assert main(["experience", "info", "--experience", str(tmp_path / "b.db")]) == 0
    assert "robot go1, grid case1_low_obstacles" in capsys.readouterr().out
    # Failures exit 1 with a one-line reason.
    assert main(["experience", "info", "--experience", str(tmp_path / "missing.db")]) == 1
    assert "no experience database" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("{not json")
    assert main(["experience", "import", str(tmp_path / "bad.json"), "--experience", str(tmp_path / "b.db")]) == 1
    assert "not JSON" in capsys.readouterr().err
    (tmp_path / "junk.db").write_bytes(b"this is not an sqlite file" * 100)
    assert main(["experience", "info", "--experience", str(tmp_path / "junk.db")]) == 1
    assert "cannot open" in capsys.readouterr().err


def test_threads_and_a_second_connection_share_the_store(tmp_path, grid):
    key = ExperienceKey.of("go1", grid)
    path = tmp_path / "exp.db"
    with ExperienceStore(path) as store, ExperienceStore(path) as other:
        def write(seed: int, target: ExperienceStore) -> None:
            rng = np.random.default_rng(seed)
            for _ in range(10):
                target.record_update(key, *attempt(rng))

        threads = [threading.Thread(target=write, args=(i, store if i % 2 else other)) for i in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert len(store.updates(key)) == len(other.updates(key)) == 40


def test_lookups_read_while_a_write_transaction_is_open_and_from_many_threads(tmp_path, grid):
    """Issue #21: reads go through each thread's read-only connection (WAL), never behind the writer's lock."""
    rng = np.random.default_rng(3)
    key = ExperienceKey.of("go1", grid)
    with ExperienceStore(tmp_path / "exp.db") as store:
        store.record_trial(key, "run", {"index": 0}, [attempt(rng)], StoredPlan("q", 2.0, {"modes": []}, b"npz"))
        row = store.best_plan_id(key, "q")
        assert row is not None and store.best_plan(key, "q").id == row
        assert store.has_experience(key) and not store.has_experience(ExperienceKey("go1", "another grid"))
        in_transaction, release = threading.Event(), threading.Event()

        def hold_the_writer() -> None:  # a trial's commit that takes its time
            with store._transaction() as db:
                store._insert_update(db, key, *attempt(rng), "run", 1)
                in_transaction.set()
                release.wait(10.0)

        writer = threading.Thread(target=hold_the_writer)
        writer.start()
        assert in_transaction.wait(10.0)
        answers: list = []
        errors: list = []

        def look_up() -> None:
            try:
                for _ in range(20):
                    answers.append((store.best_plan(key, "q").cost, len(store.update_ids(key))))
            except Exception as exc:
                errors.append(exc)

        readers = [threading.Thread(target=look_up) for _ in range(8)]
        for t in readers:
            t.start()
        for t in readers:
            t.join(5.0)
        still_reading = any(t.is_alive() for t in readers)
        release.set()
        writer.join(10.0)
        assert not still_reading, "a lookup waited for the open write transaction"
        assert errors == []
        assert answers == [(2.0, 1)] * 160  # the last commit, not the open transaction's row
        assert len(store.update_ids(key)) == 2  # committed now, and visible to this thread's reader
    with pytest.raises(sqlite3.ProgrammingError):
        store.best_plan(key, "q")  # closed: every reader too
