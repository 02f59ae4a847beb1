"""Benchmark: wall time per trial and per successful plan on case1, one against two to_server processes.

Each configuration accumulates from an empty experience store through the real node stack
(grid_map, torso_planner, K to_server processes, contact_planner, started by the harness);
trial times are the spacing of the trial reports as they arrive. Baseline in the same run:
one TO server. Prints a table, then one JSON line.

    .venv/bin/python bench/accumulate.py [--quick] [--trials N] [--grid case1]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rebar_planner.harness import Harness
from rebar_planner.paths import grid_path
from rebar_planner.pipeline import StackOptions, accumulate, start_planning_stack


def run(grid: str, servers: int, trials: int, seed: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp, Harness(log_dir=Path(tmp) / "logs") as harness:
        start_planning_stack(harness, StackOptions(grid_path(grid), Path(tmp) / "exp.sqlite", servers))
        arrivals: list[float] = []
        records: list[dict] = []

        def on_report(record: dict) -> None:
            arrivals.append(time.perf_counter())
            records.append(record)

        started = time.perf_counter()
        accumulate(harness, trials, seed, True, on_report)
    spacing = np.diff([started, *arrivals])
    success = [float(s) for s, r in zip(spacing, records, strict=True) if r["reached_goal"]]
    return {
        "servers": servers, "trials": len(records), "reached_goal": sum(r["reached_goal"] for r in records),
        "median_s": statistics.median(spacing), "p99_s": float(np.percentile(spacing, 99)),
        "mean_s": float(np.mean(spacing)),
        "success_median_s": statistics.median(success) if success else None,
        "total_s": float(arrivals[-1] - started) if arrivals else 0.0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 trials per configuration")
    parser.add_argument("--trials", type=int, default=15)
    parser.add_argument("--grid", default="case1")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    trials = 3 if args.quick else args.trials
    rows = [run(args.grid, servers, trials, args.seed) for servers in (1, 2)]
    base = rows[0]
    print(f"{'servers':>7} {'trials':>6} {'goal':>4} {'median s':>9} {'p99 s':>8} {'mean s':>8} "
          f"{'per plan s':>10} {'ratio':>6}")
    for r in rows:
        ratio = r["median_s"] / base["median_s"]
        r["ratio_vs_one_server"] = ratio
        per_plan = f"{r['success_median_s']:.2f}" if r["success_median_s"] is not None else "-"
        print(f"{r['servers']:>7} {r['trials']:>6} {r['reached_goal']:>4} {r['median_s']:>9.2f} {r['p99_s']:>8.2f} "
              f"{r['mean_s']:>8.2f} {per_plan:>10} {ratio:>6.2f}")
    print(json.dumps({"bench": "accumulate", "grid": args.grid, "median_s": rows[-1]["median_s"],
                      "p99_s": rows[-1]["p99_s"], "rows": rows}))


if __name__ == "__main__":
    main()
