"""`rebar accumulate`: offline experience accumulation through the node stack (paper section VI)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rebar_planner.commands import CommandError, add_params_option, checked_params_dir, params_record

DEFAULT_DB = Path("~/.local/share/rebar_planner/experience.sqlite")


def register(subparsers) -> None:
    parser = subparsers.add_parser("accumulate", help="offline experience accumulation (planning trials)")
    parser.add_argument("--grid", required=True, help="grid YAML file or scenario name")
    parser.add_argument("--trials", required=True, type=int, help="trials of the run (a resumed run continues)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampled TO target configurations")
    parser.add_argument("--no-torso-path", action="store_true", help="search without the torso-path term")
    parser.add_argument("--experience", type=Path, default=DEFAULT_DB, help="experience store (SQLite)")
    parser.add_argument("--servers", type=int, default=1, help="to_server processes to start")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    add_params_option(parser)
    parser.set_defaults(func=run)


def committed_trials(db: Path, grid, use_torso_path: bool) -> list[dict]:
    """Trials a previous (perhaps crashed) run already committed: a resumed run continues after them."""
    from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore
    from rebar_planner.core.robot import RobotConfig

    if not db.exists():
        return []
    with ExperienceStore(db) as store:
        key = ExperienceKey.of(RobotConfig.from_yaml().name, grid)
        return store.trials(key, "torso" if use_torso_path else "no_torso")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from rebar_planner.core.grid import GridError, load_grid
    from rebar_planner.figures import save_trial_figures
    from rebar_planner.harness import Harness
    from rebar_planner.paths import grid_path
    from rebar_planner.pipeline import PipelineError, StackOptions, accumulate, start_planning_stack

    if args.trials < 1 or args.servers < 1:
        raise CommandError(f"--trials and --servers must be at least 1, got {args.trials} and {args.servers}")
    params_dir = checked_params_dir(args.params_dir)
    try:
        grid = load_grid(grid_path(args.grid))
    except GridError as exc:
        raise CommandError(str(exc)) from None
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    db = args.experience.expanduser()
    db.parent.mkdir(parents=True, exist_ok=True)
    jsonl = out / "trials.jsonl"
    records: list[dict] = []
    bar = tqdm(total=args.trials, desc=f"accumulating on {grid.name}", unit="trial")
    previous = committed_trials(db, grid, not args.no_torso_path)
    bar.update(len(previous))

    def on_report(record: dict) -> None:
        records.append(record)
        with jsonl.open("a") as f:
            f.write(json.dumps(record) + "\n")
        bar.n = record["index"] + 1
        bar.set_postfix(goal=sum(r["reached_goal"] for r in records), refresh=True)

    jsonl.write_text("".join(json.dumps(r) + "\n" for r in previous))
    options = StackOptions(grid_path(args.grid), db, servers=args.servers, params_dir=params_dir)
    try:
        with Harness(log_dir=out / "logs") as harness:
            start_planning_stack(harness, options)
            summary = accumulate(harness, args.trials, args.seed, not args.no_torso_path, on_report)
    except PipelineError as exc:
        raise CommandError(str(exc)) from None
    finally:
        bar.close()
    guidance = "without" if args.no_torso_path else "with"
    save_trial_figures(previous + records, out, title=f"{grid.name}: {guidance} torso path")
    summary.update(grid=grid.name, use_torso_path=not args.no_torso_path, trials_this_session=len(records),
                   experience=str(db), **params_record(params_dir))
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary))
    return 0 if summary["success"] else 1
