"""MuJoCo world and simulator: geometry from the grid, joint command semantics, sensors, pushes."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim import JointCommand, RebarSim, SimParameters, world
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


def _effort(robot: RobotModel, effort_n_m: float) -> JointCommand:
    """A pure feed-forward torque command: no PD, the same effort on every joint."""
    nj = robot.nj
    return JointCommand(np.zeros(nj), np.zeros(nj), np.full(nj, effort_n_m), np.zeros(nj), np.zeros(nj))


def _joint_accelerations(sim: RebarSim, steps: int, command_at: dict[int, JointCommand]) -> np.ndarray:
    """(steps, nj) joint accelerations of each physics step, ``command_at[k]`` set before step k."""
    out = []
    for k in range(steps):
        if k in command_at:
            sim.set_command(command_at[k])
        sim.step()
        out.append(sim.data.qacc[sim.index.dof_of_joint].copy())
    return np.array(out)


def test_latency_delays_a_torque_step_by_its_physics_steps(robot, grid):
    """With 3 ms latency a torque step set at t = 0 acts from the fourth 1 ms step on, exactly as the same
    command set at t = 3 ms without latency; until then the held (zero) command stays."""
    in_air = robot.nominal_configuration(0.4, 0.75, 0.0, 0.5)
    step_torque = _effort(robot, 1.0)
    sims = {}
    for name, latency_s in (("late", 0.003), ("none", 0.0), ("uncommanded", 0.0)):
        sims[name] = RebarSim(robot, grid, SimParameters(latency_s=latency_s))
        sims[name].reset(in_air)
    assert sims["late"].params.latency_steps == 3
    late = _joint_accelerations(sims["late"], 6, {0: step_torque})
    delivered_late = _joint_accelerations(sims["none"], 6, {3: step_torque})
    uncommanded = _joint_accelerations(sims["uncommanded"], 6, {})
    np.testing.assert_array_equal(late[:3], uncommanded[:3])
    assert np.all(np.abs(late[3] - uncommanded[3]) > 1e-3)
    np.testing.assert_array_equal(late, delivered_late)
    np.testing.assert_allclose(sims["late"].read_sensors().joint_efforts, 1.0)


def test_without_latency_a_command_acts_at_the_next_step(robot, grid):
    sim = RebarSim(robot, grid)
    sim.reset(robot.nominal_configuration(0.4, 0.75, 0.0, 0.5))
    reference = RebarSim(robot, grid)
    reference.reset(robot.nominal_configuration(0.4, 0.75, 0.0, 0.5))
    assert sim.params.latency_s == 0.0
    moved = _joint_accelerations(sim, 2, {0: _effort(robot, 1.0)})
    still = _joint_accelerations(reference, 2, {})
    assert np.all(np.abs(moved - still) > 1e-3)


def test_latency_of_one_control_period_in_lockstep_applies_each_command_one_period_late(robot, grid):
    """Lockstep (one command, then one control period): the efforts read back lag the commands by one period,
    the newest due command wins, and a reset drops the commands still in flight."""
    params = SimParameters(latency_s=0.002)
    sim = RebarSim(robot, grid, params)
    sim.reset(robot.nominal_configuration(0.4, 0.75, 0.0, 0.5))
    applied = []
    for k in range(4):
        sim.set_command(_effort(robot, k + 1.0))
        sim.advance()
        applied.append(sim.read_sensors().joint_efforts[0])
    assert applied == [0.0, 1.0, 2.0, 3.0]
    sim.set_command(_effort(robot, 9.0))
    sim.reset(robot.nominal_configuration(0.4, 0.75, 0.0, 0.5))
    sim.advance(0.004)
    np.testing.assert_array_equal(sim.read_sensors().joint_efforts, 0.0)  # 9 N m was in flight: dropped


def test_latency_and_model_mismatch_parameters_are_validated():
    with pytest.raises(ValueError, match=re.escape("latency_s 0.0025 is not a multiple of timestep_s 0.001")):
        SimParameters(latency_s=0.0025)
    with pytest.raises(ValueError, match=re.escape("latency_s must be a finite number >= 0")):
        SimParameters(latency_s=-0.001)
    with pytest.raises(ValueError, match=re.escape("base_mass_scale must be a finite number > 0, got 0.0")):
        SimParameters(base_mass_scale=0.0)
    with pytest.raises(ValueError, match="base_inertia_scale"):
        SimParameters(base_inertia_scale=float("inf"))
    with pytest.raises(ValueError, match=re.escape("payload_kg must be a finite number >= 0, got -1.0")):
        SimParameters(payload_kg=-1.0)
    with pytest.raises(ValueError, match="payload_position_m must be 3 finite numbers"):
        SimParameters(payload_position_m=(0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="payload_position_m must be 3 finite numbers"):
        SimParameters(payload_position_m=(0.1, 0.0))
    with pytest.raises(ValueError, match="payload_position_m must be 3 finite numbers"):
        SimParameters(payload_position_m=0.1)
    assert SimParameters(payload_position_m=[0.1, 0, 0]).payload_position_m == (0.1, 0.0, 0.0)  # YAML and ROS lists


def _model_com(sim: RebarSim) -> np.ndarray:
    """Centre of mass of the whole robot in the MuJoCo model (m, world)."""
    return sim.data.subtree_com[sim.index.root_body].copy()


def test_default_world_has_the_urdf_mass_distribution(robot, grid):
    sim = RebarSim(robot, grid)
    q = robot.configuration(np.array([0.4, 0.7, 0.5]), 0.7, robot.nominal_joints + 0.1)
    sim.reset(q)
    assert sum(sim.model.body_mass) == pytest.approx(robot.mass_kg, abs=1e-12)
    assert mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, world.PAYLOAD_BODY) == -1
    np.testing.assert_allclose(_model_com(sim), robot.com(q), atol=1e-9)
    urdf = ET.fromstring(robot.config.urdf_path.read_text())
    trunk_kg = float(urdf.find(f"link[@name='{world.TRUNK_BODY}']/inertial/mass").get("value"))
    assert sim.model.body(world.TRUNK_BODY).mass[0] == trunk_kg


def test_mass_mismatch_scales_the_trunk_and_adds_the_payload_in_the_trunk_frame(robot, grid):
    """Total mass = URDF + (scale - 1) trunk + payload; the payload moves the CoM towards its trunk-frame offset;
    the inertia scale scales the trunk's inertia only."""
    q = robot.configuration(np.array([0.4, 0.7, 0.5]), 0.7, robot.nominal_joints)
    nominal = RebarSim(robot, grid)
    trunk_id = nominal.model.body(world.TRUNK_BODY).id
    trunk_kg = nominal.model.body_mass[trunk_id]
    offset_m = np.array([0.1, -0.05, 0.08])
    params = SimParameters(base_mass_scale=1.2, base_inertia_scale=1.5, payload_kg=2.0,
                           payload_position_m=tuple(offset_m))
    loaded = RebarSim(robot, grid, params)
    assert sum(loaded.model.body_mass) == pytest.approx(robot.mass_kg + 0.2 * trunk_kg + 2.0, abs=1e-12)
    np.testing.assert_allclose(loaded.model.body_inertia[trunk_id], 1.5 * nominal.model.body_inertia[trunk_id])
    np.testing.assert_allclose(loaded.model.body_ipos[trunk_id], nominal.model.body_ipos[trunk_id])
    payload = loaded.model.body(world.PAYLOAD_BODY)
    assert payload.parentid[0] == trunk_id and not any(loaded.model.geom_bodyid == payload.id)  # nothing collides
    only_payload = RebarSim(robot, grid, SimParameters(payload_kg=2.0, payload_position_m=tuple(offset_m)))
    for sim in (nominal, only_payload):
        sim.reset(q)
    payload_world = only_payload.data.xpos[trunk_id] + only_payload.data.xmat[trunk_id].reshape(3, 3) @ offset_m
    expected = (robot.mass_kg * robot.com(q) + 2.0 * payload_world) / (robot.mass_kg + 2.0)
    np.testing.assert_allclose(_model_com(only_payload), expected, atol=1e-9)
    assert np.linalg.norm(_model_com(only_payload) - _model_com(nominal)) > 0.01


