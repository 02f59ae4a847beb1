"""Closed loop in process (lockstep): stand up and crawl on case1, push recovery, watchdog; tracking report."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.control.controller import ControllerMode, LocomotionController
from rebar_planner.core.control.loop import run_lockstep
from rebar_planner.core.control.reference import (
    CrawlParameters,
    Reference,
    crawl_reference,
    standing_reference,
    two_bar_crawl_footholds,
)
from rebar_planner.core.modes import LEGS
from rebar_planner.core.sim import RebarSim
from rebar_planner.core.tracking import find_landings, plot_tracking, tracking_report

ROOT = Path(__file__).resolve().parents[1]
LEFT_BAR, RIGHT_BAR = 7, 5  # case1's along-x bars at y = 1.05 and y = 0.75


@pytest.fixture(scope="module")
def grid(case1_grid):
    return case1_grid


def _start(robot, grid, trajectory) -> tuple[RebarSim, LocomotionController]:
    sim = RebarSim(robot, grid)
    sim.reset(np.concatenate([trajectory.base_pose[0], trajectory.joint_positions[0]]))
    controller = LocomotionController(robot)
    controller.update_state(sim.read_sensors())
    controller.execute(Reference(trajectory, robot), sim.time_s)
    return sim, controller


@pytest.mark.slow
def test_stand_up_and_crawl_on_case1_lands_every_foot_on_its_bar(robot, grid, tmp_path):
    start, landings = two_bar_crawl_footholds(LEFT_BAR, RIGHT_BAR, 0.1125, 0.2625, 0.075)
    trajectory = crawl_reference(robot, grid, start, landings)  # from a crouch
    sim, controller = _start(robot, grid, trajectory)
    assert trajectory.base_pose[0, 2] < trajectory.base_pose[-1, 2] - 0.08  # it really stands up
    record = run_lockstep(sim, controller, controller.reference.duration_s + 0.2).arrays()
    report = tracking_report(record["time_s"], record["base_position"], record["base_quat"],
                             record["reference_base_position"], record["reference_base_quat"],
                             record["foot_positions"], record["reference_foot_positions"],
                             record["planned_contact"], record["measured_contact"], grid,
                             foot_radius_m=robot.config.foot_radius_m)
    assert len(report.landings) == len(landings)
    for planned, landing in zip(landings, report.landings, strict=True):
        assert landing.leg == planned.leg and landing.bar_id == planned.bar_id
        assert landing.lateral_error_m < 0.005, landing
        assert abs(landing.touchdown_time_s - landing.planned_time_s) < 0.05, landing
    assert report.base_position_rms_m < 0.02
    # No fall: the base stays up once standing, every foot ends on its planned bar.
    standing = record["time_s"] > CrawlParameters().stand_up_s
    assert record["base_position"][standing, 2].min() > trajectory.base_pose[-1, 2] - 0.03
    final_bars = [f"bar_{f.bar_id}" for f in sorted(landings[-4:], key=lambda f: LEGS.index(f.leg))]
    for leg, touching in enumerate(sim.foot_contact_geoms()):
        assert touching == {final_bars[leg]}, (leg, touching)
    png = plot_tracking(tmp_path / "tracking.png", record["time_s"], record["base_position"],
                        record["reference_base_position"], record["foot_positions"],
                        record["reference_foot_positions"], report)
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_push_while_standing_recovers(robot, grid):
    start, _ = two_bar_crawl_footholds(LEFT_BAR, RIGHT_BAR, 0.1125, 0.2625, 0.075)
    trajectory = standing_reference(robot, grid, start, params=CrawlParameters(settle_s=3.0), from_crouch=False)
    sim, controller = _start(robot, grid, trajectory)
    record = run_lockstep(sim, controller, 0.5)
    sim.push(np.array([0.0, 30.0, 0.0]), 0.1)
    record = run_lockstep(sim, controller, 1.5, record=record).arrays()
    error = np.linalg.norm(record["base_position"] - record["reference_base_position"], axis=1)
    after = record["time_s"] > 0.5
    assert record["base_position"][after, 1].max() - record["base_position"][~after, 1].max() > 1e-3  # it was pushed
    assert error[-1] < 0.005
    assert error.max() < 0.05
    assert all(mode == ControllerMode.TRACKING.value for mode in record["mode"])
    assert sim.foot_contacts().all()


@pytest.mark.slow
def test_stale_state_triggers_the_safe_stop_within_50_ms(robot, grid):
    start, _ = two_bar_crawl_footholds(LEFT_BAR, RIGHT_BAR, 0.1125, 0.2625, 0.075)
    trajectory = standing_reference(robot, grid, start, from_crouch=False)
    sim, controller = _start(robot, grid, trajectory)
    last_state = 0.3
    results = []
    run_lockstep(sim, controller, 0.5, deliver_state=lambda t: t <= last_state + 1e-9,
                 on_tick=lambda t, res: results.append((t, res)))
    stops = [t for t, res in results if res.mode == ControllerMode.SAFE_STOP]
    assert stops and stops[0] - last_state <= 0.05
    assert all(res.mode == ControllerMode.TRACKING for t, res in results if t <= last_state + 1e-9)
    command = results[-1][1].command
    np.testing.assert_array_equal(command.effort, 0.0)
    np.testing.assert_array_equal(command.kp, controller.p.safe_stop_kp)
    assert np.all(command.kd > 0.0)
    assert "stale" in controller.stop_reason


def test_tracking_report_numbers_from_synthetic_arrays(grid):
    t = np.arange(0.0, 1.0, 0.01)
    n = len(t)
    ref_base = np.tile([0.4, 0.9, 0.32], (n, 1))
    base = ref_base + np.array([0.003, 0.004, 0.0])  # 5 mm everywhere
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    bar = grid.bar(5)  # along x at y = 0.75
    foot = np.array([0.525, 0.75, 0.02635])
    ref_feet = np.tile(foot, (n, 4, 1))
    feet = ref_feet.copy()
    planned = np.ones((n, 4), dtype=bool)
    planned[20:50, 1] = False
    measured = planned.copy()
    measured[50:53, 1] = False  # touches down 30 ms late ...
    feet[53:, 1] += np.array([0.01, 0.002, 0.0])  # ... 2 mm across the bar, 10 mm along it
    report = tracking_report(t, base, quat, ref_base, quat, feet, ref_feet, planned, measured, grid)
    assert report.base_position_rms_m == pytest.approx(0.005)
    assert report.base_position_max_m == pytest.approx(0.005)
    assert report.base_orientation_rms_rad == pytest.approx(0.0, abs=1e-9)
    (landing,) = report.landings
    assert landing.leg == "FR" and landing.bar_id == bar.id
    assert landing.touchdown_time_s == pytest.approx(0.53)
    assert landing.lateral_error_m == pytest.approx(0.002)
    assert report.max_landing_lateral_error_m == pytest.approx(0.002)
    assert report.to_dict()["landings"][0]["leg"] == "FR"
    assert find_landings(t, feet, ref_feet, np.ones((n, 4), dtype=bool), measured, grid) == []


def test_infeasible_wbc_falls_back_to_holding_the_reference(robot, grid):
    from rebar_planner.core.control.wbc import WbcParameters

    start, _ = two_bar_crawl_footholds(LEFT_BAR, RIGHT_BAR, 0.1125, 0.2625, 0.075)
    trajectory = standing_reference(robot, grid, start, from_crouch=False)
    sim = RebarSim(robot, grid)
    q = np.concatenate([trajectory.base_pose[0], trajectory.joint_positions[0]])
    q[8::3] += 0.2  # every thigh off its reference: the stance feet are 4-6 cm from their footholds
    sim.reset(q)
    # A brutal pull back onto the footholds needs torques far beyond the limits: level 1 is infeasible.
    controller = LocomotionController(robot, wbc_params=WbcParameters(kp_stance=1e7))
    controller.update_state(sim.read_sensors())
    controller.execute(Reference(trajectory, robot), 0.0)
    result = controller.tick(0.0)
    assert result.wbc.status != "PROXQP_SOLVED"
    np.testing.assert_array_equal(result.command.kp, controller.p.fallback_kp)
    np.testing.assert_allclose(result.command.position, trajectory.joint_positions[0], atol=1e-9)
    assert np.all(np.isfinite(result.command.effort))


def test_controller_parameter_file_repeats_the_core_defaults():
    import dataclasses

    import yaml

    from rebar_planner.core.control.controller import ControllerParameters
    from rebar_planner.core.control.estimator import EstimatorParameters
    from rebar_planner.core.control.mpc import MpcParameters
    from rebar_planner.core.control.wbc import WbcParameters

    section = yaml.safe_load((ROOT / "config" / "params" / "controller.yaml").read_text())["/**"]["ros__parameters"]
    for prefix, cls in (("", ControllerParameters), ("mpc", MpcParameters), ("wbc", WbcParameters),
                        ("estimator", EstimatorParameters)):
        values = section[prefix] if prefix else section
        for f in dataclasses.fields(cls):
            if prefix == "wbc" and f.name == "control_period_s":
                continue  # the node passes the controller's WBC period
            default = getattr(cls(), f.name)
            value = tuple(values[f.name]) if isinstance(default, tuple) else values[f.name]
            assert value == default, (prefix, f.name)
