"""Typed answers of the planning services: PlanTraversal's and SolveTransition's ``status``.

Values equal the ``uint8`` constants of ``rebar_msgs_py/srv/PlanTraversal.srv`` and
``SolveTransition.srv`` (test/test_interfaces.py keeps them equal); decisions are made on
these codes, never on message text.
"""

from __future__ import annotations

import enum


class PlanStatus(enum.IntEnum):
    """How a PlanTraversal request was answered (the response's ``status``)."""

    OK = 0  # a plan: a stored one or a re-plan
    GOAL_UNREACHABLE = 1  # no lead exists (or no torso path between the poses)
    NO_EXPERIENCE = 2  # nothing accumulated yet for this robot and grid
    SOLVER_FAILURE = 3  # the trials ran and failed, or no TO server answered
    TIMEOUT = 4  # the request's budget ran out before a trial reached the goal
    INVALID_REQUEST = 5  # non-finite or negative numbers, a pose off the mat
    NO_GRID = 6  # no grid (or no torso path) received yet
    BUSY = 7  # another planning job (an accumulation or a re-plan) is running: retry later
    STORE_ERROR = 8  # the experience store refused the trial's write (read-only, disk full): nothing was kept

    @classmethod
    def of(cls, value: int) -> PlanStatus:
        """The status for ``value``; SOLVER_FAILURE for a value this version does not know (a newer interface)."""
        try:
            return cls(int(value))
        except ValueError:
            return cls.SOLVER_FAILURE


class TransitionStatus(enum.IntEnum):
    """How a SolveTransition request was answered (the response's ``status``)."""

    OK = 0  # solved, J within J_max
    INFEASIBLE = 1  # contact projection or the NLP found no feasible motion
    COST_ABOVE_MAX = 2  # solved, but J above J_max
    SOLVER_FAILURE = 3  # the NLP stopped without a solution (iterations, numerics)
    INVALID_REQUEST = 4  # NaN, unknown bar, grid mismatch, inconsistent modes
    BUSY = 5  # the server is solving another transition: no verdict, ask another server or retry

    @classmethod
    def of(cls, value: int) -> TransitionStatus:
        """The status for ``value``; SOLVER_FAILURE for a value this version does not know (a newer interface)."""
        try:
            return cls(int(value))
        except ValueError:
            return cls.SOLVER_FAILURE
