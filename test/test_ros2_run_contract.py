"""The `ros2 run rebar_planner <exe>` contract: files where ros2cli looks, and each file starts its node."""

from __future__ import annotations

import ast
import os
import sys
from pathlib import Path

import pytest

from rebar_planner.harness import find_executable

REPO = Path(__file__).resolve().parents[1]
PREFIX = Path(sys.prefix)


def entry_points() -> list[tuple[str, str]]:
    """(executable, module) pairs from setup.py's ENTRY_POINTS, read without running setup()."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "ENTRY_POINTS":
            specs = ast.literal_eval(node.value)
            return [(s.split("=")[0].strip(), s.split("=")[1].split(":")[0].strip()) for s in specs]
    raise AssertionError("setup.py has no ENTRY_POINTS list")


NODES = [(exe, module) for exe, module in entry_points() if module.startswith("rebar_planner.nodes.")]


def test_ament_index_and_package_xml_are_installed():
    assert (PREFIX / "share" / "ament_index" / "resource_index" / "packages" / "rebar_planner").is_file()
    assert (PREFIX / "share" / "rebar_planner" / "package.xml").read_text() == (REPO / "package.xml").read_text()
    assert (PREFIX / "share" / "rebar_planner" / "config" / "grids" / "case1.yaml").is_file()
    assert (PREFIX / "share" / "ament_index" / "resource_index" / "packages" / "rebar_msgs_py").is_file()
    assert (PREFIX / "share" / "rebar_msgs_py" / "srv" / "PlanTraversal.srv").is_file()


@pytest.mark.parametrize(("exe", "module"), entry_points())
def test_every_entry_point_is_an_executable_in_lib(exe, module):
    path = PREFIX / "lib" / "rebar_planner" / exe
    assert path.is_file() and os.access(path, os.X_OK), path
    assert find_executable(exe) == path
    assert (REPO / (module.replace(".", "/") + ".py")).is_file()


def test_every_node_executable_has_a_parameter_file_or_defaults():
    for exe, _ in NODES:
        params = REPO / "config" / "params" / f"{exe}.yaml"
        if params.exists():
            assert "ros__parameters" in params.read_text(), params


@pytest.mark.parametrize(("exe", "module"), NODES)
def test_running_the_executable_starts_the_node(harness, exe, module, tmp_path):
    from test.test_player_node import write_bag

    write_bag(tmp_path / "replay")
    needs = {  # the recorder writes into the test's tmp dir; the player needs a bag and stays up
        "recorder": {"bag_path": str(tmp_path / "bag")},
        "player": {"bag_path": str(tmp_path / "replay"), "loop": True, "exit_when_done": False},
    }
    process = harness.start(exe, name=f"contract_{exe}", parameters=needs.get(exe))
    harness.spin_until(lambda: f"contract_{exe}" in harness.node.get_node_names(), 120.0, f"node {exe} in the graph")
    assert process.alive()
    assert harness.stop(process) in (0, -2, 130)  # a clean exit on SIGINT
