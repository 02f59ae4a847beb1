"""MuJoCo world and simulator: geometry from the grid, joint command semantics, sensors, pushes."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim import JointCommand, RebarSim, SimParameters
from rebar_planner.core.sim.world import floor_height, sanitised_urdf

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def grid(case1_grid):
    return case1_grid


def _hold(robot: RobotModel, joints: np.ndarray, kp: float = 80.0, kd: float = 2.0) -> JointCommand:
    nj = robot.nj
    return JointCommand(joints.copy(), np.zeros(nj), np.zeros(nj), np.full(nj, kp), np.full(nj, kd))


def test_sanitised_urdf_has_no_visuals_and_positive_definite_inertias(robot):
    text = sanitised_urdf(robot.config.urdf_path.read_text())
    root = ET.fromstring(text)
    assert not list(root.iter("visual"))
    for inertia in root.iter("inertia"):
        g = {k: float(inertia.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        m = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]], [g["ixz"], g["iyz"], g["izz"]]])
        assert np.all(np.linalg.eigvalsh(m) > 0.0)
    # The original is untouched and MuJoCo rejects it, which is why the copy exists.
    assert "<visual>" in robot.config.urdf_path.read_text()


def test_world_has_every_bar_as_a_capsule_of_its_diameter(robot, grid):
    sim = RebarSim(robot, grid)
    model, data = sim.model, sim.data
    for bar in grid.bars:
        geom = model.geom(f"bar_{bar.id}")
        assert geom.type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE
        assert geom.size[0] == pytest.approx(0.5 * bar.diameter_m)
        assert geom.size[1] == pytest.approx(0.5 * bar.length_m)
        np.testing.assert_allclose(data.geom_xpos[geom.id], 0.5 * (bar.start + bar.end), atol=1e-12)
    for obstacle in grid.obstacles:
        geom = model.geom(f"obstacle_{obstacle.id}")
        np.testing.assert_allclose(geom.size, 0.5 * obstacle.size)
        np.testing.assert_allclose(data.geom_xpos[geom.id], obstacle.center, atol=1e-12)
    floor = model.geom("floor")
    top = data.geom_xpos[floor.id][2] + floor.size[2]
    assert top == pytest.approx(floor_height(grid)) and top == pytest.approx(-0.5 * grid.bar_diameter_m)
    for leg, geom in zip(robot.legs, sim.index.foot_geoms, strict=True):
        assert model.geom_size[geom][0] == pytest.approx(robot.config.foot_radius_m), leg
    assert sum(model.body_mass) == pytest.approx(robot.mass_kg)


def test_reset_round_trips_a_pinocchio_configuration(robot, grid):
    sim = RebarSim(robot, grid)
    q = robot.configuration(np.array([0.4, 0.7, 0.5]), 0.7, robot.nominal_joints + 0.1)
    v = np.linspace(-0.5, 0.5, robot.nv)
    sim.reset(q, v)
    q2, v2 = sim.configuration()
    np.testing.assert_allclose(q2, q, atol=1e-12)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    np.testing.assert_allclose(robot.foot_positions(q2), robot.foot_positions(q), atol=1e-12)


def test_joint_command_is_pd_plus_feed_forward_clamped_to_effort_limits(robot):
    nj = robot.nj
    cmd = JointCommand(position=np.full(nj, 1.0), velocity=np.full(nj, 0.5), effort=np.full(nj, 2.0),
                       kp=np.full(nj, 10.0), kd=np.full(nj, 1.0))
    q, dq = np.full(nj, 0.9), np.full(nj, 0.0)
    np.testing.assert_allclose(cmd.torques(q, dq, robot.effort_limits), 2.0 + 10.0 * 0.1 + 0.5)
    cmd.effort[:] = 1000.0
    np.testing.assert_allclose(cmd.torques(q, dq, robot.effort_limits), robot.effort_limits)


def test_applied_torque_matches_the_command_in_the_simulator(robot, grid):
    sim = RebarSim(robot, grid)
    sim.reset(robot.nominal_configuration(0.4, 0.75, 0.0, 0.5))  # in the air: no contact
    cmd = _hold(robot, robot.nominal_joints + 0.05, kp=30.0, kd=1.0)
    sim.set_command(cmd)
    q, v = sim.configuration()
    sim.step()
    expected = cmd.torques(q[7:], v[6:], robot.effort_limits)
    np.testing.assert_allclose(sim.read_sensors().joint_efforts, expected)
    np.testing.assert_allclose(sim.data.actuator_force[sim.index.actuator_of_joint], expected, atol=1e-9)


def test_bad_commands_are_rejected(robot, grid):
    sim = RebarSim(robot, grid)
    cmd = _hold(robot, robot.nominal_joints)
    cmd.position[3] = np.nan
    with pytest.raises(ValueError, match="position"):
        sim.set_command(cmd)
    with pytest.raises(ValueError, match="push"):
        sim.push(np.array([1.0, np.inf, 0.0]), 0.1)
    with pytest.raises(ValueError, match="timestep"):
        SimParameters(timestep_s=0.003, control_period_s=0.002)


def test_free_fall_imu_and_push_impulse(robot, grid):
    """In free fall the accelerometer reads ~0; a 30 N, 0.1 s push adds 3 N s of momentum."""
    sim = RebarSim(robot, grid)
    sim.reset(robot.nominal_configuration(0.4, 0.75, 0.0, 2.0))
    sim.set_command(_hold(robot, robot.nominal_joints))
    sim.advance(0.02)
    reading = sim.read_sensors()
    assert np.linalg.norm(reading.imu_linear_acceleration) < 0.05
    assert np.linalg.norm(reading.imu_angular_velocity) < 1e-6
    vx0 = reading.base_linear_velocity[0]
    sim.push(np.array([30.0, 0.0, 0.0]), 0.1)
    sim.advance(0.15)
    reading = sim.read_sensors()
    assert not sim.foot_contacts().any()
    assert (reading.base_linear_velocity[0] - vx0) * robot.mass_kg == pytest.approx(3.0, rel=0.05)


def test_standing_accelerometer_reads_gravity_and_mocap_matches_truth(robot, grid):
    sim = RebarSim(robot, grid)
    sim.reset(robot.nominal_configuration(0.3, 0.75, 0.0, 0.0127 + 0.5 * grid.bar_diameter_m))
    sim.set_command(_hold(robot, robot.nominal_joints))
    sim.advance(0.5)
    reading = sim.read_sensors()
    assert sim.foot_contacts().all()
    assert reading.imu_linear_acceleration[2] == pytest.approx(9.81, abs=0.3)
    q, _ = sim.configuration()
    np.testing.assert_allclose(reading.base_position, q[:3])
    np.testing.assert_allclose(reading.base_orientation, q[3:7])


def test_noise_is_seeded(robot, grid):
    params = SimParameters(seed=7, noise_joint_position_rad=0.01, noise_mocap_position_m=0.002,
                           noise_gyro_rad_s=0.01, noise_orientation_rad=0.01)
    readings = []
    for seed in (7, 7, 8):
        sim = RebarSim(robot, grid, SimParameters(**{**params.__dict__, "seed": seed}))
        readings.append(sim.read_sensors())
    np.testing.assert_array_equal(readings[0].joint_positions, readings[1].joint_positions)
    np.testing.assert_array_equal(readings[0].base_position, readings[1].base_position)
    assert not np.array_equal(readings[0].joint_positions, readings[2].joint_positions)
    q, _ = RebarSim(robot, grid).configuration()
    assert 0.0 < np.std(readings[0].joint_positions - q[7:]) < 0.05


def test_parameter_file_repeats_the_defaults():
    assert SimParameters.from_yaml(ROOT / "config" / "params" / "sim.yaml") == SimParameters()
