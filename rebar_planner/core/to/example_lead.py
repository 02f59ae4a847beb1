"""A hand-built straight lead on a lattice mat, for TO tests and benchmarks.

Every foot stands on the upper-layer bars (those running across the walking direction,
free of crossings) and steps one bar forward in the footfall order RL FL RR FR. Built
from the mode classes of core/modes.py; not a planner (that is core/search.py).
"""

from __future__ import annotations

import numpy as np

from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import LEGS, Foothold, Lead, Mode, ModeFamily
from rebar_planner.core.robot import RobotModel

FOOTFALL = ("RL", "FL", "RR", "FR")


def straight_lead(robot: RobotModel, grid: RebarGrid, steps: int, start_x: float | None = None) -> Lead:
    """``steps`` transitions walking +x from the grid's start, one cross bar per step."""
    cross = sorted((b for b in grid.bars if abs(b.direction[0]) < 1e-9), key=lambda b: (b.start[0], -b.start[2]))
    if not cross:
        raise ValueError(f"grid {grid.name!r} has no bars running along y to step on")
    xs = np.array([b.start[0] for b in cross])
    base_x = grid.start.x if start_x is None else start_x
    base = np.array([base_x, grid.start.y, 0.0])
    bar_index, chi = {}, {}
    for leg, offset in zip(robot.legs, robot.nominal_foot_offsets, strict=True):
        i = int(np.argmin(np.abs(xs - (base[0] + offset[0]))))
        bar_index[leg] = i
        chi[leg] = cross[i].closest_coparameter(base + np.array([0.0, offset[1], 0.0]))
    start = tuple(Foothold(leg, cross[bar_index[leg]].id, chi[leg]) for leg in LEGS)
    modes = []
    for step in range(steps + 1):
        swing = FOOTFALL[step % 4]
        stance = tuple((leg, cross[bar_index[leg]].id) for leg in LEGS if leg != swing)
        modes.append(Mode(ModeFamily(stance, swing), tuple(chi[leg] for leg, _ in stance)))
        if bar_index[swing] + 1 >= len(cross):
            raise ValueError(f"the mat ends after {step} steps")
        bar_index[swing] += 1  # lands one bar forward, at the same coparameter
    return Lead(start, tuple(modes), 0.0)


def with_landing(modes: list[Mode], index: int, leg: str, coparameter: float) -> list[Mode]:
    """The modes after transition ``index`` with ``leg`` at the coparameter where it landed."""
    out = list(modes)
    for j in range(index + 1, len(out)):
        mode = out[j]
        if leg not in mode.family.stance_legs:
            break
        chis = list(mode.coparameters)
        chis[mode.family.stance_legs.index(leg)] = coparameter
        out[j] = Mode(mode.family, tuple(chis))
    return out
