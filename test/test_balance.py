"""The CoM balance point of a crawl step (core/balance.py): overlap of two support triangles."""

from __future__ import annotations

import numpy as np
import pytest

from rebar_planner.core.balance import balance_point, clip_convex, polygon_centroid


def test_clipping_two_squares_gives_their_overlap():
    a = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    b = a + 1.0
    overlap = clip_convex(a, b[::-1])  # orientation does not matter
    centroid, area = polygon_centroid(overlap)
    assert area == pytest.approx(1.0)
    assert centroid == pytest.approx([1.5, 1.5])


def test_disjoint_polygons_have_no_overlap():
    a = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert len(clip_convex(a, a + 5.0)) == 0


def test_balance_point_lies_in_both_triangles_when_they_overlap():
    # Right-side feet shared, the landing foot on the same side as the next swing foot.
    fr, rr, fl, rl_landed = np.array([0.2, -0.1]), np.array([-0.2, -0.1]), np.array([0.2, 0.1]), np.array([-0.1, 0.1])
    point = balance_point(np.array([fl, fr, rr]), np.array([fr, rr]), rl_landed)
    for tri in (np.array([fl, fr, rr]), np.array([fr, rr, rl_landed])):
        area = polygon_centroid(tri)[1]
        parts = sum(polygon_centroid(np.array([point, tri[i], tri[(i + 1) % 3]]))[1] for i in range(3))
        assert parts == pytest.approx(area, abs=1e-12)  # inside: the three sub-triangles tile it


def test_a_diagonal_switch_waits_on_the_shared_edge():
    # FL lands ahead while RR lifts next: the triangles share only the diagonal FR-RL.
    fr, rl, rr, fl_landed = np.array([0.2, -0.1]), np.array([-0.2, 0.1]), np.array([-0.2, -0.1]), np.array([0.3, 0.1])
    point = balance_point(np.array([fr, rl, rr]), np.array([fr, rl]), fl_landed)
    assert point == pytest.approx((fr + rl) / 2)


def test_a_diagonal_switch_with_a_margin_waits_inside_the_current_triangle():
    """With ``diagonal_margin_m`` the CoM stops that far inside the current stance, off the diagonal
    towards its third foot (the next transition's support phase carries it across)."""
    fr, rl, rr, fl_landed = np.array([0.2, -0.1]), np.array([-0.2, 0.1]), np.array([-0.2, -0.1]), np.array([0.3, 0.1])
    point = balance_point(np.array([fr, rl, rr]), np.array([fr, rl]), fl_landed, diagonal_margin_m=0.02)
    edge = rl - fr
    normal = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
    assert abs((point - fr) @ normal) == pytest.approx(0.02, abs=1e-12)
    assert np.sign((point - fr) @ normal) == np.sign((rr - fr) @ normal)  # on RR's side: inside FR-RL-RR
    towards, to_rr = point - (fr + rl) / 2, rr - (fr + rl) / 2
    assert towards[0] * to_rr[1] - towards[1] * to_rr[0] == pytest.approx(0.0, abs=1e-12)  # towards RR
