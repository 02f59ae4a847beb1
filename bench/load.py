"""Benchmark: bursts of concurrent requests against the planning stack; every request must get an answer.

The stack (grid_map, torso_planner, two to_server processes, contact_planner) runs on case1
through the harness, on an experience store that already holds a plan between the grid's start
and goal (test/data/plans/case1_seed0, committed as a trial by test/support/stored_plan.py).
One client process (test/support/burst.py: client nodes with call_async, a MultiThreadedExecutor)
sends each burst at once and times every answer from the burst's start:

  lookup        /plan between the grid's poses: answered from the store (each size ``--repeats`` times, pooled)
  replan        /plan between poses no stored plan answers (new ones each burst: a plan found is stored):
                one re-plan runs (20 s budget, checked between transitions), the others get BUSY
  solve x1, x2  SolveTransition (a case1 step) to one server, or spread over two: one solve each, BUSY
  lookup+acc    /plan lookups while an accumulation runs on the TO servers (and one re-plan, BUSY)

Per burst: the answered fraction, latency median and p99 (s), the count by status. The last
line is one JSON object: ``answered_fraction`` (over every request sent) and
``plan_lookup_p99_s`` (the worse p99 of the 50-request lookup bursts, idle and during the
accumulation). The acceptance check: every request answered at every burst size, that p99
below 0.5 s.

    .venv/bin/python bench/load.py [--quick] [--bursts 1 10 50 200] [--repeats 3] [--client-nodes 5]
        [--client-threads 2] [--accumulation-servers 1]

The machine's load average is printed before and after: on a shared machine the latencies are
the client's and the server's CPU time as much as the stack's design.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rebar_planner.core.grid import RebarGrid, load_grid
from rebar_planner.harness import Harness
from rebar_planner.paths import grid_path
from rebar_planner.pipeline import StackOptions, accumulate, start_planning_stack, to_server_service
from test.support.burst import BurstClient, BurstResult
from test.support.stored_plan import seed_store

LOOKUP_P99_GOAL_S = 0.5
LOOKUP_BURST = 50  # the burst size the p99 goal is about


_FRESH_GOALS = itertools.count()  # each re-plan burst asks between poses nothing has answered yet


def lookup(i: int):
    """A PlanTraversal between the grid's start and goal: the store holds its plan."""
    from rebar_msgs_py.srv import PlanTraversal

    return PlanTraversal.Request(use_grid_poses=True, use_torso_path=True)


def fresh_replan():
    """A request factory for one burst: poses no stored plan answers (the goal 1 cm nearer than the last burst's)."""
    from geometry_msgs.msg import Pose2D
    from rebar_msgs_py.srv import PlanTraversal

    goal_x_m = 1.5 - 0.01 * next(_FRESH_GOALS)
    request = PlanTraversal.Request(use_grid_poses=False, start=Pose2D(x=0.45, y=0.75),
                                    goal=Pose2D(x=goal_x_m, y=0.75), use_torso_path=False, timeout=20.0)
    return lambda i: request


def transition_request(grid: RebarGrid):
    """A SolveTransition request of the first step of a straight case1 lead (initial state projected)."""
    from rebar_msgs_py.srv import SolveTransition

    from rebar_planner.core.robot import RobotModel
    from rebar_planner.core.to.example_lead import straight_lead
    from rebar_planner.nodes.conversions import mode_to_msg

    source, destination = straight_lead(RobotModel.from_yaml(), grid, 1).modes[:2]
    request = SolveTransition.Request(grid_fingerprint=grid.fingerprint(), source=mode_to_msg(source, grid),
                                      destination=mode_to_msg(destination, grid), seed=0)
    return lambda i: request


def row(kind: str, size: int, result: BurstResult, wall_s: float) -> dict:
    """One table row of a burst."""
    return {"kind": kind, "burst": size, "sent": result.sent, "answered": result.answered,
            "answered_fraction": result.answered_fraction, "median_s": result.latency_s(50),
            "p99_s": result.latency_s(99), "wall_s": wall_s, "by_status": result.by_status()}


def run_bursts(client: BurstClient, kind: str, sizes: list[int], requests_of_burst, timeout_s: float,
               rows: list[dict], repeats: int = 1) -> None:
    """Per size ``repeats`` bursts, pooled in one row; each after the previous one's answers are in (or its timeout).

    ``requests_of_burst()`` gives each burst its request factory (request i of the burst)."""
    for size in sizes:
        started = time.perf_counter()
        results = [client.burst(size, requests_of_burst(), timeout_s) for _ in range(repeats)]
        pooled = BurstResult([t for r in results for t in r.latencies_s], [s for r in results for s in r.statuses],
                             results[0].status_names)
        rows.append(row(kind, size, pooled, time.perf_counter() - started))
        print_row(rows[-1])


def print_row(r: dict) -> None:
    def seconds(value: float | None) -> str:
        return "-" if value is None else f"{value:.3f}"

    statuses = ", ".join(f"{k} {v}" for k, v in r["by_status"].items())
    print(f"{r['kind']:>12} {r['burst']:>5} {r['answered']:>5}/{r['sent']:<5} {r['answered_fraction']:>7.1%} "
          f"{seconds(r['median_s']):>8} {seconds(r['p99_s']):>8} {r['wall_s']:>7.1f}  {statuses}", flush=True)


