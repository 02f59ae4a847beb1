"""launch/*.launch.py describe the processes the harness starts: same executables, names, namespaces, files, parameters.

No launch runtime is needed (launch and launch_ros are not on PyPI): each launch file is loaded with small
recording stand-ins for ``launch`` and ``launch_ros`` in sys.modules, its OpaqueFunction is run with the
launch arguments, and the Nodes it returns are compared with what pipeline.py and execution.py ask the
harness to start for the same arguments.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml

from rebar_planner import execution, pipeline, stacks
from rebar_planner.paths import config_path, grid_path

REPO = Path(__file__).resolve().parents[1]
LAUNCH_DIR = REPO / "launch"
ARGUMENTS = {
    "planning.launch.py": {"grid", "servers", "experience_db", "params_dir", "namespace"},
    "execution.launch.py": {"grid", "bag", "params_dir", "namespace"},
    "demo.launch.py": {"grid", "servers", "experience_db", "bag", "params_dir", "namespace"},
}


class _Recorded:
    """A stand-in action: keeps its arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration(_Recorded):
    def perform(self, context: Any) -> str:
        return context.launch_configurations[self.args[0]]


def _stand_ins() -> dict[str, types.ModuleType]:
    """``launch``, ``launch.actions``, ``launch.substitutions``, ``launch_ros``, ``launch_ros.actions``."""
    modules = {name: types.ModuleType(name) for name in
               ("launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions")}
    modules["launch"].LaunchDescription = type("LaunchDescription", (_Recorded,), {})
    modules["launch.actions"].DeclareLaunchArgument = type("DeclareLaunchArgument", (_Recorded,), {})
    modules["launch.actions"].OpaqueFunction = type("OpaqueFunction", (_Recorded,), {})
    modules["launch.substitutions"].LaunchConfiguration = _LaunchConfiguration
    modules["launch_ros.actions"].Node = type("Node", (_Recorded,), {})
    return modules


