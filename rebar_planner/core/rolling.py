"""How far a rigid ball foot rolls across the bar it stands on, radius x its turn about the bar axis.

A foot sphere of radius r fixed to its calf turns with the calf. Rolling without slip on a bar, its
centre moves r times the turn about the bar's axis across the bar; a turn about any other axis moves it
along the bar or spins it in place, which keeps it on the crest. The TO bounds this roll per transition
(TOParameters.max_stance_roll_m) in a small-angle form of the turn since the first knot; the checkers measure
the rolled distance here with pinocchio, step by step along the path. Where the calf also turns far about other
axes (0.8 rad within a transition in the case1 plans) the TO's form reads up to about 15 % low.
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin

from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.robot import RobotModel


def across_bar_roll_m(rotations: np.ndarray, bar_axis: np.ndarray, foot_radius_m: float) -> np.ndarray:
    """(K,) signed distance (m) a foot sphere's centre has rolled across a bar of unit ``bar_axis`` since the
    first of the foot's world rotations ``rotations`` (K, 3, 3): radius x the turn about the axis, summed step by
    step (the rolled distance follows the path: a turn about other axes in between changes it)."""
    axis = np.asarray(bar_axis, dtype=float) / np.linalg.norm(bar_axis)
    steps = [foot_radius_m * float(axis @ pin.log3(after @ before.T))
             for before, after in itertools.pairwise(rotations)]
    return np.concatenate([[0.0], np.cumsum(steps)])


def stance_roll_m(robot: RobotModel, grid: RebarGrid, configurations: np.ndarray, leg: int,
                  bar_id: int) -> np.ndarray:
    """(K,) roll (m) across bar ``bar_id`` of foot ``leg`` (leg order) over pinocchio configurations (K, nq)."""
    rotations = np.array([robot.foot_rotations(q)[leg] for q in configurations])
    return across_bar_roll_m(rotations, grid.bar(bar_id).direction, robot.config.foot_radius_m)
