"""Fall detection: the base pose against the reference's, judged by three limits.

A robot has fallen when its base sank more than ``height_drop_m`` below the reference's base height,
or its base z-axis tilted more than ``tilt_rad`` from the reference's (yaw errors are not a fall), or
its base strayed more than ``position_error_m`` from the reference's position. The controller runs
``check_fall`` on its estimated state every tick; the harness runs ``first_fall`` on the measured
ground truth of a whole run, so that a run that fell is never reported as tracked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FallLimits:
    """How far the base may be from the reference before it counts as fallen (defaults: ControllerParameters)."""

    height_drop_m: float
    tilt_rad: float
    position_error_m: float

    def __post_init__(self) -> None:
        """Refuse limits that would call every state a fall."""
        for name in ("height_drop_m", "tilt_rad", "position_error_m"):
            value = getattr(self, name)
            if not value > 0.0:
                raise ValueError(f"fall limit {name} must be positive, got {value}")


@dataclass(frozen=True)
class FallCheck:
    """The base's deviation from the reference at one instant, and the limits it broke."""

    height_drop_m: float  # reference base height minus base height (positive: below the reference)
    tilt_rad: float  # angle between the base z-axis and the reference's
    position_error_m: float  # distance of the base from the reference's base position
    exceeded: tuple[str, ...]  # the names of the broken limits, empty when standing

    @property
    def fell(self) -> bool:
        return bool(self.exceeded)

    def describe(self) -> str:
        """The broken limits with their values, for people (decisions use ``fell``)."""
        return ", ".join(self.exceeded) if self.exceeded else "no fall"


def _limits_broken(height_drop_m: float, tilt_rad: float, position_error_m: float,
                   limits: FallLimits) -> tuple[str, ...]:
    broken = []
    if height_drop_m > limits.height_drop_m:
        broken.append(f"base {height_drop_m:.3f} m below the reference (limit {limits.height_drop_m} m)")
    if tilt_rad > limits.tilt_rad:
        broken.append(f"base tilted {tilt_rad:.2f} rad from the reference (limit {limits.tilt_rad} rad)")
    if position_error_m > limits.position_error_m:
        broken.append(f"base {position_error_m:.3f} m from the reference (limit {limits.position_error_m} m)")
    return tuple(broken)


def _deviations(offset: np.ndarray, z_axis: np.ndarray, reference_z_axis: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(height drop m, tilt rad, position error m) of (..., 3) offsets (reference minus base) and base z-axes."""
    z_dot = np.einsum("...d,...d->...", z_axis, reference_z_axis)
    return offset[..., 2], np.arccos(np.clip(z_dot, -1.0, 1.0)), np.linalg.norm(offset, axis=-1)


def check_fall(base_position: np.ndarray, base_rotation: np.ndarray, reference_base_position: np.ndarray,
               reference_base_rotation: np.ndarray, limits: FallLimits) -> FallCheck:
    """The check of one base pose (position m, world-from-base rotation (3, 3)) against the reference's."""
    offset = np.asarray(reference_base_position, dtype=float) - np.asarray(base_position, dtype=float)
    drop, tilt, error = (float(x) for x in _deviations(offset, np.asarray(base_rotation)[:, 2],
                                                       np.asarray(reference_base_rotation)[:, 2]))
    return FallCheck(drop, tilt, error, _limits_broken(drop, tilt, error, limits))


def z_axes(quat_xyzw: np.ndarray) -> np.ndarray:
    """(K, 3) world z-axes of the frames of (K, 4) quaternions x, y, z, w (normalised here)."""
    q = np.asarray(quat_xyzw, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)], axis=-1)


@dataclass(frozen=True)
class FallEvent:
    """The first sample of a recorded run at which the base counted as fallen."""

    time_s: float
    check: FallCheck

    def describe(self) -> str:
        return f"at {self.time_s:.3f} s: {self.check.describe()}"


def first_fall(time_s: np.ndarray, base_position: np.ndarray, base_quat: np.ndarray,
               reference_base_position: np.ndarray, reference_base_quat: np.ndarray,
               limits: FallLimits) -> FallEvent | None:
    """The first fall in (K,) samples of base position (K, 3) m and quaternion (K, 4) xyzw against the
    reference's; rows whose reference is not finite are skipped. None: it never fell."""
    offset = np.asarray(reference_base_position, dtype=float) - np.asarray(base_position, dtype=float)
    valid = np.all(np.isfinite(offset), axis=1) & np.all(np.isfinite(reference_base_quat), axis=1)
    drop, tilt, error = _deviations(np.where(valid[:, None], offset, 0.0), z_axes(base_quat),
                                    z_axes(np.where(valid[:, None], reference_base_quat, 1.0)))
    drop, tilt, error = (np.where(valid, x, 0.0) for x in (drop, tilt, error))
    fallen = (drop > limits.height_drop_m) | (tilt > limits.tilt_rad) | (error > limits.position_error_m)
    if not np.any(fallen):
        return None
    k = int(np.argmax(fallen))
    check = FallCheck(float(drop[k]), float(tilt[k]), float(error[k]),
                      _limits_broken(float(drop[k]), float(tilt[k]), float(error[k]), limits))
    return FallEvent(float(np.asarray(time_s)[k]), check)
