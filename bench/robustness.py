"""Benchmark: robustness of plan execution, a matrix of written plans x perturbed conditions, through the nodes.

Each cell executes one written plan (``rebar plan --out DIR``: plan.json + trajectory.npz) exactly as
``rebar demo`` does: grid_map, the ``sim`` node in lockstep and the ``controller`` node run as separate
processes under the launch-free harness (rebar_planner/execution.py), the sim is reset to the plan's first
knot, the first knot is held, and the plan goes through the controller's ``execute_trajectory`` action.
A condition is a set of node parameter overrides written over the base profile's files into a parameters
directory of its own (what ``rebar demo --params DIR`` would read), plus optional disturbances published
during the run on the plan's own clock (the sim clock less the start the controller's feedback implies):

- ``nominal``: the base profile as it is (baseline of the ratios, measured in the same run);
- ``mass+10%``, ``friction 0.5``, ``latency 5 ms``: sim parameters (the controller keeps its own model);
- ``push 30 N mid-swing``: ``/sim/push``, 30 N for 0.1 s towards the swing foot's side, centred on the
  middle of the plan's middle swing phase;
- ``forced slip``: ``/sim/slip`` on the stance foot nearest mid-stance at that swing (sliding friction x 0.05
  for 0.2 s) with a small push across that foot's bar; whether the foot slid (> 5 mm from where it stood)
  is measured. The controller detects the slip and stands on four feet (code SLIPPED); with ``--recover``
  the planning stack runs too (a fresh store seeded by ``--seed-trials`` accumulation trials per grid), and
  a cell that slipped re-plans from the footholds under the feet and goes on (rebar_planner/recovery.py):
  it reaches the goal when the re-planned run does.

The full run adds a harder level of each perturbation. Cells that share their parameter overrides (and grid)
share one set of nodes; the sim is reset between cells. Plans of other grids (case3, generated shapes) are
added by passing their directories: a plan's grid is found by its ``grid_fingerprint`` among
config/grids/*.yaml, or given with one ``--grid`` per plan. Prints a table, writes the matrix figure and
every cell (JSON) into ``--out``; the last printed line is one JSON object.

    .venv/bin/python bench/robustness.py [--quick] [--plans DIR ...] [--grid FILE ...] [--params PDIR] [--recover]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rebar_planner import execution as ex
from rebar_planner import pipeline
from rebar_planner.commands import CommandError, add_params_option, checked_params_dir
from rebar_planner.core.control.reference import held_end, held_start
from rebar_planner.core.grid import RebarGrid, load_grid
from rebar_planner.core.plan_check import PLAN_FILE, TRAJECTORY_FILE, read_plan
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.symbolic import euler_zyx_from_quaternion
from rebar_planner.core.trajectory import WholeBodyTrajectory
from rebar_planner.harness import Harness, HarnessError
from rebar_planner.paths import config_path, grid_path, node_params_file
from rebar_planner.recovery import execute_with_recovery

ROOT = Path(__file__).resolve().parents[1]
PLANS_DIR = ROOT / "test" / "data" / "plans"
QUICK_PLANS = ("case1_seed0", "case1_seed3")
NODE_EXECUTABLES = ("grid_map", "sim", "controller")  # the nodes a condition's parameters directory holds
PUSH_TOPIC, SLIP_TOPIC = "/sim/push", "/sim/slip"
PUSH_DURATION_S = 0.1
SLIP_DURATION_S = 0.2
SLIP_FRICTION_SCALE = 0.05
SLIP_PUSH_N = 15.0  # the small push across the slipping foot's bar that makes it slide
SLID_M = 0.005  # a slipping foot farther than this from where it stood has slid
SLIDE_SETTLE_S = 0.2  # the slide is measured until this long after the slip (or the foot's lift-off)
ARM_AHEAD_S = 1.0  # plan time before a disturbance from which the sim clock is followed
LATE_S = 0.01  # a disturbance sent later than this after its time is reported late
NODE_MATCH_TIMEOUT_S = 15.0  # wall: the sim's push and slip subscriptions discovered after a node start
DEFAULT_CELL_TIMEOUT_S = 120.0
MM = 1e3


@dataclass(frozen=True)
class Condition:
    """Node parameter overrides (per executable) and an optional disturbance during the run."""

    name: str
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)  # executable -> {parameter: value}
    disturbance: str | None = None  # None, "push" or "slip"
    push_n: float = 0.0

    @property
    def node_key(self) -> str:
        """Cells whose conditions share this key can share one set of nodes."""
        return json.dumps(self.overrides, sort_keys=True)


CONDITIONS = (
    Condition("nominal"),
    Condition("mass+10%", {"sim": {"base_mass_scale": 1.1, "base_inertia_scale": 1.1}}),
    Condition("friction 0.5", {"sim": {"friction": 0.5}}),
    Condition("latency 5 ms", {"sim": {"latency_s": 0.005}}),
    Condition("push 30 N mid-swing", disturbance="push", push_n=30.0),
    Condition("forced slip", disturbance="slip", push_n=SLIP_PUSH_N),
)
HARDER_CONDITIONS = (  # the full run only
    Condition("mass+20%", {"sim": {"base_mass_scale": 1.2, "base_inertia_scale": 1.2}}),
    Condition("friction 0.4", {"sim": {"friction": 0.4}}),
    Condition("latency 10 ms", {"sim": {"latency_s": 0.01}}),
    Condition("push 60 N mid-swing", disturbance="push", push_n=60.0),
)


@dataclass
class PlanCase:
    """A written plan and the grid it was planned on."""

    name: str
    trajectory: WholeBodyTrajectory
    grid: RebarGrid
    grid_file: Path


@dataclass(frozen=True)
class Disturbance:
    """One message to publish when the plan's clock (s from its first knot) reaches ``time_s``."""

    time_s: float
    topic: str
    data: tuple[float, ...]


