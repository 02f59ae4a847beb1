"""The rebar grid: bars, obstacles, start and goal (paper section III-B; the file format in README.md).

A grid is plain data loaded from a version-1 YAML file. Bars are straight segments
``p0 -> p1``; a point on a bar is given by its coparameter ``chi in [0, 1]`` as
``p = p0 + chi (p1 - p0)`` (paper eq. 5). Obstacles are yawed boxes; their clearance
to a point or a sphere is computed with coal (GJK).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import coal
import numpy as np
import yaml

from rebar_planner.core.geometry import point_segment_distance, rectangle_corners, segment_coparameter

GRID_FILE_VERSION = 1
_POINT_RADIUS_M = 1e-9  # coal needs a sphere; a point is one of negligible radius


class GridError(ValueError):
    """A grid file or grid description is invalid; the message names the key and value."""


@dataclass(frozen=True)
class Bar:
    """A straight rebar from ``start`` to ``end`` (m), of diameter ``diameter_m``."""

    id: int
    start: np.ndarray
    end: np.ndarray
    diameter_m: float

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def direction(self) -> np.ndarray:
        """Unit vector from start to end."""
        return (self.end - self.start) / self.length_m

    def point_at(self, coparameter: float | np.ndarray) -> np.ndarray:
        """Point(s) on the bar axis at coparameter(s) chi in [0, 1] (paper eq. 5), m."""
        chi = np.asarray(coparameter, dtype=float)
        return self.start + chi[..., None] * (self.end - self.start)

    def closest_coparameter(self, point: np.ndarray) -> float:
        """Coparameter of the bar-axis point closest to ``point`` (clamped to [0, 1])."""
        return float(segment_coparameter(point, self.start, self.end))

    def distance_to(self, point: np.ndarray) -> float | np.ndarray:
        """Distance (m) from ``point`` (3,), or from each of ``points`` (K, 3), to the bar axis segment."""
        distance = point_segment_distance(point, self.start, self.end)
        return float(distance) if np.ndim(point) == 1 else distance


@dataclass(frozen=True)
class Obstacle:
    """A box obstacle: centre (m), full size along its own axes (m), yaw about z (rad)."""

    id: int
    center: np.ndarray
    size: np.ndarray
    yaw_rad: float

    @property
    def top_z(self) -> float:
        return float(self.center[2] + 0.5 * self.size[2])

    @property
    def bottom_z(self) -> float:
        return float(self.center[2] - 0.5 * self.size[2])

    def rotation(self) -> np.ndarray:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def footprint(self) -> np.ndarray:
        """The four xy corners of the box seen from above, counter-clockwise, m."""
        return rectangle_corners(self.center, self.size, self.yaw_rad)

    def collision_object(self) -> tuple[coal.Box, coal.Transform3s]:
        """The coal shape and its placement, for GJK distance queries."""
        tf = coal.Transform3s()
        tf.setRotation(self.rotation())
        tf.setTranslation(np.asarray(self.center, dtype=float))
        return coal.Box(np.asarray(self.size, dtype=float)), tf


@dataclass(frozen=True)
class Pose2D:
    """A planar torso pose above the grid: x, y (m) and yaw (rad)."""

    x: float
    y: float
    yaw: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class NearestBarPoint:
    """The bar point closest to a query point."""

    bar_id: int
    coparameter: float
    point: np.ndarray
    distance_m: float


@dataclass
class RebarGrid:
    """A rebar mat with its obstacles and the traversal's start and goal poses."""

    name: str
    bars: tuple[Bar, ...]
    obstacles: tuple[Obstacle, ...]
    start: Pose2D
    goal: Pose2D
    frame_id: str = "map"
    bar_diameter_m: float = 0.0127
    _bars_by_id: dict[int, Bar] = field(init=False, repr=False)
    _collision_objects: list[tuple[coal.Box, coal.Transform3s]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._bars_by_id = {bar.id: bar for bar in self.bars}
        self._collision_objects = [o.collision_object() for o in self.obstacles]

    def bar(self, bar_id: int) -> Bar:
        try:
            return self._bars_by_id[bar_id]
        except KeyError:
            raise GridError(f"unknown bar id {bar_id}") from None

    def has_bar(self, bar_id: int) -> bool:
        return bar_id in self._bars_by_id

    def bar_under(self, foot_centre: np.ndarray, foot_radius_m: float) -> int:
        """The bar a foot sphere centred at ``foot_centre`` rests on: the one whose axis lies bar radius + foot
        radius from it. The bar nearest to the centre is not always it: where two layers cross, a foot resting
        on the lower bar is closer to the upper bar's axis."""
        gaps = [abs(bar.distance_to(foot_centre) - 0.5 * bar.diameter_m - foot_radius_m) for bar in self.bars]
        return self.bars[int(np.argmin(gaps))].id

    def point_on_bar(self, bar_id: int, coparameter: float) -> np.ndarray:
        """Point on bar ``bar_id`` at coparameter chi (paper eq. 5), m."""
        if not 0.0 <= coparameter <= 1.0:
            raise GridError(f"coparameter {coparameter} is outside [0, 1]")
        return self.bar(bar_id).point_at(coparameter)

    def nearest_bar_point(self, point: np.ndarray, bar_ids: list[int] | None = None) -> NearestBarPoint:
        """The closest point on any bar (or on the bars ``bar_ids``) to ``point``."""
        point = np.asarray(point, dtype=float)
        best: NearestBarPoint | None = None
        for bar in self.bars if bar_ids is None else (self.bar(i) for i in bar_ids):
            chi = bar.closest_coparameter(point)
            p = bar.point_at(chi)
            d = float(np.linalg.norm(p - point))
            if best is None or d < best.distance_m:
                best = NearestBarPoint(bar.id, chi, p, d)
        if best is None:
            raise GridError("the grid has no bars")
        return best

    def obstacle_clearance(self, point: np.ndarray, radius_m: float = 0.0) -> float:
        """Smallest signed distance (m) from a sphere at ``point`` to any obstacle (GJK, coal).

        Negative when they overlap (penetration depth); +inf without obstacles.
        """
        sphere = coal.Sphere(max(radius_m, _POINT_RADIUS_M))
        tf = coal.Transform3s()
        tf.setTranslation(np.asarray(point, dtype=float))
        best = math.inf
        for box, box_tf in self._collision_objects:
            distance = coal.distance(box, box_tf, sphere, tf, coal.DistanceRequest(), coal.DistanceResult())
            best = min(best, float(distance) + max(radius_m, _POINT_RADIUS_M) - radius_m)
        return best

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned xy bounds (min, max) of the mat's bars, m."""
        pts = np.array([p for bar in self.bars for p in (bar.start[:2], bar.end[:2])])
        return pts.min(axis=0), pts.max(axis=0)

    def fingerprint(self) -> str:
        """SHA-256 of the geometry (bars, obstacles): keys the experience of this grid."""
        geometry = {
            "bars": [[b.id, *np.round(b.start, 9), *np.round(b.end, 9), round(b.diameter_m, 9)] for b in self.bars],
            "obstacles": [
                [o.id, *np.round(o.center, 9), *np.round(o.size, 9), round(o.yaw_rad, 9)] for o in self.obstacles
            ],
        }
        return hashlib.sha256(json.dumps(geometry, default=float).encode()).hexdigest()

    def to_dict(self) -> dict[str, Any]:
        """The version-1 file form, with every bar written explicitly."""
        return {
            "version": GRID_FILE_VERSION,
            "name": self.name,
            "frame_id": self.frame_id,
            "bar_diameter": self.bar_diameter_m,
            "bars": [
                {"id": b.id, "start": _floats(b.start), "end": _floats(b.end), "diameter": b.diameter_m}
                for b in self.bars
            ],
            "obstacles": [
                {"id": o.id, "center": _floats(o.center), "size": _floats(o.size), "yaw": o.yaw_rad}
                for o in self.obstacles
            ],
            "start": {"x": self.start.x, "y": self.start.y, "yaw": self.start.yaw},
            "goal": {"x": self.goal.x, "y": self.goal.y, "yaw": self.goal.yaw},
        }


def _floats(v: np.ndarray) -> list[float]:
    return [float(x) for x in v]


# ----------------------------------------------------------------------------- loading

_TOP_KEYS = {"version", "name", "frame_id", "bar_diameter", "lattice", "bars", "obstacles", "start", "goal"}
_REQUIRED_TOP = {"version", "name", "start", "goal"}
_LATTICE_KEYS = {"origin", "along_x", "along_y"}
_LAYER_KEYS = {"count", "spacing", "length", "z"}
_BAR_KEYS = {"id", "start", "end", "diameter"}
_OBSTACLE_KEYS = {"id", "center", "size", "yaw"}
_POSE_KEYS = {"x", "y", "yaw"}


def _check_keys(mapping: Any, where: str, allowed: set[str], required: set[str]) -> dict:
    if not isinstance(mapping, dict):
        raise GridError(f"{where}: expected a mapping, got {mapping!r}")
    unknown = sorted(str(k) for k in set(mapping) - allowed)
    missing = sorted(required - set(mapping))
    problems = []
    if unknown:
        problems.append(f"{where}: unknown {_keys(unknown)} (allowed: {', '.join(sorted(allowed))})")
    if missing:
        problems.append(f"{where}: missing required {_keys(missing)}")
    if problems:
        raise GridError("; ".join(problems))
    return mapping


def _keys(names: list[str]) -> str:
    """``key 'a'`` or ``keys 'a', 'b'``: every offending key in one message."""
    return ("key " if len(names) == 1 else "keys ") + ", ".join(f"'{n}'" for n in names)


class _Problems:
    """Collects the GridErrors of independent parts of a file, so that one message names them all."""

    def __init__(self) -> None:
        self.messages: list[str] = []

    def attempt(self, parse, *args):
        """``parse(*args)``, or None after noting its GridError."""
        try:
            return parse(*args)
        except GridError as exc:
            self.messages.append(str(exc))
            return None

    def raise_any(self) -> None:
        if self.messages:
            raise GridError("; ".join(self.messages))


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GridError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise GridError(f"{where}: must be finite, got {value!r}")
    return float(value)


def _positive(value: Any, where: str) -> float:
    x = _number(value, where)
    if x <= 0.0:
        raise GridError(f"{where}: must be positive, got {value!r}")
    return x


def _integer(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise GridError(f"{where}: expected an integer, got {value!r}")
    return value


def _vector(value: Any, where: str, n: int = 3) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise GridError(f"{where}: expected a list of {n} numbers, got {value!r}")
    return np.array([_number(v, f"{where}[{i}]") for i, v in enumerate(value)])


def _pose(value: Any, where: str) -> Pose2D:
    m = _check_keys(value, where, _POSE_KEYS, {"x", "y"})
    yaw = _number(m.get("yaw", 0.0), f"{where}.yaw")
    return Pose2D(_number(m["x"], f"{where}.x"), _number(m["y"], f"{where}.y"), yaw)


def _lattice_bars(lattice: Any, diameter: float) -> list[Bar]:
    """Expand a regular two-layer mat: along_x bars first, then along_y, ids from 0."""
    m = _check_keys(lattice, "lattice", _LATTICE_KEYS, {"origin"})
    origin = _vector(m["origin"], "lattice.origin")
    bars: list[Bar] = []
    for axis, key in ((0, "along_x"), (1, "along_y")):
        if key not in m:
            continue
        where = f"lattice.{key}"
        layer = _check_keys(m[key], where, _LAYER_KEYS, {"count", "spacing", "length"})
        count = _integer(layer["count"], f"{where}.count")
        if count < 1:
            raise GridError(f"{where}.count: must be at least 1, got {count}")
        spacing = _positive(layer["spacing"], f"{where}.spacing")
        length = _positive(layer["length"], f"{where}.length")
        z = _number(layer.get("z", 0.0), f"{where}.z")
        along, across = np.eye(3)[axis], np.eye(3)[1 - axis]
        for i in range(count):
            start = origin + i * spacing * across
            start[2] = origin[2] + z
            bars.append(Bar(len(bars), start, start + length * along, diameter))
    return bars


def parse_grid(data: Any, source: str = "<grid>") -> RebarGrid:
    """Validate a version-1 grid mapping and build the grid; errors name key and value."""
    try:
        return _parse_grid(data)
    except GridError as exc:
        raise GridError(f"{source}: {exc}") from None


def _check_header(m: dict) -> None:
    """version, name and frame_id of a grid file."""
    if m["version"] != GRID_FILE_VERSION:
        raise GridError(f"version: unsupported version {m['version']!r} (expected {GRID_FILE_VERSION})")
    if not isinstance(m["name"], str) or not m["name"]:
        raise GridError(f"name: expected a non-empty string, got {m['name']!r}")
    frame_id = m.get("frame_id", "map")
    if not isinstance(frame_id, str) or not frame_id:
        raise GridError(f"frame_id: expected a non-empty string, got {frame_id!r}")


def _explicit_bar(entry: Any, where: str, diameter: float) -> Bar:
    b = _check_keys(entry, where, _BAR_KEYS, {"id", "start", "end"})
    return Bar(_integer(b["id"], f"{where}.id"), _vector(b["start"], f"{where}.start"),
               _vector(b["end"], f"{where}.end"), _positive(b.get("diameter", diameter), f"{where}.diameter"))


def _obstacle(entry: Any, where: str) -> Obstacle:
    o = _check_keys(entry, where, _OBSTACLE_KEYS, {"id", "center", "size"})
    size = _vector(o["size"], f"{where}.size")
    for k, s in enumerate(size):
        if s <= 0.0:
            raise GridError(f"{where}.size[{k}]: must be positive, got {s}")
    return Obstacle(_integer(o["id"], f"{where}.id"), _vector(o["center"], f"{where}.center"), size,
                    _number(o.get("yaw", 0.0), f"{where}.yaw"))


def _parse_grid(data: Any) -> RebarGrid:
    m = _check_keys(data, "grid", _TOP_KEYS, _REQUIRED_TOP)
    problems = _Problems()
    problems.attempt(_check_header, m)
    diameter = problems.attempt(_positive, m.get("bar_diameter", 0.0127), "bar_diameter") or 0.0127
    bars = (problems.attempt(_lattice_bars, m["lattice"], diameter) or []) if "lattice" in m else []
    explicit = m.get("bars", []) or []
    if not isinstance(explicit, list):
        raise GridError(f"bars: expected a list, got {explicit!r}")
    for i, entry in enumerate(explicit):
        bar = problems.attempt(_explicit_bar, entry, f"bars[{i}]", diameter)
        if bar is not None:
            bars.append(bar)
    start, goal = problems.attempt(_pose, m["start"], "start"), problems.attempt(_pose, m["goal"], "goal")
    entries = m.get("obstacles", []) or []
    if not isinstance(entries, list):
        raise GridError(f"obstacles: expected a list, got {entries!r}")
    parsed = [problems.attempt(_obstacle, entry, f"obstacles[{i}]") for i, entry in enumerate(entries)]
    problems.raise_any()
    if not bars:
        raise GridError("bars: the grid has no bars (give 'lattice' or 'bars')")
    seen: set[int] = set()
    for bar in bars:
        if bar.id in seen:
            raise GridError(f"bars: duplicate bar id {bar.id}")
        seen.add(bar.id)
        if np.linalg.norm(bar.end - bar.start) < 1e-9:
            raise GridError(f"bar {bar.id}: start equals end {tuple(float(x) for x in bar.start)} (zero length)")

    obstacles: list[Obstacle] = []
    for i, obstacle in enumerate(parsed):
        if any(existing.id == obstacle.id for existing in obstacles):
            raise GridError(f"obstacles[{i}].id: duplicate obstacle id {obstacle.id}")
        obstacles.append(obstacle)

    grid = RebarGrid(
        name=m["name"], bars=tuple(bars), obstacles=tuple(obstacles), start=start, goal=goal,
        frame_id=m.get("frame_id", "map"), bar_diameter_m=diameter,
    )
    lo, hi = grid.extent()
    for key, pose in (("start", grid.start), ("goal", grid.goal)):
        if not (lo[0] <= pose.x <= hi[0] and lo[1] <= pose.y <= hi[1]):
            raise GridError(
                f"{key}: ({pose.x}, {pose.y}) is off the mat "
                f"(x in [{lo[0]:.3f}, {hi[0]:.3f}], y in [{lo[1]:.3f}, {hi[1]:.3f}])"
            )
    return grid


def load_grid(path: str | Path) -> RebarGrid:
    """Load and validate a version-1 grid YAML file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise GridError(f"{path}: cannot read grid file ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise GridError(f"{path}: not valid YAML ({exc})".replace("\n", " ")) from None
    return parse_grid(data, str(path))


def save_grid(grid: RebarGrid, path: str | Path) -> None:
    """Write ``grid`` as a version-1 YAML file (bars explicit)."""
    Path(path).write_text(yaml.safe_dump(grid.to_dict(), sort_keys=False))
