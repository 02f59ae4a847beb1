"""The kinematic-inertial Kalman filter (core/control/ekf.py): state estimation without motion capture (issue #14)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rebar_planner.core.control.controller import ControllerParameters, LocomotionController
from rebar_planner.core.control.ekf import KinematicInertialEstimator
from rebar_planner.core.control.estimator import EstimatorParameters, StateEstimator
from rebar_planner.core.plan_check import read_plan
from rebar_planner.core.robot_io import SensorReading
from rebar_planner.paths import config_path
from test.support.lockstep_plan import Profile, run_plan_in_process

PLANS = Path(__file__).resolve().parent / "data" / "plans"
# Slip detection off in the whole-plan runs: on the realistic profile stance feet do slide off their bars (the
# detector would end the plan in the safe stance, test_execute_real_plan.py), and on the EKF the estimated feet
# also move with the estimate's drift (1-2 cm over a stance), so these runs measure the estimate alone.
NO_SLIP_DETECTION = ControllerParameters(slip_distance_m=np.inf)
DT_S = 0.002
# The realistic profile's datasheet noise (config/profiles/realistic/sim.yaml), per reading.
NOISE = {"joint_rad": 0.001, "joint_rad_s": 0.05, "gyro_rad_s": 0.01, "accel_m_s2": 0.1, "orientation_rad": 0.005}
ALL = np.ones(4, dtype=bool)


def _reading(q: np.ndarray, time_s: float, rng: np.random.Generator) -> SensorReading:
    """A standing robot's noisy reading at configuration ``q``: at rest, the accelerometer reads +g."""
    nj = q.size - 7
    rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().matrix()
    imu = rotation @ pin.exp3(rng.normal(0.0, NOISE["orientation_rad"], 3))
    return SensorReading(
        time_s=time_s,
        joint_positions=q[7:] + rng.normal(0.0, NOISE["joint_rad"], nj),
        joint_velocities=rng.normal(0.0, NOISE["joint_rad_s"], nj),
        joint_efforts=np.zeros(nj),
        imu_orientation=pin.Quaternion(imu).coeffs().copy(),
        imu_angular_velocity=rng.normal(0.0, NOISE["gyro_rad_s"], 3),
        imu_linear_acceleration=rotation.T @ np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, NOISE["accel_m_s2"], 3),
        base_position=q[0:3].copy(), base_orientation=q[3:7].copy(),
        base_linear_velocity=np.zeros(3), base_angular_velocity=np.zeros(3))


@pytest.fixture
def standing(robot):
    """(q, rng, filter started at q): the nominal stance on case1's start, seeded noise."""
    q = robot.nominal_configuration(0.45, 0.75, 0.3)
    rng = np.random.default_rng(7)
    ekf = KinematicInertialEstimator(robot)
    ekf.update(_reading(q, 0.0, rng), ALL)
    return q, rng, ekf


def test_a_standing_robot_with_datasheet_noise_stays_within_a_few_mm(robot, standing):
    q, rng, ekf = standing
    feet = robot.foot_positions(q)
    errors, feet_errors, slips = [], [], 0
    for k in range(1, 1500):  # 3 s
        ekf.update(_reading(q, k * DT_S, rng), ALL)
        errors.append(np.linalg.norm(ekf.position - q[0:3]))
        feet_errors.append(np.linalg.norm(ekf.feet - feet, axis=1).max())
        slips += int(ekf.slipping.sum())
    assert max(errors) < 0.003, max(errors)
    assert np.percentile(feet_errors, 99) < 0.002 and feet_errors[-1] < 0.002  # standing feet stay put
    assert slips < 5  # a 4-sigma reading may trip the slip gate now and then (its re-anchor settles back)
    assert np.linalg.norm(ekf.velocity) < 0.02
    estimate, _ = ekf.configuration()
    np.testing.assert_allclose(robot.foot_positions(estimate), ekf.feet, atol=0.004)


def _moved_leg(robot, q: np.ndarray, leg: int, delta_rad: np.ndarray) -> np.ndarray:
    moved = q.copy()
    moved[7 + 3 * leg:10 + 3 * leg] += delta_rad
    return moved


def test_a_swinging_foot_follows_its_leg_and_is_reanchored_where_it_lands(robot, standing):
    q, rng, ekf = standing
    swing = np.array([False, True, True, True])
    lifted = _moved_leg(robot, q, 0, np.array([0.0, 0.3, -0.5]))
    k = 1
    for s in np.linspace(0.0, 1.0, 100):  # FL swings to a new place, the base stands still
        ekf.update(_reading(q + s * (lifted - q), k * DT_S, rng), swing)
        k += 1
    assert np.linalg.norm(ekf.feet[0] - robot.foot_positions(lifted)[0]) < 0.005  # it moved with its leg
    assert np.linalg.norm(ekf.position - q[0:3]) < 0.003  # and did not drag the base
    ekf.update(_reading(lifted, k * DT_S, rng), ALL)  # touchdown
    np.testing.assert_allclose(ekf.feet[0], ekf.position + (robot.foot_positions(lifted)[0] - q[0:3]), atol=0.004)
    landed = ekf.feet[0].copy()
    for j in range(1, 500):
        ekf.update(_reading(lifted, (k + j) * DT_S, rng), ALL)
    assert np.linalg.norm(ekf.feet[0] - landed) < 0.003  # now it stands
    assert np.linalg.norm(ekf.position - q[0:3]) < 0.003


