"""Run a planned WholeBodyTrajectory in process (lockstep sim + controller) and report its tracking."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from rebar_planner.core.control.controller import ControllerParameters, LocomotionController, TickResult
from rebar_planner.core.control.estimator import EstimatorParameters
from rebar_planner.core.control.loop import run_lockstep
from rebar_planner.core.control.reference import Reference, held_start
from rebar_planner.core.control.wbc import WbcParameters
from rebar_planner.core.sim import RebarSim, SimParameters
from rebar_planner.core.tracking import TrackingReport, tracking_report


@dataclass(frozen=True)
class Profile:
    """What a parameters directory (config/params, config/profiles/<name>) sets for the sim and the controller."""

    sim: SimParameters = field(default_factory=SimParameters)
    wbc: WbcParameters = field(default_factory=WbcParameters)
    estimator: EstimatorParameters = field(default_factory=EstimatorParameters)

    @classmethod
    def from_dir(cls, directory: Path) -> Profile:
        """The dataclasses from ``directory``'s sim.yaml and controller.yaml; missing keys keep their defaults."""
        def section(name: str) -> dict:
            path = Path(directory) / f"{name}.yaml"
            return yaml.safe_load(path.read_text())["/**"]["ros__parameters"] if path.is_file() else {}

        controller = section("controller")
        return cls(SimParameters.from_yaml(directory / "sim.yaml") if (directory / "sim.yaml").is_file()
                   else SimParameters(), WbcParameters(**controller.get("wbc", {})),
                   EstimatorParameters(**controller.get("estimator", {})))


def run_plan_in_process(robot, grid, plan, hold_s: float, run_s: float | None = None, settle_s: float = 0.0,
                        params: ControllerParameters | None = None, profile: Profile | None = None,
                        on_tick: Callable[[RebarSim, LocomotionController, float, TickResult], None] | None = None
                        ) -> tuple[dict[str, np.ndarray], np.ndarray, TrackingReport]:
    """Reset the sim to the plan's first knot, hold it ``hold_s``, then track for ``run_s`` s in all
    (None: the whole reference plus ``settle_s``), in ``profile``'s world (default: the dataclass defaults);
    ``on_tick(sim, controller, now_s, result)`` sees each tick before the sim advances.
    Returns the record, the mask of its samples after the hold, and the tracking report over those."""
    profile = profile or Profile()
    params = params or ControllerParameters()
    sim = RebarSim(robot, grid, profile.sim)
    sim.reset(np.concatenate([plan.base_pose[0], plan.joint_positions[0]]))
    controller = LocomotionController(robot, params, wbc_params=dataclasses.replace(
        profile.wbc, control_period_s=params.wbc_period_s), estimator_params=profile.estimator)
    controller.update_state(sim.read_sensors())
    controller.execute(Reference(held_start(robot, plan, hold_s), robot), sim.time_s)
    duration_s = run_s if run_s is not None else controller.reference.duration_s + settle_s
    tick = None if on_tick is None else lambda now_s, result: on_tick(sim, controller, now_s, result)
    record = run_lockstep(sim, controller, duration_s, on_tick=tick).arrays()
    moving = record["time_s"] >= hold_s - 1e-9
    r = {k: v[moving] for k, v in record.items()}
    report = tracking_report(r["time_s"], r["base_position"], r["base_quat"], r["reference_base_position"],
                             r["reference_base_quat"], r["foot_positions"], r["reference_foot_positions"],
                             r["planned_contact"], r["measured_contact"], grid,
                             foot_radius_m=robot.config.foot_radius_m)
    return record, moving, report