def during_accumulation(harness: Harness, domain_id: int, sizes: list[int], client_nodes: int, threads: int,
                        repeats: int, rows: list[dict]) -> dict:
    """Lookup bursts (and one re-plan) while an accumulation runs; cancelled after them."""
    from rebar_msgs_py.srv import PlanTraversal

    running, stop = threading.Event(), threading.Event()
    summary: dict = {}

    def stop_when(records: list[dict]) -> bool:  # polled from the goal's acceptance on
        running.set()
        return stop.is_set()

    def accumulation() -> None:
        summary.update(accumulate(harness, trials=1000, seed=0, use_torso_path=True, on_report=lambda r: None,
                                  timeout_s=900.0, stop_when=stop_when))

    worker = threading.Thread(target=accumulation, daemon=True)
    worker.start()
    try:
        if not running.wait(120.0):
            raise RuntimeError("the accumulation goal was not accepted")
        time.sleep(3.0)  # into its first trial: the search, then TO solves
        with BurstClient(domain_id, PlanTraversal, "/plan", clients=client_nodes, threads=threads) as client:
            client.wait_ready()
            run_bursts(client, "lookup+acc", sizes, lambda: lookup, 60.0, rows, repeats)
            run_bursts(client, "replan+acc", [1], fresh_replan, 60.0, rows)
    finally:
        stop.set()
        worker.join(400.0)
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="bursts up to 50 (under 10 minutes)")
    parser.add_argument("--bursts", type=int, nargs="+", default=None, help="burst sizes (default 1 10 50 200)")
    parser.add_argument("--grid", default="case1")
    parser.add_argument("--repeats", type=int, default=3, help="lookup bursts per size, their latencies pooled")
    parser.add_argument("--client-nodes", type=int, default=5, help="client nodes the bursts are spread over")
    parser.add_argument("--client-threads", type=int, default=2, help="threads of the client's executor")
    parser.add_argument("--accumulation-servers", type=int, default=1, choices=(1, 2),
                        help="TO servers left up for the accumulation phase (the others are stopped)")
    args = parser.parse_args()
    sizes = args.bursts or ([1, 10, 50] if args.quick else [1, 10, 50, 200])
    from rebar_msgs_py.srv import PlanTraversal, SolveTransition

    grid_file = grid_path(args.grid)
    grid = load_grid(grid_file)
    rows: list[dict] = []
    load_before = os.getloadavg()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp, Harness(log_dir=Path(tmp) / "logs") as harness:
        db = Path(tmp) / "exp.sqlite"
        seed_store(db, grid)
        start_planning_stack(harness, StackOptions(grid_file, db, servers=2))
        print(f"stack up in {time.perf_counter() - started:.0f} s; {len(sizes)} burst sizes: {sizes}", flush=True)
        print(f"{'kind':>12} {'burst':>5} {'answered':>11} {'fraction':>8} {'median s':>8} {'p99 s':>8} "
              f"{'wall s':>7}  by status", flush=True)
        nodes, threads = args.client_nodes, args.client_threads
        with BurstClient(harness.domain_id, PlanTraversal, "/plan", clients=nodes, threads=threads) as client:
            client.wait_ready()
            run_bursts(client, "lookup", sizes, lambda: lookup, 60.0, rows, args.repeats)
            run_bursts(client, "replan", sizes, fresh_replan, 90.0, rows)
        solve = transition_request(grid)
        for count in (1, 2):
            services = [to_server_service(i) for i in range(count)]
            with BurstClient(harness.domain_id, SolveTransition, services, clients=nodes, threads=threads) as client:
                client.wait_ready()
                run_bursts(client, f"solve x{count}", sizes, lambda: solve, 180.0, rows)
        for process in [p for p in harness.processes if p.name.startswith("to_server_")][args.accumulation_servers:]:
            harness.stop(process)
        summary = during_accumulation(harness, harness.domain_id, sizes, nodes, threads, args.repeats, rows)
    report(rows, summary, args, time.perf_counter() - started, [load_before, os.getloadavg()])


def report(rows: list[dict], summary: dict, args, wall_s: float, loads: list) -> None:
    """The acceptance lines and the JSON line."""
    sent = sum(r["sent"] for r in rows)
    answered = sum(r["answered"] for r in rows)
    lookup_p99 = {r["kind"]: r["p99_s"] for r in rows if r["kind"] in ("lookup", "lookup+acc")
                  and r["burst"] == LOOKUP_BURST}
    worst = max((v for v in lookup_p99.values() if v is not None), default=None)
    every = all(r["answered_fraction"] == 1.0 for r in rows)
    print(f"answered {answered}/{sent} requests ({answered / sent:.1%}); every burst fully answered: {every}")
    if worst is not None:
        print(f"stored-plan lookup p99 at {LOOKUP_BURST} concurrent: idle {lookup_p99.get('lookup')} s, during the "
              f"accumulation {lookup_p99.get('lookup+acc')} s; goal < {LOOKUP_P99_GOAL_S} s: "
              f"{'met' if worst < LOOKUP_P99_GOAL_S else 'NOT met'}")
    print(f"accumulation during the lookups: {summary.get('message', 'no result')}; total {wall_s:.0f} s")
    print(f"load average (1, 5, 15 min) before {tuple(round(v, 2) for v in loads[0])}, after "
          f"{tuple(round(v, 2) for v in loads[1])} on {os.cpu_count()} CPUs")
    print(json.dumps({"bench": "load", "grid": args.grid, "quick": args.quick, "answered_fraction": answered / sent,
                      "every_burst_answered": every, "plan_lookup_p99_s": worst,
                      "plan_lookup_p99_idle_s": lookup_p99.get("lookup"),
                      "plan_lookup_p99_during_accumulation_s": lookup_p99.get("lookup+acc"),
                      "accumulation_servers": args.accumulation_servers, "client_nodes": args.client_nodes,
                      "client_threads": args.client_threads, "repeats": args.repeats, "wall_s": wall_s,
                      "load_average_before": loads[0], "load_average_after": loads[1], "cpus": os.cpu_count(),
                      "rows": rows}))


if __name__ == "__main__":
    main()
