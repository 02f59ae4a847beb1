"""`rebar experience info|export|import --experience DB`: inspect and move accumulated experience."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rebar_planner.commands import CommandError


def register(subparsers) -> None:
    parser = subparsers.add_parser("experience", help="inspect, export or import an experience database")
    actions = parser.add_subparsers(dest="experience_command", required=True, metavar="ACTION")
    info = actions.add_parser("info", help="summarise what the database holds, per robot and grid")
    info.add_argument("--experience", required=True, type=Path, metavar="DB", help="experience database (SQLite)")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=run_info)
    export = actions.add_parser("export", help="write every attempt, trial record and stored plan as one JSON file")
    export.add_argument("--experience", required=True, type=Path, metavar="DB", help="experience database (SQLite)")
    export.add_argument("--out", required=True, metavar="FILE", help="JSON file to write ('-' for stdout)")
    export.set_defaults(func=run_export)
    load = actions.add_parser("import", help="merge a JSON export into the database (created if missing)")
    load.add_argument("file", type=Path, help="JSON file written by 'rebar experience export'")
    load.add_argument("--experience", required=True, type=Path, metavar="DB", help="experience database (SQLite)")
    load.set_defaults(func=run_import)


def _open(path: Path, create: bool = False):
    import sqlite3

    from rebar_planner.core.experience_store import ExperienceStore, ExperienceStoreError

    if not create and not path.is_file():
        raise CommandError(f"no experience database at {str(path)!r}")
    try:
        return ExperienceStore(path)
    except (sqlite3.DatabaseError, ExperienceStoreError) as exc:
        raise CommandError(f"{path}: cannot open the experience database: {exc}") from None


def run_info(args: argparse.Namespace) -> int:
    with _open(args.experience) as store:
        info = store.info()
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"{info['path']}: schema version {info['schema_version']}, {len(info['experiences'])} experience(s)")
    for e in info["experiences"]:
        runs = ", ".join(f"{run}: {n} trials" for run, n in e["trials_by_run"].items()) or "no trials"
        print(f"  robot {e['robot']}, grid {e['grid_name'] or '?'} ({e['grid'][:12]}): {e['attempts']} attempts "
              f"({e['infinite_cost_attempts']} with infinite cost), {runs}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    with _open(args.experience) as store:
        text = json.dumps(store.export_json(), indent=1, allow_nan=False)
    if args.out == "-":
        sys.stdout.write(text + "\n")
        return 0
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n", encoding="utf-8")
    except OSError as exc:
        raise CommandError(f"cannot write {str(out)!r}: {exc.strerror}") from None
    print(out)
    return 0


def run_import(args: argparse.Namespace) -> int:
    from rebar_planner.core.experience_store import ExperienceStoreError

    try:
        data = json.loads(args.file.read_text(encoding="utf-8"))
    except OSError as exc:
        raise CommandError(f"cannot read {str(args.file)!r}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise CommandError(f"{args.file}: not JSON ({exc.msg} at line {exc.lineno})") from None
    with _open(args.experience, create=True) as store:
        try:
            added = store.import_json(data)
        except ExperienceStoreError as exc:
            raise CommandError(f"{args.file}: {exc}") from None
    print(json.dumps({"imported": str(args.file), "into": str(args.experience), **added}))
    return 0
