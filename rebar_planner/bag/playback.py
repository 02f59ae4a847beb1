"""Replay timing: when each recorded message is due, for a rate factor and a start offset.

Bag time ``t`` (ns, the message's log time) maps to wall time
``wall_start + (t - bag_start - offset) / rate``; ``bag_time_at`` is the inverse, for ``/clock``.
"""

from __future__ import annotations

from dataclasses import dataclass

from rebar_planner.bag.errors import BagError


@dataclass(frozen=True)
class PlaybackTiming:
    """One pass over the bag: ``rate`` > 0, ``start_offset_ns`` skipped from the bag's start."""

    bag_start_ns: int
    wall_start_ns: int
    rate: float = 1.0
    start_offset_ns: int = 0

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise BagError(f"playback rate must be > 0, got {self.rate}")
        if self.start_offset_ns < 0:
            raise BagError(f"start offset must be >= 0, got {self.start_offset_ns} ns")

    @property
    def first_bag_time_ns(self) -> int:
        return self.bag_start_ns + self.start_offset_ns

    def due_wall_ns(self, log_time_ns: int) -> int:
        """Wall-clock time (same clock as ``wall_start_ns``) at which a message is published."""
        return self.wall_start_ns + round((log_time_ns - self.first_bag_time_ns) / self.rate)

    def bag_time_at(self, wall_ns: int) -> int:
        """The bag time being replayed at a wall-clock instant (for ``/clock``)."""
        return self.first_bag_time_ns + round((wall_ns - self.wall_start_ns) * self.rate)


def parse_remaps(entries: list[str]) -> dict[str, str]:
    """``["/from:=/to", ...]`` -> {from: to}; a malformed entry is an error naming it."""
    remaps = {}
    for entry in entries:
        source, sep, target = entry.partition(":=")
        if not sep or not source.strip() or not target.strip():
            raise BagError(f"remap {entry!r} is not of the form /from:=/to")
        remaps[source.strip()] = target.strip()
    return remaps
