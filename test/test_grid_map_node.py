"""grid_map node over DDS: latched grid and markers, run-time loading that rejects bad files."""

from __future__ import annotations

import pytest
from rebar_msgs_py.msg import RebarGrid
from rebar_msgs_py.srv import LoadGrid
from visualization_msgs.msg import Marker, MarkerArray

from rebar_planner.core.grid import load_grid
from rebar_planner.nodes.conversions import grid_from_msg
from rebar_planner.nodes.qos import LATCHED

BAD_FILES = {
    "unknown_key.yaml": ("version: 1\nname: x\ncolour: red\nstart: {x: 0, y: 0}\ngoal: {x: 0, y: 0}\n",
                         "unknown key 'colour'"),
    "missing_key.yaml": ("version: 1\nname: x\nbars: [{id: 0, start: [0,0,0], end: [1,0,0]}]\nstart: {x: 0, y: 0}\n",
                         "missing required key 'goal'"),
    "nan.yaml": ("version: 1\nname: x\nbars: [{id: 0, start: [0,.nan,0], end: [1,0,0]}]\n"
                 "start: {x: 0, y: 0}\ngoal: {x: 1, y: 0}\n", "must be finite"),
    "zero_length.yaml": ("version: 1\nname: x\nbars: [{id: 0, start: [1,0,0], end: [1,0,0]}]\n"
                         "start: {x: 1, y: 0}\ngoal: {x: 1, y: 0}\n", "zero length"),
    "duplicate.yaml": ("version: 1\nname: x\nbars: [{id: 0, start: [0,0,0], end: [1,0,0]}, "
                       "{id: 0, start: [0,1,0], end: [1,1,0]}]\nstart: {x: 0, y: 0}\ngoal: {x: 1, y: 0}\n",
                       "duplicate bar id 0"),
    "off_mat.yaml": ("version: 1\nname: x\nbars: [{id: 0, start: [0,0,0], end: [1,0,0]}]\n"
                     "start: {x: 0, y: 0}\ngoal: {x: 3, y: 0}\n", "off the mat"),
    "not_yaml.yaml": ("version: 1\nname: [x\n", "not valid YAML"),
}


@pytest.fixture
def grid_map(harness, grid_file):
    harness.start("grid_map", parameters={"grid_file": str(grid_file("case1"))},
                  ready_service="/grid_map/load_grid")
    return harness


def latest_grid(h, name: str | None = None) -> RebarGrid:
    return h.wait_for_message(RebarGrid, "/rebar_grid", LATCHED, timeout_s=20.0,
                              predicate=None if name is None else (lambda m: m.name == name))


def test_publishes_the_grid_latched_with_markers(grid_map, grid_file):
    expected = load_grid(grid_file("case1"))
    msg = latest_grid(grid_map)  # a late subscriber still gets it: transient_local
    assert msg.fingerprint == expected.fingerprint()
    assert grid_from_msg(msg).fingerprint() == expected.fingerprint()
    assert len(msg.bars) == len(expected.bars) and len(msg.obstacles) == len(expected.obstacles)
    markers = grid_map.wait_for_message(MarkerArray, "/rebar_grid/markers", LATCHED, timeout_s=20.0)
    cylinders = [m for m in markers.markers if m.type == Marker.CYLINDER]
    boxes = [m for m in markers.markers if m.type == Marker.CUBE]
    assert len(cylinders) == len(expected.bars) and len(boxes) == len(expected.obstacles)
    assert all(abs(c.scale.x - expected.bar_diameter_m) < 1e-12 for c in cylinders)


def test_load_service_rejects_bad_files_and_keeps_the_previous_grid(grid_map, grid_file, tmp_path):
    before = latest_grid(grid_map)
    for name, (text, reason) in BAD_FILES.items():
        path = tmp_path / name
        path.write_text(text)
        response = grid_map.call(LoadGrid, "/grid_map/load_grid", LoadGrid.Request(path=str(path)))
        assert not response.success, name
        assert reason in response.message, (name, response.message)
        assert response.fingerprint == before.fingerprint
    assert latest_grid(grid_map).fingerprint == before.fingerprint


def test_load_service_switches_to_a_good_file(grid_map, grid_file):
    response = grid_map.call(LoadGrid, "/grid_map/load_grid", LoadGrid.Request(path=str(grid_file("case2"))))
    assert response.success, response.message
    msg = latest_grid(grid_map, name="case2_tall_obstacle")
    assert msg.fingerprint == load_grid(grid_file("case2")).fingerprint() == response.fingerprint
