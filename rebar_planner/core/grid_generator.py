"""Seeded procedural rebar grids (issue #15): mats of many shapes, as validated grid-file v1 data.

A grid is drawn from a :class:`GeneratorParameters` (every range in one place) and a set of
families, each adding one kind of variation to a plain two-layer mat like case1:

- ``lattice``: bar spacing, mat length and width drawn from their ranges (else case1's);
- ``rotated``: the lattice turned against the walking direction, and the whole scene yawed;
- ``holes``: rectangular blocks of bars cut out, and whole bars missing;
- ``steps``: the mat in 2-3 sections at different heights, a few cm apart;
- ``mixed_diameter``: every bar's diameter drawn from 10-16 mm;
- ``pillars``, ``barriers``, ``debris`` (``obstacles`` = all three);
- ``turn``: the goal heading turned up to 180 deg from the start heading, on a mat that is a band along the
  turning centre line (an L or U shape), so the path has to turn with it.

Geometry is built in the mat frame (x along the start heading, origin at the mat corner),
then yawed into the world. The start and goal poses are placed so that the Go1's nominal
stance snapped onto the bars (as the mode graph snaps it) puts each foot close to its nominal
spot and clear of the other bars; holes and obstacles keep away from both stances, and a
raster check keeps the goal connected to the start around holes and pillars for a body of
the robot's width, and the project's torso planner must find a path from the start to the goal. Every grid
goes through :func:`parse_grid`, the file validation.
Each family draws from its own random stream (seed, family), so adding a family to a seed
leaves the others' draws unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from rebar_planner.core.grid import GRID_FILE_VERSION, RebarGrid, parse_grid
from rebar_planner.core.planar_geometry import (
    Rect,
    box_footprint,
    clip_line_to_rect,
    polygon_distance,
    polyline_distance,
    polyline_point,
    rect_distance,
)
from rebar_planner.core.stance_placement import BarArrays, StanceRules, place_stance
from rebar_planner.core.torso import TorsoPathUnreachable, plan_torso_path

FAMILIES: tuple[str, ...] = ("lattice", "rotated", "holes", "steps", "mixed_diameter", "pillars", "barriers",
                             "debris", "turn")
FAMILY_ALIASES: dict[str, tuple[str, ...]] = {"obstacles": ("pillars", "barriers", "debris"), "all": FAMILIES}
MIXED = "mixed"  # a random subset of the families per seed
_STREAMS = {name: k for k, name in enumerate((MIXED, *FAMILIES))}  # stable per-family random streams


class GridGenerationError(RuntimeError):
    """The generator could not place a feature within its attempts (the ranges leave no room)."""


Range = tuple[float, float]
CountRange = tuple[int, int]


@dataclass(frozen=True)
class GeneratorParameters:
    """Ranges of every family (defaults: issue #15's) and the plain mat used without a family."""

    # lattice: plain mat (case1) and the ranges the `lattice` family draws from
    spacing_m: float = 0.15
    length_m: float = 2.0
    width_m: float = 1.5
    spacing_range_m: Range = (0.12, 0.25)
    length_range_m: Range = (1.5, 4.0)  # along the start heading
    width_range_m: Range = (1.2, 2.0)  # a straight mat's; a turning one is a band (turn_band_half_width_m)
    min_bar_length_m: float = 0.1  # shorter bar pieces (clipped, cut by holes) are dropped
    band_sample_step_m: float = 0.01  # bars are clipped to a turning mat's band at this resolution
    # rotated: lattice against the walking direction, and the whole scene's yaw
    lattice_angle_range_rad: Range = (-math.pi / 4.0, math.pi / 4.0)
    world_yaw_range_rad: Range = (-math.pi, math.pi)
    # holes and missing bars
    hole_count_range: CountRange = (1, 2)
    hole_size_range_m: Range = (0.2, 0.45)  # each side of a hole block
    hole_offset_range_m: Range = (-0.4, 0.4)  # a hole's centre from the path's centre line
    missing_bar_count_range: CountRange = (1, 3)
    # steps: sections along the mat at 2-3 heights
    level_count_range: CountRange = (2, 3)
    step_height_range_m: Range = (0.02, 0.05)
    section_gap_m: float = 0.03  # between the bar ends of two sections
    step_keepout_m: float = 0.3  # a section boundary from the start and goal poses (under no stance)
    min_section_length_m: float = 0.3
    # bar diameters
    diameter_m: float = 0.0127
    diameter_range_m: Range = (0.010, 0.016)
    diameter_resolution_m: float = 0.0001
    # obstacles: pillars (tall), barriers (low, across the path), debris (small, low)
    pillar_count_range: CountRange = (1, 2)
    pillar_size_range_m: Range = (0.15, 0.3)
    pillar_height_range_m: Range = (1.0, 1.2)
    pillar_offset_range_m: Range = (-0.3, 0.3)  # a pillar's centre from the path's centre line
    barrier_count_range: CountRange = (1, 1)
    barrier_thickness_range_m: Range = (0.02, 0.04)
    barrier_height_range_m: Range = (0.04, 0.07)
    barrier_length_range_m: Range = (0.4, 1.0)
    barrier_yaw_range_rad: Range = (-0.3, 0.3)  # from across the path
    debris_count_range: CountRange = (2, 5)
    debris_size_range_m: Range = (0.04, 0.10)
    debris_height_range_m: Range = (0.03, 0.06)
    # turn: start-to-goal heading change (sign drawn), along an arc of this radius
    turn_range_rad: Range = (0.0, math.pi)
    turn_radius_range_m: Range = (0.3, 0.5)
    turn_band_half_width_m: float = 0.45  # a turning mat keeps only the bars this close to its centre line (L, U)
    # start and goal
    start_inset_m: float = 0.45  # start pose from the mat's near edge
    goal_inset_m: float = 0.4  # goal pose (and a turn's apex) from the far edge
    side_margin_m: float = 0.45  # path centre line from the mat's sides
    keepout_radius_m: float = 0.35  # holes, missing bars and obstacles keep this far from start and goal (xy)
    path_fraction_range: Range = (0.25, 0.75)  # holes, pillars and barriers sit in this part of the path
    # the robot: its stance at the start and goal (shifted up to half the largest spacing), its body's width
    stance: StanceRules = field(default_factory=StanceRules)
    body_half_width_m: float = 0.2  # holes and pillars dilated by this for the corridor check
    raster_resolution_m: float = 0.02
    # sampling
    mixed_probability: float = 0.5  # each family's chance in `mixed`
    max_attempts: int = 60  # placements tried per feature
    max_scene_attempts: int = 10  # whole draws tried per seed (the next one when a feature finds no place)
    coordinate_resolution_m: float = 1e-5  # written coordinates are rounded to this


@dataclass
class _Segment:
    """A bar under construction in the mat frame: axis end points (m), diameter (m), layer, section."""

    start: np.ndarray
    end: np.ndarray
    diameter_m: float
    layer: int  # 0: along the lattice's first direction (bottom), 1: across (top)
    section: int

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.end[:2] - self.start[:2]))