def _foot_contacts_of(sim: RebarSim, geom: int) -> list:
    """The MuJoCo contacts of one foot geom now (with their mixed friction, solref, solimp)."""
    return [sim.data.contact[i] for i in range(sim.data.ncon) if geom in (sim.data.contact[i].geom1,
                                                                          sim.data.contact[i].geom2)]


def test_slip_scales_one_foot_sliding_friction_for_its_duration_then_restores_it(robot, grid):
    """The contact of the slipping foot gets its sliding friction times the scale, nothing else changes (MuJoCo
    would otherwise take the bar's larger friction), the other feet keep theirs, and the foot's own parameters
    come back after the duration and on a reset."""
    sim = RebarSim(robot, grid)
    standing = robot.nominal_configuration(0.3, 0.75, 0.0, 0.0127 + 0.5 * grid.bar_diameter_m)
    sim.reset(standing)
    sim.set_command(_hold(robot, robot.nominal_joints))
    sim.advance(0.1)
    leg, other = 1, 2
    geom, other_geom = sim.index.foot_geoms[leg], sim.index.foot_geoms[other]
    own = {name: getattr(sim.model, name)[geom].copy() for name in ("geom_friction", "geom_priority",
                                                                   "geom_solref", "geom_solimp", "geom_condim")}
    before = _foot_contacts_of(sim, geom)[0]
    friction, solref, solimp = before.friction.copy(), before.solref.copy(), before.solimp.copy()
    other_friction = _foot_contacts_of(sim, other_geom)[0].friction.copy()
    sim.slip(leg, 0.01, 0.05)
    assert sim.slipping_legs() == [leg]
    sim.advance()
    during = _foot_contacts_of(sim, geom)[0]
    np.testing.assert_allclose(during.friction, [0.05 * friction[0], 0.05 * friction[1], *friction[2:]])
    np.testing.assert_array_equal(during.solref, solref)
    np.testing.assert_array_equal(during.solimp, solimp)
    np.testing.assert_array_equal(_foot_contacts_of(sim, other_geom)[0].friction, other_friction)
    sim.advance(0.01)
    assert sim.slipping_legs() == []
    for name, value in own.items():
        np.testing.assert_array_equal(getattr(sim.model, name)[geom], value, err_msg=name)
    np.testing.assert_array_equal(_foot_contacts_of(sim, geom)[0].friction, friction)
    sim.slip(leg, 5.0, 0.0)
    sim.slip(leg, 5.0, 0.5)  # replaces the running slip: scaled from the foot's own, not from the slipped one
    assert sim.model.geom_friction[geom][0] == pytest.approx(0.5 * max(own["geom_friction"][0],
                                                                       sim.model.geom_friction[0][0]))
    sim.reset(standing)
    assert sim.slipping_legs() == []
    for name, value in own.items():
        np.testing.assert_array_equal(getattr(sim.model, name)[geom], value, err_msg=name)


