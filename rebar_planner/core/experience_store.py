"""Persistent experience: an SQLite store of transition attempts and trial records (paper section V-B).

Experience belongs to one robot on one grid, so every row is keyed by the robot name and
the grid fingerprint (``RebarGrid.fingerprint()``). The store keeps the raw attempts (the
two modes and the cost J, NULL for +inf) and rebuilds the in-memory ``Experience`` by
replaying them in order, so a change of penalty parameters applies to old experience too.
Trial records of the accumulation loop are append-only and unique per robot, grid, run
name and trial index, which makes accumulation resumable. A trial that reached the goal can
keep its plan (the lead and its whole-body trajectory) in the same transaction, so that a
planning request answers with it instead of solving every transition again. The database runs in WAL mode
with one transaction per update (or per trial with its updates): a crash loses nothing
that was committed.

A store is thread-safe: writes go through one connection under a lock, reads through a
read-only connection of the reading thread's own, so that lookups run concurrently with each
other and with a writer (WAL lets readers see the last commit while a transaction is open).

A write that the disk refuses (a read-only file or directory, a full disk, an I/O error) raises
``ExperienceStoreWriteError`` naming the store and the reason, and leaves nothing of it behind:
its transaction is rolled back whole. A store whose file can be read but not written opens
read-only: lookups work, every write raises. ``max_size_bytes`` caps the file (SQLite's
``max_page_count``): a write beyond it fails as a full disk does (SQLITE_FULL).
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rebar_planner.core.experience import Experience, ExperienceParameters, mode_from_dict, mode_to_dict
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import Mode

SCHEMA_VERSION = 2  # 2: the plans table
EXPORT_FORMAT = "rebar_planner.experience"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS scopes (
    robot TEXT NOT NULL, grid TEXT NOT NULL, grid_name TEXT NOT NULL DEFAULT '',
    created_unix_s REAL NOT NULL, PRIMARY KEY (robot, grid));
CREATE TABLE IF NOT EXISTS updates (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    uid TEXT NOT NULL UNIQUE,
    robot TEXT NOT NULL, grid TEXT NOT NULL,
    source TEXT NOT NULL, destination TEXT NOT NULL,
    cost REAL,                 -- J; NULL means +inf (failed contact projection)
    run TEXT, trial_index INTEGER,
    created_unix_s REAL NOT NULL,
    FOREIGN KEY (robot, grid) REFERENCES scopes (robot, grid));
CREATE INDEX IF NOT EXISTS updates_by_scope ON updates (robot, grid, id);
CREATE TABLE IF NOT EXISTS trials (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    robot TEXT NOT NULL, grid TEXT NOT NULL, run TEXT NOT NULL, trial_index INTEGER NOT NULL,
    record TEXT NOT NULL, created_unix_s REAL NOT NULL,
    UNIQUE (robot, grid, run, trial_index),
    FOREIGN KEY (robot, grid) REFERENCES scopes (robot, grid));
CREATE TABLE IF NOT EXISTS plans (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    robot TEXT NOT NULL, grid TEXT NOT NULL,
    query TEXT NOT NULL,       -- the request it answers (the caller's canonical JSON: start, goal, ...)
    run TEXT NOT NULL, trial_index INTEGER NOT NULL,
    cost REAL NOT NULL,        -- path cost, the sum of its transitions' J
    lead TEXT NOT NULL,        -- JSON, the caller's form
    trajectory BLOB NOT NULL,  -- WholeBodyTrajectory.save_npz bytes
    created_unix_s REAL NOT NULL,
    UNIQUE (robot, grid, run, trial_index),
    FOREIGN KEY (robot, grid) REFERENCES scopes (robot, grid));
CREATE INDEX IF NOT EXISTS plans_by_query ON plans (robot, grid, query, cost);
CREATE TRIGGER IF NOT EXISTS trials_no_update BEFORE UPDATE ON trials
    BEGIN SELECT RAISE(ABORT, 'trial records are append-only'); END;
CREATE TRIGGER IF NOT EXISTS trials_no_delete BEFORE DELETE ON trials
    BEGIN SELECT RAISE(ABORT, 'trial records are append-only'); END;
"""


class ExperienceStoreError(RuntimeError):
    """The experience database cannot be used (wrong schema version, malformed import)."""


class ExperienceStoreWriteError(ExperienceStoreError):
    """A write was refused by the disk (read-only, full, I/O error); nothing of it was committed."""


