"""The MuJoCo world: the rebar mat, its obstacles, a floor and the robot from its URDF.

Each bar is a capsule of its real diameter on its real axis, each obstacle a box, and the
floor lies just below the lower bar layer. The robot comes from the same URDF the planner
uses, sanitised on a copy (visuals dropped, non-positive-definite inertias repaired) so that
MuJoCo accepts it. Only the foot spheres and the trunk collide, and only with the world.
With ``foot_joint: ball`` each foot sphere sits on a damped ball joint at its centre and resists
rolling (MuJoCo condim 6): a pad whose contact holds while the calf turns over it. The URDF's
rigid sphere (``fixed``) rolls instead, its centre moving by radius x calf rotation.
Model mismatch lives here only: the trunk's mass and inertia may be scaled and a point payload
welded to it (SimParameters), while the controller keeps the URDF's pinocchio model.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim.parameters import SimParameters

ROBOT_COLLISION = 2  # contype of robot geoms that touch the world
WORLD_COLLISION = 2  # conaffinity of world geoms
ROOT_BODY = "base"
TRUNK_BODY = "trunk"  # the link holding the body's mass (the root link is a massless frame), fixed to the root
PAYLOAD_BODY = "payload"
_MIN_INERTIA = 1e-9


def sanitised_urdf(urdf_text: str) -> str:
    """A copy of the URDF that MuJoCo compiles: no visuals, positive-definite inertias, free root."""
    root = ET.fromstring(urdf_text)
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        inertia = link.find("inertial/inertia")
        if inertia is not None and not _positive_definite(inertia):
            for key in ("ixy", "ixz", "iyz"):
                inertia.set(key, "0")
            for key in ("ixx", "iyy", "izz"):
                inertia.set(key, repr(max(abs(float(inertia.get(key, "0"))), _MIN_INERTIA)))
    for tag in ("transmission", "gazebo", "mujoco"):
        for element in root.findall(tag):
            root.remove(element)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", {"discardvisual": "true", "fusestatic": "false", "balanceinertia": "true"})
    return ET.tostring(root, encoding="unicode")


def _positive_definite(inertia: ET.Element) -> bool:
    g = {k: float(inertia.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    matrix = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]], [g["ixz"], g["iyz"], g["izz"]]])
    return bool(np.all(np.linalg.eigvalsh(matrix) > 0.0))


@dataclass
class WorldIndex:
    """Where the robot's parts live in the compiled model, in the robot's own leg/joint order."""

    root_body: int
    qpos_of_joint: np.ndarray  # (nj,) qpos address of each robot joint
    dof_of_joint: np.ndarray  # (nj,) dof address of each robot joint
    actuator_of_joint: np.ndarray  # (nj,)
    foot_geoms: np.ndarray  # (4,) foot sphere geom ids, leg order
    world_geoms: set[int]


def floor_height(grid: RebarGrid, gap_m: float = 0.0) -> float:
    """Top of the floor: the bottom of the lowest bar, minus ``gap_m`` (m)."""
    return min(min(b.start[2], b.end[2]) - 0.5 * b.diameter_m for b in grid.bars) - gap_m


def build_world(robot: RobotModel, grid: RebarGrid, params: SimParameters) -> tuple[mujoco.MjModel, WorldIndex]:
    """Compile the MuJoCo model of ``robot`` standing on ``grid``."""
    spec = mujoco.MjSpec.from_string(sanitised_urdf(robot.config.urdf_path.read_text()))
    spec.option.timestep = params.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.noslip_iterations = params.noslip_iterations
    spec.option.impratio = params.impratio
    _add_environment(spec, grid, params)
    root = spec.body(ROOT_BODY)
    if root is None:
        raise ValueError(f"URDF {robot.config.urdf_path} has no root link {ROOT_BODY!r}")
    root.add_freejoint(name="floating_base")
    _apply_mass_mismatch(spec, params)
    imu_site = root.add_site(name="imu", pos=[0.0, 0.0, 0.0])
    del imu_site
    foot_bodies = {robot.config.foot_frames[leg] for leg in robot.legs}
    if params.foot_joint == "ball":
        for name in sorted(foot_bodies):  # the sphere turns on its centre: the calf turns, the contact holds
            spec.body(name).add_joint(name=f"{name}_pad", type=mujoco.mjtJoint.mjJNT_BALL,
                                      damping=params.foot_joint_damping_n_m_s_rad,
                                      armature=params.foot_joint_armature_kg_m2)
    for geom in spec.geoms:
        if geom.parent.name in foot_bodies:
            geom.contype, geom.conaffinity = ROBOT_COLLISION, 0
            geom.size = [robot.config.foot_radius_m, 0.0, 0.0]
            geom.friction = [params.friction, params.torsional_friction_m, params.rolling_friction_m]
            geom.condim = params.foot_condim
            geom.solref = [params.contact_time_constant_s, 1.0]
            geom.solimp = [params.contact_dmin, params.contact_dmax, params.contact_width_m, 0.5, 2.0]
        elif geom.parent.name == TRUNK_BODY:
            geom.contype, geom.conaffinity = ROBOT_COLLISION, 0
        elif geom.parent.name != "world":
            geom.contype, geom.conaffinity = 0, 0
    for name, limit in zip(robot.joint_names, robot.effort_limits, strict=True):
        spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          ctrlrange=[-limit, limit], ctrllimited=True)
    spec.add_sensor(name="imu_quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname="imu")
    spec.add_sensor(name="imu_gyro", type=mujoco.mjtSensor.mjSENS_GYRO, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname="imu")
    spec.add_sensor(name="imu_accel", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname="imu")
    model = spec.compile()
    return model, _index(model, robot)


def _apply_mass_mismatch(spec: mujoco.MjSpec, params: SimParameters) -> None:
    """Scale the trunk's mass and inertia and weld the payload point mass to it (a mismatch the controller
    does not know of); the default parameters leave the model as the URDF has it."""
    trunk = spec.body(TRUNK_BODY)
    if trunk is None:
        raise ValueError(f"the URDF has no trunk link {TRUNK_BODY!r} to scale or load")
    if params.base_mass_scale != 1.0:
        trunk.mass = trunk.mass * params.base_mass_scale
    if params.base_inertia_scale != 1.0:
        trunk.fullinertia = np.asarray(trunk.fullinertia) * params.base_inertia_scale
    if params.payload_kg > 0.0:  # a point: its own inertia is zero, its offset adds the parallel-axis term
        trunk.add_body(name=PAYLOAD_BODY, pos=list(params.payload_position_m), mass=params.payload_kg,
                       ipos=[0.0, 0.0, 0.0], inertia=[0.0, 0.0, 0.0], explicitinertial=True)


def _add_environment(spec: mujoco.MjSpec, grid: RebarGrid, params: SimParameters) -> None:
    world = spec.worldbody
    friction = [params.friction, params.torsional_friction_m, params.rolling_friction_m]
    lo, hi = grid.extent()
    centre = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo) + 1.0
    top = floor_height(grid, params.floor_gap_m)
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half[0], half[1], 0.05],
                   pos=[centre[0], centre[1], top - 0.05], contype=0, conaffinity=WORLD_COLLISION,
                   friction=friction, rgba=[0.5, 0.5, 0.5, 1.0])
    for bar in grid.bars:
        world.add_geom(name=f"bar_{bar.id}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                       fromto=[*bar.start, *bar.end], size=[0.5 * bar.diameter_m, 0.0, 0.0],
                       contype=0, conaffinity=WORLD_COLLISION, friction=friction,
                       rgba=[0.6, 0.3, 0.1, 1.0])
    for obstacle in grid.obstacles:
        c, s = np.cos(0.5 * obstacle.yaw_rad), np.sin(0.5 * obstacle.yaw_rad)
        world.add_geom(name=f"obstacle_{obstacle.id}", type=mujoco.mjtGeom.mjGEOM_BOX,
                       size=list(0.5 * np.asarray(obstacle.size)), pos=list(obstacle.center), quat=[c, 0.0, 0.0, s],
                       contype=0, conaffinity=WORLD_COLLISION, friction=friction,
                       rgba=[0.3, 0.3, 0.8, 1.0])


def _index(model: mujoco.MjModel, robot: RobotModel) -> WorldIndex:
    qpos, dof, act = [], [], []
    for name in robot.joint_names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"joint {name!r} of the pinocchio model is missing in the MuJoCo model")
        qpos.append(model.jnt_qposadr[jid])
        dof.append(model.jnt_dofadr[jid])
        act.append(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name))
    feet = []
    for leg in robot.legs:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.config.foot_frames[leg])
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
        if not geoms:
            raise ValueError(f"foot {leg}: body {robot.config.foot_frames[leg]!r} has no collision geom")
        feet.append(geoms[0])
    world = {g for g in range(model.ngeom) if model.geom_bodyid[g] == 0}
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ROOT_BODY)
    return WorldIndex(root, np.array(qpos), np.array(dof), np.array(act), np.array(feet), world)