# ----------------------------------------------------------------------------- plans and grids

def grids_by_fingerprint() -> dict[str, Path]:
    """Every shipped grid file (config/grids/*.yaml) by the fingerprint of its geometry."""
    return {load_grid(path).fingerprint(): path for path in sorted(config_path("grids").glob("*.yaml"))}


def load_plans(plan_dirs: list[Path], grid_args: list[str] | None) -> list[PlanCase]:
    """The plans, each with its grid: the ``--grid`` given for it, else the shipped grid of its fingerprint."""
    if grid_args and len(grid_args) != len(plan_dirs):
        raise SystemExit(f"--grid: give one per plan ({len(plan_dirs)} plans), got {len(grid_args)}")
    known = None if grid_args else grids_by_fingerprint()
    cases = []
    for i, plan_dir in enumerate(plan_dirs):
        if not (plan_dir / PLAN_FILE).is_file() or not (plan_dir / TRAJECTORY_FILE).is_file():
            raise SystemExit(f"plan {plan_dir}: expected {PLAN_FILE} and {TRAJECTORY_FILE} in it")
        written = read_plan(plan_dir)
        if grid_args:
            grid_file = grid_path(grid_args[i])
        else:
            fingerprint = written.document.get("grid_fingerprint")
            if fingerprint not in known:
                raise SystemExit(f"plan {plan_dir}: grid_fingerprint {fingerprint!r} matches none of "
                                 f"{config_path('grids')}/*.yaml; pass --grid FILE for each plan")
            grid_file = known[fingerprint]
        cases.append(PlanCase(plan_dir.name, written.trajectory, load_grid(grid_file), grid_file))
    return cases


# ----------------------------------------------------------------------------- parameters directories

