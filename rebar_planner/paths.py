"""Where the package's configuration lives: the source tree, or share/rebar_planner when installed."""

from __future__ import annotations

import os
import sys
from functools import cache
from pathlib import Path

import yaml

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


class ParamsFileError(ValueError):
    """A parameters directory that does not exist, or a file in it that is not a ``ros__parameters`` YAML file."""


def params_dir_of(name_or_path: str | Path) -> Path:
    """A parameters directory, or the name of a profile under ``config/profiles/`` (``realistic``)."""
    path = Path(name_or_path)
    profile = config_path("profiles", str(name_or_path))
    return profile if not path.exists() and profile.is_dir() else path


def node_params_file(executable: str, params_dir: Path | None = None) -> Path | None:
    """The parameter file a node is started with: ``params_dir/<executable>.yaml`` when that directory holds one
    (checked, so that a broken override fails before anything starts), else the installed
    ``config/params/<executable>.yaml``, as a launch file would pass it; None when there is neither."""
    if params_dir is not None:
        _check_is_dir(params_dir)
        override = Path(params_dir) / f"{executable}.yaml"
        if override.is_file():
            check_ros_parameters_file(override)
            return override
    path = config_path("params", f"{executable}.yaml")
    return path if path.is_file() else None


def check_params_dir(params_dir: Path) -> list[Path]:
    """Every ``*.yaml`` file of a parameters directory, each checked as a ``ros__parameters`` file."""
    _check_is_dir(params_dir)
    files = sorted(Path(params_dir).glob("*.yaml"))
    for path in files:
        check_ros_parameters_file(path)
    return files


def _check_is_dir(params_dir: Path) -> None:
    """Refuse a parameters directory that is missing or a file: a typo must not silently mean "the defaults"."""
    if not Path(params_dir).exists():
        raise ParamsFileError(f"parameters directory {params_dir} does not exist")
    if not Path(params_dir).is_dir():
        raise ParamsFileError(f"parameters directory {params_dir} is not a directory")


def check_ros_parameters_file(path: Path) -> None:
    """Raise ParamsFileError unless ``path`` is YAML of ``<node>: ros__parameters: {name: value}`` sections, the
    form ``--params-file`` takes (node names may nest, as in ``/ns: node: ros__parameters:``)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamsFileError(f"{path}: cannot read it ({exc})") from None
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        raise ParamsFileError(f"{path}: not valid YAML{line} ({getattr(exc, 'problem', None) or exc})") from None
    if data is None:
        raise ParamsFileError(f"{path}: the file is empty; expected '<node>: ros__parameters: ...' (e.g. '/**:')")
    if not isinstance(data, dict):
        raise ParamsFileError(f"{path}: expected '<node>: ros__parameters: ...' sections (e.g. '/**:'), got "
                              f"{data!r}")
    for node, section in data.items():
        _check_node_section(path, str(node), section)


def _check_node_section(path: Path, node: str, section: object) -> None:
    """One ``<node>:`` entry: a ``ros__parameters`` mapping, or namespace levels that lead to one."""
    if not isinstance(section, dict) or not section:
        raise ParamsFileError(f"{path}: {node}: expected a mapping with 'ros__parameters', got {section!r}")
    if "ros__parameters" not in section:
        for child, value in section.items():  # a namespace level above the node's name
            _check_node_section(path, f"{node}/{child}", value)
        return
    if not isinstance(section["ros__parameters"], dict):
        raise ParamsFileError(f"{path}: {node}: ros__parameters must be a mapping of parameter names to values, "
                              f"got {section['ros__parameters']!r}")


def grid_path(name_or_path: str) -> Path:
    """A scenario name (``case1``) or a grid file path."""
    candidate = Path(name_or_path)
    if candidate.suffix in {".yaml", ".yml"} or candidate.exists():
        return candidate
    return config_path("grids", f"{name_or_path}.yaml")
