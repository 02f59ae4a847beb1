"""`rebar study` and `rebar ablation`: the paper's case studies over several seeds (section VI).

For each grid, seed and torso-path setting, a fresh experience store is accumulated until
five consecutive trials reach the goal (or the trial limit); the table reports the trials
to the first success and to five consecutive successes.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from rebar_planner.commands import CommandError, add_params_option, checked_params_dir, params_record

CONSECUTIVE = 5


def register(subparsers) -> None:
    study = subparsers.add_parser("study", help="case studies: trials to success over seeds")
    study.add_argument("--grids", nargs="+", default=["case1", "case2", "case3"], help="grid files or names")
    study.add_argument("--torso", choices=["on", "off", "both"], default="on", help="torso-path guidance")
    _common(study)
    ablation = subparsers.add_parser("ablation", help="case2 with and without the torso path, same seeds")
    ablation.add_argument("--grid", default="case2", help="grid file or name")
    _common(ablation)
    ablation.set_defaults(func=lambda args: run(args, [args.grid], [True, False]))
    study.set_defaults(func=lambda args: run(args, args.grids, {"on": [True], "off": [False],
                                                                 "both": [True, False]}[args.torso]))


def _common(parser) -> None:
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--trials", type=int, default=60, help="trial limit per run")
    parser.add_argument("--servers", type=int, default=1, help="to_server processes")
    parser.add_argument("--out", required=True, type=Path)
    add_params_option(parser)


def run(args: argparse.Namespace, grids: list[str], torso_settings: list[bool]) -> int:
    from tqdm import tqdm

    from rebar_planner.core.grid import GridError, load_grid
    from rebar_planner.figures import save_trial_figures
    from rebar_planner.harness import Harness
    from rebar_planner.paths import grid_path
    from rebar_planner.pipeline import (
        PipelineError,
        StackOptions,
        accumulate,
        restart_contact_planner,
        start_planning_stack,
        trials_until,
    )

    params_dir = checked_params_dir(args.params_dir)
    out: Path = args.out
    rows = []
    for spec in grids:
        try:
            grid = load_grid(grid_path(spec))
        except GridError as exc:
            raise CommandError(str(exc)) from None
        with Harness(log_dir=out / grid.name / "logs") as harness:
            for torso in torso_settings:
                for seed in args.seeds:
                    label = f"{grid.name}/{'torso' if torso else 'no_torso'}/seed{seed}"
                    run_dir = out / label
                    run_dir.mkdir(parents=True, exist_ok=True)
                    db = run_dir / "experience.sqlite"
                    db.unlink(missing_ok=True)
                    records: list[dict] = []
                    try:
                        if not harness.processes:
                            start_planning_stack(harness, StackOptions(grid_path(spec), db, args.servers,
                                                                       params_dir=params_dir))
                        else:
                            restart_contact_planner(harness, db, params_dir=params_dir)
                        with tqdm(total=args.trials, desc=label, unit="trial") as bar:
                            def on_report(record: dict, bar=bar, records=records) -> None:
                                records.append(record)
                                bar.update(1)
                            accumulate(harness, args.trials, seed, torso, on_report,
                                       stop_when=lambda r: trials_until(r, CONSECUTIVE) is not None)
                    except PipelineError as exc:
                        raise CommandError(f"{label}: {exc}") from None
                    (run_dir / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
                    save_trial_figures(records, run_dir, title=label)
                    rows.append({"grid": grid.name, "torso_path": torso, "seed": seed, "trials": len(records),
                                 "first_success": trials_until(records, 1),
                                 "five_consecutive": trials_until(records, CONSECUTIVE)})
    summary = {"runs": rows, "by_setting": _by_setting(rows), **params_record(params_dir)}
    (out / "study.json").write_text(json.dumps(summary, indent=2))
    _print_table(rows, summary["by_setting"])
    return 0


def _by_setting(rows: list[dict]) -> list[dict]:
    settings: dict[tuple[str, bool], list[dict]] = {}
    for row in rows:
        settings.setdefault((row["grid"], row["torso_path"]), []).append(row)
    result = []
    for (grid, torso), runs in settings.items():
        def median(key: str, runs=runs) -> float | None:
            values = [r[key] for r in runs if r[key] is not None]
            return statistics.median(values) if len(values) == len(runs) else None
        result.append({"grid": grid, "torso_path": torso, "seeds": len(runs),
                       "median_first_success": median("first_success"),
                       "median_five_consecutive": median("five_consecutive"),
                       "reached": sum(r["first_success"] is not None for r in runs)})
    return result


def _print_table(rows: list[dict], settings: list[dict]) -> None:
    print(f"{'grid':28} {'torso':6} {'seed':>4} {'trials':>6} {'first':>6} {'5 in a row':>10}")
    for r in rows:
        print(f"{r['grid']:28} {r['torso_path']!s:6} {r['seed']:>4} {r['trials']:>6} "
              f"{r['first_success'] if r['first_success'] is not None else '-':>6} "
              f"{r['five_consecutive'] if r['five_consecutive'] is not None else '-':>10}")
    for s in settings:
        print(f"median {s['grid']:21} torso={s['torso_path']!s:5} first={s['median_first_success']} "
              f"five={s['median_five_consecutive']} reached {s['reached']}/{s['seeds']}")
    print(json.dumps({"bench": "study", "settings": settings}))