def _describe(monkeypatch, launch_file: str, arguments: dict[str, str]) -> tuple[dict[str, str], list[dict]]:
    """The launch file's declared arguments (name -> default) and its Nodes' keyword arguments when launched."""
    for name, module in _stand_ins().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location(launch_file.replace(".", "_"), LAUNCH_DIR / launch_file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    entities = module.generate_launch_description().args[0]
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    opaque = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    assert len(opaque) == 1 and len(entities) == len(declared) + 1
    context = types.SimpleNamespace(launch_configurations={**declared, **arguments})
    nodes = opaque[0].kwargs["function"](context)
    assert all(type(n).__name__ == "Node" for n in nodes)
    return declared, [n.kwargs for n in nodes]


def _as_started(node: dict) -> tuple[str, tuple]:
    """A launch Node as (name, (executable, namespace, params file, parameters)), like the harness's record."""
    assert node["package"] == stacks.PACKAGE
    files = [p for p in node["parameters"] if isinstance(p, str)]
    overrides = [p for p in node["parameters"] if isinstance(p, dict)]
    assert node["parameters"] == files + overrides and len(files) <= 1 and len(overrides) <= 1  # file, then dict
    return node["name"], (node["executable"], node["namespace"], Path(files[0]) if files else None,
                          overrides[0] if overrides else {})


class _RecordingHarness:
    """Records what would be started (as the launch Node would describe it) instead of starting it."""

    def __init__(self) -> None:
        self.started: dict[str, tuple] = {}
        self.ready: dict[str, str | None] = {}

    def start(self, executable: str, name: str | None = None, **kwargs: Any) -> None:
        name = name or executable
        assert name not in self.started, f"{name} started twice"
        self.started[name] = (executable, kwargs["namespace"], kwargs["params_file"], kwargs["parameters"])
        self.ready[name] = kwargs["ready_service"] or kwargs["ready_topic"]


@pytest.fixture
def installed_executables(monkeypatch):
    """execution.py starts the installed executables (not its ``python -m`` fallback), as a launch file does."""
    monkeypatch.setattr(execution, "find_executable", lambda name: Path("/installed") / name)


@pytest.fixture
def params_dir(tmp_path) -> Path:
    directory = tmp_path / "params"
    directory.mkdir()
    for name, parameters in (("to_server", {"solver": "ipopt"}), ("sim", {"latency_s": 0.002})):
        (directory / f"{name}.yaml").write_text(yaml.safe_dump({"/**": {"ros__parameters": parameters}}))
    return directory


def _planning(harness: _RecordingHarness, grid: str, db: str, servers: int, params_dir: Path | None,
              namespace: str) -> None:
    pipeline.start_planning_stack(harness, pipeline.StackOptions(grid_path(grid), Path(db), servers,
                                                                 params_dir=params_dir, namespace=namespace))


def _execution(harness: _RecordingHarness, grid: str | None, bag: str, params_dir: Path | None, namespace: str) -> None:
    execution.start_execution_nodes(harness, grid_path(grid) if grid else None, params_dir=params_dir,
                                    namespace=namespace)
    execution.start_recorder(harness, Path(bag), params_dir=params_dir, namespace=namespace)


@pytest.mark.parametrize("launch_file", sorted(ARGUMENTS))
def test_each_launch_file_declares_its_arguments(monkeypatch, launch_file):
    declared, _ = _describe(monkeypatch, launch_file, {})
    assert set(declared) == ARGUMENTS[launch_file]
    assert declared["namespace"] == "" and declared["params_dir"] == "" and declared["grid"] == "case1"


def test_planning_launch_is_the_harness_planning_stack(monkeypatch, tmp_path, params_dir):
    args = {"grid": "case2", "servers": "3", "experience_db": str(tmp_path / "exp.sqlite"),
            "params_dir": str(params_dir), "namespace": "/robotA"}
    _, nodes = _describe(monkeypatch, "planning.launch.py", args)
    harness = _RecordingHarness()
    _planning(harness, "case2", args["experience_db"], 3, params_dir, "/robotA")
    assert dict(map(_as_started, nodes)) == harness.started
    assert [n["name"] for n in nodes] == ["grid_map", "torso_planner", "to_server_0", "to_server_1", "to_server_2",
                                          "contact_planner"]
    launched = dict(map(_as_started, nodes))
    assert launched["to_server_2"][2] == params_dir / "to_server.yaml"  # the user's file
    assert launched["torso_planner"][2] == config_path("params", "torso_planner.yaml")  # none there: the installed
    assert launched["grid_map"][3] == {"grid_file": str(config_path("grids", "case2.yaml"))}
    assert launched["to_server_1"][3]["service_name"] == "to_server_1/solve_transition"  # relative: namespaced
    assert harness.ready["to_server_1"] == "/robotA/to_server_1/solve_transition"
    assert harness.ready["contact_planner"] == "/robotA/plan"


def test_execution_launch_is_the_harness_execution_nodes_and_recorder(monkeypatch, tmp_path, params_dir,
                                                                     installed_executables):
    grid = str(REPO / "config" / "grids" / "case3.yaml")
    args = {"grid": grid, "bag": str(tmp_path / "bag"), "params_dir": str(params_dir), "namespace": "robotB"}
    _, nodes = _describe(monkeypatch, "execution.launch.py", args)
    harness = _RecordingHarness()
    _execution(harness, grid, args["bag"], params_dir, "robotB")
    assert dict(map(_as_started, nodes)) == harness.started
    assert set(harness.started) == {"grid_map", "sim", "controller", "recorder"}
    assert {n["namespace"] for n in nodes} == {"/robotB"}
    assert harness.started["sim"][2:] == (params_dir / "sim.yaml", {"lockstep": True})
    assert harness.started["controller"][3] == {"use_sim_time": True}
    assert harness.ready["sim"] == "/robotB/sim/reset"

    _, without_grid = _describe(monkeypatch, "execution.launch.py", {**args, "grid": ""})  # a planning stack's grid
    assert [n["name"] for n in without_grid] == ["sim", "controller", "recorder"]


def test_demo_launch_is_what_rebar_demo_starts(monkeypatch, tmp_path, installed_executables):
    """With its defaults and with every argument set: the planning stack, then sim, controller, recorder."""
    _, nodes = _describe(monkeypatch, "demo.launch.py", {})
    harness = _RecordingHarness()
    execution.start_recorder(harness, tmp_path / "bag")
    pipeline.start_planning_stack(harness, pipeline.StackOptions(grid_path("case1"), tmp_path / "e.sqlite"))
    execution.start_execution_nodes(harness, None)
    launched = dict(map(_as_started, nodes))
    # The harness always names its store and bag; the launch file's "" leaves them to the nodes' own defaults.
    assert harness.started["contact_planner"][3].pop("experience_db") == str(tmp_path / "e.sqlite")
    assert harness.started["recorder"][3].pop("bag_path") == str(tmp_path / "bag")
    assert launched == harness.started
    assert {n["namespace"] for n in nodes} == {""}
    assert harness.ready == {"recorder": "/recorder/get_parameters", "grid_map": "/grid_map/load_grid",
                             "torso_planner": "/torso_path", "to_server_0": "/to_server_0/solve_transition",
                             "contact_planner": "/plan", "sim": "/sim/reset", "controller": "/stand"}

    args = {"grid": "case3", "servers": "2", "experience_db": str(tmp_path / "e.sqlite"), "bag": str(tmp_path / "b"),
            "params_dir": "realistic", "namespace": "/robotA"}
    _, nodes = _describe(monkeypatch, "demo.launch.py", args)
    harness = _RecordingHarness()
    profile = config_path("profiles", "realistic")
    _planning(harness, "case3", args["experience_db"], 2, profile, "/robotA")
    _execution(harness, None, args["bag"], profile, "/robotA")
    assert dict(map(_as_started, nodes)) == harness.started
    assert harness.started["sim"][2] == profile / "sim.yaml"


def test_a_bad_servers_argument_names_the_argument(monkeypatch):
    with pytest.raises(ValueError, match=r"launch argument servers: .* got 'two'"):
        _describe(monkeypatch, "planning.launch.py", {"servers": "two"})


def test_the_launch_files_are_installed_beside_the_config():
    """setup.py puts launch/*.launch.py into share/rebar_planner/launch, where ``ros2 launch`` looks."""
    installed = Path(sys.prefix) / "share" / stacks.PACKAGE
    if not (installed / "package.xml").is_file():
        pytest.skip(f"rebar_planner is not installed in {sys.prefix} (scripts/setup.sh installs it)")
    for path in sorted(LAUNCH_DIR.glob("*.launch.py")):
        assert (installed / "launch" / path.name).read_text() == path.read_text(), f"{path.name}: re-run setup.sh"
    assert {p.name for p in LAUNCH_DIR.glob("*.launch.py")} == set(ARGUMENTS)


def test_namespaces_are_normalised_and_names_qualified():
    assert stacks.normalized_namespace("robotA/") == stacks.normalized_namespace("/robotA") == "/robotA"
    assert stacks.normalized_namespace("/") == stacks.normalized_namespace("") == ""
    assert stacks.qualified("", "plan") == "/plan"
    assert stacks.qualified("/robotA", "sim/reset") == "/robotA/sim/reset"
    assert stacks.qualified("/robotA", "/clock") == "/clock"
    assert pipeline.to_server_service(1, "robotB") == "/robotB/to_server_1/solve_transition"
    with pytest.raises(ValueError, match="at least one to_server"):
        stacks.planning_nodes(grid_path("case1"), servers=0)
