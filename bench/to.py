"""Benchmark: TO solve time and iterations per transition of a straight case1 lead, per solver.

Warm-up (problem build, solver construction, one solve per solver), then repeated passes
over the lead's transitions, each chained from the previous one's final state. Prints a
table (median, p99, iterations, ratio against ipopt measured in the same run) and, as the
last line, one JSON object.

    .venv/bin/python bench/to.py [--quick] [--solvers ipopt,sqp,fatrop] [--steps 4] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rebar_planner.core.grid import load_grid
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.example_lead import straight_lead, with_landing
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.solve import TransitionSolver

GRID = Path(__file__).resolve().parents[1] / "config" / "grids" / "case1.yaml"
BASELINE = "ipopt"


def run_lead(solver: TransitionSolver, grid, modes, method: str, seed: int) -> list[dict]:
    """Solve the lead's transitions in order; stop at the first failure (later ones have no start)."""
    records, state, modes = [], None, list(modes)
    for i in range(len(modes) - 1):
        result = solver.solve(grid, modes[i], modes[i + 1], state, seed=seed + i, solver=method)
        records.append({"transition": i, "success": result.success, "time_s": result.solve_time_s,
                        "iterations": result.iterations, "cost": result.cost, "message": result.message})
        if not result.success:
            break
        modes = with_landing(modes, i, modes[i].family.swing_leg, result.landing_coparameter)
        state = result.final_state
    return records


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one pass over a one-transition lead per solver")
    parser.add_argument("--solvers", default="ipopt,sqp,fatrop")
    parser.add_argument("--steps", type=int, default=4, help="transitions in the lead")
    parser.add_argument("--repeats", type=int, default=3, help="passes over the lead per solver")
    args = parser.parse_args()
    steps, repeats = (1, 1) if args.quick else (args.steps, args.repeats)
    methods = [m.strip() for m in args.solvers.split(",") if m.strip()]
    if BASELINE not in methods:
        methods.insert(0, BASELINE)

    robot, grid = RobotModel.from_yaml(), load_grid(GRID)
    started = time.perf_counter()
    solver = TransitionSolver(robot, TOParameters())
    build_s = time.perf_counter() - started
    modes = straight_lead(robot, grid, steps).modes

    results: dict[str, dict] = {}
    for method in methods:
        try:
            run_lead(solver, grid, modes[:2], method, seed=1000)  # warm-up: builds this solver
        except Exception as exc:  # a solver that cannot even be built is reported, not fatal
            results[method] = {"error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:120]}"}
            continue
        records = []
        for r in range(repeats):
            records += run_lead(solver, grid, modes, method, seed=r * 100)
        solved = [rec for rec in records if rec["success"]]
        times = [rec["time_s"] for rec in solved]
        results[method] = {
            "transitions": len(records), "solved": len(solved),
            "median_s": percentile(times, 50), "p99_s": percentile(times, 99),
            "median_iterations": percentile([rec["iterations"] for rec in solved], 50),
            "failures": sorted({rec["message"] for rec in records if not rec["success"]}),
        }
    base = results.get(BASELINE, {}).get("median_s", float("nan"))
    print(f"TO per transition, case1 straight lead ({steps} transitions x {repeats} passes), "
          f"problem build {build_s:.1f} s")
    print(f"{'solver':<8} {'solved':>9} {'median s':>9} {'p99 s':>8} {'iters':>6} {'vs ipopt':>9}")
    for method, res in results.items():
        if "error" in res:
            print(f"{method:<8} error: {res['error']}")
            continue
        ratio = res["median_s"] / base if base == base and base > 0 else float("nan")
        res["ratio_vs_ipopt"] = ratio
        print(f"{method:<8} {res['solved']:>4}/{res['transitions']:<4} {res['median_s']:>9.3f} {res['p99_s']:>8.3f} "
              f"{res['median_iterations']:>6.0f} {ratio:>9.2f}")
        for failure in res["failures"]:
            print(f"         failed: {failure}")
    valid = {m: r for m, r in results.items() if "error" not in r and r["solved"]}
    best = min(valid, key=lambda m: valid[m]["median_s"]) if valid else BASELINE
    summary = {"bench": "to", "median_s": valid.get(best, {}).get("median_s"),
               "p99_s": valid.get(best, {}).get("p99_s"), "best_solver": best, "build_s": build_s,
               "solvers": results}
    print(json.dumps(summary, default=lambda v: None if v != v else v))


if __name__ == "__main__":
    main()
