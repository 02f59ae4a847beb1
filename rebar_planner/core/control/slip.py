"""Slip detection: a stance foot that leaves the point where its stance began (kinematics of the estimate).

A foot planned in stance is anchored once its stance has lasted ``settle_s`` (the touch-down transient is
over); from then until it lifts off, its foot-sphere centre (forward kinematics of the estimated state) must
stay within ``distance_m`` of the anchor. A ball foot rolling on a bar moves its centre too: plans that bound
the roll (TOParameters.max_stance_roll_m, 5 mm) stay well inside the default; a foot sliding along or off its
bar does not. The check needs no contact sensor, as on a Go1 (no foot force sensors are used).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SlipLimits:
    """When a stance foot counts as slipped."""

    distance_m: float = 0.015  # from its anchor; inf switches the detector off
    settle_s: float = 0.05  # stance time before the anchor is taken

    def __post_init__(self) -> None:
        """Refuse a limit that is not positive, or a negative settle time."""
        if not self.distance_m > 0.0 or not self.settle_s >= 0.0:
            raise ValueError(f"slip limits need distance_m > 0 and settle_s >= 0, got {self}")

    @property
    def enabled(self) -> bool:
        """False when ``distance_m`` is inf."""
        return math.isfinite(self.distance_m)


@dataclass(frozen=True)
class SlipEvent:
    """The first stance foot found beyond the limit."""

    leg: int  # robot leg order
    distance_m: float  # from its anchor
    time_s: float

    def describe(self, legs: tuple[str, ...] | list[str]) -> str:
        """One line for logs and results."""
        return (f"{legs[self.leg]} foot slipped {self.distance_m * 1e3:.1f} mm from where it stood "
                f"(reference time {self.time_s:.3f} s)")


class SlipDetector:
    """Anchors each settled stance foot and reports the first one that moves beyond the limit."""

    def __init__(self, limits: SlipLimits, legs: int = 4) -> None:
        self.limits = limits
        self._since = np.full(legs, np.nan)  # s: when each foot's planned stance began (NaN: swinging)
        self._anchor = np.full((legs, 3), np.nan)

    def reset(self) -> None:
        """Forget every anchor (a new reference)."""
        self._since[:] = np.nan
        self._anchor[:] = np.nan

    def update(self, time_s: float, stance: np.ndarray, feet: np.ndarray) -> SlipEvent | None:
        """Feed the planned stance flags (4,) and estimated foot centres (4, 3) m at ``time_s``; a slip or None."""
        if not self.limits.enabled:
            return None
        stance = np.asarray(stance, dtype=bool)
        self._since[~stance] = np.nan
        self._anchor[~stance] = np.nan
        starting = stance & np.isnan(self._since)
        self._since[starting] = time_s
        settled = stance & (time_s - self._since >= self.limits.settle_s)
        anchoring = settled & np.isnan(self._anchor[:, 0])
        self._anchor[anchoring] = feet[anchoring]
        watched = settled & ~anchoring
        if not watched.any():
            return None
        distance = np.where(watched, np.linalg.norm(feet - np.nan_to_num(self._anchor), axis=1), 0.0)
        leg = int(np.argmax(distance))
        return SlipEvent(leg, float(distance[leg]), time_s) if distance[leg] > self.limits.distance_m else None
