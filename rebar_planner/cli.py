"""The `rebar` command (docs/architecture.md): one console command with subcommands."""

from __future__ import annotations

import argparse
import importlib
import sys

from rebar_planner.commands import CommandError
from rebar_planner.offscreen_gl import choose_offscreen_gl

choose_offscreen_gl()  # before build_parser imports the commands (and mujoco): rebar bag render, the demo's video

# Modules under rebar_planner/commands/, each with register(subparsers).
COMMAND_MODULES: tuple[str, ...] = ("grid", "experience", "bag", "reachability", "accumulate", "plan", "check_plan",
                                     "study", "demo")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rebar", description="Quadruped rebar-grid traversal planning.")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"rebar_planner.commands.{name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CommandError as exc:
        print(f"rebar {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"rebar {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
