"""An animated image of a run: recorded base poses and joint angles replayed in the MuJoCo world, offscreen.

Nothing is simulated: each frame sets the model's configuration to the recorded state at that
time (base from odometry, joints by name) and renders it with a camera that follows the base.
The simulator's model keeps only the collision shapes (trunk and feet), so each leg is drawn as
capsules through its joints.
MuJoCo's offscreen rendering needs an OpenGL platform chosen before ``mujoco`` is imported:
``MUJOCO_GL=egl`` on a headless machine (the ``rebar`` command sets it where there is no display).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim.parameters import SimParameters
from rebar_planner.core.sim.world import build_world


@dataclass(frozen=True)
class VideoParameters:
    """Frame size (px), frame rate (frames per s of run time) and the camera that follows the base."""

    width_px: int = 480
    height_px: int = 360
    fps: float = 10.0
    max_frames: int = 400  # a longer run is sampled more sparsely (the GIF still plays at fps)
    camera_distance_m: float = 1.4
    camera_elevation_deg: float = -25.0
    camera_azimuth_deg: float = 135.0
    leg_radius_m: float = 0.012
    headlight: float = 0.6  # ambient and diffuse intensity of the viewer's light, 0-1

    def __post_init__(self) -> None:
        if self.width_px < 16 or self.height_px < 16 or self.fps <= 0.0 or self.max_frames < 1:
            raise ValueError(f"need a frame of at least 16 x 16 px, fps > 0 and max_frames >= 1, got {self}")


@dataclass(frozen=True)
class RecordedRun:
    """States of a run over time: base pose (position m, quaternion x y z w) and named joint angles (rad)."""

    base_time_s: np.ndarray  # (K,)
    base_xyz: np.ndarray  # (K, 3)
    base_quat_xyzw: np.ndarray  # (K, 4)
    joint_time_s: np.ndarray  # (L,)
    joint_names: list[str]
    joint_positions: np.ndarray  # (L, nj)


def frame_times(run: RecordedRun, params: VideoParameters) -> np.ndarray:
    """Run times (s) of the frames: ``fps`` over the span both series cover, at most ``max_frames``."""
    start = max(run.base_time_s[0], run.joint_time_s[0])
    end = min(run.base_time_s[-1], run.joint_time_s[-1])
    if end < start:
        raise ValueError(f"the base poses ({run.base_time_s[0]:.2f}-{run.base_time_s[-1]:.2f} s) and joint states "
                         f"({run.joint_time_s[0]:.2f}-{run.joint_time_s[-1]:.2f} s) do not overlap in time")
    count = min(params.max_frames, int((end - start) * params.fps) + 1)
    return np.linspace(start, end, count)


def _nearest(times_s: np.ndarray, t: float) -> int:
    return int(np.clip(np.searchsorted(times_s, t), 0, len(times_s) - 1))


def render_run(robot: RobotModel, grid: RebarGrid, run: RecordedRun,
               params: VideoParameters | None = None) -> list[np.ndarray]:
    """RGB frames (height, width, 3) of ``run`` on ``grid``, one per frame time."""
    params = params or VideoParameters()
    model, index = build_world(robot, grid, SimParameters())
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, params.width_px)
    model.vis.global_.offheight = max(model.vis.global_.offheight, params.height_px)
    data = mujoco.MjData(model)
    columns = [run.joint_names.index(name) if name in run.joint_names else -1 for name in robot.joint_names]
    camera = mujoco.MjvCamera()
    camera.distance, camera.elevation = params.camera_distance_m, params.camera_elevation_deg
    camera.azimuth = params.camera_azimuth_deg
    model.vis.headlight.ambient[:] = model.vis.headlight.diffuse[:] = params.headlight
    chains = _leg_chains(model, robot)
    frames = []
    with mujoco.Renderer(model, params.height_px, params.width_px) as renderer:
        for t in frame_times(run, params):
            b, j = _nearest(run.base_time_s, t), _nearest(run.joint_time_s, t)
            x, y, z, w = run.base_quat_xyzw[b]
            data.qpos[:7] = [*run.base_xyz[b], w, x, y, z]  # MuJoCo's free joint: w first
            for address, column in zip(index.qpos_of_joint, columns, strict=True):
                if column >= 0 and np.isfinite(run.joint_positions[j, column]):
                    data.qpos[address] = run.joint_positions[j, column]
            mujoco.mj_kinematics(model, data)
            camera.lookat[:] = run.base_xyz[b]
            renderer.update_scene(data, camera)
            for chain in chains:
                for parent, child in itertools.pairwise(chain):
                    _add_capsule(renderer.scene, data.xpos[parent], data.xpos[child], params.leg_radius_m)
            frames.append(renderer.render().copy())
    return frames


LEG_RGBA = np.array([0.85, 0.85, 0.9, 1.0], dtype=np.float32)


def _leg_chains(model: mujoco.MjModel, robot: RobotModel) -> list[list[int]]:
    """Body ids from each leg's first body below the root down to its foot."""
    root = model.body_rootid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.config.foot_frames[
        robot.legs[0]])]
    chains = []
    for leg in robot.legs:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.config.foot_frames[leg])
        chain = [body]
        while model.body_parentid[chain[-1]] not in (root, 0):
            chain.append(int(model.body_parentid[chain[-1]]))
        chains.append(chain[::-1])
    return chains


def _add_capsule(scene: mujoco.MjvScene, start: np.ndarray, end: np.ndarray, radius_m: float) -> None:
    """One decorative capsule from ``start`` to ``end`` (m) in the scene, if it has room."""
    if scene.ngeom >= scene.maxgeom or np.linalg.norm(end - start) < 1e-6:
        return
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), LEG_RGBA)
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, radius_m, start, end)
    scene.ngeom += 1


def save_animation(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """An endlessly looping animated GIF (Pillow) of ``frames`` at ``fps``."""
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    images = [Image.fromarray(frame) for frame in frames]
    path = Path(path)
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000.0 / fps), loop=0,
                   optimize=False)
    return path
