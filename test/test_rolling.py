"""core/rolling.py: how far a rigid ball foot rolls across its bar, against hand values."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rebar_planner.core.rolling import across_bar_roll_m, stance_roll_m

RADIUS_M = 0.02


def _turns(axis: np.ndarray, angles: np.ndarray, start: np.ndarray) -> np.ndarray:
    return np.array([pin.exp3(np.asarray(axis, dtype=float) * a) @ start for a in angles])


def test_a_turn_about_the_bar_axis_rolls_the_centre_radius_times_the_angle():
    start = pin.exp3(np.array([0.1, -0.3, 0.2]))  # any starting orientation of the calf
    angles = np.linspace(0.0, 0.3, 7)
    rolled = across_bar_roll_m(_turns([0.0, 1.0, 0.0], angles, start), np.array([0.0, 2.0, 0.0]), RADIUS_M)
    assert rolled == pytest.approx(RADIUS_M * angles, abs=1e-12)


def test_turns_about_other_axes_roll_along_the_bar_or_spin_and_do_not_count():
    start = np.eye(3)
    angles = np.linspace(-0.4, 0.4, 9)
    for axis in ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]):  # on a bar along y: rolls along it, spins in place
        rolled = across_bar_roll_m(_turns(axis, angles, start), np.array([0.0, 1.0, 0.0]), RADIUS_M)
        assert np.abs(rolled).max() < 1e-12


def test_stance_roll_of_a_configuration_stack_follows_the_calf(robot, case1_grid):
    q = robot.configuration(np.array([0.5, 0.75, 0.3]), 0.0)
    knee = robot.joint_names.index(next(n for n in robot.joint_names if n.startswith("FL") and "calf" in n))
    qs = np.array([q, q.copy()])
    qs[1, 7 + knee] += 0.1
    bar = next(b for b in case1_grid.bars if abs(b.direction[0]) < 1e-9)  # a bar along y: the knee turns about y
    rolled = stance_roll_m(robot, case1_grid, qs, 0, bar.id)
    assert rolled[0] == pytest.approx(0.0, abs=1e-15)
    assert abs(rolled[1]) == pytest.approx(robot.config.foot_radius_m * 0.1, rel=1e-9)