@dataclass
class _Scene:
    """Everything drawn for one grid, in the mat frame, before it is yawed into the world."""

    rect: Rect  # x0, y0, x1, y1 of the mat
    path_xy: np.ndarray  # (n, 2) centre line from start to goal
    start: np.ndarray  # x, y, yaw
    goal: np.ndarray
    spacing_m: tuple[float, float]  # across the first direction's bars, across the second's
    lattice_angle_rad: float = 0.0
    section_x: list[float] = field(default_factory=list)  # inner section boundaries
    levels_m: list[float] = field(default_factory=lambda: [0.0])
    segments: list[_Segment] = field(default_factory=list)
    holes: list[Rect] = field(default_factory=list)
    obstacles: list[dict[str, Any]] = field(default_factory=list)  # center, size, yaw (mat frame)
    band_xy: np.ndarray | None = None  # a turning mat: its centre line, extended to the mat's ends
    band_half_width_m: float = math.inf
    info: dict[str, Any] = field(default_factory=dict)


def resolve_families(spec: str | list[str] | tuple[str, ...] | None, seed: int,
                     params: GeneratorParameters | None = None) -> tuple[str, ...]:
    """The families of a spec (comma list, aliases, ``mixed``: a random subset drawn from ``seed``)."""
    params = params or GeneratorParameters()
    names = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec or [])
    chosen: set[str] = set()
    for name in filter(None, names):
        if name == MIXED:
            rng = _rng(seed, MIXED)
            chosen.update(f for f in FAMILIES if rng.random() < params.mixed_probability)
        elif name in FAMILY_ALIASES:
            chosen.update(FAMILY_ALIASES[name])
        elif name in FAMILIES:
            chosen.add(name)
        else:
            allowed = ", ".join((*FAMILIES, *FAMILY_ALIASES, MIXED))
            raise ValueError(f"unknown grid family {name!r} (allowed: {allowed})")
    return tuple(f for f in FAMILIES if f in chosen)


