"""Benchmark: does the discrete planner find a lead on generated grids (issue #15)? Lead search only, no TO.

For each seed, a grid from ``rebar_planner.core.grid_generator`` (``--family``, default mixed), a fresh
mode graph and one A* search (config/params/search.yaml) from the grid's start to its goal, without the
torso path and, with ``--torso``, with it too. Counts the grids with a lead, and why the others have none
(no lead at all, search budget); times the searches (median, p99). Two checks of what a lead is worth (the
mode graph's goal test is the CoM position only, and it has no torso collision): whether the lead's last
four-foot stance faces the goal yaw (rear-to-front feet, within ``HEADING_OK_RAD``), and whether its nominal
CoMs stay outside every tall obstacle's footprint. Prints a table, then one JSON line.

    .venv/bin/python bench/generated_leads.py [--quick] [--seeds N] [--family mixed] [--torso]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rebar_planner.core.grid_generator import generate_grid
from rebar_planner.core.mode_graph import ModeGraph, wrap_angle
from rebar_planner.core.modes import stance_yaw
from rebar_planner.core.reachability import load_or_fit_reachability
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.search import GoalUnreachable, SearchBudgetExceeded, load_search_parameters, search_lead
from rebar_planner.core.torso import plan_torso_path

HEADING_OK_RAD = math.pi / 4.0  # a lead that turned with the grid ends this close to the goal yaw
TALL_OBSTACLE_M = 0.15  # the grid_map node's tall-obstacle height: these block the torso


def tall_obstacle_clearance(grid, xy) -> float:
    """Signed xy distance (m) of a point from the nearest tall obstacle's footprint (negative inside)."""
    best = math.inf
    for o in grid.obstacles:
        if o.top_z < TALL_OBSTACLE_M:
            continue
        c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
        d = np.asarray(xy) - o.center[:2]
        local = np.abs([c * d[0] + s * d[1], -s * d[0] + c * d[1]]) - 0.5 * o.size[:2]
        best = min(best, float(np.hypot(*np.maximum(local, 0.0))) if np.any(local > 0.0) else float(local.max()))
    return best


def final_stance_yaw(graph: ModeGraph, path: list) -> float:
    """Yaw (rad) of the lead's last four-foot stance: the last mode's stance feet and, for its swing leg,
    where that foot stood in the mode before."""
    last = graph.data(path[-1]).points.copy()
    swing = path[-1].swing
    last[swing] = graph.data(path[-2]).points[swing] if len(path) > 1 else np.nan
    if not np.all(np.isfinite(last)):
        return graph.data(path[-1]).yaw
    return stance_yaw(last)


def search_once(grid, robot, reach, params, torso_path) -> dict:
    """One fresh graph and search: outcome, time (s), expanded modes, lead length."""
    graph = ModeGraph.for_robot(grid, robot, reach, params.mode_graph)
    t0 = time.perf_counter()
    try:
        result = search_lead(graph, params.search, torso_path=torso_path)
    except SearchBudgetExceeded as exc:
        return {"outcome": "search_budget", "time_s": time.perf_counter() - t0, "message": str(exc)}
    except GoalUnreachable as exc:
        return {"outcome": "no_lead", "time_s": time.perf_counter() - t0, "message": str(exc)}
    stats = result.statistics
    yaw_error = abs(float(wrap_angle(final_stance_yaw(graph, result.path) - grid.goal.yaw)))
    clearance = min(tall_obstacle_clearance(grid, graph.com(node)[:2]) for node in result.path)
    return {"outcome": "lead", "time_s": stats.time_s, "expanded": stats.expanded_nodes,
            "lead_length": stats.lead_length, "goal_yaw_error_rad": yaw_error,
            "tall_obstacle_clearance_m": None if math.isinf(clearance) else clearance}


def summarize(rows: list[dict]) -> dict:
    leads = [r for r in rows if r["outcome"] == "lead"]
    times = [r["time_s"] for r in leads]
    return {"grids": len(rows), "leads": len(times),
            "leads_facing_goal_yaw": sum(r["goal_yaw_error_rad"] <= HEADING_OK_RAD for r in leads),
            "leads_through_tall_obstacle": sum((r["tall_obstacle_clearance_m"] or 0.0) < 0.0 for r in leads),
            "no_lead": sum(r["outcome"] == "no_lead" for r in rows),
            "search_budget": sum(r["outcome"] == "search_budget" for r in rows),
            "median_s": statistics.median(times) if times else None,
            "p99_s": float(np.percentile(times, 99)) if times else None}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="6 seeds")
    parser.add_argument("--seeds", type=int, default=30, help="seeds 0 .. N - 1")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--family", default="mixed")
    parser.add_argument("--torso", action="store_true", help="also search with the torso path")
    parser.add_argument("--jsonl", type=Path, help="write one record per grid and search here")
    args = parser.parse_args(argv)
    seeds = range(args.first_seed, args.first_seed + (6 if args.quick else args.seeds))

    robot = RobotModel.from_yaml()
    params = load_search_parameters()
    reach = load_or_fit_reachability(robot, params.reachability)
    rows: dict[str, list[dict]] = {"no_torso": [], "torso": []}
    for seed in seeds:
        grid = generate_grid(seed, args.family)
        variants = [("no_torso", None)]
        if args.torso:
            variants.append(("torso", plan_torso_path(grid).points_xy))
        for label, path in variants:
            row = {"seed": seed, "grid": grid.name, "variant": label, **search_once(grid, robot, reach, params, path)}
            rows[label].append(row)
            print(f"{seed:4d} {label:8s} {row['outcome']:13s} {row['time_s']:7.3f} s  {grid.name}", flush=True)
            if args.jsonl:
                with args.jsonl.open("a") as f:
                    f.write(json.dumps(row) + "\n")
    summary = {label: summarize(r) for label, r in rows.items() if r}
    for label, s in summary.items():
        median = "-" if s["median_s"] is None else f"{s['median_s']:.3f}"
        p99 = "-" if s["p99_s"] is None else f"{s['p99_s']:.3f}"
        print(f"{label}: lead on {s['leads']}/{s['grids']} (no lead {s['no_lead']}, budget {s['search_budget']}), "
              f"search median {median} s, p99 {p99} s; facing the goal yaw {s['leads_facing_goal_yaw']}, "
              f"CoM through a tall obstacle {s['leads_through_tall_obstacle']}")
    print(json.dumps({"family": args.family, "seeds": [seeds.start, seeds.stop - 1], **summary}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
