"""Benchmark: start-to-goal lead search on case1..3, with and without the torso path (paper IV-B, VI-B).

Each query builds a fresh mode graph (so that no lazily generated mode is reused) and runs
A* from the grid's start to its goal with the parameters of config/params/contact_planner.yaml.
Baseline in the same run: the search without the torso path. Graph construction (slices,
snapping) and the torso path itself are timed separately. Prints a table, then one JSON line.

    .venv/bin/python bench/search.py [--quick] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rebar_planner.core.grid import load_grid
from rebar_planner.core.mode_graph import ModeGraph
from rebar_planner.core.reachability import load_or_fit_reachability
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.search import load_search_parameters, search_lead
from rebar_planner.core.torso import plan_torso_path
from rebar_planner.paths import grid_path

CASES = ("case1", "case2", "case3")


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def run_case(name: str, robot, reach, params, repeats: int, warmup: int) -> dict:
    grid = load_grid(grid_path(name))
    t0 = time.perf_counter()
    torso = plan_torso_path(grid)
    torso_s = time.perf_counter() - t0
    rows = {}
    for label, path in (("no_torso", None), ("torso", torso.points_xy)):
        times, graph_times, expanded, costs, lengths = [], [], [], [], []
        for i in range(warmup + repeats):
            t0 = time.perf_counter()
            graph = ModeGraph.for_robot(grid, robot, reach, params.mode_graph)
            t1 = time.perf_counter()
            result = search_lead(graph, params.search, torso_path=path)
            t2 = time.perf_counter()
            if i >= warmup:
                graph_times.append(t1 - t0)
                times.append(t2 - t1)
                expanded.append(result.statistics.expanded_nodes)
                costs.append(result.statistics.cost)
                lengths.append(result.statistics.lead_length)
        rows[label] = {
            "median_s": statistics.median(times), "p99_s": percentile(times, 99),
            "graph_build_s": statistics.median(graph_times),
            "expanded": int(statistics.median(expanded)), "cost": costs[0], "lead_length": lengths[0],
        }
    rows["torso_path_s"] = torso_s
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short run (3 repeats, 1 warm-up)")
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args(argv)
    repeats, warmup = (3, 1) if args.quick else (args.repeats, 3)

    robot = RobotModel.from_yaml()
    params = load_search_parameters()
    t0 = time.perf_counter()
    reach = load_or_fit_reachability(robot, params.reachability)
    reach_s = time.perf_counter() - t0

    results = {name: run_case(name, robot, reach, params, repeats, warmup) for name in CASES}
    print(f"lead search, {repeats} queries per row after {warmup} warm-up; heuristic_weight = "
          f"{params.search.heuristic_weight}, slices {params.mode_graph.slice_width_m} m; reachability {reach_s:.2f} s")
    header = f"{'grid':6} {'torso':6} {'median ms':>10} {'p99 ms':>8} {'ratio':>6} {'expanded':>9} {'lead':>5} " \
             f"{'cost':>7} {'graph ms':>9}"
    print(header)
    print("-" * len(header))
    all_times = []
    for name, rows in results.items():
        base = rows["no_torso"]["median_s"]
        for label in ("no_torso", "torso"):
            r = rows[label]
            torso = "yes" if label == "torso" else "no"
            print(f"{name:6} {torso:6} {1e3 * r['median_s']:10.1f} {1e3 * r['p99_s']:8.1f} "
                  f"{r['median_s'] / base:6.2f} {r['expanded']:9d} {r['lead_length']:5d} {r['cost']:7.3f} "
                  f"{1e3 * r['graph_build_s']:9.1f}")
            all_times.append(r)
        print(f"{name:6} torso path planned in {1e3 * rows['torso_path_s']:.1f} ms")
    medians = [r["median_s"] for r in all_times]
    summary = {
        "bench": "search",
        "median_s": float(statistics.median(medians)),
        "p99_s": float(max(r["p99_s"] for r in all_times)),
        "repeats": repeats,
        "heuristic_weight": params.search.heuristic_weight,
        "cases": {name: {label: dict(rows[label]) for label in ("no_torso", "torso")}
                  for name, rows in results.items()},
        "torso_over_no_torso": {name: rows["torso"]["median_s"] / rows["no_torso"]["median_s"]
                                for name, rows in results.items()},
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
