"""The node processes of each stack, as data: one list that the harness starts and the launch files describe.

A stack is a list of NodeSpec: executable, node name, namespace, the parameter file it is started with
(``params_dir/<executable>.yaml`` or the installed ``config/params`` one, paths.node_params_file), the
parameters set over that file, and the service or topic whose appearance says it is ready. The harness
(pipeline.py, execution.py) and ``launch/*.launch.py`` (through rebar_planner/launch_actions.py) both build
their processes from these functions, so the two cannot drift apart. No ROS import here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rebar_planner.paths import node_params_file

PACKAGE = "rebar_planner"
RECORDER_FLUSH_PERIOD_S = 0.5  # s: the harness's bags lose at most this much when a run is killed

# Ready names, relative to the stack's namespace (qualified() gives the graph name).
GRID_MAP_READY_SERVICE = "grid_map/load_grid"
TORSO_PLANNER_READY_TOPIC = "torso_path"
CONTACT_PLANNER_READY_SERVICE = "plan"
SIM_READY_SERVICE = "sim/reset"
CONTROLLER_READY_SERVICE = "stand"
RECORDER_READY_SERVICE = "recorder/get_parameters"


@dataclass(frozen=True)
class NodeSpec:
    """One node process: what is run, under which name and namespace, with which parameters."""

    executable: str
    name: str
    params_file: Path | None  # the node's ros__parameters file; None: it has none
    parameters: dict[str, Any] = field(default_factory=dict)  # set over the file (-p name:=value)
    namespace: str = ""  # "" is the root namespace, else e.g. "/robotA"
    ready_service: str | None = None  # relative to the namespace
    ready_topic: str | None = None  # relative to the namespace

    @property
    def ready_service_name(self) -> str | None:
        """The fully qualified ready service, or None."""
        return None if self.ready_service is None else qualified(self.namespace, self.ready_service)

    @property
    def ready_topic_name(self) -> str | None:
        """The fully qualified ready topic, or None."""
        return None if self.ready_topic is None else qualified(self.namespace, self.ready_topic)


def normalized_namespace(namespace: str) -> str:
    """``robotA``, ``/robotA/`` -> ``/robotA``; "" and "/" -> "" (the root)."""
    stripped = namespace.strip().strip("/")
    return f"/{stripped}" if stripped else ""


def qualified(namespace: str, name: str) -> str:
    """The graph name of ``name`` (relative, or absolute and kept) in ``namespace``."""
    if name.startswith("/"):
        return name
    return f"{normalized_namespace(namespace)}/{name}"


def to_server_name(index: int) -> str:
    """Node name of the ``index``-th TO server."""
    return f"to_server_{index}"


def to_server_service_name(index: int) -> str:
    """The ``service_name`` parameter of the ``index``-th TO server: relative, so that it follows the namespace."""
    return f"{to_server_name(index)}/solve_transition"


def grid_map_node(grid_file: Path | str, params_dir: Path | None = None, namespace: str = "") -> NodeSpec:
    """grid_map publishing ``grid_file`` (a path; paths.grid_path resolves scenario names)."""
    return NodeSpec("grid_map", "grid_map", node_params_file("grid_map", params_dir), {"grid_file": str(grid_file)},
                    normalized_namespace(namespace), ready_service=GRID_MAP_READY_SERVICE)


def torso_planner_node(params_dir: Path | None = None, namespace: str = "") -> NodeSpec:
    """torso_planner, ready once its latched torso path is published."""
    return NodeSpec("torso_planner", "torso_planner", node_params_file("torso_planner", params_dir), {},
                    normalized_namespace(namespace), ready_topic=TORSO_PLANNER_READY_TOPIC)


def to_server_node(index: int, params_dir: Path | None = None, namespace: str = "",
                   parameters: dict[str, Any] | None = None, solver: str = "") -> NodeSpec:
    """The ``index``-th to_server: ``parameters`` over its file, its own service name, ``solver`` if given."""
    params = {**(parameters or {}), "service_name": to_server_service_name(index),
              **({"solver": solver} if solver else {})}
    return NodeSpec("to_server", to_server_name(index), node_params_file("to_server", params_dir), params,
                    normalized_namespace(namespace), ready_service=to_server_service_name(index))


def contact_planner_node(experience_db: Path | str = "", params_dir: Path | None = None, namespace: str = "",
                         parameters: dict[str, Any] | None = None) -> NodeSpec:
    """contact_planner on ``experience_db`` ("": its parameter file's, the user's data directory)."""
    params = {**(parameters or {}), **({"experience_db": str(experience_db)} if str(experience_db) else {})}
    return NodeSpec("contact_planner", "contact_planner", node_params_file("contact_planner", params_dir), params,
                    normalized_namespace(namespace), ready_service=CONTACT_PLANNER_READY_SERVICE)


def planning_nodes(grid_file: Path | str, experience_db: Path | str = "", servers: int = 1,
                   params_dir: Path | None = None, namespace: str = "", solver: str = "",
                   to_server_parameters: dict[str, Any] | None = None,
                   contact_planner_parameters: dict[str, Any] | None = None) -> list[NodeSpec]:
    """The planning stack in start order: grid_map, torso_planner, ``servers`` to_servers, contact_planner."""
    if servers < 1:
        raise ValueError(f"servers: the planning stack needs at least one to_server, got {servers}")
    return [grid_map_node(grid_file, params_dir, namespace),
            torso_planner_node(params_dir, namespace),
            *(to_server_node(i, params_dir, namespace, to_server_parameters, solver) for i in range(servers)),
            contact_planner_node(experience_db, params_dir, namespace, contact_planner_parameters)]


def sim_node(lockstep: bool = True, params_dir: Path | None = None, namespace: str = "") -> NodeSpec:
    """The MuJoCo sim; ``lockstep``: it steps only on the controller's commands."""
    return NodeSpec("sim", "sim", node_params_file("sim", params_dir), {"lockstep": lockstep},
                    normalized_namespace(namespace), ready_service=SIM_READY_SERVICE)


