"""The commands start every node with its config/params file, as a launch file would: a user's edit there counts."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from rebar_planner import execution, pipeline
from rebar_planner.paths import ParamsFileError, check_params_dir, config_path, node_params_file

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
        assert kwargs["params_file"] == node_params_file(executable), name
    for name in ("torso_planner", "to_server_0", "contact_planner"):
        assert harness.started[name]["params_file"].is_file(), name
    # The parameter is relative (it follows a namespace); at the root it is served as to_server_service(1).
    assert harness.started["to_server_1"]["parameters"]["service_name"] == "to_server_1/solve_transition"
    assert harness.started["to_server_1"]["ready_service"] == pipeline.to_server_service(1)
    assert harness.started["contact_planner"]["parameters"]["experience_db"] == str(options.experience_db)


def test_execution_nodes_get_their_params_files(monkeypatch):
    harness = _RecordingHarness()
    monkeypatch.setattr(execution, "find_executable", lambda name: Path("/installed") / name)
    execution.start_execution_nodes(harness, REPO / "config" / "grids" / "case1.yaml")
    assert harness.started["grid_map"]["params_file"] == config_path("params", "grid_map.yaml")
    for name in ("sim", "controller"):
        assert harness.started[name]["params_file"] == config_path("params", f"{name}.yaml"), name
    assert harness.started["sim"]["parameters"] == {"lockstep": True}


def _ros_yaml(path: Path, parameters: dict) -> Path:
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": parameters}}))
    return path


def test_a_params_dir_file_replaces_the_installed_one_and_only_that_one(tmp_path):
    override = _ros_yaml(tmp_path / "sim.yaml", {"latency_s": 0.002})
    assert node_params_file("sim", tmp_path) == override
    assert node_params_file("controller", tmp_path) == config_path("params", "controller.yaml")  # absent: installed
    assert node_params_file("no_such_node", tmp_path) is None
    assert node_params_file("sim", None) == config_path("params", "sim.yaml")
    assert check_params_dir(tmp_path) == [override]


def test_a_missing_params_dir_or_a_broken_file_in_it_is_a_one_line_error(tmp_path):
    for bad in (tmp_path / "nope", _ros_yaml(tmp_path / "file.yaml", {})):
        with pytest.raises(ParamsFileError, match=r"parameters directory .* (does not exist|is not a directory)"):
            node_params_file("sim", bad)
    broken = tmp_path / "dir"
    broken.mkdir()
    cases = {"sim.yaml": "/**:\n  ros__parameters:\n    latency_s: [0.1\n",  # not YAML
             "controller.yaml": "latency_s: 0.1\n",  # no ros__parameters section
             "recorder.yaml": "/**:\n  ros__parameters: 3\n",
             "grid_map.yaml": ""}
    for name, text in cases.items():
        (broken / name).write_text(text)
        with pytest.raises(ParamsFileError) as error:
            node_params_file(name.removesuffix(".yaml"), broken)
        message = str(error.value)
        assert message.startswith(str(broken / name)) and "\n" not in message, message
        with pytest.raises(ParamsFileError, match=re.escape(str(broken))):
            check_params_dir(broken)
        (broken / name).unlink()
    nested = _ros_yaml(broken / "to_server.yaml", {"solver": "ipopt"})
    nested.write_text(yaml.safe_dump({"/robotA": {"to_server": {"ros__parameters": {"solver": "ipopt"}}}}))
    assert node_params_file("to_server", broken) == nested  # a namespaced node section is a parameter file too


def test_commands_thread_the_params_dir_to_every_node_they_start(tmp_path, monkeypatch):
    _ros_yaml(tmp_path / "sim.yaml", {"latency_s": 0.002})
    _ros_yaml(tmp_path / "to_server.yaml", {"solver": "ipopt"})
    harness = _RecordingHarness()
    options = pipeline.StackOptions(grid_file=REPO / "config" / "grids" / "case1.yaml",
                                    experience_db=tmp_path / "experience.sqlite", params_dir=tmp_path)
    pipeline.start_planning_stack(harness, options)
    assert harness.started["to_server_0"]["params_file"] == tmp_path / "to_server.yaml"
    assert harness.started["torso_planner"]["params_file"] == config_path("params", "torso_planner.yaml")
    monkeypatch.setattr(execution, "find_executable", lambda name: Path("/installed") / name)
    execution.start_execution_nodes(harness, REPO / "config" / "grids" / "case1.yaml", params_dir=tmp_path)
    execution.start_recorder(harness, tmp_path / "bag", params_dir=tmp_path)
    assert harness.started["sim"]["params_file"] == tmp_path / "sim.yaml"
    assert harness.started["controller"]["params_file"] == config_path("params", "controller.yaml")
    assert harness.started["recorder"]["params_file"] == config_path("params", "recorder.yaml")


def test_restarted_contact_planner_keeps_its_params_file(tmp_path):
    class Restarting(_RecordingHarness):
        """No contact_planner running yet, none left in the graph."""

        processes: tuple = ()
        node = type("Graph", (), {"count_services": staticmethod(lambda name: 0)})()

        def spin_until(self, condition, timeout_s: float, what: str) -> None:
            assert condition(), what

    harness = Restarting()
    pipeline.restart_contact_planner(harness, tmp_path / "experience.sqlite")
    assert harness.started["contact_planner"]["params_file"] == config_path("params", "contact_planner.yaml")
    _ros_yaml(tmp_path / "contact_planner.yaml", {"plan_timeout": 5.0})
    pipeline.restart_contact_planner(harness, tmp_path / "experience.sqlite", params_dir=tmp_path)
    assert harness.started["contact_planner"]["params_file"] == tmp_path / "contact_planner.yaml"


@pytest.mark.parametrize("command", [["demo"], ["accumulate", "--grid", "case1", "--trials", "1"],
                                     ["plan", "--grid", "case1"], ["study"], ["ablation"]])
def test_rebar_commands_refuse_a_missing_params_dir_before_starting_anything(command, tmp_path, capsys):
    from rebar_planner.cli import main

    out = tmp_path / "out"
    missing = tmp_path / "no_such_params"
    assert main([*command, "--out", str(out), "--params", str(missing)]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"rebar {command[0]}: --params: parameters directory {missing} does not exist"
    assert not out.exists()


def test_rebar_demo_refuses_a_params_dir_with_a_broken_file(tmp_path, capsys):
    from rebar_planner.cli import main

    (tmp_path / "sim.yaml").write_text("latency_s: 0.002\n")
    assert main(["demo", "--out", str(tmp_path / "out"), "--params", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"rebar demo: --params: {tmp_path / 'sim.yaml'}: ") and "ros__parameters" in err
    assert "\n" not in err and not (tmp_path / "out").exists()


def test_sim_node_declares_every_sim_yaml_entry_with_its_value(ros_domain):
    """sim.yaml = the declared parameters = SimParameters' defaults, the payload position as a double array."""
    import rclpy

    from rebar_planner.core.sim import SimParameters
    from rebar_planner.nodes.sim import SimNode

    in_file = yaml.safe_load(config_path("params", "sim.yaml").read_text())["/**"]["ros__parameters"]
    rclpy.init(args=["--ros-args", "-p", "payload_position_m:=[0.1, 0.0, -0.02]", "-p", "latency_s:=0.004"],
               domain_id=ros_domain)
    try:
        node = SimNode()
        try:
            declared = {name: p.value for name, p in node.get_parameters_by_prefix("").items()
                        if name not in ("use_sim_time", "start_type_description_service", "reset_configuration")}
            params = node.params
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
    assert set(declared) == set(in_file)
    overridden = {"payload_position_m", "latency_s"}
    assert {k: v for k, v in declared.items() if k not in overridden} == {
        k: v for k, v in in_file.items() if k not in overridden}
    assert params == SimParameters(payload_position_m=(0.1, 0.0, -0.02), latency_s=0.004)


