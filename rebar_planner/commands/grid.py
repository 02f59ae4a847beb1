"""`rebar grid check FILE`, `rebar grid show FILE... --out DIR` and `rebar grid generate --seed N --out DIR`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rebar_planner.commands import CommandError


def register(subparsers) -> None:
    parser = subparsers.add_parser("grid", help="validate, draw or generate grid files")
    actions = parser.add_subparsers(dest="grid_command", required=True, metavar="ACTION")
    check = actions.add_parser("check", help="validate a grid file and print a summary")
    check.add_argument("file", help="grid YAML file or scenario name (case1, case2, case3)")
    check.add_argument("--json", action="store_true", help="print the summary as JSON")
    check.set_defaults(func=run_check)
    show = actions.add_parser("show", help="write a top-view PNG of a grid, or a sheet of several (sheet.png)")
    show.add_argument("file", nargs="+",
                      help="grid YAML files, scenario names or directories of grid files (several: one sheet)")
    show.add_argument("--out", required=True, type=Path, help="output directory")
    show.set_defaults(func=run_show)
    generate = actions.add_parser("generate", help="write seeded procedural grid files (grid YAML v1)")
    generate.add_argument("--seed", type=int, required=True, help="first seed")
    generate.add_argument("--count", type=int, default=1, help="number of grids: seeds N .. N + count - 1")
    generate.add_argument("--family", default="mixed",
                          help="comma-separated families (lattice, rotated, holes, steps, mixed_diameter, pillars, "
                               "barriers, debris, turn; obstacles = the three obstacle kinds; all), or mixed: a "
                               "random subset per seed (default)")
    generate.add_argument("--out", required=True, type=Path, help="output directory")
    generate.add_argument("--sheet", action="store_true", help="also draw them all on DIR/sheet.png")
    generate.set_defaults(func=run_generate)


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


def _grid_specs(specs: list[str]) -> list[str]:
    """Files and scenario names as given, each directory replaced by its grid files in name order."""
    out: list[str] = []
    for spec in specs:
        path = Path(spec)
        out.extend(sorted(str(p) for p in (*path.glob("*.yaml"), *path.glob("*.yml"))) if path.is_dir() else [spec])
    return out


def run_show(args: argparse.Namespace) -> int:
    specs = _grid_specs(args.file)
    if not specs:
        raise CommandError(f"no grid files in {' '.join(args.file)}")
    grids = [_load(spec) for spec in specs]
    if len(grids) == 1 and not Path(args.file[0]).is_dir():
        from rebar_planner.figures import save_top_view

        grid = grids[0]
        path = save_top_view(grid, args.out / f"{grid.name}.png")
        (args.out / f"{grid.name}.json").write_text(json.dumps(summary(grid), indent=2))
    else:
        path = _save_sheet(grids, args.out)
    print(path)
    return 0


def _save_sheet(grids: list, out: Path) -> Path:
    from rebar_planner.grid_sheet import save_grid_sheet

    path = save_grid_sheet(grids, out / "sheet.png")
    (out / "sheet.json").write_text(json.dumps([summary(g) for g in grids], indent=2))
    return path


def run_generate(args: argparse.Namespace) -> int:
    from rebar_planner.core.grid import save_grid
    from rebar_planner.core.grid_generator import GridGenerationError, generate_grid, resolve_families

    if args.count < 1:
        raise CommandError(f"--count must be at least 1, got {args.count}")
    try:
        resolve_families(args.family, args.seed)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    args.out.mkdir(parents=True, exist_ok=True)
    grids = []
    for seed in range(args.seed, args.seed + args.count):
        try:
            grid = generate_grid(seed, args.family)
        except GridGenerationError as exc:
            raise CommandError(str(exc)) from None
        path = args.out / f"{grid.name}.yaml"
        save_grid(grid, path)
        grids.append(grid)
        print(path)
    if args.sheet:
        print(_save_sheet(grids, args.out))
    return 0