# SQLite's primary result codes for a write the file system refuses, and how an error message names them.
_WRITE_FAILURES = {"SQLITE_FULL": "disk full", "SQLITE_READONLY": "read-only", "SQLITE_CANTOPEN": "cannot open",
                   "SQLITE_IOERR": "I/O error", "SQLITE_BUSY": "locked by another writer",
                   "SQLITE_PERM": "permission denied"}


def write_failure(exc: sqlite3.Error) -> str | None:
    """What kind of refused write ``exc`` is ('disk full', 'read-only', ...), or None for any other error."""
    name = getattr(exc, "sqlite_errorname", "") or ""
    for code, reason in _WRITE_FAILURES.items():
        if name == code or name.startswith(code + "_"):
            return reason
    text = str(exc).lower()  # Python < 3.11 has no sqlite_errorname
    for needle, reason in (("disk is full", "disk full"), ("readonly", "read-only"), ("unable to open", "cannot open"),
                           ("disk i/o", "I/O error")):
        if needle in text:
            return reason
    return None


class TrialExistsError(ExperienceStoreError):
    """A trial with this robot, grid, run and index is already committed."""


@dataclass(frozen=True)
class ExperienceKey:
    """Whose experience: a robot name and a grid fingerprint."""

    robot: str
    grid: str
    grid_name: str = ""

    @classmethod
    def of(cls, robot: str, grid: RebarGrid) -> ExperienceKey:
        return cls(robot, grid.fingerprint(), grid.name)


@dataclass(frozen=True)
class StoredUpdate:
    """One committed transition attempt."""

    id: int
    source: Mode
    destination: Mode
    cost: float  # J, +inf for a failed projection
    run: str | None
    trial_index: int | None


def _cost_to_sql(cost: float) -> float | None:
    cost = float(cost)
    if math.isnan(cost) or cost < 0.0:
        raise ValueError(f"a transition cost must be >= 0 or +inf, got {cost!r}")
    return None if math.isinf(cost) else cost


def _cost_from_sql(value: float | None) -> float:
    return math.inf if value is None else float(value)


@dataclass(frozen=True)
class StoredPlan:
    """A plan that reached the goal in a trial, kept so that planning can answer without re-solving."""

    query: str  # the request it answers: the caller's canonical JSON (start, goal, torso-path use)
    cost: float  # path cost, the sum of its transitions' J
    lead: dict[str, Any]  # the executed lead, JSON-ready, in the caller's form
    trajectory: bytes  # WholeBodyTrajectory.save_npz bytes
    run: str = ""
    trial_index: int = -1
    id: int = field(default=-1, compare=False)  # its row in the store (-1: not stored yet)


