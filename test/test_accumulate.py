"""The offline trial loop (paper section VI), driven by recorded transition outcomes."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.accumulate import (
    END_CANCELLED,
    END_COST_ABOVE_MAX,
    END_FAILURE,
    END_GOAL,
    END_NO_LEAD,
    AccumulateParameters,
    ExperienceAccumulator,
    TransitionOutcome,
    jsonl_appender,
)
from rebar_planner.core.experience import Experience, ExperienceParameters
from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore, StoredPlan, TrialExistsError
from rebar_planner.core.grid import load_grid
from rebar_planner.core.modes import LEGS, Foothold, Lead, Mode, ModeFamily

ROOT = Path(__file__).resolve().parents[1]
CASE1 = ROOT / "config" / "grids" / "case1.yaml"
FOOTFALL = ("RL", "FL", "RR", "FR")


def walking_lead(steps: int, start_chi: float, step_chi: float = 0.05, cost: float = 1.0) -> Lead:
    """A straight walk along bars 6 (left feet) and 4 (right feet) of case 1, footfall RL FL RR FR."""
    feet = {leg: [6 if leg in ("FL", "RL") else 4, start_chi + (0.09 if leg[0] == "F" else 0.0)] for leg in LEGS}
    start = tuple(Foothold(leg, feet[leg][0], feet[leg][1]) for leg in LEGS)
    modes = []
    for i in range(steps + 1):
        swing = FOOTFALL[i % 4]
        stance = tuple((leg, feet[leg][0]) for leg in LEGS if leg != swing)
        modes.append(Mode(ModeFamily(stance, swing), tuple(feet[leg][1] for leg, _ in stance)))
        feet[swing][1] += step_chi
    return Lead(start, tuple(modes), cost)


class OutcomeTable:
    """Recorded TO outcomes, looked up by transition; unknown transitions are a test error.

    It also records every call, so that the order and the state passed along can be checked.
    """

    def __init__(self, rows: dict[tuple[Mode, Mode], TransitionOutcome]) -> None:
        self.rows = rows
        self.calls: list[tuple[Mode, Mode, object]] = []

    def __call__(self, source: Mode, destination: Mode, initial_state: object) -> TransitionOutcome:
        self.calls.append((source, destination, initial_state))
        return self.rows[(source, destination)]


def solved(j: float, t: float, state: object = None) -> TransitionOutcome:
    return TransitionOutcome(True, j, t, final_state=state, message="converged")


def failed(t: float) -> TransitionOutcome:
    return TransitionOutcome(False, math.inf, t, message="contact projection failed")


def table_for(lead: Lead, outcomes: list[TransitionOutcome]) -> dict[tuple[Mode, Mode], TransitionOutcome]:
    return dict(zip(zip(lead.modes[:-1], lead.modes[1:], strict=True), outcomes, strict=True))


class ToySearch:
    """Picks, among fixed candidate leads, the one of least base cost plus summed experience D."""

    class NoLeadError(ValueError):
        pass

    def __init__(self, leads: list[Lead]) -> None:
        self.leads = leads
        self.chosen: list[Lead] = []

    def lead_cost(self, lead: Lead, edge_weight) -> float:
        total = lead.cost
        for s, d in zip(lead.modes[:-1], lead.modes[1:], strict=True):
            total += float(edge_weight(s.family, d.family, np.array([s.coparameters]), np.array([d.coparameters]))[0])
        return total

    def __call__(self, grid, edge_weight, use_torso_path):
        if not self.leads:
            raise self.NoLeadError("no lead from start to goal")
        best = min(self.leads, key=lambda lead: self.lead_cost(lead, edge_weight))
        self.chosen.append(best)
        return best


@pytest.fixture
def grid():
    return load_grid(CASE1)


def test_a_trial_stops_at_the_first_failed_transition(grid):
    lead = walking_lead(4, 0.1)
    table = OutcomeTable(table_for(lead, [solved(12.0, 0.4), solved(20.0, 0.6), failed(2.0), solved(5.0, 0.1)]))
    experience = Experience()
    records = []
    result = ExperienceAccumulator(grid, experience, ToySearch([lead]), table, on_trial=records.append).run(1)
    record = result.trials[0].record
    assert len(table.calls) == 3
    assert (record.succeeded, record.failed, record.not_attempted) == (2, 1, 1)
    assert not record.reached_goal and record.path_cost is None and record.end == END_FAILURE
    assert "transition 2 failed: contact projection failed" in record.message
    assert record.to_time_s == {"min": 0.4, "mean": pytest.approx(1.0), "max": 2.0}
    assert [a.cost for a in experience.attempts] == [12.0, 20.0, math.inf]
    assert records == [record]


def test_a_cost_above_j_max_ends_the_trial(grid):
    lead = walking_lead(3, 0.1)
    table = OutcomeTable(table_for(lead, [solved(12.0, 0.4), solved(2500.0, 3.0), solved(5.0, 0.1)]))
    params = AccumulateParameters(cost_max=1000.0)
    result = ExperienceAccumulator(grid, Experience(), ToySearch([lead]), table, params).run(1)
    record = result.trials[0].record
    assert record.end == END_COST_ABOVE_MAX and "above J_max" in record.message
    assert (record.succeeded, record.failed, record.not_attempted) == (1, 1, 1)


def test_a_successful_trial_chains_states_and_sums_the_path_cost(grid):
    lead = walking_lead(3, 0.1)
    table = OutcomeTable(table_for(lead, [solved(10.0, 0.5, "x1"), solved(20.0, 0.7, "x2"), solved(5.0, 0.3, "x3")]))
    accumulator = ExperienceAccumulator(grid, Experience(), ToySearch([lead]), table, initial_state="x0")
    record = accumulator.run(1).trials[0].record
    assert [state for _, _, state in table.calls] == ["x0", "x1", "x2"]
    assert record.reached_goal and record.end == END_GOAL
    assert record.path_cost == pytest.approx(35.0)
    assert (record.succeeded, record.failed, record.not_attempted) == (3, 0, 0)
    row = json.loads(json.dumps(record.to_json()))
    assert set(row) >= {"index", "reached_goal", "search_time_s", "to_time_s", "subproblems", "path_cost"}
    assert row["subproblems"] == {"succeeded": 3, "failed": 0, "not_attempted": 0}


def test_a_trial_that_reaches_the_goal_commits_its_plan_with_it(grid, tmp_path):
    good, bad = walking_lead(2, 0.1), walking_lead(2, 0.3)
    table = OutcomeTable({**table_for(good, [solved(10.0, 0.5), solved(20.0, 0.7)]),
                          **table_for(bad, [solved(10.0, 0.5), failed(0.2)])})
    key = ExperienceKey.of("go1", grid)
    seen = []

    def plan_of(trial):
        seen.append(trial.record.index)
        return StoredPlan("query", trial.record.path_cost, {"modes": len(trial.lead.modes)}, b"npz")

    with ExperienceStore(tmp_path / "exp.db") as store:
        uniform = ExperienceParameters(prior="uniform")  # equal priors: the toy search tries the bad lead first
        accumulator = ExperienceAccumulator(grid, store.load(grid, "go1", uniform), ToySearch([bad, good]), table,
                                            store=store, key=key, plan_of=plan_of)
        accumulator.run(2)
        assert seen == [1]  # the failed trial 0 keeps no plan
        assert store.best_plan(key, "query") == StoredPlan("query", 30.0, {"modes": 3}, b"npz", "default", 1)


def test_cancellation_keeps_what_was_learned(grid, tmp_path):
    lead = walking_lead(4, 0.1)
    table = OutcomeTable(table_for(lead, [solved(10.0, 0.5), solved(20.0, 0.7), solved(5.0, 0.3), solved(5.0, 0.3)]))
    key = ExperienceKey.of("go1", grid)
    with ExperienceStore(tmp_path / "exp.db") as store:
        experience = store.load(grid, "go1")
        accumulator = ExperienceAccumulator(grid, experience, ToySearch([lead]), table, store=store, key=key,
                                            should_stop=lambda: len(table.calls) >= 2)
        result = accumulator.run(10)
        assert result.stopped == END_CANCELLED and len(result.trials) == 1
        record = result.trials[0].record
        assert record.end == END_CANCELLED and (record.succeeded, record.not_attempted) == (2, 2)
        assert len(store.updates(key)) == len(experience.attempts) == 2
        assert store.next_trial_index(key, "default") == 1


class CrashError(RuntimeError):
    """Stands for the process dying in the middle of a trial."""


def test_a_run_resumes_after_a_crash_without_repeating_a_trial(grid, tmp_path):
    lead = walking_lead(3, 0.1)
    rows = table_for(lead, [solved(10.0, 0.5), solved(20.0, 0.7), solved(5.0, 0.3)])
    key = ExperienceKey.of("go1", grid)
    path = tmp_path / "exp.db"

    calls = 0

    def crashing_solver(source, destination, state):
        nonlocal calls
        calls += 1
        if calls == 8:  # trial 2, second transition
            raise CrashError("killed")
        return rows[(source, destination)]

    with ExperienceStore(path) as store:
        accumulator = ExperienceAccumulator(grid, store.load(grid, "go1"), ToySearch([lead]), crashing_solver,
                                            store=store, key=key)
        with pytest.raises(CrashError):
            accumulator.run(5)
    with ExperienceStore(path) as store:
        assert [t["index"] for t in store.trials(key, "default")] == [0, 1]
        assert len(store.updates(key)) == 6  # trial 2's first attempt was never committed
        indices = []
        accumulator = ExperienceAccumulator(grid, store.load(grid, "go1"), ToySearch([lead]), OutcomeTable(rows),
                                            store=store, key=key, on_trial=lambda r: indices.append(r.index))
        assert accumulator.next_index() == 2
        result = accumulator.run(5)
        assert indices == [2, 3, 4] and result.first_index == 2 and result.stopped == "completed"
        assert [t["index"] for t in store.trials(key, "default")] == [0, 1, 2, 3, 4]
        assert len(store.updates(key)) == 15
        assert accumulator.run(5).trials == []  # a finished run has nothing left to do
        with pytest.raises(TrialExistsError):
            accumulator.run_trial(3)
        with pytest.raises(ValueError, match=r"load it with ExperienceStore\.load"):
            ExperienceAccumulator(grid, Experience(), ToySearch([lead]), OutcomeTable(rows), store=store, key=key)


def test_experience_steers_the_search_away_from_a_failing_edge(grid):
    risky = walking_lead(2, 0.10, cost=1.00)  # shorter, but its first step fails
    safe = walking_lead(2, 0.40, cost=1.20)
    rows = {**table_for(risky, [failed(3.0), solved(10.0, 0.2)]),
            **table_for(safe, [solved(10.0, 0.2), solved(10.0, 0.2)])}
    search = ToySearch([risky, safe])
    records = ExperienceAccumulator(grid, Experience(), search, OutcomeTable(rows)).run(3).trials
    assert search.chosen == [risky, safe, safe]
    assert [r.record.reached_goal for r in records] == [False, True, True]
    # Without learning, the same search keeps choosing the failing lead.
    blind = ToySearch([risky, safe])
    for _ in range(2):
        blind(grid, Experience().edge_weight, True)
    assert blind.chosen == [risky, risky]


def test_no_lead_ends_the_run(grid, tmp_path):
    key = ExperienceKey.of("go1", grid)
    with ExperienceStore(tmp_path / "exp.db") as store:
        accumulator = ExperienceAccumulator(grid, store.load(grid, "go1"), ToySearch([]), OutcomeTable({}),
                                            store=store, key=key)
        result = accumulator.run(10)
        assert result.stopped == END_NO_LEAD and len(result.trials) == 1
        record = result.trials[0].record
        assert record.end == END_NO_LEAD and "no lead from start to goal" in record.message
        assert record.to_time_s == {"min": None, "mean": None, "max": None}
        assert store.trials(key, "default")[0]["subproblems"] == {"succeeded": 0, "failed": 0, "not_attempted": 0}


def test_parameters_come_from_the_yaml_file():
    params = AccumulateParameters.from_yaml(ROOT / "config" / "params" / "contact_planner.yaml")
    assert params == AccumulateParameters()  # the file lists the default J_max; the rest is per request
    with pytest.raises(ValueError, match="cost_max"):
        AccumulateParameters(cost_max=0.0)


def test_records_stream_to_trials_jsonl(grid, tmp_path):
    lead = walking_lead(2, 0.1)
    table = OutcomeTable(table_for(lead, [solved(10.0, 0.5), failed(1.5)]))
    path = tmp_path / "out" / "trials.jsonl"
    ExperienceAccumulator(grid, Experience(), ToySearch([lead]), table, on_trial=jsonl_appender(path)).run(2)
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    assert [r["index"] for r in rows] == [0, 1]
    assert rows[0]["subproblems"] == {"succeeded": 1, "failed": 1, "not_attempted": 0}
    assert rows[0]["to_time_s"] == {"min": 0.5, "mean": 1.0, "max": 1.5} and rows[0]["path_cost"] is None


def test_a_stop_request_between_trials_ends_the_run_after_the_current_trial(grid):
    lead = walking_lead(2, 0.1)
    table = OutcomeTable(table_for(lead, [solved(10.0, 0.5), solved(10.0, 0.5)]))
    stop = {"now": False}

    def on_trial(record):
        stop["now"] = True  # e.g. a cancelled action goal, noticed while trial 0 was reported

    result = ExperienceAccumulator(grid, Experience(), ToySearch([lead]), table, on_trial=on_trial,
                                   should_stop=lambda: stop["now"]).run(5)
    assert result.stopped == END_CANCELLED
    assert [t.record.index for t in result.trials] == [0] and result.trials[0].record.reached_goal
    assert result.first_success == 0 and result.best is result.trials[0]


LOOP = """
import sys
from rebar_planner.core.accumulate import AccumulateParameters, ExperienceAccumulator, TransitionOutcome
from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore
from rebar_planner.core.grid import load_grid
from rebar_planner.core.modes import Foothold, Lead, Mode, ModeFamily

