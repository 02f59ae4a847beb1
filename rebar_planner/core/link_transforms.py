"""The URDF's link tree as parent -> child transforms, from pinocchio (what robot_state_publisher sends on /tf).

Each link (pinocchio BODY frame) hangs below the link of its parent through one URDF joint: a moving joint
gives a transform that changes with the configuration (``/tf``), a fixed joint one that never does
(``/tf_static``). The root link follows the floating base: its transform is the base pose in the world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class LinkEdge:
    """One URDF joint between two links, by pinocchio frame index."""

    parent: str
    child: str
    parent_frame: int
    child_frame: int
    fixed: bool  # a fixed URDF joint: the transform never changes


def link_tree(model: pin.Model) -> tuple[str, list[LinkEdge]]:
    """The root link's name and every parent -> child link edge of ``model``'s URDF tree."""
    frames = model.frames
    root: str | None = None
    edges = []
    for index, frame in enumerate(frames):
        if frame.type != pin.FrameType.BODY:
            continue
        joint = frames[frame.parentFrame]  # the URDF joint that creates this link
        parent = frames[joint.parentFrame]
        if parent.type != pin.FrameType.BODY:  # below the universe through the floating base: the root link
            root = frame.name
            continue
        edges.append(LinkEdge(parent.name, frame.name, joint.parentFrame, index,
                              joint.type == pin.FrameType.FIXED_JOINT))
    if root is None:
        raise ValueError("the model has no root link below its floating base")
    return root, edges


def edge_transforms(model: pin.Model, data: pin.Data, q: np.ndarray,
                    edges: list[LinkEdge]) -> list[tuple[LinkEdge, pin.SE3]]:
    """The transform of each edge at configuration ``q`` (child pose in the parent link's frame, m)."""
    pin.framesForwardKinematics(model, data, q)
    return [(edge, data.oMf[edge.parent_frame].actInv(data.oMf[edge.child_frame])) for edge in edges]
