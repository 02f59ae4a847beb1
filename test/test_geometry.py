"""core/geometry.py: angle wrapping, stance yaw and segment distances against hand-worked cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rebar_planner.core.geometry import (
    closest_on_segment,
    fit_planar_placement,
    line_distance_xy,
    point_segment_distance,
    rectangle_corners,
    segment_coparameter,
    stance_yaw,
    wrap_angle,
)


def test_wrap_angle_lands_in_minus_pi_to_pi_and_keeps_the_direction():
    angles = np.array([0.0, math.pi, -math.pi, 2.0 * math.pi + 0.1, -0.1 - 4.0 * math.pi, 3.0 * math.pi - 0.5])
    wrapped = wrap_angle(angles)
    assert wrapped == pytest.approx([0.0, -math.pi, -math.pi, 0.1, -0.1, math.pi - 0.5])
    assert np.all((wrapped >= -math.pi) & (wrapped < math.pi))
    assert np.allclose(np.cos(wrapped), np.cos(angles)) and np.allclose(np.sin(wrapped), np.sin(angles))
    assert float(wrap_angle(7.0)) == pytest.approx(7.0 - 2.0 * math.pi)


def _feet(yaw: float, at=(1.0, 2.0)) -> np.ndarray:
    """A 0.38 m x 0.26 m stance (FL FR RL RR) turned by ``yaw`` about ``at``."""
    local = np.array([[0.19, 0.13], [0.19, -0.13], [-0.19, 0.13], [-0.19, -0.13]])
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, -s], [s, c]]).T + np.asarray(at)


@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2, 3.0])
def test_stance_yaw_and_the_fitted_placement_find_the_turn_of_a_stance(yaw):
    feet = _feet(yaw)
    assert stance_yaw(feet) == pytest.approx(yaw, abs=1e-12)
    assert stance_yaw(np.column_stack([feet, np.full(4, 0.02)])) == pytest.approx(yaw, abs=1e-12)  # z ignored
    base, fitted = fit_planar_placement(feet, _feet(0.0, at=(0.0, 0.0)))
    assert float(fitted) == pytest.approx(yaw, abs=1e-12)
    assert base == pytest.approx([1.0, 2.0], abs=1e-12)


def test_fit_planar_placement_broadcasts_over_stances():
    stances = np.stack([_feet(0.2), _feet(-0.5, at=(0.0, 1.0))])
    base, yaw = fit_planar_placement(stances, _feet(0.0, at=(0.0, 0.0)))
    assert yaw == pytest.approx([0.2, -0.5], abs=1e-12)
    assert base == pytest.approx(np.array([[1.0, 2.0], [0.0, 1.0]]), abs=1e-12)


def test_stance_yaw_refuses_anything_but_four_feet():
    with pytest.raises(ValueError, match="four feet"):
        stance_yaw(np.zeros((3, 2)))


def test_segment_closest_point_inside_and_beyond_each_end():
    start, end = np.array([0.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0])
    points = np.array([[1.0, 1.0, 0.0], [-1.0, 0.0, 1.0], [3.0, 4.0, 0.0], [0.5, 0.0, 0.0]])
    chi, closest = closest_on_segment(points, start, end)
    assert chi == pytest.approx([0.5, 0.0, 1.0, 0.25])
    assert closest == pytest.approx(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.5, 0.0, 0.0]]))
    assert point_segment_distance(points, start, end) == pytest.approx([1.0, math.sqrt(2.0), math.sqrt(17.0), 0.0])
    assert float(point_segment_distance(points[0], start, end)) == pytest.approx(1.0)


def test_segment_distance_broadcasts_points_against_many_segments():
    starts = np.array([[0.0, 0.0], [0.0, 1.0], [5.0, 5.0]])
    ends = np.array([[1.0, 0.0], [0.0, 2.0], [5.0, 5.0]])  # the last one has zero length: a point
    points = np.array([[0.5, 0.5], [0.0, 3.0]])
    distances = point_segment_distance(points[:, None, :], starts, ends)
    assert distances.shape == (2, 3)
    expected = [[0.5, math.hypot(0.5, 0.5), math.hypot(4.5, 4.5)], [3.0, 1.0, math.hypot(5.0, 2.0)]]
    assert distances == pytest.approx(np.array(expected))
    assert segment_coparameter(points[:, None, :], starts, ends)[:, 2] == pytest.approx([0.0, 0.0])
    rng = np.random.default_rng(0)  # against a dense sampling of each segment
    p, a, b = rng.normal(size=(50, 3)), rng.normal(size=3), rng.normal(size=3)
    samples = a + np.linspace(0.0, 1.0, 20001)[:, None] * (b - a)
    brute = np.linalg.norm(p[:, None, :] - samples[None], axis=-1).min(axis=1)
    assert point_segment_distance(p, a, b) == pytest.approx(brute, abs=1e-4)


def test_line_distance_is_the_offset_across_the_unbounded_line_in_xy():
    start, end = np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 0.5])
    points = np.array([[1.0, 0.0, 3.0], [5.0, 5.0, 0.0], [-2.0, -1.0, 0.0]])  # z ignored; beyond the ends too
    assert line_distance_xy(points, start, end) == pytest.approx([math.sqrt(0.5), 0.0, math.sqrt(0.5)])
    assert float(line_distance_xy(points[0], start, end)) == pytest.approx(math.sqrt(0.5))


def test_rectangle_corners_turn_about_the_centre_counter_clockwise():
    corners = rectangle_corners((1.0, 2.0), (0.4, 0.2), 0.5 * math.pi)
    assert corners == pytest.approx(np.array([[0.9, 2.2], [0.9, 1.8], [1.1, 1.8], [1.1, 2.2]]))
    x, y = corners[:, 0], corners[:, 1]
    assert 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) == pytest.approx(0.08)  # positive: CCW