grid = load_grid(sys.argv[2])
a = Mode(ModeFamily((("FL", 6), ("FR", 4), ("RR", 4)), "RL"), (0.19, 0.19, 0.1))
b = Mode(ModeFamily((("FR", 4), ("RL", 6), ("RR", 4)), "FL"), (0.19, 0.15, 0.1))
c = Mode(ModeFamily((("FL", 6), ("FR", 4), ("RL", 6)), "RR"), (0.24, 0.19, 0.15))
lead = Lead(tuple(Foothold(leg, bar, chi) for leg, bar, chi in
                  (("FL", 6, 0.19), ("FR", 4, 0.19), ("RL", 6, 0.1), ("RR", 4, 0.1))), (a, b, c), 1.0)
store = ExperienceStore(sys.argv[1])
key = ExperienceKey.of("go1", grid)
ExperienceAccumulator(grid, store.load(grid, "go1"), lambda g, w, t: lead,
                      lambda s, d, x: TransitionOutcome(True, 7.0, 0.01), AccumulateParameters(run_name="crash"),
                      store=store, key=key, on_trial=lambda r: print(r.index, flush=True)).run(10**9)
"""


def test_a_killed_accumulation_resumes_at_the_next_uncommitted_trial(grid, tmp_path):
    path = tmp_path / "exp.db"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    loop = subprocess.Popen([sys.executable, "-c", LOOP, str(path), str(CASE1)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        printed = [int(loop.stdout.readline() or -1) for _ in range(20)]
    finally:
        loop.send_signal(signal.SIGKILL)
        rest, errors = loop.communicate(timeout=10)
    assert -1 not in printed, errors
    printed += [int(x) for x in rest.split()]
    key = ExperienceKey.of("go1", grid)
    with ExperienceStore(path) as store:
        assert store.integrity_check() == "ok"
        committed = [t["index"] for t in store.trials(key, "crash")]
        assert committed == list(range(len(committed))) and printed == committed[:len(printed)]
        assert len(committed) - len(printed) <= 1
        assert len(store.updates(key)) == 2 * len(committed)  # every trial with both its updates, or not at all
        experience = store.load(grid, "go1")
        accumulator = ExperienceAccumulator(grid, experience, lambda g, w, t: None, OutcomeTable({}),
                                            AccumulateParameters(run_name="crash"), store=store, key=key)
        assert accumulator.next_index() == len(committed)
