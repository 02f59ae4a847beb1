"""The commands start every node with its config/params file, as a launch file would: a user's edit there counts."""

from __future__ import annotations

from pathlib import Path

from rebar_planner import execution, pipeline
from rebar_planner.paths import config_path, node_params_file

REPO = Path(__file__).resolve().parents[1]


class _RecordingHarness:
    """Records what would be started instead of starting it."""

    def __init__(self) -> None:
        self.started: dict[str, dict] = {}

    def start(self, executable: str, name: str | None = None, **kwargs) -> None:
        self.started[name or executable] = kwargs


def test_node_params_file_is_the_nodes_yaml_or_none():
    assert node_params_file("to_server") == config_path("params", "to_server.yaml")
    assert node_params_file("to_server").is_file()
    assert node_params_file("no_such_node") is None


def test_planning_stack_passes_each_nodes_params_file_under_its_overrides(tmp_path):
    harness = _RecordingHarness()
    options = pipeline.StackOptions(grid_file=REPO / "config" / "grids" / "case1.yaml",
                                    experience_db=tmp_path / "experience.sqlite", servers=2)
    pipeline.start_planning_stack(harness, options)
    assert set(harness.started) == {"grid_map", "torso_planner", "to_server_0", "to_server_1", "contact_planner"}
    for name, kwargs in harness.started.items():
        executable = "to_server" if name.startswith("to_server") else name
        assert kwargs["params_file"] == node_params_file(executable), name  # grid_map has none
    for name in ("torso_planner", "to_server_0", "contact_planner"):
        assert harness.started[name]["params_file"].is_file(), name
    assert harness.started["to_server_1"]["parameters"]["service_name"] == pipeline.to_server_service(1)
    assert harness.started["contact_planner"]["parameters"]["experience_db"] == str(options.experience_db)


def test_execution_nodes_get_their_params_files(monkeypatch):
    harness = _RecordingHarness()
    monkeypatch.setattr(execution, "find_executable", lambda name: Path("/installed") / name)
    execution.start_execution_nodes(harness, REPO / "config" / "grids" / "case1.yaml")
    assert harness.started["grid_map"]["params_file"] is None  # it has no file
    for name in ("sim", "controller"):
        assert harness.started[name]["params_file"] == config_path("params", f"{name}.yaml"), name
    assert harness.started["sim"]["parameters"] == {"lockstep": True}