def test_slip_lets_a_pushed_robot_slide(robot, grid):
    """A robot standing on two bars, pushed along them (40 N for 0.3 s): its feet hold at full friction and
    slide while every foot slips."""
    from rebar_planner.core.control.reference import bar_stance_footholds, stance_configuration

    start = grid.start
    q = stance_configuration(robot, grid, bar_stance_footholds(robot, grid, start.x, start.y, start.yaw), start.yaw)
    moved = {}
    for name, scale in (("held", None), ("slipping", 0.0)):
        sim = RebarSim(robot, grid)
        sim.reset(q)
        sim.set_command(_hold(robot, q[7:]))
        sim.advance(0.2)
        feet = robot.foot_positions(sim.configuration()[0])
        if scale is not None:
            for leg in range(len(robot.legs)):
                sim.slip(leg, 0.3, scale)
        sim.push(np.array([40.0, 0.0, 0.0]), 0.3)
        sim.advance(0.3)
        moved[name] = np.linalg.norm(robot.foot_positions(sim.configuration()[0]) - feet, axis=1).min()
    assert moved["slipping"] > 0.01 and moved["held"] < 0.005, moved


@pytest.mark.parametrize(("leg", "duration_s", "scale", "message"), [
    (4, 0.1, 0.5, "leg must be an integer index in [0, 4)"),
    (-1, 0.1, 0.5, "leg must be an integer index"),
    (1.0, 0.1, 0.5, "leg must be an integer index"),
    (True, 0.1, 0.5, "leg must be an integer index"),
    (0, 0.0, 0.5, "duration_s must be a finite number > 0, got 0.0"),
    (0, float("nan"), 0.5, "duration_s must be a finite number > 0"),
    (0, 0.1, 1.5, "friction_scale must be in [0, 1], got 1.5"),
    (0, 0.1, -0.1, "friction_scale must be in [0, 1]"),
])
def test_bad_slips_are_rejected_and_change_nothing(robot, grid, leg, duration_s, scale, message):
    sim = RebarSim(robot, grid)
    friction = sim.model.geom_friction.copy()
    with pytest.raises(ValueError, match=re.escape(f"slip: {message}")):
        sim.slip(leg, duration_s, scale)
    np.testing.assert_array_equal(sim.model.geom_friction, friction)
    assert sim.slipping_legs() == []


def test_slip_message_needs_three_values_and_a_whole_leg_index():
    from rebar_planner.nodes.conversions import MessageError
    from rebar_planner.nodes.sim import slip_from_msg

    assert slip_from_msg([2.0, 0.2, 0.05]) == (2, 0.2, 0.05)
    with pytest.raises(MessageError, match=re.escape("slip needs [leg_index, duration_s, friction_scale], got [1.0]")):
        slip_from_msg([1.0])
    with pytest.raises(MessageError, match=re.escape("leg_index must be a whole number, got 1.5")):
        slip_from_msg([1.5, 0.2, 0.05])