def write_condition_params(base_dir: Path | None, condition: Condition, dest: Path) -> Path:
    """Write each node's base profile file into ``dest`` with the condition's values over its ``/**`` mapping.

    A profile file may list only what it changes; an override must name a parameter of the installed file
    (config/params/<executable>.yaml lists every one), else it is refused: a node would ignore it silently.
    """
    dest.mkdir(parents=True, exist_ok=True)
    unknown = set(condition.overrides) - set(NODE_EXECUTABLES)
    if unknown:
        raise ValueError(f"condition {condition.name!r}: overrides for {sorted(unknown)}, not one of "
                         f"{NODE_EXECUTABLES}")
    for executable in NODE_EXECUTABLES:
        base = node_params_file(executable, base_dir)
        if base is None and not condition.overrides.get(executable):
            continue  # no file for this node anywhere, and nothing to change: it starts as it would without
        data = (yaml.safe_load(base.read_text()) if base is not None else None) or {}
        section = data.setdefault("/**", {}).setdefault("ros__parameters", {})
        installed = node_params_file(executable)
        known = ((yaml.safe_load(installed.read_text()) or {}).get("/**", {}).get("ros__parameters", {})
                 if installed is not None else {})
        _overlay(section, condition.overrides.get(executable, {}), known, f"{condition.name}: {executable}")
        (dest / f"{executable}.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return dest


def _overlay(section: dict[str, Any], values: dict[str, Any], known: dict[str, Any], where: str) -> None:
    """Write ``values`` over ``section`` (nested mappings key by key), each key one of ``known``'s."""
    for key, value in values.items():
        if key not in known:
            raise ValueError(f"condition {where}: {key!r} is not a parameter of the installed parameter file")
        if isinstance(value, dict):
            _overlay(section.setdefault(key, {}), value, known[key], f"{where}.{key}")
        else:
            section[key] = value


# ----------------------------------------------------------------------------- disturbances

def _plan_time_s(trajectory: WholeBodyTrajectory) -> np.ndarray:
    """Knot times (s) from the plan's first knot."""
    return trajectory.time_s - trajectory.time_s[0]


def _contact_run(contact: np.ndarray, k: int, value: bool) -> tuple[int, int]:
    """Knots ``[a, b)`` of the run of ``contact[:, ·] == value`` around knot ``k`` of one leg's column."""
    a, b = k, k + 1
    while a > 0 and contact[a - 1] == value:
        a -= 1
    while b < len(contact) and contact[b] == value:
        b += 1
    return a, b


def middle_swing(trajectory: WholeBodyTrajectory) -> tuple[int, float, float]:
    """(leg, lift-off s, touch-down s) of the swing phase whose middle is nearest the plan's middle."""
    t = _plan_time_s(trajectory)
    contact = np.asarray(trajectory.contact, dtype=bool)
    swings = []
    for leg in range(contact.shape[1]):
        k = 0
        while k < len(t):
            if not contact[k, leg]:
                a, b = _contact_run(contact[:, leg], k, False)
                swings.append((leg, float(t[a]), float(t[min(b, len(t) - 1)])))
                k = b
            k += 1
    if not swings:
        raise ValueError("the plan has no swing phase (every foot in contact at every knot)")
    middle = 0.5 * t[-1]
    return min(swings, key=lambda s: abs(0.5 * (s[1] + s[2]) - middle))


def _knot(trajectory: WholeBodyTrajectory, time_s: float) -> int:
    """The knot nearest plan time ``time_s``."""
    return int(np.argmin(np.abs(_plan_time_s(trajectory) - time_s)))


def push_disturbance(trajectory: WholeBodyTrajectory, force_n: float) -> tuple[list[Disturbance], dict]:
    """A lateral push of ``force_n`` centred on the middle swing, towards the swinging foot's (unsupported) side."""
    leg, lift_s, land_s = middle_swing(trajectory)
    start_s = 0.5 * (lift_s + land_s) - 0.5 * PUSH_DURATION_S
    if start_s < lift_s or start_s + PUSH_DURATION_S > land_s:
        raise ValueError(f"the middle swing ({lift_s:.2f}-{land_s:.2f} s) is shorter than the push")
    k = _knot(trajectory, lift_s)
    yaw = float(euler_zyx_from_quaternion(trajectory.base_pose[k, 3:7])[0])
    left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    side = 1.0 if np.dot(trajectory.foot_positions[k, leg] - trajectory.base_pose[k, 0:3], left) >= 0.0 else -1.0
    force = side * force_n * left
    info = {"swing_leg": leg, "swing_s": [lift_s, land_s], "push_start_s": start_s, "force_n": force.tolist()}
    return [Disturbance(start_s, PUSH_TOPIC, (*force.tolist(), PUSH_DURATION_S))], info


def slip_disturbance(trajectory: WholeBodyTrajectory, grid: RebarGrid, robot: RobotModel,
                     push_n: float) -> tuple[list[Disturbance], dict]:
    """A slip of the stance foot nearest mid-stance, centred on the middle swing, with a push across its bar.

    The push (``push_n``, outwards from the base) lasts as long as the slip, so that the slipping foot slides.
    """
    swing_leg, lift_s, land_s = middle_swing(trajectory)
    start_s = 0.5 * (lift_s + land_s) - 0.5 * SLIP_DURATION_S
    contact = np.asarray(trajectory.contact, dtype=bool)
    t = _plan_time_s(trajectory)
    k0, k1 = _knot(trajectory, start_s), _knot(trajectory, start_s + SLIP_DURATION_S)
    candidates = []
    for leg in range(contact.shape[1]):
        if leg == swing_leg or not contact[k0:k1 + 1, leg].all():
            continue
        a, b = _contact_run(contact[:, leg], k0, True)
        stance_s = (float(t[a]), float(t[b - 1]))
        candidates.append((abs(0.5 * sum(stance_s) - (start_s + 0.5 * SLIP_DURATION_S)), leg, stance_s))
    if not candidates:
        raise ValueError(f"no foot stays in stance through {start_s:.2f}-{start_s + SLIP_DURATION_S:.2f} s")
    _, leg, stance_s = min(candidates)
    foot = trajectory.foot_positions[k0, leg]
    bar_id = ex.landing_bar(grid, foot, robot.config.foot_radius_m)
    axis = grid.bar(bar_id).direction
    across = np.array([-axis[1], axis[0], 0.0]) / np.linalg.norm(axis[:2])
    if np.dot(foot - trajectory.base_pose[k0, 0:3], across) < 0.0:
        across = -across
    force = push_n * across + 0.0  # no -0.0 in the record
    info = {"slip_leg": leg, "bar_id": bar_id, "stance_s": list(stance_s), "slip_start_s": start_s,
            "force_n": force.tolist()}
    return [Disturbance(start_s, SLIP_TOPIC, (float(leg), SLIP_DURATION_S, SLIP_FRICTION_SCALE)),
            Disturbance(start_s, PUSH_TOPIC, (*force.tolist(), SLIP_DURATION_S))], info


class DisturbanceClock:
    """Publishes each disturbance when the plan's clock reaches its time.

    The plan starts at the sim time of the goal's start plus the first-knot hold; the goal's start is bounded
    from above by the newest sim clock at each feedback less its ``time_from_start`` (the tightest bound wins),
    so a disturbance goes out a few ms late at most. ``/clock`` (500 Hz) is followed only from ARM_AHEAD_S
    before the first disturbance on.
    """

    def __init__(self, harness: Harness, publishers: dict[str, Any], disturbances: list[Disturbance],
                 hold_s: float) -> None:
        self._harness, self._publishers, self._hold_s = harness, publishers, hold_s
        self._pending = sorted(disturbances, key=lambda d: d.time_s)
        self._clock_s = -math.inf
        self._plan_start_s = math.inf
        self._sub = None
        self.fired: list[dict] = []

    def on_feedback(self, time_from_start_s: float, error_m: float) -> None:
        """Follow the sim clock once the first disturbance is near; tighten the plan's start time."""
        if self._pending and self._sub is None and time_from_start_s - self._hold_s >= \
                self._pending[0].time_s - ARM_AHEAD_S:
            from rosgraph_msgs.msg import Clock

            from rebar_planner.nodes.qos import SENSOR

            self._sub = self._harness.node.create_subscription(Clock, "/clock", self._on_clock, SENSOR)
        if math.isfinite(self._clock_s):
            self._plan_start_s = min(self._plan_start_s, self._clock_s - time_from_start_s + self._hold_s)

    def _on_clock(self, msg: Any) -> None:
        """Send every disturbance whose time has come on the plan's clock."""
        from std_msgs.msg import Float64MultiArray

        self._clock_s = msg.clock.sec + 1e-9 * msg.clock.nanosec
        plan_s = self._clock_s - self._plan_start_s
        while self._pending and plan_s >= self._pending[0].time_s:
            d = self._pending.pop(0)
            self._publishers[d.topic].publish(Float64MultiArray(data=list(d.data)))
            self.fired.append({"topic": d.topic, "data": list(d.data), "planned_s": d.time_s, "sent_s": plan_s})
        if not self._pending:
            self.close()

    def close(self) -> None:
        """Stop following the sim clock."""
        if self._sub is not None:
            self._harness.node.destroy_subscription(self._sub)
            self._sub = None


def slide_m(result: ex.ExecutionResult, leg: int, start_s: float, stance_end_s: float) -> float | None:
    """How far (m) the slipping foot got from where it stood at ``start_s``; None without measurements.

    Measured until SLIDE_SETTLE_S after the slip ends, or until the foot's planned lift-off if that is sooner.
    """
    m = result.measured
    if m is None or len(m.time_s) == 0:
        return None
    end_s = min(start_s + SLIP_DURATION_S + SLIDE_SETTLE_S, stance_end_s)
    inside = (m.time_s >= start_s) & (m.time_s <= end_s)
    if not inside.any():
        return None
    stood = m.foot_positions[int(np.argmin(np.abs(m.time_s - start_s))), leg]
    return float(np.max(np.linalg.norm(m.foot_positions[inside, leg] - stood, axis=1)))


# ----------------------------------------------------------------------------- running the matrix

def restart_nodes(harness: Harness, grid_file: Path, params_dir: Path, p: ex.ExecutionParameters,
                  publishers: dict[str, Any], planning: PlanningStack | None = None) -> float:
    """Stop the execution nodes and start sim and controller with ``params_dir`` (grid_map too, unless the
    planning stack of ``planning`` serves this grid: it is started, and seeded, when its grid changes)."""
    started = time.monotonic()
    if planning is not None and planning.grid_file != grid_file:
        for node in reversed(list(harness.processes)):
            harness.stop(node)
        planning.start(harness, grid_file)
    for node in reversed([n for n in harness.processes if n.name in ("sim", "controller", "grid_map")
                          and (planning is None or n.name != "grid_map")]):
        harness.stop(node)
    ex.start_execution_nodes(harness, None if planning is not None else grid_file, p, params_dir=params_dir)
    harness.spin_until(lambda: all(pub.get_subscription_count() > 0 for pub in publishers.values()),
                       NODE_MATCH_TIMEOUT_S, "the sim's push and slip subscriptions")
    return time.monotonic() - started


@dataclass
class PlanningStack:
    """The planning stack for ``--recover``: one per grid, its store seeded by a short accumulation."""

    store_dir: Path
    seed_trials: int
    grid_file: Path | None = None
    seeded: dict[str, int] = field(default_factory=dict)  # grid file -> seed trials that reached the goal

    def start(self, harness: Harness, grid_file: Path) -> None:
        """Start grid_map, torso_planner, a to_server and the contact_planner on ``grid_file``; seed the store."""
        db = self.store_dir / f"{grid_file.stem}.db"
        pipeline.start_planning_stack(harness, pipeline.StackOptions(grid_file=grid_file, experience_db=db))
        self.grid_file = grid_file
        if str(grid_file) not in self.seeded:
            reached: list[bool] = []
            pipeline.accumulate(harness, self.seed_trials, seed=0, use_torso_path=False,
                                on_report=lambda record: reached.append(bool(record["reached_goal"])))
            self.seeded[str(grid_file)] = sum(reached)


def run_cell(harness: Harness, case: PlanCase, condition: Condition, robot: RobotModel,
             p: ex.ExecutionParameters, params_dir: Path, publishers: dict[str, Any], bar: Any,
             recover: bool = False) -> dict:
    """Execute one plan under one condition; the cell's record."""
    if condition.disturbance == "push":
        disturbances, info = push_disturbance(case.trajectory, condition.push_n)
    elif condition.disturbance == "slip":
        disturbances, info = slip_disturbance(case.trajectory, case.grid, robot, condition.push_n)
    else:
        disturbances, info = [], {}
    measured = held_end(robot, case.trajectory, p.last_knot_hold_s)  # as execute_trajectory builds its goal
    hold_s = held_start(robot, measured, p.first_knot_hold_s).duration_s - measured.duration_s
    clock = DisturbanceClock(harness, publishers, disturbances, hold_s)

    def on_feedback(time_from_start_s: float, error_m: float) -> None:
        """Pass the controller's feedback to the disturbance clock and the progress bar."""
        clock.on_feedback(time_from_start_s, error_m)
        bar.set_postfix(t=f"{time_from_start_s:.1f}", error_mm=f"{MM * error_m:.1f}", refresh=False)

    cell: dict[str, Any] = {"plan": case.name, "grid": case.grid.name, "condition": condition.name,
                            "overrides": condition.overrides, "disturbance": condition.disturbance, **info}
    try:
        limits = ex.controller_fall_limits(params_dir)
        if recover:
            recovered = execute_with_recovery(harness, case.trajectory, case.grid, robot, p, None, on_feedback, limits)
            result, final = recovered.first, recovered.final
            cell.update(recovery_attempts=len(recovered.attempts), recovery_error=recovered.error,
                        recovery=[a.to_dict() | {"result": None} for a in recovered.attempts],
                        final_code=final.code.name, final_message=final.message,
                        final_max_landing_lateral_error_m=(final.tracking.max_landing_lateral_error_m
                                                           if final.tracking else None))
        else:
            result = final = ex.execute_trajectory(harness, case.trajectory, case.grid, robot, p, on_feedback,
                                                   fall_limits=limits)
    except (ex.ExecutionError, HarnessError) as exc:
        cell.update(reached_goal=False, fell=False, code="NO_RESULT", message=str(exc).splitlines()[0],
                    max_landing_lateral_error_m=None, base_position_rms_m=None, wall_time_s=None, landings=0)
        return cell
    finally:
        clock.close()
    tracking = result.tracking
    cell.update(reached_goal=bool(final.success and not final.fell), fell=bool(result.fell or final.fell),
                code=result.code.name, message=result.message, wall_time_s=result.wall_time_s,
                max_landing_lateral_error_m=tracking.max_landing_lateral_error_m if tracking else None,
                base_position_rms_m=tracking.base_position_rms_m if tracking else None,
                landings=len(tracking.landings) if tracking else 0,
                measured_fall=result.measured_fall.describe() if result.measured_fall else None,
                disturbances_sent=clock.fired)
    if condition.disturbance and len(clock.fired) < len(disturbances):
        cell["message"] += f"; only {len(clock.fired)} of {len(disturbances)} disturbances were sent"
    if condition.disturbance == "slip":
        sent_s = clock.fired[0]["sent_s"] if clock.fired else info["slip_start_s"]
        slid = slide_m(result, info["slip_leg"], sent_s, info["stance_s"][1])
        cell.update(slide_m=slid, slid=bool(slid is not None and slid > SLID_M))
    return cell


# ----------------------------------------------------------------------------- reporting

def _mm(value: float | None) -> str:
    """Metres as millimetres for the table, ``-`` for none."""
    return f"{MM * value:.1f}" if value is not None else "-"


def _sent(cell: dict) -> str:
    """When the disturbances went out on the plan's clock, and whether late or missing."""
    sent = cell.get("disturbances_sent") or []
    if not sent:
        return "NOT SENT"
    late = max(d["sent_s"] - d["planned_s"] for d in sent)
    return f"sent at {sent[0]['sent_s']:.3f} s" + (f" ({MM * late:.0f} ms LATE)" if late > LATE_S else "")


def _note(cell: dict, robot: RobotModel) -> str:
    """The table's disturbance column of a cell."""
    if cell["disturbance"] == "push":
        return (f"{np.linalg.norm(cell['force_n']):.0f} N during {robot.legs[cell['swing_leg']]} swing "
                f"{cell['swing_s'][0]:.2f}-{cell['swing_s'][1]:.2f} s, {_sent(cell)}")
    if cell["disturbance"] == "slip":
        slid = "slid" if cell.get("slid") else "did NOT slide"
        return (f"{robot.legs[cell['slip_leg']]} foot on bar {cell['bar_id']} {slid} {_mm(cell.get('slide_m'))} mm, "
                f"{_sent(cell)}")
    return ""


def _rate(cells: list[dict]) -> float | None:
    """The share of ``cells`` that reached the goal; None for no cells."""
    return sum(c["reached_goal"] for c in cells) / len(cells) if cells else None


def _stat(values: list[float | None], q: float) -> float | None:
    """Percentile ``q`` of the values that are not None; None when there are none."""
    finite = [v for v in values if v is not None]
    return float(np.percentile(finite, q)) if finite else None


def condition_summary(cells: list[dict], conditions: tuple[Condition, ...]) -> dict[str, dict]:
    """Per condition: cells, reached, falls, median / p99 of landing error and base RMS, ratios to nominal."""
    out: dict[str, dict] = {}
    for condition in conditions:
        mine = [c for c in cells if c["condition"] == condition.name]
        out[condition.name] = {
            "cells": len(mine), "reached_goal": sum(c["reached_goal"] for c in mine),
            "success_rate": _rate(mine), "falls": sum(c["fell"] for c in mine),
            "landing_median_m": _stat([c["max_landing_lateral_error_m"] for c in mine], 50),
            "landing_p99_m": _stat([c["max_landing_lateral_error_m"] for c in mine], 99),
            "rms_median_m": _stat([c["base_position_rms_m"] for c in mine], 50),
            "rms_p99_m": _stat([c["base_position_rms_m"] for c in mine], 99),
            "wall_median_s": _stat([c["wall_time_s"] for c in mine], 50),
        }
    base = out[conditions[0].name]
    for row in out.values():
        for key in ("landing", "rms"):
            b, v = base[f"{key}_median_m"], row[f"{key}_median_m"]
            row[f"{key}_ratio_vs_nominal"] = v / b if b and v is not None else None
    return out


def print_tables(cells: list[dict], summary: dict[str, dict], robot: RobotModel) -> None:
    """The cell table, then the per-condition table."""
    print(f"{'plan':<14}{'condition':<22}{'goal':>5}{'fell':>5}  {'code':<18}{'landing mm':>11}{'RMS mm':>8}"
          f"{'wall s':>8}  disturbance")
    for c in cells:
        wall = f"{c['wall_time_s']:.1f}" if c["wall_time_s"] is not None else "-"
        print(f"{c['plan']:<14}{c['condition']:<22}{'yes' if c['reached_goal'] else 'no':>5}"
              f"{'yes' if c['fell'] else 'no':>5}  {c['code']:<18}{_mm(c['max_landing_lateral_error_m']):>11}"
              f"{_mm(c['base_position_rms_m']):>8}{wall:>8}  {_note(c, robot)}")
    print()
    print(f"{'condition':<22}{'goal':>6}{'falls':>6}{'landing med mm':>15}{'p99 mm':>8}{'x nominal':>10}"
          f"{'RMS med mm':>11}{'p99 mm':>8}{'x nominal':>10}{'wall med s':>11}")
    for name, s in summary.items():
        def ratio(v: float | None) -> str:
            """A ratio for the table."""
            return f"{v:.2f}" if v is not None else "-"
        wall = f"{s['wall_median_s']:.1f}" if s["wall_median_s"] is not None else "-"
        print(f"{name:<22}{s['reached_goal']:>3}/{s['cells']:<2}{s['falls']:>6}{_mm(s['landing_median_m']):>15}"
              f"{_mm(s['landing_p99_m']):>8}{ratio(s['landing_ratio_vs_nominal']):>10}{_mm(s['rms_median_m']):>11}"
              f"{_mm(s['rms_p99_m']):>8}{ratio(s['rms_ratio_vs_nominal']):>10}{wall:>11}")


OUTCOME_COLOURS = {"reached goal": "#7fc97f", "fell": "#f0027f", "stopped": "#fdc086", "no result": "#bdbdbd"}


def _outcome(cell: dict) -> str:
    """The figure's outcome class of a cell (a key of OUTCOME_COLOURS)."""
    if cell["reached_goal"]:
        return "reached goal"
    if cell["fell"]:
        return "fell"
    return "no result" if cell["code"] == "NO_RESULT" else "stopped"


def save_figure(cells: list[dict], plans: list[str], conditions: list[str], path: Path, title: str) -> Path:
    """The matrix: one row per plan, one column per condition, coloured by outcome, landing / RMS in mm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    fig, ax = plt.subplots(figsize=(2.1 * len(conditions) + 1.5, 1.1 * len(plans) + 1.8))
    by_key = {(c["plan"], c["condition"]): c for c in cells}
    for i, plan in enumerate(plans):
        for j, condition in enumerate(conditions):
            cell = by_key.get((plan, condition))
            if cell is None:
                continue
            ax.add_patch(Rectangle((j, i), 1, 1, facecolor=OUTCOME_COLOURS[_outcome(cell)], edgecolor="white"))
            text = f"{cell['code']}\nland {_mm(cell['max_landing_lateral_error_m'])} mm\n" \
                   f"RMS {_mm(cell['base_position_rms_m'])} mm"
            if "slide_m" in cell:
                text += f"\nslid {_mm(cell['slide_m'])} mm"
            ax.text(j + 0.5, i + 0.5, text, ha="center", va="center", fontsize=7)
    ax.set_xlim(0, len(conditions))
    ax.set_ylim(len(plans), 0)
    ax.set_xticks(np.arange(len(conditions)) + 0.5, conditions, rotation=20, ha="right", fontsize=8)
    ax.set_yticks(np.arange(len(plans)) + 0.5, plans, fontsize=8)
    ax.tick_params(length=0)
    ax.set_title(title, fontsize=9)
    ax.legend(handles=[Patch(color=c, label=n) for n, c in OUTCOME_COLOURS.items()], loc="upper center",
              bbox_to_anchor=(0.5, -0.25), ncol=4, fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- main

def main() -> None:
    """Run the matrix, print the tables and the JSON line, write the figure and cells.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help=f"the plans {', '.join(QUICK_PLANS)} x the six conditions (no harder levels)")
    parser.add_argument("--plans", type=Path, nargs="+", default=None,
                        help="plan directories (plan.json + trajectory.npz); default: test/data/plans/*")
    parser.add_argument("--grid", action="append", default=None,
                        help="the grid of each plan, once per plan in --plans order (name or file); default: the "
                             "shipped grid matching the plan's grid_fingerprint")
    add_params_option(parser)  # the base profile, as rebar demo takes it (a directory or a profile name)
    parser.add_argument("--recover", action="store_true",
                        help="run the planning stack too and re-plan after a slip (rebar_planner/recovery.py)")
    parser.add_argument("--seed-trials", type=int, default=2,
                        help="with --recover: accumulation trials that seed each grid's fresh store (default 2)")
    parser.add_argument("--out", type=Path, default=Path("out/robustness"),
                        help="figure, cells.json and node logs (default out/robustness)")
    parser.add_argument("--cell-timeout", type=float, default=DEFAULT_CELL_TIMEOUT_S, dest="cell_timeout_s",
                        help=f"wall seconds one cell may take (default {DEFAULT_CELL_TIMEOUT_S:.0f})")
    args = parser.parse_args()
    from tqdm import tqdm

    if args.plans is None:
        names = QUICK_PLANS if args.quick else sorted(d.name for d in PLANS_DIR.iterdir() if (d / PLAN_FILE).is_file())
        args.plans = [PLANS_DIR / name for name in names]
    try:
        args.params_dir = checked_params_dir(args.params_dir)
    except CommandError as exc:
        raise SystemExit(str(exc)) from None
    conditions = CONDITIONS if args.quick else CONDITIONS + HARDER_CONDITIONS
    cases = load_plans(args.plans, args.grid)
    robot = RobotModel.from_yaml()
    p = ex.ExecutionParameters(max_run_timeout_wall_s=args.cell_timeout_s)
    args.out.mkdir(parents=True, exist_ok=True)
    profile = args.params_dir.name if args.params_dir is not None else "default (config/params)"
    # Cells sharing node parameters and a grid share one node start; the matrix is printed in its own order.
    groups: dict[tuple[str, str], list[tuple[PlanCase, Condition]]] = {}
    for condition in conditions:
        for case in cases:
            groups.setdefault((condition.node_key, str(case.grid_file)), []).append((case, condition))
    cells: list[dict] = []
    node_starts_s: list[float] = []
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="rebar_robustness_") as tmp, \
            Harness(log_dir=args.out / "logs", env={"PYTHONPATH": str(ex.package_source_root())}) as harness, \
            tqdm(total=sum(map(len, groups.values())), desc="robustness cells", unit="cell") as bar:
        from std_msgs.msg import Float64MultiArray

        from rebar_planner.nodes.qos import RELIABLE

        publishers = {topic: harness.node.create_publisher(Float64MultiArray, topic, RELIABLE)
                      for topic in (PUSH_TOPIC, SLIP_TOPIC)}
        planning = PlanningStack(Path(tmp) / "stores", args.seed_trials) if args.recover else None
        for g, ((_, grid_file), group) in enumerate(groups.items()):
            params_dir = write_condition_params(args.params_dir, group[0][1], Path(tmp) / f"params_{g}")
            need_start = True
            for case, condition in group:
                bar.set_description(f"{condition.name} / {case.name}")
                if need_start or not all(n.alive() for n in harness.processes):
                    try:
                        node_starts_s.append(restart_nodes(harness, Path(grid_file), params_dir, p, publishers,
                                                           planning))
                    except (ex.ExecutionError, HarnessError) as exc:
                        raise SystemExit(f"nodes for {condition.name!r} did not start: {str(exc).splitlines()[0]}"
                                         f" (logs in {harness.log_dir})") from None
                    need_start = False
                cell = run_cell(harness, case, condition, robot, p, params_dir, publishers, bar, args.recover)
                need_start = cell["code"] in ("NO_RESULT", "TIMEOUT", "REJECTED")  # fresh nodes for the next
                cells.append(cell)
                bar.update()
    total_s = time.monotonic() - started
    order = {(c.name, k.name): (i, j) for i, c in enumerate(conditions) for j, k in enumerate(cases)}
    cells.sort(key=lambda c: order[(c["condition"], c["plan"])])
    summary = condition_summary(cells, conditions)
    figure = save_figure(cells, [c.name for c in cases], [c.name for c in conditions], args.out / "robustness.png",
                         f"plan execution through the nodes, profile {profile}: outcome, worst landing distance "
                         f"from the bar axis, base RMS")
    no_slip = [c for c in cells if c["disturbance"] != "slip"]
    slips = [c for c in cells if c["disturbance"] == "slip"]
    walls = [c["wall_time_s"] for c in cells]
    record = {
        "bench": "robustness", "profile": profile, "params_dir": str(args.params_dir) if args.params_dir else None,
        "quick": bool(args.quick), "cells": len(cells), "plans": [c.name for c in cases],
        "recover": bool(args.recover), "success_rate": _rate(no_slip), "slip_recovery_rate": _rate(slips),
        "slipped_cells": sum(c.get("code") == "SLIPPED" for c in cells),
        "slip_slid_rate": sum(bool(c.get("slid")) for c in slips) / len(slips) if slips else None,
        "falls": sum(c["fell"] for c in cells),
        "per_condition_success_rate": {name: s["success_rate"] for name, s in summary.items()},
        "median_s": _stat(walls, 50), "p99_s": _stat(walls, 99), "node_start_median_s": _stat(node_starts_s, 50),
        "node_starts": len(node_starts_s), "total_wall_s": total_s,
        "figure": str(figure), "cells_file": str(args.out / "cells.json"),
    }
    (args.out / "cells.json").write_text(json.dumps({"summary": record, "conditions": summary, "cells": cells},
                                                    indent=2) + "\n")
    print(f"robustness benchmark: {len(cases)} plans x {len(conditions)} conditions through the nodes "
          f"({'quick' if args.quick else 'full'}, profile {profile}), {total_s:.0f} s wall, "
          f"{len(node_starts_s)} node starts (median {_seconds(record['node_start_median_s'])} s)")
    print_tables(cells, summary, robot)
    print(f"figure {figure}, cells {args.out / 'cells.json'}")
    print(json.dumps(record))


def _seconds(value: float | None) -> str:
    """Seconds for the header line, ``-`` for none."""
    return f"{value:.1f}" if value is not None else "-"


if __name__ == "__main__":
    main()
