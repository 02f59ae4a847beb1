"""Whole-body reference trajectories: what the TO produces and the controller tracks.

Arrays are indexed by knot k. The base pose is ``[x, y, z, qx, qy, qz, qw]`` (m), the
centroidal momentum ``h = [k, l]`` (linear N s, angular N m s, about the CoM), contact
forces (N) and foot positions (m) are per leg in the order FL, FR, RL, RR.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np

ARRAYS = ("time_s", "base_pose", "joint_positions", "momentum", "joint_velocities", "contact_forces",
          "foot_positions", "contact")  # the per-knot fields
_PER_KNOT = ARRAYS[1:]  # ... after the knot times


@dataclass
class WholeBodyTrajectory:
    """A sampled whole-body motion; ``segment_starts`` indexes each transition's first knot."""

    time_s: np.ndarray  # (K,)
    base_pose: np.ndarray  # (K, 7)
    joint_positions: np.ndarray  # (K, nj) rad
    momentum: np.ndarray  # (K, 6)
    joint_velocities: np.ndarray  # (K, nj) rad/s (input v_j; last knot repeats)
    contact_forces: np.ndarray  # (K, 4, 3) N
    foot_positions: np.ndarray  # (K, 4, 3) m
    contact: np.ndarray  # (K, 4) bool, stance flags
    joint_names: list[str] = field(default_factory=list)
    segment_starts: list[int] = field(default_factory=lambda: [0])

    def __post_init__(self) -> None:
        k = len(self.time_s)
        for name in _PER_KNOT:
            if len(getattr(self, name)) != k:
                raise ValueError(f"trajectory field {name} has {len(getattr(self, name))} knots, expected {k}")

    @property
    def knots(self) -> int:
        return len(self.time_s)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0]) if self.knots else 0.0

    def save_npz(self, file: str | Path | BinaryIO) -> None:
        """Write every array, the joint names and the segment starts (``np.savez``, to a path or binary file)."""
        np.savez(file, **{name: getattr(self, name) for name in ARRAYS}, joint_names=np.array(self.joint_names),
                 segment_starts=np.array(self.segment_starts))

    @classmethod
    def load_npz(cls, file: str | Path | BinaryIO) -> WholeBodyTrajectory:
        """Read what ``save_npz`` wrote."""
        with np.load(file, allow_pickle=False) as data:
            return cls(**{name: np.array(data[name]) for name in ARRAYS},
                       joint_names=[str(n) for n in data["joint_names"]],
                       segment_starts=[int(s) for s in data["segment_starts"]])

    @staticmethod
    def concatenate(parts: list[WholeBodyTrajectory]) -> WholeBodyTrajectory:
        """Join consecutive transition segments; each part's first knot repeats the last one's end.

        At a join the later part's knot is kept: the state is the same, and its forces and
        joint velocities are the inputs applied from there on (the earlier part's last knot
        only repeats its last input).
        """
        if not parts:
            raise ValueError("no trajectory segments to concatenate")
        offset, times, starts = 0.0, [], []
        chunks: dict[str, list[np.ndarray]] = {n: [] for n in _PER_KNOT}
        count = 0
        for i, part in enumerate(parts):
            end = part.knots if i == len(parts) - 1 else part.knots - 1
            starts.append(count)
            times.append(part.time_s[:end] - part.time_s[0] + offset)
            for name, acc in chunks.items():
                acc.append(getattr(part, name)[:end])
            count += end
            offset += float(part.time_s[-1] - part.time_s[0])
        return WholeBodyTrajectory(np.concatenate(times), **{n: np.concatenate(c) for n, c in chunks.items()},
                                   joint_names=list(parts[0].joint_names), segment_starts=starts)