def grid_name(seed: int, families: tuple[str, ...]) -> str:
    """The generated grid's name: seed and families, e.g. ``gen_00007_holes+turn``."""
    return f"gen_{seed:05d}_{'+'.join(families) or 'plain'}"


def generate_grid(seed: int, families: str | list[str] | tuple[str, ...] | None = MIXED,
                  params: GeneratorParameters | None = None) -> RebarGrid:
    """A validated grid drawn from ``seed`` with ``families``; the same arguments give the same grid."""
    data = generate_grid_data(seed, families, params)
    return parse_grid(data, data["name"])


def generate_grid_data(seed: int, families: str | list[str] | tuple[str, ...] | None = MIXED,
                       params: GeneratorParameters | None = None) -> dict[str, Any]:
    """The version-1 grid mapping of :func:`generate_grid`, every bar explicit (what was drawn: see
    :func:`generation_info`)."""
    params = params or GeneratorParameters()
    chosen = resolve_families(families, seed, params)
    return _generated(seed, chosen, params)[1]


def generation_info(seed: int, families: str | list[str] | tuple[str, ...] | None = MIXED,
                    params: GeneratorParameters | None = None) -> dict[str, Any]:
    """What the generator drew for a seed (families, spacing, angles, levels, turn, counts), for tests and
    summaries."""
    params = params or GeneratorParameters()
    chosen = resolve_families(families, seed, params)
    return {"families": list(chosen), **_generated(seed, chosen, params)[0].info}


# ----------------------------------------------------------------------------- drawing


def _rng(seed: int, stream: str, attempt: int = 0) -> np.random.Generator:
    return np.random.default_rng([int(seed), _STREAMS[stream], attempt])


def _uniform(rng: np.random.Generator, bounds: Range) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _count(rng: np.random.Generator, bounds: CountRange) -> int:
    return int(rng.integers(bounds[0], bounds[1] + 1))


def _generated(seed: int, families: tuple[str, ...], p: GeneratorParameters) -> tuple[_Scene, dict[str, Any]]:
    """The scene of a seed and its grid mapping: drawn again from the next streams (seed, family, attempt)
    while a feature finds no place or the torso planner finds no path around the tall obstacles (its point
    graph on the bars is sparser than the generator's corridor check), so a seed always gives the same grid."""
    error: Exception | None = None
    for attempt in range(p.max_scene_attempts):
        try:
            scene = _draw_scene(seed, families, p, attempt)
            data = _to_grid_data(scene, seed, families, p)
            plan_torso_path(parse_grid(data, data["name"]))
        except (GridGenerationError, TorsoPathUnreachable) as exc:
            error = exc
            continue
        scene.info["attempt"] = attempt
        return scene, data
    raise GridGenerationError(f"seed {seed}, families {'+'.join(families)}: {error}")


