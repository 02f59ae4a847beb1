"""Benchmark: TO solve time and iterations per transition of a case1 lead, per solver and Hessian.

The lead is the graph search's first lead on case1 (no experience yet; ``--lead straight``:
a hand-built straight lead). Warm-up (problem build, solver construction, one solve per
row), then repeated passes over the lead's transitions, each chained from the previous
one's final state (a pass stops at its first failure). Rows are ``solver:hessian``, solved
cold (no cached solution of the edge), or ``solver:hessian:warm``, where later passes start
from the previous pass's solution of each edge (the solver's warm-start cache). The
baseline is ipopt with the Gauss-Newton Hessian, cold, measured in the same run. Prints a table
(median, p99, iterations, ratio against the baseline) and, as the last line, one JSON object.

With ``--peer`` (the default where .peer-venv exists, scripts/peer_venv.sh) the transitions one row solved
(``--peer-row``) go to crocoddyl FDDP and mim-solvers CSQP (bench/peer_crocoddyl.py, in the peer venv) in
the same run: peer rows, each of our rows' median as a ratio of the peer's, and what the peer's problem lacks.

    .venv/bin/python bench/to.py [--quick] [--rows ipopt:exact,ipopt:gauss-newton,sqp:exact,fatrop:exact]
                                 [--steps 8] [--repeats 3] [--lead searched|straight] [--peer | --no-peer]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rebar_planner.core.grid import load_grid
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.example_lead import straight_lead, with_landing
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.solve import TransitionSolver

sys.path.insert(0, str(Path(__file__).resolve().parent))
from peer_report import compare, print_peer  # bench/, beside this script
from peer_transitions import PEER_VENV, PeerUnavailable, run_peer, transition_record, transitions_document

GRID = Path(__file__).resolve().parents[1] / "config" / "grids" / "case1.yaml"
BASELINE = "ipopt:gauss-newton"


def searched_lead(robot: RobotModel, grid, steps: int):
    """The first ``steps`` transitions of the search's first lead and its start state."""
    from rebar_planner.core.experience import Experience, ExperienceParameters
    from rebar_planner.core.modes import Lead
    from rebar_planner.core.planning import GridPlanner
    from rebar_planner.core.reachability import load_or_fit_reachability
    from rebar_planner.core.search import load_search_parameters
    from rebar_planner.core.torso import plan_torso_path

    params = load_search_parameters()
    planner = GridPlanner(grid, robot, params, load_or_fit_reachability(robot, params.reachability))
    experience = Experience.for_grid(grid, ExperienceParameters.from_yaml(
        Path(__file__).resolve().parents[1] / "config" / "params" / "contact_planner.yaml"), robot.nominal_foot_offsets)
    lead = planner.search(experience.edge_weight, plan_torso_path(grid).points_xy).lead
    lead = Lead(lead.start_footholds, lead.modes[:steps + 1], lead.cost)
    return lead.modes, planner.start_state(lead)


