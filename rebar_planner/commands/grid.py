"""`rebar grid check FILE` and `rebar grid show FILE --out DIR`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rebar_planner.commands import CommandError


def register(subparsers) -> None:
    parser = subparsers.add_parser("grid", help="validate or draw a grid file")
    actions = parser.add_subparsers(dest="grid_command", required=True, metavar="ACTION")
    check = actions.add_parser("check", help="validate a grid file and print a summary")
    check.add_argument("file", help="grid YAML file or scenario name (case1, case2, case3)")
    check.add_argument("--json", action="store_true", help="print the summary as JSON")
    check.set_defaults(func=run_check)
    show = actions.add_parser("show", help="write a top-view PNG of the grid")
    show.add_argument("file", help="grid YAML file or scenario name")
    show.add_argument("--out", required=True, type=Path, help="output directory")
    show.set_defaults(func=run_show)


def _load(spec: str):
    from rebar_planner.core.grid import GridError, load_grid
    from rebar_planner.paths import grid_path

    try:
        return load_grid(grid_path(spec))
    except GridError as exc:
        raise CommandError(str(exc)) from None


def summary(grid) -> dict:
    lo, hi = grid.extent()
    return {
        "name": grid.name,
        "bars": len(grid.bars),
        "obstacles": len(grid.obstacles),
        "extent_m": {"x": [float(lo[0]), float(hi[0])], "y": [float(lo[1]), float(hi[1])]},
        "start": [grid.start.x, grid.start.y, grid.start.yaw],
        "goal": [grid.goal.x, grid.goal.y, grid.goal.yaw],
        "fingerprint": grid.fingerprint(),
    }


def run_check(args: argparse.Namespace) -> int:
    info = summary(_load(args.file))
    if args.json:
        print(json.dumps(info))
    else:
        ext = info["extent_m"]
        print(f"{info['name']}: {info['bars']} bars, {info['obstacles']} obstacles, "
              f"extent x {ext['x'][0]:.2f}..{ext['x'][1]:.2f} m, y {ext['y'][0]:.2f}..{ext['y'][1]:.2f} m, "
              f"start ({info['start'][0]:.2f}, {info['start'][1]:.2f}), goal ({info['goal'][0]:.2f}, "
              f"{info['goal'][1]:.2f}): OK")
    return 0


def run_show(args: argparse.Namespace) -> int:
    from rebar_planner.figures import save_top_view

    grid = _load(args.file)
    path = save_top_view(grid, args.out / f"{grid.name}.png")
    (args.out / f"{grid.name}.json").write_text(json.dumps(summary(grid), indent=2))
    print(path)
    return 0