def _draw_scene(seed: int, families: tuple[str, ...], p: GeneratorParameters, attempt: int) -> _Scene:
    has = set(families)

    def _rng_of(stream: str) -> np.random.Generator:
        return _rng(seed, stream, attempt)
    base = _rng_of("lattice")
    if "lattice" in has:
        spacing = (_uniform(base, p.spacing_range_m), _uniform(base, p.spacing_range_m))
        length, width = _uniform(base, p.length_range_m), _uniform(base, p.width_range_m)
    else:
        spacing, length, width = (p.spacing_m, p.spacing_m), p.length_m, p.width_m
    turn, radius = 0.0, 0.0
    if "turn" in has:
        rng = _rng_of("turn")
        magnitude = _uniform(rng, p.turn_range_rad)
        sign = -1.0 if magnitude >= math.pi - 1e-9 else float(rng.choice([-1.0, 1.0]))  # 180: the shorter arc is cw
        turn, radius = sign * magnitude, _uniform(rng, p.turn_radius_range_m)
    scene = _layout(length, width, turn, radius, spacing, p)
    if "turn" in has:
        ahead = np.array([math.cos(turn), math.sin(turn)])  # the goal heading; the start heads along x
        scene.band_xy = np.vstack([scene.path_xy[0] - [p.start_inset_m, 0.0], scene.path_xy,
                                   scene.path_xy[-1] + p.goal_inset_m * ahead])
        scene.band_half_width_m = p.turn_band_half_width_m
    scene.info.update(spacing_m=list(spacing), length_m=scene.rect[2] - scene.rect[0],
                      width_m=scene.rect[3] - scene.rect[1], turn_rad=turn, turn_radius_m=radius)
    world_yaw = 0.0
    if "rotated" in has:
        rng = _rng_of("rotated")
        scene.lattice_angle_rad = _uniform(rng, p.lattice_angle_range_rad)
        world_yaw = _uniform(rng, p.world_yaw_range_rad)
    scene.info["lattice_angle_rad"] = scene.lattice_angle_rad
    if "steps" in has:
        _draw_steps(_rng_of("steps"), scene, p)
    scene.info["levels_m"] = list(scene.levels_m)
    _build_bars(scene, _rng_of("mixed_diameter") if "mixed_diameter" in has else None, p)
    if "holes" in has:
        _draw_holes(_rng_of("holes"), scene, p)
    scene.start = _stance_pose(scene, scene.start, p)
    scene.goal = _stance_pose(scene, scene.goal, p)
    for family, draw in (("pillars", _draw_pillars), ("barriers", _draw_barriers), ("debris", _draw_debris)):
        if family in has:
            draw(_rng_of(family), scene, p)
    scene.info["world_yaw_rad"] = world_yaw
    scene.info["obstacle_kinds"] = [o["kind"] for o in scene.obstacles]
    scene.info["holes"] = len(scene.holes)
    return _yawed(scene, world_yaw)


def _layout(length_m: float, width_m: float, turn_rad: float, radius_m: float, spacing: tuple[float, float],
            p: GeneratorParameters) -> _Scene:
    """Mat rectangle and centre line: straight, an arc turning ``turn_rad``, straight; the mat ``length_m`` long
    along the start heading (as far as the turn lets it be) and at least ``width_m`` wide."""
    phi, sign = abs(turn_rad), (1.0 if turn_rad >= 0.0 else -1.0)
    inner = max(0.0, length_m - p.start_inset_m - p.goal_inset_m)  # x extent of the centre line
    if phi <= math.pi / 2.0:
        first = second = max(0.0, (inner - radius_m * math.sin(phi)) / (1.0 + math.cos(phi)))
    else:
        first = max(0.0, inner - radius_m)
        second = min(first + radius_m, (first + radius_m * math.sin(phi)) / max(-math.cos(phi), 1e-9))
    path = [np.array([0.0, 0.0]), np.array([first, 0.0])]
    centre = np.array([first, sign * radius_m])
    for a in np.linspace(0.0, phi, max(2, math.ceil(phi / 0.1) + 1))[1:]:
        path.append(centre + radius_m * np.array([math.sin(a), -sign * math.cos(a)]))
    heading = np.array([math.cos(turn_rad), math.sin(turn_rad)])
    path.append(path[-1] + second * heading)
    path_xy = np.array(path)
    lo, hi = path_xy.min(axis=0), path_xy.max(axis=0)
    x0, x1 = lo[0] - p.start_inset_m, hi[0] + p.goal_inset_m
    y0, y1 = lo[1] - p.side_margin_m, hi[1] + p.side_margin_m
    if y1 - y0 < width_m:
        y0, y1 = 0.5 * (y0 + y1) - 0.5 * width_m, 0.5 * (y0 + y1) + 0.5 * width_m
    shift = np.array([-x0, -y0])
    path_xy = path_xy + shift
    start = np.array([*path_xy[0], 0.0])
    goal = np.array([*path_xy[-1], turn_rad])
    return _Scene((0.0, 0.0, x1 - x0, y1 - y0), path_xy, start, goal, spacing)


