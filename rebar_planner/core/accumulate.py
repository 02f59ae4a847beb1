"""Offline experience accumulation: the planning-trial loop (paper sections V-B and VI).

A trial runs the graph search with the current experience to get a lead, then solves the
lead's mode transitions in order, each from the previous one's end state, and learns from
every attempted transition. A trial ends at the goal, at the first failed transition, or
at the first cost above J_max. Each trial yields a record (a line of
``trials.jsonl``, docs/interfaces.md) that is streamed to a callback and, when a store is given, committed
together with the trial's experience updates in one transaction, so a restarted run
continues at the next trial index.

The loop is written against two callables so that it does not depend on the real
planner: ``search(grid, edge_weight, use_torso_path) -> Lead`` (core/search.py; raises a
ValueError subclass when no lead exists) and ``solve_transition(source_mode,
destination_mode, initial_state) -> TransitionOutcome`` (a client of the to_server
processes). Transitions of one lead are sequential; ``solve_transition`` is the seam where
a pool of TO servers plugs in.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from rebar_planner.core.experience import Experience
from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore, StoredPlan
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import Lead, Mode, ModeFamily
from rebar_planner.core.params_doc import param
from rebar_planner.core.params_file import load_parameters
from rebar_planner.core.status import TransitionStatus
from rebar_planner.core.trajectory import WholeBodyTrajectory

EdgeWeight = Callable[[ModeFamily, ModeFamily, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TransitionOutcome:
    """What one trajectory optimisation of a mode transition returned."""

    success: bool
    cost: float  # J (eq. 9); +inf when the transition failed (e.g. contact projection)
    solve_time_s: float
    final_state: Any = None  # the next transition's initial state
    trajectory: WholeBodyTrajectory | None = None
    message: str = ""
    status: TransitionStatus | None = None  # the server's typed answer; None: OK on success, else SOLVER_FAILURE

    def __post_init__(self) -> None:
        if self.status is None:
            object.__setattr__(self, "status", TransitionStatus.OK if self.success else TransitionStatus.SOLVER_FAILURE)
        else:
            object.__setattr__(self, "status", TransitionStatus.of(self.status))


class LeadSearch(Protocol):
    def __call__(self, grid: RebarGrid, edge_weight: EdgeWeight, use_torso_path: bool) -> Lead: ...


class TransitionSolver(Protocol):
    def __call__(self, source_mode: Mode, destination_mode: Mode, initial_state: Any) -> TransitionOutcome: ...


@dataclass(frozen=True)
class AccumulateParameters:
    """Trial-loop settings; the paper uses J_max without giving its value (ours: 1000)."""

    cost_max: float = param(1000.0, "J_max: a transition cost above it ends the trial", low=0.0)
    use_torso_path: bool = param(True, "the search follows the torso path (per request)")
    run_name: str = param("default", "trials are numbered per robot, grid and run name (per request)")

    def __post_init__(self) -> None:
        if math.isnan(self.cost_max) or self.cost_max <= 0.0:
            raise ValueError(f"cost_max (J_max) must be positive, got {self.cost_max!r}")
        if not self.run_name:
            raise ValueError("run_name must not be empty")

    @classmethod
    def from_yaml(cls, path: str | Path) -> AccumulateParameters:
        """Read the ``trial`` group of the contact planner's parameter file (config/params/contact_planner.yaml);
        ``use_torso_path`` and ``run_name`` are per request, not in the file."""
        return load_parameters(cls, path, "trial")


def _boolean(value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in ("true", "false"):
        return value.lower() == "true"
    raise ValueError(f"expected a boolean, got {value!r}")


# How a trial ended.
END_GOAL = "goal"
END_FAILURE = "failure"
END_COST_ABOVE_MAX = "cost_above_max"
END_NO_LEAD = "no_lead"
END_CANCELLED = "cancelled"


@dataclass
class TrialRecord:
    """One trial as a ``trials.jsonl`` line holds it (times in s, docs/interfaces.md), plus how it ended."""

    index: int
    reached_goal: bool
    search_time_s: float
    to_times_s: list[float]
    succeeded: int
    failed: int
    not_attempted: int
    path_cost: float | None  # sum of J over the lead when the goal was reached
    lead_length: int
    end: str
    message: str = ""

    @property
    def to_time_s(self) -> dict[str, float | None]:
        """Min, mean and max TO solve time over the trial's attempted transitions (None if none)."""
        if not self.to_times_s:
            return {"min": None, "mean": None, "max": None}
        return {"min": min(self.to_times_s), "mean": statistics.fmean(self.to_times_s), "max": max(self.to_times_s)}

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "reached_goal": self.reached_goal,
            "search_time_s": self.search_time_s,
            "to_time_s": self.to_time_s,
            "subproblems": {"succeeded": self.succeeded, "failed": self.failed, "not_attempted": self.not_attempted},
            "path_cost": self.path_cost,
            "lead_length": self.lead_length,
            "end": self.end,
            "message": self.message,
        }


