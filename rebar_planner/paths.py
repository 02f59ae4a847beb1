"""Where the package's configuration lives: the source tree, or share/rebar_planner when installed."""

from __future__ import annotations

import os
import sys
from functools import cache
from pathlib import Path

PACKAGE = "rebar_planner"


@cache
def share_dir() -> Path:
    """The directory holding ``config/``: the source checkout, else the ament share dir, else the venv's."""
    source = Path(__file__).resolve().parents[1]
    if (source / "config").is_dir() and (source / "package.xml").is_file():
        return source
    installed = Path(sys.prefix) / "share" / PACKAGE  # the venv prefix, without a sourced ROS environment
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            return Path(get_package_share_directory(PACKAGE))
        except PackageNotFoundError:
            pass
    return installed


def config_path(*parts: str) -> Path:
    """A file under ``config/``, e.g. ``config_path("grids", "case1.yaml")``."""
    return share_dir().joinpath("config", *parts)


def node_params_file(executable: str) -> Path | None:
    """``config/params/<executable>.yaml``, as a launch file would pass it; None when the node has none."""
    path = config_path("params", f"{executable}.yaml")
    return path if path.is_file() else None


def grid_path(name_or_path: str) -> Path:
    """A scenario name (``case1``) or a grid file path."""
    candidate = Path(name_or_path)
    if candidate.suffix in {".yaml", ".yml"} or candidate.exists():
        return candidate
    return config_path("grids", f"{name_or_path}.yaml")
