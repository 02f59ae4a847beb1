"""`rebar plan`: one plan from what the experience store knows, written as plan.json + trajectory."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rebar_planner.commands import CommandError, add_params_option, checked_params_dir
from rebar_planner.commands.accumulate import DEFAULT_DB


def register(subparsers) -> None:
    parser = subparsers.add_parser("plan", help="plan a traversal with the accumulated experience")
    parser.add_argument("--grid", required=True, help="grid YAML file or scenario name")
    parser.add_argument("--experience", type=Path, default=DEFAULT_DB, help="experience store (SQLite)")
    parser.add_argument("--no-torso-path", action="store_true", help="search without the torso-path term")
    parser.add_argument("--servers", type=int, default=1, help="to_server processes to start")
    parser.add_argument("--timeout", type=float, default=600.0, help="planning budget, s")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    add_params_option(parser)
    parser.set_defaults(func=run)


def plan_document(response) -> dict:
    """plan.json: footholds per mode (leg, bar id, coparameter, position), cost and search statistics."""
    def foothold(f) -> dict:
        return {"leg": f.leg, "bar_id": f.bar_id, "coparameter": f.coparameter,
                "position_m": [f.position.x, f.position.y, f.position.z]}

    plan = response.plan
    return {
        "grid_fingerprint": plan.grid_fingerprint,
        "cost": plan.cost,
        "search_time_s": plan.search_time,
        "expanded_nodes": plan.expanded_nodes,
        "used_torso_path": plan.used_torso_path,
        "start_footholds": [foothold(f) for f in plan.start_footholds],
        "modes": [{"swing_leg": m.swing_leg, "stance": [foothold(f) for f in m.stance],
                   "nominal_com_m": [m.nominal_com.x, m.nominal_com.y, m.nominal_com.z]} for m in plan.modes],
    }


def run(args: argparse.Namespace) -> int:
    from rebar_planner.core.grid import GridError, load_grid
    from rebar_planner.figures import save_top_view
    from rebar_planner.harness import Harness
    from rebar_planner.nodes.conversions import trajectory_from_msg
    from rebar_planner.paths import grid_path
    from rebar_planner.pipeline import PipelineError, StackOptions, plan, start_planning_stack

    params_dir = checked_params_dir(args.params_dir)
    try:
        grid = load_grid(grid_path(args.grid))
    except GridError as exc:
        raise CommandError(str(exc)) from None
    db = args.experience.expanduser()
    if not db.exists():
        raise CommandError(f"no experience store at {db}: run `rebar accumulate` first")
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        with Harness(log_dir=args.out / "logs") as harness:
            start_planning_stack(harness, StackOptions(grid_path(args.grid), db, args.servers, params_dir=params_dir))
            response = plan(harness, not args.no_torso_path, args.timeout)
    except PipelineError as exc:
        raise CommandError(str(exc)) from None
    if not response.success:
        raise CommandError(f"planning failed (status {response.status}): {response.message}")
    document = plan_document(response)
    (args.out / "plan.json").write_text(json.dumps(document, indent=2))
    trajectory = trajectory_from_msg(response.trajectory)
    trajectory.save_npz(args.out / "trajectory.npz")
    footholds = [(f["leg"], np.array(f["position_m"])) for m in document["modes"] for f in m["stance"]]
    save_top_view(grid, args.out / "plan.png", torso_path=trajectory.base_pose[:, :2], footholds=footholds,
                  title=f"{grid.name}: plan of {len(document['modes'])} modes")
    print(json.dumps({"modes": len(document["modes"]), "cost": document["cost"],
                      "duration_s": trajectory.duration_s, "out": str(args.out)}))
    return 0