def run_lead(solver: TransitionSolver, grid, modes, method: str, seed: int, start=None) -> list[dict]:
    """Solve the lead's transitions in order; stop at the first failure (later ones have no start).
    Each record keeps its ``result`` and swing leg (for the peer), dropped before the summary."""
    records, state, modes = [], start, list(modes)
    for i in range(len(modes) - 1):
        result = solver.solve(grid, modes[i], modes[i + 1], state, seed=seed + i, solver=method)
        records.append({"transition": i, "success": result.success, "time_s": result.solve_time_s,
                        "iterations": result.iterations, "cost": result.cost, "message": result.message,
                        "result": result, "swing_leg": modes[i].family.swing_leg})
        if not result.success:
            break
        modes = with_landing(modes, i, modes[i].family.swing_leg, result.landing_coparameter)
        state = result.final_state
    return records


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def peer_comparison(robot: RobotModel, records: list[dict], ours: dict[str, dict], args) -> dict:
    """Run the peer on the transitions ``--peer-row`` solved; print its rows and our ratios against it."""
    if not records:
        print(f"peer: skipped, row {args.peer_row} solved no transition (--peer-row picks another)")
        return {"error": f"row {args.peer_row} solved no transition"}
    with tempfile.TemporaryDirectory() as folder:
        path = args.peer_file or Path(folder) / "transitions.json"
        try:
            document = transitions_document(robot, TOParameters(), records, args.peer_threads)
            peer = run_peer(document, path, args.peer_timeout_s)
        except PeerUnavailable as exc:
            print(f"peer: {exc}")
            return {"error": str(exc)}
    comparison = compare(peer, ours)
    print_peer(comparison, args.peer_row, len(records))
    return comparison


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one pass over a two-transition lead per row")
    parser.add_argument("--rows", default="ipopt:exact,ipopt:exact:warm,ipopt:gauss-newton,sqp:exact,fatrop:exact",
                        help="solver:hessian[:warm] rows")
    parser.add_argument("--steps", type=int, default=8, help="transitions in the lead")
    parser.add_argument("--repeats", type=int, default=3, help="passes over the lead per row")
    parser.add_argument("--lead", choices=["searched", "straight"], default="searched")
    parser.add_argument("--peer", action=argparse.BooleanOptionalAction, default=PEER_VENV.exists(),
                        help="also solve the transitions with crocoddyl FDDP and mim-solvers CSQP (default: "
                             "where .peer-venv exists; scripts/peer_venv.sh makes it)")
    parser.add_argument("--peer-row", default=f"{TOParameters().solver}:{TOParameters().hessian}",
                        help="the row whose solved transitions the peer gets (default: the product's solver)")
    parser.add_argument("--peer-timeout-s", type=float, default=900.0, help="the peer run's time limit")
    parser.add_argument("--peer-threads", type=int, default=1,
                        help="threads crocoddyl evaluates the knots on (ours solves on one)")
    parser.add_argument("--peer-file", type=Path, default=None,
                        help="keep the transitions handed to the peer here (default: a temporary file)")
    args = parser.parse_args()
    steps, repeats = (2, 1) if args.quick else (args.steps, args.repeats)
    rows = [r.strip() for r in args.rows.split(",") if r.strip()]
    if BASELINE not in rows:
        rows.append(BASELINE)

    robot, grid = RobotModel.from_yaml(), load_grid(GRID)
    started = time.perf_counter()
    problem = TransitionSolver(robot, TOParameters()).problem
    build_s = time.perf_counter() - started
    if args.lead == "searched":
        modes, start = searched_lead(robot, grid, steps)
    else:
        modes, start = straight_lead(robot, grid, steps).modes, None

    results: dict[str, dict] = {}
    peer_records: list[dict] = []
    for row in rows:
        method, hessian, warm = [*row.split(":"), "", ""][:3]
        params = TOParameters(hessian=hessian or "exact", warm_start_cache=256 if warm == "warm" else 0)
        solver = TransitionSolver(robot, params, problem=problem)
        try:
            run_lead(solver, grid, modes[:2], method, seed=1000, start=start)  # warm-up: builds this solver
        except Exception as exc:  # a solver that cannot even be built is reported, not fatal
            results[row] = {"error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:120]}"}
            continue
        records = []
        for r in range(repeats):
            records += [{**rec, "pass": r} for rec in run_lead(solver, grid, modes, method, seed=r * 100, start=start)]
        solved = [rec for rec in records if rec["success"]]
        if row == args.peer_row:
            peer_records = [transition_record(robot, params, rec["result"], rec["swing_leg"], rec["transition"],
                                              rec["pass"]) for rec in solved]
        times = [rec["time_s"] for rec in solved]
        results[row] = {
            "transitions": len(records), "solved": len(solved),
            "median_s": percentile(times, 50), "p99_s": percentile(times, 99),
            "median_iterations": percentile([rec["iterations"] for rec in solved], 50),
            "failures": sorted({rec["message"] for rec in records if not rec["success"]}),
        }
    base = results.get(BASELINE, {}).get("median_s", float("nan"))
    print(f"TO per transition, case1 {args.lead} lead ({len(modes) - 1} transitions x {repeats} passes), "
          f"problem build {build_s:.1f} s")
    print(f"{'solver:hessian':<20} {'solved':>9} {'median s':>9} {'p99 s':>8} {'iters':>6} {'vs base':>8}")
    for row, res in results.items():
        if "error" in res:
            print(f"{row:<20} error: {res['error']}")
            continue
        ratio = res["median_s"] / base if base == base and base > 0 else float("nan")
        res["ratio_vs_baseline"] = ratio
        print(f"{row:<20} {res['solved']:>4}/{res['transitions']:<4} {res['median_s']:>9.3f} {res['p99_s']:>8.3f} "
              f"{res['median_iterations']:>6.0f} {ratio:>8.2f}")
        for failure in res["failures"]:
            print(f"{'':<21}failed: {failure}")
    valid = {m: r for m, r in results.items() if "error" not in r and r["solved"]}
    best = min(valid, key=lambda m: valid[m]["median_s"]) if valid else BASELINE
    summary = {"bench": "to", "median_s": valid.get(best, {}).get("median_s"),
               "p99_s": valid.get(best, {}).get("p99_s"), "best": best, "baseline": BASELINE, "build_s": build_s,
               "rows": results}
    if args.peer:
        summary["peer"] = peer_comparison(robot, peer_records, valid, args)
    print(json.dumps(summary, default=lambda v: None if v != v else v))


if __name__ == "__main__":
    main()
