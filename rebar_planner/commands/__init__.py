"""Subcommands of the `rebar` command; each module registers one subcommand."""

from __future__ import annotations

import argparse
from pathlib import Path


class CommandError(RuntimeError):
    """A command failed; the message is the one-line reason printed to the user."""


def add_params_option(parser: argparse.ArgumentParser) -> None:
    """``--params DIR``: the nodes a command starts read ``DIR/<executable>.yaml`` where there is one."""
    parser.add_argument("--params", type=Path, default=None, metavar="DIR", dest="params_dir",
                        help="directory of <executable>.yaml parameter files used in place of the installed "
                             "config/params ones (a node without one there keeps the installed file), or the name "
                             "of a profile in config/profiles (realistic)")


def checked_params_dir(params_dir: Path | None) -> Path | None:
    """``--params DIR`` checked before anything starts (every *.yaml a ros__parameters file), else CommandError."""
    from rebar_planner.paths import ParamsFileError, check_params_dir, params_dir_of

    if params_dir is None:
        return None
    params_dir = params_dir_of(params_dir)
    try:
        check_params_dir(params_dir)
    except ParamsFileError as exc:
        raise CommandError(f"--params: {exc}") from None
    return params_dir.resolve()  # the nodes may run in another working directory


def params_record(params_dir: Path | None) -> dict:
    """Which parameter files a run's nodes read, for its summary: the directory and the files it overrides."""
    from rebar_planner.paths import check_params_dir, config_path

    return {"params_dir": None if params_dir is None else str(params_dir),
            "params_overrides": [] if params_dir is None else [p.name for p in check_params_dir(params_dir)],
            "installed_params_dir": str(config_path("params"))}