def _parameter_names(path: Path) -> set[str]:
    """Dotted names of every parameter in a ``/**: ros__parameters:`` file (``wbc.rolling_contact``)."""
    def walk(mapping: dict, prefix: str) -> set[str]:
        names = set()
        for key, value in mapping.items():
            names |= walk(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key}
        return names

    return walk(yaml.safe_load(path.read_text())["/**"]["ros__parameters"], "")


@pytest.mark.parametrize("profile", sorted(p.name for p in (REPO / "config" / "profiles").iterdir() if p.is_dir()))
def test_a_profile_names_only_parameters_its_nodes_have(profile):
    """A profile file overrides some of its node's parameters (the rest keep their defaults): a typo would be
    ignored by the node, so every name must be one the installed file lists."""
    from rebar_planner.paths import params_dir_of

    directory = params_dir_of(profile)
    assert directory == config_path("profiles", profile) and directory.is_dir()
    files = check_params_dir(directory)
    assert files
    for path in files:
        installed = config_path("params", path.name)
        assert installed.is_file(), f"{path.name}: no node has this parameter file"
        unknown = _parameter_names(path) - _parameter_names(installed)
        assert not unknown, f"{profile}/{path.name} names parameters its node does not have: {sorted(unknown)}"


def test_the_load_parameters_in_the_yaml_files_are_the_code_defaults():
    """Issue #21: queue depths and retry backoff have their defaults in one place, listed as they are."""
    from rebar_planner.nodes.qos import SERVICE_QUEUE_DEPTH
    from rebar_planner.nodes.transition_pool import RETRY_BACKOFF_MAX_S, RETRY_BACKOFF_S

    def parameters(executable: str) -> dict:
        return yaml.safe_load(config_path("params", f"{executable}.yaml").read_text())["/**"]["ros__parameters"]

    planner, server = parameters("contact_planner"), parameters("to_server")
    assert planner["service_queue_depth"] == server["service_queue_depth"] == SERVICE_QUEUE_DEPTH
    assert planner["transition_retry_backoff_s"] == RETRY_BACKOFF_S
    assert planner["transition_retry_backoff_max_s"] == RETRY_BACKOFF_MAX_S
