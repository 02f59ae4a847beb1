"""bench/to.py's peer hand-off: the transition file holds what bench/peer_crocoddyl.py reads, and a missing
peer venv is said plainly."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rebar_planner.core.robot import RobotModel
from rebar_planner.core.status import TransitionStatus
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.solve import TransitionResult
from rebar_planner.core.trajectory import WholeBodyTrajectory

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))

from peer_transitions import (  # noqa: E402  (bench/ is not a package)
    PEER_VENV,
    PeerUnavailable,
    peer_python,
    run_peer,
    transition_record,
    transitions_document,
)

STEP_M = 0.05  # the synthetic transition's swing foot lands this far ahead of its lift-off
MOMENTUM = np.array([0.3, -0.1, 0.05, 0.01, 0.02, -0.01])  # a start that is not at rest: v0 must carry it


def synthetic_result(robot: RobotModel, params: TOParameters, swing: int) -> TransitionResult:
    """A solved transition standing still on the nominal stance, the swing foot landing STEP_M ahead."""
    knots = params.knots + 1
    q = robot.nominal_configuration(0.0, 0.0, 0.0)
    feet = np.repeat(robot.foot_positions(q)[None], knots, axis=0)
    feet[-1, swing, 0] += STEP_M
    momentum = np.zeros((knots, 6))
    momentum[0] = MOMENTUM
    trajectory = WholeBodyTrajectory(
        time_s=np.arange(knots) * params.dt_s, base_pose=np.repeat(q[None, :7], knots, axis=0),
        joint_positions=np.repeat(q[None, 7:], knots, axis=0), momentum=momentum,
        joint_velocities=np.zeros((knots, robot.nj)), contact_forces=np.zeros((knots, 4, 3)), foot_positions=feet,
        contact=np.ones((knots, 4), dtype=bool), joint_names=list(robot.joint_names))
    return TransitionResult(True, TransitionStatus.OK, 1.0, 0.5, trajectory, None, 5, 0.1, "ok", "ipopt")


@pytest.fixture(scope="module")
def document() -> dict:
    robot, params = RobotModel.from_yaml(), TOParameters()
    swing = 0
    records = [transition_record(robot, params, synthetic_result(robot, params, swing), robot.legs[swing], i, 0)
               for i in range(2)]
    return json.loads(json.dumps(transitions_document(robot, params, records)))  # as the peer reads it


def keys_read(source: str, name: str) -> set[str]:
    """The string keys ``source`` reads from the mapping named ``name`` (name["key"])."""
    return set(re.findall(rf'{name}\["(\w+)"\]', source))


def test_document_holds_every_key_the_peer_reads(document):
    source = (BENCH / "peer_crocoddyl.py").read_text()
    assert keys_read(source, "spec") <= set(document)
    assert keys_read(source, "self.w") <= set(document["peer"])
    for transition in document["transitions"]:
        assert keys_read(source, "transition") <= set(transition)


def test_document_shapes_and_numbers(document):
    robot, params = RobotModel.from_yaml(), TOParameters()
    assert Path(document["urdf_path"]).is_file()
    assert document["joint_names"] == list(robot.joint_names)
    assert (document["horizon_s"], document["knots"]) == (params.horizon_s, params.knots)
    for t in document["transitions"]:
        assert len(t["q0"]) == robot.nq and len(t["v0"]) == robot.nv
        assert np.asarray(t["stance_positions_m"]).shape == (3, 3) and len(t["stance_legs"]) == 3
        assert t["swing_leg"] not in t["stance_legs"]
        for key in ("lift_off_m", "landing_target_m", "apex_m"):
            assert len(t[key]) == 3
        assert params.support_knots < t["apex_knot"] < params.knots
        numbers = np.concatenate([np.ravel(t[k]) for k in ("q0", "v0", "stance_positions_m", "lift_off_m",
                                                           "landing_target_m", "apex_m")])
        assert np.all(np.isfinite(numbers))
        assert t["apex_m"][2] > max(t["lift_off_m"][2], t["landing_target_m"][2])  # the spline's knot nearest its apex
        assert np.isclose(t["landing_target_m"][0] - t["lift_off_m"][0], STEP_M)


def test_start_velocity_carries_the_momentum_with_standing_feet_still(document):
    robot = RobotModel.from_yaml()
    t = document["transitions"][0]
    q, v = np.asarray(t["q0"]), np.asarray(t["v0"])
    data = robot.model.createData()
    assert np.allclose(pin.computeCentroidalMap(robot.model, data, q) @ v, MOMENTUM, atol=1e-8)
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    for frame in robot.foot_frame_ids:  # the support phase: the swing foot stands too
        jacobian = pin.getFrameJacobian(robot.model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        assert np.allclose(jacobian @ v, 0.0, atol=1e-8)


def test_missing_peer_venv_says_how_to_make_it(tmp_path, document):
    with pytest.raises(PeerUnavailable, match=re.escape("scripts/peer_venv.sh")):
        peer_python(tmp_path / "no-venv")
    with pytest.raises(PeerUnavailable, match="no peer venv"):
        run_peer(document, tmp_path / "transitions.json", timeout_s=1.0, venv=tmp_path / "no-venv")


@pytest.mark.slow
@pytest.mark.skipif(not (PEER_VENV / "bin" / "python").exists(), reason="no .peer-venv (scripts/peer_venv.sh)")
def test_peer_solves_the_document(tmp_path, document):
    peer = run_peer(document, tmp_path / "transitions.json", timeout_s=300.0)
    assert set(peer["rows"]) == {"fddp", "fddp:warm", "csqp"}
    assert len(peer["rows"]["fddp"]) == len(document["transitions"]) and len(peer["rows"]["fddp:warm"]) == 1
    for row in peer["rows"].values():
        for record in row:
            assert record["time_s"] > 0.0 and np.isfinite(record["swing_error_m"])