class ExperienceStore:
    """An SQLite experience database (WAL mode); use as a context manager or call ``close()``."""

    def __init__(self, path: str | Path, synchronous: str = "FULL", busy_timeout_s: float = 10.0,
                 max_size_bytes: int = 0) -> None:
        if synchronous.upper() not in ("NORMAL", "FULL", "EXTRA"):
            raise ValueError(f"synchronous must be NORMAL, FULL or EXTRA, got {synchronous!r}")
        if max_size_bytes < 0:
            raise ValueError(f"max_size_bytes must be >= 0 (0: no cap), got {max_size_bytes}")
        self.path = Path(path)
        self._busy_timeout_s = busy_timeout_s
        # The readers: one read-only connection per reading thread, opened on its first read.
        self._local = threading.local()
        self._readers: list[sqlite3.Connection] = []
        self._readers_lock = threading.Lock()
        self._closed = False
        self._lock = threading.RLock()
        self._reader_options = "mode=ro"
        self.read_only_reason: str | None = None  # why the store opened read-only (None: writable)
        # The writer: one connection, shared by the caller's threads (a ROS executor's, say) under a lock.
        self._db: sqlite3.Connection | None = None
        try:
            self._db = sqlite3.connect(self.path, timeout=busy_timeout_s, isolation_level=None,
                                       check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={synchronous.upper()}")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._migrate()
        except (sqlite3.OperationalError, ExperienceStoreWriteError) as exc:
            if self._db is not None:
                self._db.close()
                self._db = None
            reason = write_failure(exc) if isinstance(exc, sqlite3.Error) else str(exc)
            if reason is None or not self.path.is_file():
                raise ExperienceStoreError(f"experience store {self.path}: cannot open it ({exc})") from None
            self._open_read_only(f"{reason}: {exc}")
        except BaseException:
            if self._db is not None:
                self._db.close()
            raise
        if max_size_bytes and self._db is not None:
            page_size = int(self._db.execute("PRAGMA page_size").fetchone()[0])
            self._db.execute(f"PRAGMA max_page_count={max(1, max_size_bytes // page_size)}")

    def _open_read_only(self, reason: str) -> None:
        """Serve reads only: the file (or its directory) cannot be written. A read-only directory cannot hold
        WAL's -shm file, so the readers open the file as immutable then (nobody can write it either)."""
        self.read_only_reason = reason
        try:
            self._reader().execute("SELECT 1 FROM meta").fetchall()
        except sqlite3.OperationalError:
            self._close_readers()
            self._local = threading.local()
            self._reader_options = "mode=ro&immutable=1"
        try:
            version = self.schema_version
        except sqlite3.Error as exc:
            raise ExperienceStoreError(f"experience store {self.path}: read-only ({reason}) and unreadable: "
                                       f"{exc}") from None
        if version > SCHEMA_VERSION:
            raise ExperienceStoreError(f"{self.path}: schema version {version} is newer than this program's "
                                       f"{SCHEMA_VERSION}")

    @property
    def writable(self) -> bool:
        """Whether the store opened for writing (a write may still fail: a full disk)."""
        return self._db is not None

    def __enter__(self) -> ExperienceStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the writer and every thread's reader."""
        with self._readers_lock:
            self._closed = True
        self._close_readers()
        if self._db is not None:
            self._db.close()

    def _close_readers(self) -> None:
        with self._readers_lock:
            readers, self._readers = self._readers, []
        for reader in readers:
            reader.close()

    @contextmanager
    def _transaction(self, mode: str = "IMMEDIATE") -> Iterator[sqlite3.Connection]:
        """One transaction: IMMEDIATE takes the write lock at once; DEFERRED gives a read snapshot.

        A write the disk refuses raises ExperienceStoreWriteError, after the whole transaction is rolled back
        (SQLite may have rolled it back itself: a full disk does).
        """
        if self._db is None:
            raise ExperienceStoreWriteError(f"experience store {self.path} is read-only ({self.read_only_reason}): "
                                            f"nothing was written")
        with self._lock:
            try:
                self._db.execute(f"BEGIN {mode}")
                self._local.in_transaction = True
                try:
                    yield self._db
                    self._db.execute("COMMIT")
                except BaseException:
                    if self._db.in_transaction:
                        self._db.execute("ROLLBACK")
                    raise
                finally:
                    self._local.in_transaction = False
            except sqlite3.OperationalError as exc:
                reason = write_failure(exc)
                if reason is None:
                    raise
                raise ExperienceStoreWriteError(f"experience store {self.path}: write failed ({reason}: {exc}); "
                                                f"nothing of it was committed") from None

    def _query(self, sql: str, parameters: tuple = ()) -> list[tuple]:
        """Rows of a read: in this thread's open transaction if there is one, else on its read-only connection."""
        if getattr(self._local, "in_transaction", False):
            return self._db.execute(sql, parameters).fetchall()
        return self._reader().execute(sql, parameters).fetchall()

    def _reader(self) -> sqlite3.Connection:
        """This thread's read-only connection (WAL: it never waits for the writer, nor the writer for it)."""
        reader = getattr(self._local, "reader", None)
        if reader is None:
            uri = f"{self.path.resolve().as_uri()}?{self._reader_options}"
            reader = sqlite3.connect(uri, uri=True, timeout=self._busy_timeout_s, isolation_level=None,
                                     check_same_thread=False)
            with self._readers_lock:
                if self._closed:
                    reader.close()
                    raise sqlite3.ProgrammingError("Cannot operate on a closed database.")
                self._readers.append(reader)
            self._local.reader = reader
        return reader

    def _migrate(self) -> None:
        self._db.executescript("BEGIN IMMEDIATE;" + _SCHEMA + "COMMIT;")  # executescript commits by itself
        with self._transaction() as db:
            row = db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
            if row is None:
                db.execute("INSERT INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
            elif int(row[0]) > SCHEMA_VERSION:
                raise ExperienceStoreError(f"{self.path}: schema version {row[0]} is newer than this program's "
                                           f"{SCHEMA_VERSION}")
            elif int(row[0]) < SCHEMA_VERSION:  # 1 -> 2 only adds the plans table, created above
                db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))

    @property
    def schema_version(self) -> int:
        return int(self._query("SELECT value FROM meta WHERE key = 'schema_version'")[0][0])

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check``: 'ok' for a sound file."""
        return str(self._query("PRAGMA integrity_check")[0][0])

    # ------------------------------------------------------------------------- writing

    def _ensure_scope(self, db: sqlite3.Connection, key: ExperienceKey) -> None:
        db.execute("INSERT OR IGNORE INTO scopes VALUES (?, ?, ?, ?)",
                   (key.robot, key.grid, key.grid_name, time.time()))

    def _insert_update(self, db: sqlite3.Connection, key: ExperienceKey, source: Mode, destination: Mode,
                       cost: float, run: str | None, trial_index: int | None, uid: str | None = None) -> int:
        cursor = db.execute(
            "INSERT INTO updates (uid, robot, grid, source, destination, cost, run, trial_index, created_unix_s) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (uid or uuid.uuid4().hex, key.robot, key.grid, json.dumps(mode_to_dict(source)),
             json.dumps(mode_to_dict(destination)), _cost_to_sql(cost), run, trial_index, time.time()))
        return int(cursor.lastrowid)

    def _insert_plan(self, db: sqlite3.Connection, key: ExperienceKey, plan: StoredPlan, run: str, trial_index: int,
                     or_ignore: bool = False) -> int:
        """Insert ``plan`` as the plan of trial ``trial_index`` of ``run``; returns the rows written (0 or 1)."""
        cursor = db.execute(
            f"INSERT {'OR IGNORE ' if or_ignore else ''}INTO plans (robot, grid, query, run, trial_index, cost, "
            "lead, trajectory, created_unix_s) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (key.robot, key.grid, plan.query, run, trial_index, float(plan.cost),
             json.dumps(plan.lead, allow_nan=False), sqlite3.Binary(plan.trajectory), time.time()))
        return cursor.rowcount

    def record_update(self, key: ExperienceKey, source: Mode, destination: Mode, cost: float) -> int:
        """Commit one attempt (its own transaction); returns its id once it is durable."""
        with self._transaction() as db:
            self._ensure_scope(db, key)
            return self._insert_update(db, key, source, destination, cost, None, None)

    def record_trial(self, key: ExperienceKey, run: str, record: dict[str, Any],
                     attempts: Iterable[tuple[Mode, Mode, float]], plan: StoredPlan | None = None) -> list[int]:
        """Commit a trial record together with its attempts and, if given, its plan, in one transaction.

        ``record["index"]`` is the trial index; a second commit of the same index raises
        ``TrialExistsError`` and writes nothing. Returns the attempts' update ids.
        """
        index = int(record["index"])
        try:
            with self._transaction() as db:
                self._ensure_scope(db, key)
                db.execute("INSERT INTO trials (robot, grid, run, trial_index, record, created_unix_s) "
                           "VALUES (?, ?, ?, ?, ?, ?)",
                           (key.robot, key.grid, run, index, json.dumps(record, allow_nan=False), time.time()))
                if plan is not None:
                    self._insert_plan(db, key, plan, run, index)
                return [self._insert_update(db, key, s, d, c, run, index) for s, d, c in attempts]
        except sqlite3.IntegrityError as exc:
            if "UNIQUE" in str(exc):
                raise TrialExistsError(f"trial {index} of run {run!r} is already committed for robot "
                                       f"{key.robot!r} on grid {key.grid[:12]}") from None
            raise

    # ------------------------------------------------------------------------- reading

    def updates(self, key: ExperienceKey) -> list[StoredUpdate]:
        """Every committed attempt of this robot on this grid, in commit order."""
        rows = self._query("SELECT id, source, destination, cost, run, trial_index FROM updates "
                                "WHERE robot = ? AND grid = ? ORDER BY id", (key.robot, key.grid))
        return [StoredUpdate(i, mode_from_dict(json.loads(s)), mode_from_dict(json.loads(d)), _cost_from_sql(c), r, t)
                for i, s, d, c, r, t in rows]

    def update_ids(self, key: ExperienceKey | None = None) -> list[int]:
        if key is None:
            return [r[0] for r in self._query("SELECT id FROM updates ORDER BY id")]
        return [r[0] for r in self._query("SELECT id FROM updates WHERE robot = ? AND grid = ? ORDER BY id",
                                               (key.robot, key.grid))]

    def load_experience(self, key: ExperienceKey, experience: Experience) -> Experience:
        """Replay every stored attempt of ``key`` into ``experience`` (built with its prior) and return it."""
        for u in self.updates(key):
            experience.update(u.source, u.destination, u.cost)
        return experience

    def load(self, grid: RebarGrid, robot: str, params: ExperienceParameters | None = None,
             nominal_foot_offsets_m: np.ndarray | None = None) -> Experience:
        """The experience of ``robot`` on ``grid``: the prior ``params`` names, plus every stored attempt."""
        return self.load_experience(ExperienceKey.of(robot, grid),
                                    Experience.for_grid(grid, params or ExperienceParameters(), nominal_foot_offsets_m))

    def trials(self, key: ExperienceKey, run: str) -> list[dict[str, Any]]:
        """The committed trial records of one run, by trial index."""
        rows = self._query("SELECT record FROM trials WHERE robot = ? AND grid = ? AND run = ? "
                                "ORDER BY trial_index", (key.robot, key.grid, run))
        return [json.loads(r[0]) for r in rows]

    def has_experience(self, key: ExperienceKey) -> bool:
        """Whether any attempt of this robot on this grid is stored (one indexed row, not the whole list)."""
        return bool(self._query("SELECT EXISTS (SELECT 1 FROM updates WHERE robot = ? AND grid = ?)",
                                (key.robot, key.grid))[0][0])

    def best_plan_id(self, key: ExperienceKey, query: str) -> int | None:
        """The row id of ``best_plan(key, query)`` without reading the plan (None: there is none)."""
        rows = self._query("SELECT id FROM plans WHERE robot = ? AND grid = ? AND query = ? ORDER BY cost, id LIMIT 1",
                           (key.robot, key.grid, query))
        return int(rows[0][0]) if rows else None

    def best_plan(self, key: ExperienceKey, query: str) -> StoredPlan | None:
        """The lowest-cost stored plan that answers ``query`` (None: no trial has reached that goal)."""
        rows = self._query("SELECT query, cost, lead, trajectory, run, trial_index, id FROM plans "
                           "WHERE robot = ? AND grid = ? AND query = ? ORDER BY cost, id LIMIT 1",
                           (key.robot, key.grid, query))
        if not rows:
            return None
        q, cost, lead, trajectory, run, index, row = rows[0]
        return StoredPlan(q, float(cost), json.loads(lead), bytes(trajectory), run, int(index), int(row))

    def next_trial_index(self, key: ExperienceKey, run: str) -> int:
        """The index a resumed run continues at: one past the last committed trial (0 for a new run)."""
        row = self._query("SELECT MAX(trial_index) FROM trials WHERE robot = ? AND grid = ? AND run = ?",
                               (key.robot, key.grid, run))[0]
        return 0 if row[0] is None else int(row[0]) + 1

    def info(self) -> dict[str, Any]:
        """A summary: schema version and, per robot and grid, attempts, failures, runs and trials."""
        scopes = []
        for robot, grid, name in self._query("SELECT robot, grid, grid_name FROM scopes ORDER BY robot, grid"):
            attempts, failed = self._query(
                "SELECT COUNT(*), COALESCE(SUM(cost IS NULL), 0) FROM updates WHERE robot = ? AND grid = ?",
                (robot, grid))[0]
            runs = {run: count for run, count in self._query(
                "SELECT run, COUNT(*) FROM trials WHERE robot = ? AND grid = ? GROUP BY run ORDER BY run",
                (robot, grid))}
            scopes.append({"robot": robot, "grid": grid, "grid_name": name, "attempts": attempts,
                           "infinite_cost_attempts": failed, "trials_by_run": runs})
        return {"path": str(self.path), "schema_version": self.schema_version, "experiences": scopes}

    def counts(self) -> dict[str, int]:
        """Rows held over every robot and grid (attempts, trials, plans): cheap enough for a node's diagnostics."""
        return {table: int(self._query(f"SELECT COUNT(*) FROM {table}")[0][0])
                for table in ("updates", "trials", "plans")}

    # ------------------------------------------------------------------------- JSON

    def export_json(self) -> dict[str, Any]:
        """Everything in the store as one JSON-able mapping (costs: null means +inf)."""
        with self._transaction("DEFERRED"):  # one consistent snapshot while other processes write
            return self._export()

    def _export(self) -> dict[str, Any]:
        out = []
        for robot, grid, name in self._query("SELECT robot, grid, grid_name FROM scopes ORDER BY robot, grid"):
            updates = [{"uid": uid, "source": json.loads(s), "destination": json.loads(d), "cost": c, "run": r,
                        "trial_index": t}
                       for uid, s, d, c, r, t in self._query(
                           "SELECT uid, source, destination, cost, run, trial_index FROM updates "
                           "WHERE robot = ? AND grid = ? ORDER BY id", (robot, grid))]
            trials = [{"run": run, "index": idx, "record": json.loads(rec)}
                      for run, idx, rec in self._query(
                          "SELECT run, trial_index, record FROM trials WHERE robot = ? AND grid = ? "
                          "ORDER BY run, trial_index", (robot, grid))]
            plans = [{"query": q, "run": run, "index": idx, "cost": cost, "lead": json.loads(lead),
                      "trajectory_npz_base64": base64.b64encode(bytes(trajectory)).decode("ascii")}
                     for q, run, idx, cost, lead, trajectory in self._query(
                         "SELECT query, run, trial_index, cost, lead, trajectory FROM plans "
                         "WHERE robot = ? AND grid = ? ORDER BY run, trial_index", (robot, grid))]
            out.append({"robot": robot, "grid": grid, "grid_name": name, "updates": updates, "trials": trials,
                        "plans": plans})
        return {"format": EXPORT_FORMAT, "schema_version": SCHEMA_VERSION, "experiences": out}

    def import_json(self, data: dict[str, Any]) -> dict[str, int]:
        """Merge an export into this store in one transaction; rows already present (same
        update uid, same trial key, a plan of the same trial) are skipped. Returns the counts added."""
        if not isinstance(data, dict) or data.get("format") != EXPORT_FORMAT:
            raise ExperienceStoreError(f"not an experience export: format is {_get(data, 'format')!r}, "
                                       f"expected {EXPORT_FORMAT!r}")
        if int(data.get("schema_version", -1)) > SCHEMA_VERSION:
            raise ExperienceStoreError(f"export schema version {data['schema_version']} is newer than {SCHEMA_VERSION}")
        added = {"updates": 0, "trials": 0, "plans": 0}
        try:
            with self._transaction() as db:
                for scope in data["experiences"]:
                    key = ExperienceKey(str(scope["robot"]), str(scope["grid"]), str(scope.get("grid_name", "")))
                    self._ensure_scope(db, key)
                    for t in scope.get("trials", []):
                        cursor = db.execute(
                            "INSERT OR IGNORE INTO trials (robot, grid, run, trial_index, record, created_unix_s) "
                            "VALUES (?, ?, ?, ?, ?, ?)",
                            (key.robot, key.grid, str(t["run"]), int(t["index"]), json.dumps(t["record"]), time.time()))
                        added["trials"] += cursor.rowcount
                    known = {r[0] for r in db.execute("SELECT uid FROM updates WHERE robot = ? AND grid = ?",
                                                      (key.robot, key.grid))}
                    for u in scope.get("updates", []):
                        if u["uid"] in known:
                            continue
                        cost = math.inf if u["cost"] is None else float(u["cost"])
                        self._insert_update(db, key, mode_from_dict(u["source"]), mode_from_dict(u["destination"]),
                                            cost, u.get("run"), u.get("trial_index"), uid=str(u["uid"]))
                        added["updates"] += 1
                    for plan in scope.get("plans", []):  # exports of schema 1 have none
                        stored = StoredPlan(str(plan["query"]), float(plan["cost"]), plan["lead"],
                                            base64.b64decode(plan["trajectory_npz_base64"], validate=True))
                        added["plans"] += self._insert_plan(db, key, stored, str(plan["run"]), int(plan["index"]),
                                                            or_ignore=True)
        except (KeyError, TypeError, ValueError, binascii.Error) as exc:
            raise ExperienceStoreError(f"malformed experience export: {type(exc).__name__}: {exc}") from None
        return added


def _get(data: Any, key: str) -> Any:
    return data.get(key) if isinstance(data, dict) else type(data).__name__