@dataclass
class Trial:
    """A finished trial: its record, lead, attempts (source, destination, J) and trajectory segments."""

    record: TrialRecord
    lead: Lead | None
    attempts: list[tuple[Mode, Mode, float]] = field(default_factory=list)
    segments: list[WholeBodyTrajectory] = field(default_factory=list)


@dataclass
class AccumulationResult:
    """A run's trials (this session's), and why it stopped."""

    trials: list[Trial]
    first_index: int
    stopped: str  # "completed", "cancelled" or "no_lead"

    @property
    def first_success(self) -> int | None:
        return next((t.record.index for t in self.trials if t.record.reached_goal), None)

    @property
    def best(self) -> Trial | None:
        """The successful trial of lowest path cost, if any."""
        done = [t for t in self.trials if t.record.reached_goal]
        return min(done, key=lambda t: t.record.path_cost) if done else None


def jsonl_appender(path: str | Path) -> Callable[[TrialRecord], None]:
    """An ``on_trial`` callback appending each record as one line of ``trials.jsonl`` (flushed).

    A resumed run appends after the lines already there; the store stays the reference
    (``ExperienceStore.trials`` rebuilds the file if a crash hit between commit and write).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def append(record: TrialRecord) -> None:
        with path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(record.to_json(), allow_nan=False) + "\n")
            f.flush()

    return append


def learned_cost(outcome: TransitionOutcome) -> float:
    """The J experience learns from an outcome: a missing, NaN or negative cost counts as +inf."""
    cost = float(outcome.cost)
    return math.inf if math.isnan(cost) or cost < 0.0 else cost


class ExperienceAccumulator:
    """Runs planning trials, learning from each (paper section VI), optionally persisted.

    ``experience`` must already hold what ``store`` holds for ``key`` (build it with
    ``ExperienceStore.load``); it is updated only after a trial is committed, so memory and
    store never disagree. An exception from ``search`` other than ValueError, or from
    ``solve_transition``, is an infrastructure fault: it propagates and the unfinished
    trial is not committed (a resumed run repeats it from scratch). ``plan_of`` turns a trial
    that reached the goal into the ``StoredPlan`` committed with it.
    """

    def __init__(self, grid: RebarGrid, experience: Experience, search: LeadSearch,
                 solve_transition: TransitionSolver, params: AccumulateParameters | None = None,
                 store: ExperienceStore | None = None, key: ExperienceKey | None = None,
                 initial_state: Any = None, on_trial: Callable[[TrialRecord], None] | None = None,
                 should_stop: Callable[[], bool] | None = None,
                 plan_of: Callable[[Trial], StoredPlan] | None = None) -> None:
        if (store is None) != (key is None):
            raise ValueError("an experience store needs its key (robot, grid fingerprint), and a key its store")
        if key is not None and key.grid != grid.fingerprint():
            raise ValueError(f"experience key grid {key.grid[:12]} does not match grid {grid.name!r} "
                             f"({grid.fingerprint()[:12]})")
        if store is not None and len(store.update_ids(key)) != len(experience.attempts):
            raise ValueError(f"the experience holds {len(experience.attempts)} attempts but the store holds "
                             f"{len(store.update_ids(key))} for this robot and grid: load it with ExperienceStore.load")
        self.grid = grid
        self.experience = experience
        self.search = search
        self.solve_transition = solve_transition
        self.params = params or AccumulateParameters()
        self.store = store
        self.key = key
        self.initial_state = initial_state
        self.on_trial = on_trial or (lambda record: None)
        self.should_stop = should_stop or (lambda: False)
        self.plan_of = plan_of

    def next_index(self) -> int:
        """The next trial's index: one past the last committed trial of this run (0 without a store)."""
        return 0 if self.store is None else self.store.next_trial_index(self.key, self.params.run_name)

    def run(self, trials: int) -> AccumulationResult:
        """Run the run's trials up to index ``trials - 1``, resuming after the last committed one."""
        if trials < 0:
            raise ValueError(f"trials must be >= 0, got {trials}")
        first = index = self.next_index()
        done: list[Trial] = []
        stopped = "completed"
        while index < trials:
            if self.should_stop():
                stopped = END_CANCELLED
                break
            trial = self.run_trial(index)
            done.append(trial)
            if trial.record.end == END_NO_LEAD:
                stopped = END_NO_LEAD  # nothing was learned, so the next search would find nothing either
                break
            if trial.record.end == END_CANCELLED:
                stopped = END_CANCELLED
                break
            index += 1
        return AccumulationResult(done, first, stopped)

    def run_trial(self, index: int) -> Trial:
        """One trial: search, solve the lead's transitions in order, commit, learn, report."""
        started = time.perf_counter()
        try:
            lead = self.search(self.grid, self.experience.edge_weight, self.params.use_torso_path)
        except ValueError as exc:
            record = TrialRecord(index, False, time.perf_counter() - started, [], 0, 0, 0, None, 0, END_NO_LEAD,
                                 f"no lead: {exc}")
            return self._commit(Trial(record, None))
        search_time_s = time.perf_counter() - started
        trial = self._attempt_lead(index, lead, search_time_s)
        return self._commit(trial)

    def _attempt_lead(self, index: int, lead: Lead, search_time_s: float) -> Trial:
        transitions = list(zip(lead.modes[:-1], lead.modes[1:], strict=True))
        attempts: list[tuple[Mode, Mode, float]] = []
        segments: list[WholeBodyTrajectory] = []
        times: list[float] = []
        state = self.initial_state
        end, message, failed = END_GOAL, "", 0
        for i, (source, destination) in enumerate(transitions):
            outcome = self.solve_transition(source, destination, state)
            cost = learned_cost(outcome)
            attempts.append((source, destination, cost))
            times.append(float(outcome.solve_time_s))
            if not outcome.success:
                end, failed = END_FAILURE, 1
                message = f"transition {i} failed: {outcome.message or 'no reason given'}"
                break
            if cost > self.params.cost_max:
                end, failed = END_COST_ABOVE_MAX, 1
                message = f"transition {i}: cost {cost:.6g} is above J_max {self.params.cost_max:.6g}"
                break
            if outcome.trajectory is not None:
                segments.append(outcome.trajectory)
            state = outcome.final_state
            if self.should_stop() and i + 1 < len(transitions):
                end, message = END_CANCELLED, f"cancelled after transition {i}"
                break
        succeeded = len(attempts) - failed
        reached = end == END_GOAL
        record = TrialRecord(
            index=index, reached_goal=reached, search_time_s=search_time_s, to_times_s=times,
            succeeded=succeeded, failed=failed, not_attempted=len(transitions) - len(attempts),
            path_cost=float(sum(c for _, _, c in attempts)) if reached else None,
            lead_length=len(transitions), end=end, message=message or "reached the goal")
        return Trial(record, lead, attempts, segments)

    def _commit(self, trial: Trial) -> Trial:
        """Persist the record with its attempts (one transaction), then learn and report."""
        if self.store is not None:
            plan = self.plan_of(trial) if self.plan_of is not None and trial.record.reached_goal else None
            self.store.record_trial(self.key, self.params.run_name, trial.record.to_json(), trial.attempts, plan)
        for source, destination, cost in trial.attempts:
            self.experience.update(source, destination, cost)
        self.on_trial(trial.record)
        return trial
