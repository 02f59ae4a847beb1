"""Launch descriptions of the stacks for ``ros2 launch``: stacks.py's NodeSpec lists as launch_ros Nodes.

``launch/planning.launch.py``, ``execution.launch.py`` and ``demo.launch.py`` each call stack_description()
with their stack's name. The launch arguments are read when the description is launched (an OpaqueFunction),
turned into the same stacks.py calls the harness makes (pipeline.start_planning_stack,
execution.start_execution_nodes, execution.start_recorder), and each NodeSpec becomes one Node with its
parameter file first and its parameters over it, as ``--params-file`` then ``-p`` on the harness's command line.
``launch`` and ``launch_ros`` are imported only in the functions that build actions: this module loads
without a ROS install.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rebar_planner import stacks
from rebar_planner.paths import grid_path, params_dir_of


@dataclass(frozen=True)
class LaunchArgument:
    """One ``name:=value`` argument of a launch file, its default and what it means."""

    name: str
    default: str
    description: str


GRID = LaunchArgument("grid", "case1", "scenario (case1, case2, case3) or grid file; "
                      "execution.launch.py: \"\" = another stack publishes the grid")
SERVERS = LaunchArgument("servers", "1", "how many to_server processes solve transitions")
EXPERIENCE_DB = LaunchArgument("experience_db", "", "SQLite experience store of the contact_planner "
                               "(\"\": its parameter file's, ~/.local/share/rebar_planner/experience.sqlite)")
PARAMS_DIR = LaunchArgument("params_dir", "", "directory (or profile name, e.g. realistic) of <executable>.yaml "
                            "files used in place of the installed config/params ones (\"\": those)")
NAMESPACE = LaunchArgument("namespace", "", "namespace of every node (\"\": the root, else e.g. /robotA)")
BAG = LaunchArgument("bag", "", "directory of the new bag the recorder writes (\"\": ./rosbag2_<time>)")


def _params_dir(values: Mapping[str, str]) -> Path | None:
    return params_dir_of(values[PARAMS_DIR.name]) if values[PARAMS_DIR.name] else None


def _servers(values: Mapping[str, str]) -> int:
    text = values[SERVERS.name]
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"launch argument servers: a whole number of TO servers, got {text!r}") from None


def planning_specs(values: Mapping[str, str]) -> list[stacks.NodeSpec]:
    """grid_map, torso_planner, the to_servers and the contact_planner, as start_planning_stack starts them."""
    return stacks.planning_nodes(grid_path(values[GRID.name]), values[EXPERIENCE_DB.name], _servers(values),
                                 _params_dir(values), values[NAMESPACE.name])


def execution_specs(values: Mapping[str, str], grid_map: bool = True) -> list[stacks.NodeSpec]:
    """grid_map (``grid_map`` and a grid given), sim, controller and recorder, as `rebar demo` starts them."""
    grid = grid_path(values[GRID.name]) if grid_map and values[GRID.name] else None
    params_dir, namespace = _params_dir(values), values[NAMESPACE.name]
    return [*stacks.execution_nodes(grid, params_dir=params_dir, namespace=namespace),
            stacks.recorder_node(values[BAG.name], params_dir, namespace)]


def demo_specs(values: Mapping[str, str]) -> list[stacks.NodeSpec]:
    """The planning stack and the execution nodes on its grid: what `rebar demo` starts."""
    return [*planning_specs(values), *execution_specs(values, grid_map=False)]


STACKS: dict[str, tuple[tuple[LaunchArgument, ...], Callable[[Mapping[str, str]], list[stacks.NodeSpec]]]] = {
    "planning": ((GRID, SERVERS, EXPERIENCE_DB, PARAMS_DIR, NAMESPACE), planning_specs),
    "execution": ((GRID, BAG, PARAMS_DIR, NAMESPACE), execution_specs),
    "demo": ((GRID, SERVERS, EXPERIENCE_DB, BAG, PARAMS_DIR, NAMESPACE), demo_specs),
}


def node_action(spec: stacks.NodeSpec) -> Any:
    """A launch_ros Node running ``spec``: its parameter file, then its parameters over it."""
    from launch_ros.actions import Node

    files = [str(spec.params_file)] if spec.params_file is not None else []
    overrides = [dict(spec.parameters)] if spec.parameters else []
    return Node(package=stacks.PACKAGE, executable=spec.executable, name=spec.name, namespace=spec.namespace,
                parameters=[*files, *overrides], output="screen")


def stack_description(stack: str) -> Any:
    """The LaunchDescription of ``stack`` (planning, execution, demo): its arguments, then its nodes."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration

    arguments, specs = STACKS[stack]

    def nodes(context: Any) -> list[Any]:
        values = {a.name: LaunchConfiguration(a.name).perform(context) for a in arguments}
        return [node_action(spec) for spec in specs(values)]

    return LaunchDescription([*(DeclareLaunchArgument(a.name, default_value=a.default, description=a.description)
                                for a in arguments), OpaqueFunction(function=nodes)])
