"""A whole-body plan from chained TO transitions of a straight lead, for execution tests.

Solves ``steps`` transitions of ``example_lead.straight_lead`` in order (paper section IV-C),
each from the previous result's final state and with the previous landing's coparameter
carried into the later modes, and joins the segments into one WholeBodyTrajectory that the
controller can track. Not a planner: the lead is hand-built (core/search.py plans leads).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rebar_planner.core.control.reference import stance_configuration
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.example_lead import straight_lead, with_landing
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.solve import TransitionSolver
from rebar_planner.core.trajectory import WholeBodyTrajectory


class PlanError(RuntimeError):
    """A transition of the example plan did not solve."""


def straight_plan(robot: RobotModel, grid: RebarGrid, steps: int, start_x: float | None = None,
                  params: TOParameters | None = None, solver: TransitionSolver | None = None,
                  seed: int = 0) -> WholeBodyTrajectory:
    """``steps`` chained TO transitions walking +x over the cross bars, as one trajectory.

    The first transition starts at rest with all four feet on the lead's start footholds (the base centred
    above them at the nominal height), so the first swing is one bar long like the others. Raises PlanError
    naming the first transition that fails, with the solver's message.
    """
    if steps < 1:
        raise ValueError(f"a plan needs at least one transition, got steps={steps}")
    solver = solver or TransitionSolver(robot, params)
    lead = straight_lead(robot, grid, steps, start_x)
    modes = list(lead.modes)
    start = stance_configuration(robot, grid, list(lead.start_footholds), grid.start.yaw)
    state, parts = np.concatenate([start, np.zeros(6)]), []
    for i in range(steps):
        result = solver.solve(grid, modes[i], modes[i + 1], state, seed=seed + i)
        if not result.success or result.trajectory is None:
            raise PlanError(f"transition {i} ({modes[i].family.swing_leg} swing to bar {result.landing_bar_id}) "
                            f"failed: {result.message}")
        parts.append(result.trajectory)
        modes = with_landing(modes, i, modes[i].family.swing_leg, result.landing_coparameter)
        state = result.final_state
    return WholeBodyTrajectory.concatenate(parts)


def save_trajectory(path: str | Path, trajectory: WholeBodyTrajectory) -> Path:
    """Write ``trajectory`` to an ``.npz`` file (every array, the joint names and segment starts)."""
    path = Path(path)
    trajectory.save_npz(path)
    return path


def load_trajectory(path: str | Path) -> WholeBodyTrajectory:
    """Read a trajectory written by ``save_trajectory``."""
    return WholeBodyTrajectory.load_npz(Path(path))
