"""Typed outcomes of a tracked trajectory: why the controller stopped tracking, or how a goal ended.

``StopCode`` values equal the ``uint8`` constants of ``rebar_msgs_py/action/ExecuteTrajectory.action``'s
result (test/test_interfaces.py keeps them equal); decisions are made on these codes, never on message text.
"""

from __future__ import annotations

import enum


class StopCode(enum.IntEnum):
    """How an ExecuteTrajectory goal ended (the result's ``code``), or why the controller left tracking."""

    UNKNOWN = 0  # no outcome yet (a result never carries it on purpose)
    SUCCEEDED = 1  # tracked to the reference's end
    FELL = 2  # fall detected: base sank, tilted or strayed too far from the reference
    STATE_STALE = 3  # the watchdog: no fresh robot state within state_timeout_s
    STOP_REQUESTED = 4  # the stop service
    PREEMPTED = 5  # a new trajectory or a stand-up replaced the goal
    CANCELED = 6  # the client canceled the goal
    CONTROLLER_ERROR = 7  # the controller raised while computing a command
    REJECTED = 8  # the goal was refused (bad trajectory, no state yet)
    INVALID_TRAJECTORY = 9  # accepted, but no reference could be built from it
    TIMEOUT = 10  # the client gave up waiting for the result (harness side)
    SLIPPED = 11  # a stance foot slipped: the controller left the reference for its safe stance (re-plan from it)

    @classmethod
    def of(cls, value: int) -> StopCode:
        """The code for ``value``; UNKNOWN for a value this version does not know (a newer interface)."""
        try:
            return cls(int(value))
        except ValueError:
            return cls.UNKNOWN