def _draw_steps(rng: np.random.Generator, scene: _Scene, p: GeneratorParameters) -> None:
    """2-3 sections along x at distinct heights, each step a few cm; no boundary under the start or goal.
    A mat too short for the drawn number of sections gets fewer (at least two)."""
    levels = _count(rng, p.level_count_range)
    lo = scene.start[0] + p.step_keepout_m
    hi = scene.rect[2] - p.goal_inset_m
    forbidden = (scene.start[0], scene.goal[0])
    cuts = None
    while cuts is None and levels >= 2:
        for _ in range(p.max_attempts):
            trial = np.sort(rng.uniform(lo, hi, levels - 1)) if hi > lo else np.array([])
            if len(trial) == levels - 1 and all(abs(c - f) >= p.step_keepout_m for c in trial for f in forbidden) \
                    and np.all(np.diff(trial) >= p.min_section_length_m):
                cuts = trial
                break
        else:
            levels -= 1
    if cuts is None:
        raise GridGenerationError(f"no room for two step sections on a mat {scene.rect[2]:.2f} m long")
    heights = [0.0]
    for _ in range(levels - 1):
        step = _uniform(rng, p.step_height_range_m) * float(rng.choice([-1.0, 1.0]))
        if any(abs(heights[-1] + step - h) < 0.5 * p.step_height_range_m[0] for h in heights):
            step = -step  # keep the levels distinct
        heights.append(heights[-1] + step)
    scene.section_x = [float(c) for c in cuts]
    scene.levels_m = heights


def _build_bars(scene: _Scene, diameters: np.random.Generator | None, p: GeneratorParameters) -> None:
    """Two layers per section: bars along the lattice direction (bottom), bars across (on top of them)."""
    a = scene.lattice_angle_rad
    along = np.array([math.cos(a), math.sin(a)])
    across = np.array([-math.sin(a), math.cos(a)])
    x0, y0, x1, y1 = scene.rect
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    bounds = [x0, *scene.section_x, x1]
    gap = 0.5 * p.section_gap_m
    for section, level in enumerate(scene.levels_m):
        rect = (bounds[section] + (gap if section > 0 else 0.0), y0,
                bounds[section + 1] - (gap if section < len(scene.levels_m) - 1 else 0.0), y1)
        layers: list[list[_Segment]] = [[], []]
        for layer, (direction, normal, spacing) in enumerate(((along, across, scene.spacing_m[0]),
                                                              (across, along, scene.spacing_m[1]))):
            offsets = corners @ normal
            for k in range(math.floor(offsets.min() / spacing), math.ceil(offsets.max() / spacing) + 1):
                origin = k * spacing * normal
                span = clip_line_to_rect(origin, direction, rect)
                if span is None or span[1] - span[0] < p.min_bar_length_m:
                    continue
                d = p.diameter_m
                if diameters is not None:
                    d = round(_uniform(diameters, p.diameter_range_m) / p.diameter_resolution_m) \
                        * p.diameter_resolution_m
                start, end = origin + span[0] * direction, origin + span[1] * direction
                layers[layer].append(_Segment(np.array([*start, 0.0]), np.array([*end, 0.0]), d, layer, section))
        ground = level - 0.5 * p.diameter_m  # bottom bars rest on it (a 12.7 mm bar's axis at the level)
        top_of_bottom = max((ground + s.diameter_m for s in layers[0]), default=ground)
        for s in layers[0]:
            s.start[2] = s.end[2] = ground + 0.5 * s.diameter_m
        for s in layers[1]:
            s.start[2] = s.end[2] = top_of_bottom + 0.5 * s.diameter_m
        scene.segments.extend(q for s in layers[0] + layers[1] for q in _clip_to_band(s, scene, p))


