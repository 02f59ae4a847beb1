"""Grid model: loading, validation errors that name key and value, geometric queries."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from rebar_planner.core.grid import GridError, load_grid, parse_grid, save_grid

BASE = {
    "version": 1,
    "name": "t",
    "frame_id": "map",
    "bar_diameter": 0.0127,
    "lattice": {
        "origin": [0.0, 0.0, 0.0],
        "along_x": {"count": 3, "spacing": 0.15, "length": 1.0, "z": 0.0},
        "along_y": {"count": 4, "spacing": 0.15, "length": 0.3, "z": 0.0127},
    },
    "bars": [{"id": 100, "start": [0.0, 0.4, 0.0], "end": [1.0, 0.4, 0.0]}],
    "obstacles": [{"id": 0, "center": [0.5, 0.15, 0.04], "size": [0.1, 0.1, 0.08], "yaw": 0.0}],
    "start": {"x": 0.1, "y": 0.15, "yaw": 0.0},
    "goal": {"x": 0.4, "y": 0.15},
}


def variant(path: str, value, delete: bool = False) -> dict:
    data = copy.deepcopy(BASE)
    *parents, last = path.split(".")
    node = data
    for key in parents:
        node = node[int(key)] if key.isdigit() else node[key]
    if delete:
        del node[last]
    elif last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value
    return data


def test_lattice_expands_along_x_first_then_along_y():
    grid = parse_grid(BASE)
    assert [b.id for b in grid.bars] == [0, 1, 2, 3, 4, 5, 6, 100]
    assert np.allclose(grid.bar(1).start, [0.0, 0.15, 0.0]) and np.allclose(grid.bar(1).end, [1.0, 0.15, 0.0])
    assert np.allclose(grid.bar(4).start, [0.15, 0.0, 0.0127]) and np.allclose(grid.bar(4).end, [0.15, 0.3, 0.0127])


@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
def test_shipped_scenarios_load_and_round_trip(case, grid_file, tmp_path):
    grid = load_grid(grid_file(case))
    assert len(grid.bars) > 20 and grid.obstacles
    save_grid(grid, tmp_path / "copy.yaml")
    again = load_grid(tmp_path / "copy.yaml")
    assert again.fingerprint() == grid.fingerprint()
    assert again.start == grid.start and again.goal == grid.goal


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (variant("colour", "red"), "unknown key 'colour'"),
        (variant("lattice.along_x.width", 3), "lattice.along_x: unknown key 'width'"),
        (variant("obstacles.0.mass", 3.0), "obstacles[0]: unknown key 'mass'"),
        (variant("goal", None, delete=True), "missing required key 'goal'"),
        (variant("bars.0.end", None, delete=True), "bars[0]: missing required key 'end'"),
        (variant("bars.0.start", [0.0, math.nan, 0.0]), "bars[0].start[1]: must be finite, got nan"),
        (variant("obstacles.0.yaw", math.inf), "obstacles[0].yaw: must be finite, got inf"),
        (variant("start.x", "left"), "start.x: expected a number, got 'left'"),
        (variant("bars.0.end", [0.0, 0.4, 0.0]), "bar 100: start equals end (0.0, 0.4, 0.0) (zero length)"),
        (variant("bars.0.id", 2), "duplicate bar id 2"),
        (variant("obstacles", [BASE["obstacles"][0], BASE["obstacles"][0]]), "duplicate obstacle id 0"),
        (variant("start.x", 5.0), "start: (5.0, 0.15) is off the mat"),
        (variant("goal.y", -1.0), "goal: (0.4, -1.0) is off the mat"),
        (variant("version", 2), "version: unsupported version 2"),
        (variant("obstacles.0.size", [0.1, 0.0, 0.1]), "obstacles[0].size[1]: must be positive, got 0.0"),
        (variant("lattice.along_x.count", 0), "lattice.along_x.count: must be at least 1, got 0"),
        (variant("bar_diameter", -0.01), "bar_diameter: must be positive, got -0.01"),
    ],
)
def test_invalid_grids_are_rejected_naming_key_and_value(data, expected):
    with pytest.raises(GridError) as info:
        parse_grid(data, "g.yaml")
    assert expected in str(info.value)
    assert str(info.value).startswith("g.yaml: ")


def test_malformed_yaml_and_missing_file_are_clear_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nname: [unclosed\n")
    with pytest.raises(GridError, match="not valid YAML"):
        load_grid(bad)
    with pytest.raises(GridError, match="cannot read grid file"):
        load_grid(tmp_path / "missing.yaml")
    bad.write_text(yaml.safe_dump(["not", "a", "mapping"]))
    with pytest.raises(GridError, match="expected a mapping"):
        load_grid(bad)


def test_point_on_bar_and_nearest_bar_point():
    grid = parse_grid(BASE)
    assert np.allclose(grid.point_on_bar(100, 0.25), [0.25, 0.4, 0.0])
    with pytest.raises(GridError, match="unknown bar id 7"):
        grid.point_on_bar(7, 0.5)
    with pytest.raises(GridError, match="outside"):
        grid.point_on_bar(100, 1.5)
    nearest = grid.nearest_bar_point(np.array([0.52, 0.41, 0.05]))
    assert nearest.bar_id == 100
    assert nearest.coparameter == pytest.approx(0.52)
    assert nearest.distance_m == pytest.approx(math.hypot(0.01, 0.05))


def test_obstacle_clearance_matches_box_geometry():
    grid = parse_grid(BASE)  # box centred (0.5, 0.15, 0.04), half sizes 0.05, 0.05, 0.04
    assert grid.obstacle_clearance(np.array([0.7, 0.15, 0.04])) == pytest.approx(0.15, abs=1e-6)
    assert grid.obstacle_clearance(np.array([0.7, 0.15, 0.04]), radius_m=0.02) == pytest.approx(0.13, abs=1e-6)
    assert grid.obstacle_clearance(np.array([0.5, 0.15, 0.04])) < 0.0  # inside: penetration
    assert grid.obstacle_clearance(np.array([0.5, 0.15, 0.2]), radius_m=0.02) == pytest.approx(0.10, abs=1e-6)


def test_yawed_obstacle_footprint_and_clearance():
    data = variant("obstacles.0.yaw", math.pi / 4)
    grid = parse_grid(data)
    corners = grid.obstacles[0].footprint()
    assert np.allclose(np.linalg.norm(corners - [0.5, 0.15], axis=1), math.hypot(0.05, 0.05))
    # along the diagonal the yawed box reaches out to its corner
    d = grid.obstacle_clearance(np.array([0.5 + 0.2, 0.15, 0.04]))
    assert d == pytest.approx(0.2 - math.hypot(0.05, 0.05), abs=1e-6)


def test_fingerprint_depends_on_geometry_only():
    a = parse_grid(BASE)
    b = parse_grid(variant("name", "other"))
    c = parse_grid(variant("obstacles.0.center", [0.5, 0.16, 0.04]))
    assert a.fingerprint() == b.fingerprint() != c.fingerprint()


def test_a_broken_file_names_every_problem_at_once(tmp_path):
    """Issue #17: every missing or unknown key, bad bar and bad obstacle in one message, not one per attempt."""
    path = tmp_path / "bad.yaml"
    path.write_text("version: 1\nname: bad\nstart: {x: 0.1, y: 0.1}\ngoal: {x: 0.2}\nbars:\n"
                    "  - {id: 0, start: [0, 0, 0]}\n  - {id: 1, end: [0, 0, 0], colour: red}\n"
                    "  - {id: 2, start: [0, 0, 0], end: [1, 0, 0]}\n"
                    "obstacles:\n  - {id: 0, center: [0, 0, 0], size: [0.1, -1, 0.1]}\n")
    with pytest.raises(GridError) as error:
        load_grid(path)
    message = str(error.value)
    for part in ("bars[0]: missing required key 'end'", "bars[1]: unknown key 'colour'",
                 "bars[1]: missing required key 'start'", "goal: missing required key 'y'",
                 "obstacles[0].size[1]: must be positive"):
        assert part in message, message
    path.write_text("version: 1\nbars: []\n")
    with pytest.raises(GridError, match="missing required keys 'goal', 'name', 'start'"):
        load_grid(path)
