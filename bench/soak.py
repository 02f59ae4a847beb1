"""Benchmark: the demo's accumulate-plan-execute loop repeated for 30 minutes (``--quick``: 5), watched for leaks.

The demo's nodes run on case1 through the harness, as `rebar demo` starts them: the planning
stack (grid_map, torso_planner, a to_server, contact_planner), the execution stack (sim in
lockstep, controller on sim time) and the recorder. The store starts with a plan between the
grid's start and goal (test/data/plans/case1_seed0, committed by test/support/stored_plan.py), so
that every iteration executes something. One iteration: an accumulation of one more trial (the
action resumes after the last committed one; cut at ``--accumulate-budget-s``, which keeps what
was learned), a /plan between the grid's poses, and the plan's execution in the sim. Iterations
repeat until ``--duration-s``; the one running then is finished.

Every ``--sample-period-s`` a thread reads each node process's resident memory (VmRSS) and its
open file descriptors (psutil if installed, else /proc/<pid>). Reported: per node the RSS and fds
over time (``soak_samples.jsonl`` in ``--out``, and a few rows printed), the RSS growth after
warm-up (the last sample against the first one after ``--warmup-fraction`` of the run), the fd
count growth; per stage the duration median / p99 and the failures (an exception, a plan not
answered OK, an execution that did not end SUCCEEDED); at the end ``PRAGMA integrity_check`` of
the store. The last line is one JSON object. The acceptance check (issue #21): no failure, RSS
growth below 5 % per node after warm-up, integrity ``ok``.

    .venv/bin/python bench/soak.py [--quick] [--duration-s 1800] [--out DIR] [--no-recorder]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rebar_planner import execution as ex
from rebar_planner.core.experience_store import ExperienceStore
from rebar_planner.core.grid import load_grid
from rebar_planner.core.robot import RobotModel
from rebar_planner.harness import Harness
from rebar_planner.paths import grid_path
from rebar_planner.pipeline import StackOptions, accumulate, plan, start_planning_stack
from test.support.stored_plan import seed_store

DURATION_S = 1800.0
QUICK_DURATION_S = 300.0
RSS_GROWTH_GOAL_PCT = 5.0
BYTES_PER_KB = 1024  # /proc/<pid>/status counts kB


# ----------------------------------------------------------------------------- sampling

def process_sample(pid: int) -> tuple[int, int] | None:
    """(RSS bytes, open file descriptors) of ``pid``, or None once it is gone: psutil if installed, else /proc."""
    try:
        import psutil
    except ImportError:
        return _proc_sample(pid)
    try:
        process = psutil.Process(pid)
        return int(process.memory_info().rss), int(process.num_fds())
    except psutil.Error:
        return None


def _proc_sample(pid: int) -> tuple[int, int] | None:
    try:
        rss_kb = next(int(line.split()[1]) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
                      if line.startswith("VmRSS:"))
        return rss_kb * BYTES_PER_KB, len(os.listdir(f"/proc/{pid}/fd"))
    except (OSError, StopIteration, ValueError):
        return None


class Sampler(threading.Thread):
    """Samples every node process of a harness every ``period_s``; samples are (t s, node, rss bytes, fds)."""

    def __init__(self, harness: Harness, period_s: float, out: Path) -> None:
        super().__init__(name="soak-sampler", daemon=True)
        self.harness, self.period_s, self.out = harness, period_s, out
        self.samples: list[dict] = []
        self.started = time.monotonic()
        self._done = threading.Event()

    def run(self) -> None:
        with self.out.open("w") as f:
            while not self._done.is_set():
                now = time.monotonic() - self.started
                for process in list(self.harness.processes):
                    sample = process_sample(process.process.pid)
                    if sample is None:
                        continue
                    row = {"t_s": round(now, 2), "node": process.name, "rss_bytes": sample[0], "fds": sample[1]}
                    self.samples.append(row)
                    f.write(json.dumps(row) + "\n")
                f.flush()
                self._done.wait(self.period_s)

    def stop(self) -> None:
        self._done.set()
        self.join(timeout=self.period_s + 5.0)


# ----------------------------------------------------------------------------- the loop

@dataclass
class Iteration:
    """One accumulate-plan-execute round: stage durations (wall s) and what failed."""

    index: int
    durations_s: dict[str, float] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def timed(iteration: Iteration, stage: str, work):
    """Run ``work()``; its wall time goes into the iteration, an exception into its failures (None returned)."""
    started = time.monotonic()
    try:
        return work()
    except Exception as exc:  # a soak counts every failure and goes on
        iteration.failures.append(f"{stage}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
        traceback.print_exc()
        return None
    finally:
        iteration.durations_s[stage] = time.monotonic() - started


def one_iteration(harness: Harness, index: int, grid, robot: RobotModel, trials_done: int,
                  accumulate_budget_s: float) -> tuple[Iteration, int]:
    """Accumulate one more trial, plan, execute; returns the iteration and the trials the run holds now."""
    from rebar_planner.nodes.conversions import trajectory_from_msg

    iteration = Iteration(index)
    summary = timed(iteration, "accumulate", lambda: accumulate(
        harness, trials_done + 1, seed=0, use_torso_path=True, on_report=lambda r: None,
        timeout_s=accumulate_budget_s))
    if summary is not None:
        trials_done = max(trials_done, summary["trials_completed"])
        if summary["stopped_by_time_budget"]:
            iteration.notes.append(f"accumulation cut at {accumulate_budget_s:.0f} s (what it learned is kept)")
        elif not summary["message"]:
            iteration.failures.append("accumulate: no result message")
        else:
            iteration.notes.append(f"accumulation: {summary['message']}")
    response = timed(iteration, "plan", lambda: plan(harness, use_torso_path=True, timeout_s=120.0))
    if response is None:
        return iteration, trials_done
    if not response.success:
        iteration.failures.append(f"plan: status {response.status}: {response.message}")
        return iteration, trials_done
    trajectory = trajectory_from_msg(response.trajectory)
    result = timed(iteration, "execute", lambda: ex.execute_trajectory(harness, trajectory, grid, robot))
    if result is not None and not result.success:
        iteration.failures.append(f"execute: {result.code.name}: {result.message}")
    return iteration, trials_done


# ----------------------------------------------------------------------------- figures

def percentile(values: list[float], q: float) -> float | None:
    """The ``q``-th percentile (nearest rank) of ``values``; None for none."""
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100.0 * len(ordered) + 0.5) - 1))]


def node_figures(samples: list[dict], warmup_s: float) -> dict[str, dict]:
    """Per node: RSS after warm-up and at the end (MB), its growth (%), RSS median/p99/max, fds first/last/max."""
    figures: dict[str, dict] = {}
    for node in sorted({s["node"] for s in samples}):
        rows = [s for s in samples if s["node"] == node]
        warm = [s for s in rows if s["t_s"] >= warmup_s] or rows[-1:]
        rss_mb = [s["rss_bytes"] / 1e6 for s in rows]
        base, last = warm[0]["rss_bytes"], rows[-1]["rss_bytes"]
        figures[node] = {
            "samples": len(rows), "rss_warm_mb": base / 1e6, "rss_end_mb": last / 1e6,
            "rss_growth_pct": 100.0 * (last - base) / base if base else None,
            "rss_median_mb": statistics.median(rss_mb), "rss_p99_mb": percentile(rss_mb, 99),
            "rss_max_mb": max(rss_mb), "fds_warm": warm[0]["fds"], "fds_end": rows[-1]["fds"],
            "fds_max": max(s["fds"] for s in rows), "fds_growth": rows[-1]["fds"] - warm[0]["fds"],
            "warm_from_s": warm[0]["t_s"], "end_s": rows[-1]["t_s"]}
    return figures


def stage_figures(iterations: list[Iteration]) -> dict[str, dict]:
    stages = sorted({s for it in iterations for s in it.durations_s})
    return {stage: {"count": len(d), "median_s": statistics.median(d) if d else None, "p99_s": percentile(d, 99),
                    "failures": sum(f.startswith(stage + ":") for it in iterations for f in it.failures)}
            for stage in stages for d in [[it.durations_s[stage] for it in iterations if stage in it.durations_s]]}


def print_series(samples: list[dict], rows_per_node: int = 6) -> None:
    """A few evenly spaced samples per node: RSS (MB) and fds over time."""
    for node in sorted({s["node"] for s in samples}):
        rows = [s for s in samples if s["node"] == node]
        picks = sorted({round(i * (len(rows) - 1) / max(1, rows_per_node - 1)) for i in range(rows_per_node)})
        series = "  ".join(f"{rows[i]['t_s']:.0f}s:{rows[i]['rss_bytes'] / 1e6:.0f}MB/{rows[i]['fds']}fd"
                           for i in picks)
        print(f"  {node:>16}  {series}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_DURATION_S / 60:.0f} minutes")
    parser.add_argument("--duration-s", type=float, default=None, help=f"default {DURATION_S:.0f}")
    parser.add_argument("--grid", default="case1")
    parser.add_argument("--sample-period-s", type=float, default=None, help="default 10 (quick: 5)")
    parser.add_argument("--warmup-fraction", type=float, default=0.2, help="of the duration, before RSS growth counts")
    parser.add_argument("--accumulate-budget-s", type=float, default=None, help="per iteration; default 120 (quick 45)")
    parser.add_argument("--no-recorder", action="store_true", help="leave the recorder out")
    parser.add_argument("--out", type=Path, default=None, help="samples and logs (default: a temporary directory)")
    args = parser.parse_args()
    duration_s = args.duration_s or (QUICK_DURATION_S if args.quick else DURATION_S)
    period_s = args.sample_period_s or (5.0 if args.quick else 10.0)
    budget_s = args.accumulate_budget_s or (45.0 if args.quick else 120.0)
    warmup_s = args.warmup_fraction * duration_s
    out = args.out or Path(tempfile.mkdtemp(prefix="rebar_soak_"))
    out.mkdir(parents=True, exist_ok=True)
    grid_file = grid_path(args.grid)
    grid, robot = load_grid(grid_file), RobotModel.from_yaml()
    db = out / "experience.sqlite"
    if not db.exists():
        seed_store(db, grid)
    load_before = os.getloadavg()
    iterations: list[Iteration] = []
    started = time.monotonic()
    with Harness(log_dir=out / "logs", env={"PYTHONPATH": str(ex.package_source_root())}) as harness:
        if not args.no_recorder:
            ex.start_recorder(harness, out / "bag")
        start_planning_stack(harness, StackOptions(grid_file, db, servers=1))
        ex.start_execution_nodes(harness)
        up_s = time.monotonic() - started
        print(f"nodes up in {up_s:.0f} s: {', '.join(p.name for p in harness.processes)}; soak for "
              f"{duration_s:.0f} s, samples every {period_s:.0f} s into {out / 'soak_samples.jsonl'}", flush=True)
        sampler = Sampler(harness, period_s, out / "soak_samples.jsonl")
        sampler.start()
        trials = 0
        while time.monotonic() - sampler.started < duration_s:
            iteration, trials = one_iteration(harness, len(iterations), grid, robot, trials, budget_s)
            iterations.append(iteration)
            print(f"iteration {iteration.index}: " + ", ".join(f"{k} {v:.0f} s" for k, v in
                                                              iteration.durations_s.items())
                  + (f"; FAILED {iteration.failures}" if iteration.failures else "; ok")
                  + (f"; {'; '.join(iteration.notes)}" if iteration.notes else ""), flush=True)
        sampler.stop()
        dead = [p.name for p in harness.processes if not p.alive()]
    with ExperienceStore(db) as store:
        integrity = store.integrity_check()
        info = store.info()
    report(iterations, sampler.samples, warmup_s, integrity, info, dead, args, duration_s,
           time.monotonic() - started, [load_before, os.getloadavg()])


def report(iterations: list[Iteration], samples: list[dict], warmup_s: float, integrity: str, info: dict,
           dead: list[str], args, duration_s: float, wall_s: float, loads: list) -> None:
    """The per-node and per-stage tables, the acceptance line and the JSON line."""
    nodes = node_figures(samples, warmup_s)
    stages = stage_figures(iterations)
    failures = [f"iteration {it.index}: {f}" for it in iterations for f in it.failures] + \
        [f"node {name} died" for name in dead]
    print("RSS (MB) and open fds over time:")
    print_series(samples)
    print(f"{'node':>16} {'rss warm':>8} {'rss end':>8} {'growth %':>8} {'rss p99':>8} {'fds warm':>8} "
          f"{'fds end':>7} {'fds max':>7}")
    for name, f in nodes.items():
        growth = "n/a" if f["rss_growth_pct"] is None else f"{f['rss_growth_pct']:+.2f}"
        print(f"{name:>16} {f['rss_warm_mb']:8.1f} {f['rss_end_mb']:8.1f} {growth:>8} {f['rss_p99_mb']:8.1f} "
              f"{f['fds_warm']:8d} {f['fds_end']:7d} {f['fds_max']:7d}")
    print(f"{'stage':>12} {'count':>5} {'median s':>8} {'p99 s':>8} {'failures':>8}")
    for name, s in stages.items():
        print(f"{name:>12} {s['count']:5d} {s['median_s']:8.1f} {s['p99_s']:8.1f} {s['failures']:8d}")
    growths = [f["rss_growth_pct"] for f in nodes.values() if f["rss_growth_pct"] is not None]
    worst = max(growths, default=None)
    trials = sum(sum(s["trials_by_run"].values()) for s in info["experiences"])
    print(f"{len(iterations)} iterations in {wall_s:.0f} s, {len(failures)} failures"
          + (f": {failures}" if failures else "") + f"; store: {trials} trials, integrity_check {integrity!r}")
    ok = not failures and integrity == "ok" and worst is not None and worst < RSS_GROWTH_GOAL_PCT
    print(f"goal (no failure, RSS growth < {RSS_GROWTH_GOAL_PCT:.0f} % per node after warm-up at "
          f"{warmup_s:.0f} s, integrity ok): {'met' if ok else 'NOT met'}"
          + ("" if duration_s >= DURATION_S else f" (a {duration_s / 60:.0f}-minute run; the goal is about 30)"))
    print(f"load average (1, 5, 15 min) before {tuple(round(v, 2) for v in loads[0])}, after "
          f"{tuple(round(v, 2) for v in loads[1])} on {os.cpu_count()} CPUs")
    print(json.dumps({"bench": "soak", "grid": args.grid, "quick": args.quick, "duration_s": duration_s,
                      "wall_s": wall_s, "iterations": len(iterations), "failures": len(failures),
                      "failure_messages": failures, "integrity_check": integrity, "store_trials": trials,
                      "warmup_s": warmup_s, "max_rss_growth_pct": worst,
                      "rss_growth_pct": {n: f["rss_growth_pct"] for n, f in nodes.items()},
                      "fds_growth": {n: f["fds_growth"] for n, f in nodes.items()}, "nodes": nodes,
                      "stages": stages, "goal_met": ok, "load_average_before": loads[0],
                      "load_average_after": loads[1], "cpus": os.cpu_count()}))


if __name__ == "__main__":
    main()