def _on_mat(scene: _Scene, xy: np.ndarray) -> np.ndarray:
    """Whether points (n, 2) lie on the mat: in its rectangle and, for a turning mat, in its band."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    x0, y0, x1, y1 = scene.rect
    inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
    if scene.band_xy is not None:
        inside &= polyline_distance(xy, scene.band_xy) <= scene.band_half_width_m
    return inside


def _clip_to_band(segment: _Segment, scene: _Scene, p: GeneratorParameters) -> list[_Segment]:
    """The pieces of ``segment`` on the mat's band (all of it on a rectangular mat), each long enough."""
    if scene.band_xy is None:
        return [segment]
    n = max(2, math.ceil(segment.length_m / p.band_sample_step_m) + 1)
    t = np.linspace(0.0, 1.0, n)
    inside = _on_mat(scene, segment.start[:2] + t[:, None] * (segment.end[:2] - segment.start[:2]))
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
    pieces = []
    for first, stop in zip(edges[::2], edges[1::2], strict=True):
        a, b = t[first], t[stop - 1]
        if (b - a) * segment.length_m >= p.min_bar_length_m:
            d = segment.end - segment.start
            pieces.append(_Segment(segment.start + a * d, segment.start + b * d, segment.diameter_m, segment.layer,
                                   segment.section))
    return pieces


def _near_stances(scene: _Scene, xy: np.ndarray, p: GeneratorParameters) -> np.ndarray:
    """Whether points (n, 2) lie within the keep-out radius of the start or the goal."""
    d = np.minimum(np.linalg.norm(xy - scene.start[:2], axis=-1), np.linalg.norm(xy - scene.goal[:2], axis=-1))
    return d < p.keepout_radius_m


def _segment_near_stances(scene: _Scene, segment: _Segment, p: GeneratorParameters) -> bool:
    t = np.linspace(0.0, 1.0, max(2, math.ceil(segment.length_m / 0.02) + 1))[:, None]
    return bool(np.any(_near_stances(scene, segment.start[:2] + t * (segment.end[:2] - segment.start[:2]), p)))


def _draw_holes(rng: np.random.Generator, scene: _Scene, p: GeneratorParameters) -> None:
    """Blocks of bars cut out near the path (the goal stays connected around them) and whole bars missing,
    all away from the stances."""
    x0, y0, x1, y1 = scene.rect
    for _ in range(_count(rng, p.hole_count_range)):
        for _ in range(p.max_attempts):
            w, h = _uniform(rng, p.hole_size_range_m), _uniform(rng, p.hole_size_range_m)
            point, tangent = _path_point(scene, _uniform(rng, p.path_fraction_range))
            cx, cy = point + _uniform(rng, p.hole_offset_range_m) * np.array([-tangent[1], tangent[0]])
            hole = (cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h)
            if rect_distance(hole, np.array([scene.start[:2], scene.goal[:2]])).min() < p.keepout_radius_m:
                continue
            if _connected(scene, [*scene.holes, hole], [], p):
                scene.holes.append(hole)
                break
        else:
            raise GridGenerationError(f"no place for a hole on mat {x1 - x0:.2f} x {y1 - y0:.2f} m")
    pieces: list[_Segment] = []
    for s in scene.segments:
        parts = [s]
        for hole in scene.holes:
            parts = [q for part in parts for q in _cut(part, hole, p.min_bar_length_m)]
        pieces.extend(parts)
    removable = [i for i, s in enumerate(pieces) if not _segment_near_stances(scene, s, p)]
    missing = min(len(removable), _count(rng, p.missing_bar_count_range))
    drop = set(rng.choice(removable, size=missing, replace=False).tolist()) if missing else set()
    scene.segments = [s for i, s in enumerate(pieces) if i not in drop]
    scene.info["missing_bars"] = len(drop)


def _cut(segment: _Segment, hole: Rect, min_length_m: float) -> list[_Segment]:
    """The pieces of ``segment`` outside the rectangle ``hole`` (each at least ``min_length_m``)."""
    direction = segment.end - segment.start
    span = clip_line_to_rect(segment.start[:2], direction[:2], hole)
    if span is None or span[1] <= 0.0 or span[0] >= 1.0:
        return [segment]
    pieces = []
    for a, b in ((0.0, span[0]), (span[1], 1.0)):
        if b - a > 0.0 and (b - a) * segment.length_m >= min_length_m:
            pieces.append(_Segment(segment.start + a * direction, segment.start + b * direction, segment.diameter_m,
                                   segment.layer, segment.section))
    return pieces


