"""`rebar check-plan PLAN_DIR`: re-check what `rebar plan --out DIR` wrote, independently of the TO.

Prints one row per transition (core/plan_check.py), then one JSON line; exits 1 naming the
failing checks.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rebar_planner.commands import CommandError


def register(subparsers) -> None:
    parser = subparsers.add_parser("check-plan", help="re-check a written plan with pinocchio and coal")
    parser.add_argument("plan_dir", type=Path, help="directory `rebar plan --out` wrote (plan.json, trajectory.npz)")
    parser.add_argument("--grid", help="grid YAML file or scenario name (default: the shipped scenario whose "
                                       "fingerprint plan.json names)")
    parser.add_argument("--robot", type=Path, help="robot YAML (default config/robot/go1.yaml)")
    parser.add_argument("--to-params", type=Path, help="to_server parameters: friction coefficient mu, gravity "
                                                       "(default config/params/to_server.yaml)")
    parser.add_argument("--search-params", type=Path, help="search parameters: footfall sequence "
                                                           "(default config/params/contact_planner.yaml)")
    parser.set_defaults(func=run)


def _grid_for(spec: str | None, fingerprint: str):
    """The grid named on the command line, or the shipped scenario the plan was made on."""
    from rebar_planner.core.grid import GridError, load_grid
    from rebar_planner.paths import config_path, grid_path

    try:
        if spec is not None:
            return load_grid(grid_path(spec))
        for path in sorted(config_path("grids").glob("*.yaml")):
            grid = load_grid(path)
            if grid.fingerprint() == fingerprint:
                return grid
    except GridError as exc:
        raise CommandError(str(exc)) from None
    raise CommandError(f"no shipped grid has the plan's fingerprint {fingerprint[:12]!r}: pass --grid FILE")


def run(args: argparse.Namespace) -> int:
    from rebar_planner.core.params_file import read_ros_parameters
    from rebar_planner.core.plan_check import PlanFileError, check_plan, read_plan
    from rebar_planner.core.robot import RobotModel
    from rebar_planner.core.search import load_search_parameters
    from rebar_planner.paths import config_path

    try:
        plan = read_plan(args.plan_dir)
        grid = _grid_for(args.grid, plan.grid_fingerprint)
        to_params = read_ros_parameters(args.to_params or config_path("params", "to_server.yaml"))
        footfall = load_search_parameters(args.search_params or config_path("params", "contact_planner.yaml")) \
            .mode_graph.footfall_sequence
        robot = RobotModel.from_yaml(args.robot)
        report = check_plan(plan, grid, robot, float(to_params["friction_coefficient"]), tuple(footfall),
                            float(to_params.get("gravity_mps2", 9.81)))
    except (PlanFileError, ValueError, KeyError, OSError) as exc:
        raise CommandError(f"{type(exc).__name__}: {exc}") from None
    print(f"plan {args.plan_dir} on grid {grid.name!r}: {len(plan.modes)} modes, {len(report.transitions)} transitions")
    print(report.table())
    for check, detail in report.failures:
        print(f"FAIL {check}: {detail}")
    print(json.dumps({"ok": report.ok, "transitions": len(report.transitions), "failed_checks": report.failed_checks,
                      "failures": [{"check": c, "detail": d} for c, d in report.failures]}))
    if not report.ok:
        raise CommandError(f"plan check failed: {', '.join(report.failed_checks)}")
    return 0
