"""The friction polygon shared by the MPC and the WBC: inside the cone, and holding the TO's pyramid."""

from __future__ import annotations

import numpy as np
import pytest

from rebar_planner.core.control.friction import friction_bounds, friction_demand, friction_polygon


def _inside(rows: np.ndarray, force: np.ndarray, sides: int) -> bool:
    return bool(np.all(rows[:sides] @ force <= 1e-12) and rows[sides] @ force >= 0.0)


@pytest.mark.parametrize("sides", [4, 8, 16])
def test_polygon_lies_in_the_cone_and_touches_it_at_its_vertices(sides):
    mu, fz = 0.4, 50.0
    rows = friction_polygon(mu, sides)
    for angle in np.linspace(0.0, 2.0 * np.pi, 361):
        direction = np.array([np.cos(angle), np.sin(angle)])
        assert not _inside(rows, np.append(1.001 * mu * fz * direction, fz), sides)  # past the cone: out
    for k in range(sides):  # a vertex every 2 pi / sides from 45 degrees, on the cone
        angle = 0.25 * np.pi + 2 * np.pi * k / sides
        vertex = np.array([np.cos(angle), np.sin(angle)])
        assert _inside(rows, np.append(0.999 * mu * fz * vertex, fz), sides)


@pytest.mark.parametrize("sides", [4, 8])
def test_polygon_holds_the_pyramid_inscribed_in_the_same_cone(sides):
    """The TO's pyramid |f_x|, |f_y| <= mu / sqrt(2) f_z: every corner is inside (four sides: it is that pyramid)."""
    mu, fz = 0.5, 80.0
    rows = friction_polygon(mu, sides)
    side = mu / np.sqrt(2.0) * fz
    for corner in ([1, 1], [1, -1], [-1, 1], [-1, -1]):
        assert _inside(rows, np.array([0.999 * side * corner[0], 0.999 * side * corner[1], fz]), sides)
    if sides == 4:
        assert not _inside(rows, np.array([1.001 * side, 0.0, fz]), sides)


def test_bad_coefficients_are_refused():
    with pytest.raises(ValueError, match="positive"):
        friction_polygon(0.0)
    with pytest.raises(ValueError, match="3 sides"):
        friction_polygon(0.5, 2)


def test_bounds_leave_a_foot_in_the_air_free():
    lower, upper = friction_bounds(8, False, 1.0, 150.0)
    assert np.all(np.isneginf(lower)) and np.all(np.isposinf(upper))
    lower, upper = friction_bounds(8, True, 1.0, 150.0)
    assert lower[-1] == 1.0 and upper[-1] == 150.0 and np.all(upper[:-1] == 0.0)


def test_demand_is_the_largest_tangential_ratio_of_the_loaded_feet():
    forces = np.array([[[3.0, 4.0, 20.0], [0.0, 0.0, 50.0]], [[0.3, 0.4, 0.5], [1.0, 0.0, 10.0]]])
    assert friction_demand(forces) == pytest.approx(0.25)  # 5 / 20; the 0.5 N foot is not loaded
    assert friction_demand(np.zeros((3, 4, 3))) == 0.0