def _connected(scene: _Scene, holes: list, pillars: list[np.ndarray], p: GeneratorParameters) -> bool:
    """Whether a body of ``body_half_width_m`` can move from the start to the goal on the mat around the holes
    (rectangles) and pillar footprints ((4, 2) polygons), on a raster."""
    x0, y0, x1, y1 = scene.rect
    r = p.raster_resolution_m
    xs, ys = np.arange(x0, x1 + r, r), np.arange(y0, y1 + r, r)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    cells = np.column_stack([gx.ravel(), gy.ravel()])
    blocked = ~_on_mat(scene, cells)
    for hole in holes:
        blocked |= rect_distance(hole, cells) < p.body_half_width_m
    for polygon in pillars:
        blocked |= polygon_distance(polygon, cells) < p.body_half_width_m
    free = ~blocked.reshape(gx.shape)
    labels, _ = ndimage.label(free)
    ends = [np.rint((np.asarray(q[:2]) - [x0, y0]) / r).astype(int) for q in (scene.start, scene.goal)]
    a, b = (labels[e[0], e[1]] for e in ends)
    return bool(a and a == b)


# ----------------------------------------------------------------------------- start and goal stances


def _stance_pose(scene: _Scene, pose: np.ndarray, p: GeneratorParameters) -> np.ndarray:
    """``pose`` shifted (within half the largest spacing) so its snapped stance is near nominal and clear."""
    bars = BarArrays(np.array([s.start for s in scene.segments]), np.array([s.end for s in scene.segments]),
                     np.array([s.diameter_m for s in scene.segments]))
    placed = place_stance(pose, bars, p.stance, 0.5 * max(scene.spacing_m),
                          lift_m=0.5 * p.diameter_m + p.stance.foot_radius_m)
    if placed is None:
        raise GridGenerationError(f"no stance near ({pose[0]:.2f}, {pose[1]:.2f}) puts every foot within "
                                  f"{p.stance.max_snap_m} m of its spot and clear of the other bars")
    return placed


# ----------------------------------------------------------------------------- obstacles


def _level_at(scene: _Scene, x: float) -> float:
    """Level (m) of the section holding mat-frame x: the axis height of its bottom bars (at the default
    diameter), where obstacles stand as in case1."""
    return scene.levels_m[int(np.searchsorted(scene.section_x, x))]


def _box(scene: _Scene, kind: str, xy: np.ndarray, size: tuple[float, float, float], yaw: float,
         p: GeneratorParameters) -> dict[str, Any]:
    ground = _level_at(scene, float(xy[0]))
    return {"kind": kind, "center": np.array([xy[0], xy[1], ground + 0.5 * size[2]]), "size": np.array(size),
            "yaw": yaw}


def _footprint(box: dict[str, Any]) -> np.ndarray:
    return box_footprint(box["center"][:2], box["size"][:2], box["yaw"])


def _clear_of_stances(scene: _Scene, box: dict[str, Any], p: GeneratorParameters) -> bool:
    footprint = _footprint(box)
    inside_mat = np.all(_on_mat(scene, footprint))
    ends = np.array([scene.start[:2], scene.goal[:2]])
    return bool(inside_mat and np.all(polygon_distance(footprint, ends) >= p.keepout_radius_m))


