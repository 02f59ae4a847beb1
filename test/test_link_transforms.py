"""The URDF link tree from pinocchio: every link reachable from the root, edges that compose to the FK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rebar_planner.core.link_transforms import edge_transforms, link_tree
from rebar_planner.core.robot import RobotModel


@pytest.fixture(scope="module")
def robot():
    return RobotModel.from_yaml()


def test_every_link_hangs_below_the_root_once_and_joints_move_only_their_own_edges(robot):
    root, edges = link_tree(robot.model)
    links = {f.name for f in robot.model.frames if f.type == pin.FrameType.BODY}
    children = [e.child for e in edges]
    assert root == "base" and len(children) == len(set(children)) == len(links) - 1
    assert set(children) | {root} == links
    moving = {e.child for e in edges if not e.fixed}
    assert moving == {f"{leg}_{part}" for leg in robot.legs for part in ("hip", "thigh", "calf")}


def test_edges_from_the_root_to_each_foot_compose_to_the_forward_kinematics(robot):
    root, edges = link_tree(robot.model)
    parent_of = {e.child: e for e in edges}
    q = pin.randomConfiguration(robot.model, -np.ones(robot.model.nq), np.ones(robot.model.nq))
    q[3:7] /= np.linalg.norm(q[3:7])
    poses = {e.child: pose for e, pose in edge_transforms(robot.model, robot.model.createData(), q, edges)}
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    for foot in robot.config.foot_frames.values():
        chain, link = pin.SE3.Identity(), foot
        while link != root:
            chain = poses[link] * chain
            link = parent_of[link].parent
        world = pin.XYZQUATToSE3(q[0:7]) * chain
        expected = data.oMf[robot.model.getFrameId(foot)]
        assert np.allclose(world.homogeneous, expected.homogeneous, atol=1e-9), foot