def controller_node(params_dir: Path | None = None, namespace: str = "") -> NodeSpec:
    """The controller, on the sim's clock."""
    return NodeSpec("controller", "controller", node_params_file("controller", params_dir), {"use_sim_time": True},
                    normalized_namespace(namespace), ready_service=CONTROLLER_READY_SERVICE)


def recorder_node(bag_path: Path | str = "", params_dir: Path | None = None, namespace: str = "") -> NodeSpec:
    """The recorder writing every project topic into the new bag ``bag_path`` ("": ./rosbag2_<time>)."""
    params: dict[str, Any] = {"bag_path": str(bag_path)} if str(bag_path) else {}
    params["flush_period_s"] = RECORDER_FLUSH_PERIOD_S
    return NodeSpec("recorder", "recorder", node_params_file("recorder", params_dir), params,
                    normalized_namespace(namespace), ready_service=RECORDER_READY_SERVICE)


def execution_nodes(grid_file: Path | str | None = None, lockstep: bool = True, params_dir: Path | None = None,
                    namespace: str = "") -> list[NodeSpec]:
    """grid_map (when ``grid_file`` is given: no planning stack serves the grid), sim, controller."""
    grid = [grid_map_node(grid_file, params_dir, namespace)] if grid_file is not None else []
    return [*grid, sim_node(lockstep, params_dir, namespace), controller_node(params_dir, namespace)]


def start(harness: Any, spec: NodeSpec, timeout_s: float) -> Any:
    """Start ``spec`` through a harness.Harness and wait until it is ready; returns the NodeProcess."""
    return harness.start(spec.executable, name=spec.name, parameters=spec.parameters, params_file=spec.params_file,
                         ready_service=spec.ready_service_name, ready_topic=spec.ready_topic_name, timeout_s=timeout_s,
                         namespace=spec.namespace)