def _path_point(scene: _Scene, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """Point and unit tangent of the centre line at ``fraction`` of its length."""
    return polyline_point(scene.path_xy, fraction)


def _place(scene: _Scene, make, p: GeneratorParameters, kind: str, pillars_too: bool = False) -> None:
    for _ in range(p.max_attempts):
        box = make()
        if not _clear_of_stances(scene, box, p):
            continue
        if pillars_too:
            pillars = [_footprint(o) for o in scene.obstacles if o["kind"] == "pillar"] + [_footprint(box)]
            if not _connected(scene, scene.holes, pillars, p):
                continue
        scene.obstacles.append(box)
        return
    raise GridGenerationError(f"no place for a {kind} on mat {scene.rect[2]:.2f} x {scene.rect[3]:.2f} m")


def _draw_pillars(rng: np.random.Generator, scene: _Scene, p: GeneratorParameters) -> None:
    """Tall boxes near the centre line, in the middle of the path; a corridor stays open around them."""
    def make() -> dict[str, Any]:
        point, tangent = _path_point(scene, _uniform(rng, p.path_fraction_range))
        normal = np.array([-tangent[1], tangent[0]])
        xy = point + _uniform(rng, p.pillar_offset_range_m) * normal
        size = (_uniform(rng, p.pillar_size_range_m), _uniform(rng, p.pillar_size_range_m),
                _uniform(rng, p.pillar_height_range_m))
        return _box(scene, "pillar", xy, size, float(rng.uniform(-math.pi / 4, math.pi / 4)), p)
    for _ in range(_count(rng, p.pillar_count_range)):
        _place(scene, make, p, "pillar", pillars_too=True)


def _draw_barriers(rng: np.random.Generator, scene: _Scene, p: GeneratorParameters) -> None:
    """Low thin walls across the path: the feet must step over them."""
    def make() -> dict[str, Any]:
        point, tangent = _path_point(scene, _uniform(rng, p.path_fraction_range))
        yaw = math.atan2(tangent[1], tangent[0]) + _uniform(rng, p.barrier_yaw_range_rad)
        size = (_uniform(rng, p.barrier_thickness_range_m), _uniform(rng, p.barrier_length_range_m),
                _uniform(rng, p.barrier_height_range_m))
        return _box(scene, "barrier", point, size, yaw, p)
    for _ in range(_count(rng, p.barrier_count_range)):
        _place(scene, make, p, "barrier")


def _draw_debris(rng: np.random.Generator, scene: _Scene, p: GeneratorParameters) -> None:
    """Small low boxes anywhere on the mat away from the stances."""
    x0, y0, x1, y1 = scene.rect

    def make() -> dict[str, Any]:
        xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        size = (_uniform(rng, p.debris_size_range_m), _uniform(rng, p.debris_size_range_m),
                _uniform(rng, p.debris_height_range_m))
        return _box(scene, "debris", xy, size, float(rng.uniform(-math.pi, math.pi)), p)
    for _ in range(_count(rng, p.debris_count_range)):
        _place(scene, make, p, "debris")


# ----------------------------------------------------------------------------- output


def _yawed(scene: _Scene, yaw: float) -> _Scene:
    """The scene turned by ``yaw`` about the mat frame's origin (bars, obstacles, poses, centre line)."""
    if yaw == 0.0:
        return scene
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])

    def turn(xy: np.ndarray) -> np.ndarray:
        return xy @ rot.T
    for seg in scene.segments:
        seg.start[:2], seg.end[:2] = turn(seg.start[:2]), turn(seg.end[:2])
    for box in scene.obstacles:
        box["center"][:2] = turn(box["center"][:2])
        box["yaw"] = box["yaw"] + yaw
    scene.start = np.array([*turn(scene.start[:2]), scene.start[2] + yaw])
    scene.goal = np.array([*turn(scene.goal[:2]), scene.goal[2] + yaw])
    scene.path_xy = turn(scene.path_xy)
    return scene


def _wrap(angle: float) -> float:
    return float((angle + math.pi) % (2.0 * math.pi) - math.pi)


def _to_grid_data(scene: _Scene, seed: int, families: tuple[str, ...], p: GeneratorParameters) -> dict[str, Any]:
    res = p.coordinate_resolution_m

    def r(v) -> list[float]:
        return [round(float(x) / res) * res for x in v]

    def pose(q: np.ndarray) -> dict[str, float]:
        return {"x": r([q[0]])[0], "y": r([q[1]])[0], "yaw": round(_wrap(float(q[2])), 9)}
    diameters = [s.diameter_m for s in scene.segments]
    default = p.diameter_m if len(set(diameters)) <= 1 else float(np.median(diameters))
    default = round(default / p.diameter_resolution_m) * p.diameter_resolution_m
    return {
        "version": GRID_FILE_VERSION,
        "name": grid_name(seed, families),
        "frame_id": "map",
        "bar_diameter": default,
        "bars": [{"id": i, "start": r(s.start), "end": r(s.end), "diameter": s.diameter_m}
                 for i, s in enumerate(scene.segments)],
        "obstacles": [{"id": i, "center": r(o["center"]), "size": r(o["size"]), "yaw": round(_wrap(o["yaw"]), 9)}
                      for i, o in enumerate(scene.obstacles)],
        "start": pose(scene.start),
        "goal": pose(scene.goal),
    }