def test_a_standing_foot_that_slips_is_reanchored_and_does_not_drag_the_base(robot, standing):
    def slip(gate: float) -> tuple[float, bool]:
        q, _, _ = standing
        rng = np.random.default_rng(3)
        params = dataclasses.replace(EstimatorParameters(), ekf_slip_velocity_chi2=gate, ekf_slip_offset_chi2=gate)
        ekf = KinematicInertialEstimator(robot, params)
        ekf.update(_reading(q, 0.0, rng), ALL)
        slid = _moved_leg(robot, q, 0, np.array([0.1, 0.1, -0.1]))  # FL's foot slides ~3 cm in a tick
        assert np.linalg.norm(robot.foot_positions(slid)[0] - robot.foot_positions(q)[0]) > 0.02
        flagged = False
        for k in range(1, 500):
            ekf.update(_reading(q if k < 100 else slid, k * DT_S, rng), ALL)
            flagged |= bool(ekf.slipping[0])
        return float(np.linalg.norm(ekf.position - q[0:3])), flagged

    gated, flagged = slip(EstimatorParameters().ekf_slip_velocity_chi2)
    believed, _ = slip(np.inf)
    assert flagged
    assert gated < 0.003, gated
    assert believed > 2.0 * gated  # without the gate the slide leaks into the base


@pytest.mark.parametrize("name", ["joint_positions", "joint_velocities", "imu_orientation", "imu_angular_velocity",
                                  "imu_linear_acceleration"])
def test_a_non_finite_reading_raises_naming_the_field(robot, standing, name):
    q, rng, ekf = standing
    reading = _reading(q, DT_S, rng)
    value = np.asarray(getattr(reading, name), dtype=float).copy()
    value[0] = np.nan
    with pytest.raises(ValueError, match=name):
        ekf.update(dataclasses.replace(reading, **{name: value}), ALL)


def test_motion_capture_is_read_at_the_start_only(robot, standing):
    q, rng, ekf = standing
    blind = {"base_position": np.full(3, np.nan), "base_orientation": np.full(4, np.nan),
             "base_linear_velocity": np.full(3, np.nan), "base_angular_velocity": np.full(3, np.nan)}
    for k in range(1, 50):
        ekf.update(dataclasses.replace(_reading(q, k * DT_S, rng), **blind), ALL)
    assert np.all(np.isfinite(ekf.x)) and np.linalg.norm(ekf.position - q[0:3]) < 0.003
    ekf.reset()
    with pytest.raises(ValueError, match="base_position"):  # a start needs the known start pose
        ekf.update(dataclasses.replace(_reading(q, 0.0, rng), **blind), ALL)
    start = q[0:3] + np.array([0.01, 0.0, 0.0])
    ekf.reset(start_position_m=start)  # or is given it
    ekf.update(dataclasses.replace(_reading(q, 0.0, rng), **blind), ALL)
    np.testing.assert_allclose(ekf.position, start)


def test_the_controller_selects_its_estimator_by_use_motion_capture(robot):
    assert isinstance(LocomotionController(robot).estimator, StateEstimator)
    params = EstimatorParameters(use_motion_capture=False)
    assert isinstance(LocomotionController(robot, estimator_params=params).estimator, KinematicInertialEstimator)


def _realistic_without_motion_capture() -> Profile:
    """The realistic profile on the EKF, with the weighted WBC: on the strict-priority HQP (the default) the
    whole-plan run below fell in 2 of 2 runs (issue #14, open); on the weighted QP it walks."""
    profile = Profile.from_dir(config_path("profiles", "realistic"))
    return dataclasses.replace(profile, estimator=dataclasses.replace(profile.estimator, use_motion_capture=False),
                               wbc=dataclasses.replace(profile.wbc, hierarchy="weighted"))


def _estimate_errors():
    """A list of the estimate's base position error (m) against the sim, and the on_tick that fills it."""
    errors: list[float] = []

    def on_tick(sim, controller, now_s, result):
        q, _ = sim.configuration()
        errors.append(float(np.linalg.norm(controller.estimator.position - q[0:3])))

    return errors, on_tick


def test_the_controller_tracks_the_start_of_a_plan_on_the_ekf(robot, case1_grid):
    """Realistic profile, no motion capture: the first steps of a roll-bounded case1 plan (4 landings)."""
    plan = read_plan(PLANS / "case1_seed0_roll5mm").trajectory
    errors, on_tick = _estimate_errors()
    record, _, report = run_plan_in_process(robot, case1_grid, plan, 0.5, run_s=2.6, params=NO_SLIP_DETECTION,
                                            profile=_realistic_without_motion_capture(), on_tick=on_tick)
    assert set(record["mode"]) == {"tracking"}
    assert max(errors) < 0.01, max(errors)
    assert len(report.landings) == 4
    for landing in report.landings:
        assert landing.lateral_error_m < 0.005, landing


@pytest.mark.slow
def test_a_whole_plan_on_the_ekf_drifts_less_than_3_cm(robot, case1_grid):
    """Issue #14's goal on the realistic profile without motion capture: a whole roll-bounded case1 plan, no fall,
    every landing made, the estimate's final drift below 3 cm (16-23 mm on this plan in three runs; the closed loop
    is not repeatable run to run). Its landings are not within 5 mm of their bars (7-24 mm off): the drift moves the
    feet with the estimate. Other plans drift up to 37 mm and one run of nine fell (bench/estimation.py)."""
    plan = read_plan(PLANS / "case1_seed0_roll5mm").trajectory
    errors, on_tick = _estimate_errors()
    record, _, report = run_plan_in_process(robot, case1_grid, plan, 0.5, settle_s=0.3, params=NO_SLIP_DETECTION,
                                            profile=_realistic_without_motion_capture(), on_tick=on_tick)
    assert set(record["mode"]) == {"tracking"}
    assert record["base_position"][:, 2].min() > plan.base_pose[:, 2].min() - 0.03
    assert len(report.landings) == len(plan.segment_starts)
    assert errors[-1] < 0.03, errors[-1]
