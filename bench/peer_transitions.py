"""The transitions bench/to.py hands to its crocoddyl peer (bench/peer_crocoddyl.py), and the call into it.

The peer runs in its own venv (.peer-venv, scripts/peer_venv.sh: other pinned pinocchio), so it gets the
transitions as a JSON file: the project's Go1 URDF and joint order, and per transition the start state
our TO started from (q and a velocity v that carries its centroidal momentum with the standing feet
still), the stance feet's world positions, the swing foot's lift-off point, mid-flight apex and landing
point (where our TO landed it), T, N, the support phase, the friction coefficient and the peer's weights.
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.desired import swing_spline
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.solve import TransitionResult

REPO = Path(__file__).resolve().parents[1]
PEER_VENV = REPO / ".peer-venv"
PEER_SCRIPT = Path(__file__).resolve().with_name("peer_crocoddyl.py")
FORMAT_VERSION = 1
# Weights of the peer's costs that have no counterpart in our TO (its input is joint torque, ours foot
# forces and joint velocities), in the ratios of crocoddyl's quadruped gait example (a foot target far
# above the regularisation, the friction barrier level with it); the state regularisation is ours.
TORQUE_WEIGHT = 1e-2
LANDING_WEIGHT = 1e5
APEX_WEIGHT = 1e3
FRICTION_WEIGHT = 1.0
CONTACT_GAINS = (0.0, 50.0)  # Baumgarte gains of the contacts (crocoddyl's example)


class PeerUnavailable(RuntimeError):
    """The peer venv is missing or its run failed."""


@dataclass(frozen=True)
class PeerWeights:
    """Cost weights of the peer's step: state regularisation from our TO's, the rest crocoddyl-style."""

    base_position: float
    base_orientation: float
    joints: float
    base_velocity: float
    joint_velocity: float
    torque: float = TORQUE_WEIGHT
    landing: float = LANDING_WEIGHT
    apex: float = APEX_WEIGHT
    friction: float = FRICTION_WEIGHT
    contact_gains: tuple[float, float] = CONTACT_GAINS

    @classmethod
    def from_parameters(cls, p: TOParameters) -> PeerWeights:
        return cls(p.weight_base_position, p.weight_base_orientation, p.weight_joints, p.weight_momentum,
                   p.weight_joint_velocity)


def velocity_from_momentum(robot: RobotModel, q: np.ndarray, h: np.ndarray, standing: list[int]) -> np.ndarray:
    """Generalised velocity (nv) with centroidal momentum ``h`` and the ``standing`` feet still (least norm)."""
    data = robot.model.createData()
    centroidal = pin.computeCentroidalMap(robot.model, data, q)
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    rows = [pin.getFrameJacobian(robot.model, data, robot.foot_frame_ids[leg], pin.LOCAL_WORLD_ALIGNED)[:3]
            for leg in standing]
    A = np.vstack([centroidal, *rows])
    b = np.concatenate([h, np.zeros(3 * len(standing))])
    return np.linalg.lstsq(A, b, rcond=None)[0]


def transition_record(robot: RobotModel, params: TOParameters, result: TransitionResult, swing_leg: str,
                      index: int, pass_index: int) -> dict:
    """What the peer needs of one transition our TO solved: its start state, footholds and landing."""
    traj = result.trajectory
    if traj is None:
        raise ValueError("a transition without a trajectory (a failed solve) has nothing to hand the peer")
    legs = list(robot.legs)
    swing = legs.index(swing_leg)
    stance = [i for i in range(len(legs)) if i != swing]
    q0 = np.concatenate([traj.base_pose[0], traj.joint_positions[0]])
    h0 = traj.momentum[0]
    standing = stance + ([swing] if params.support_knots > 0 else [])
    lift_off, landing = traj.foot_positions[0, swing], traj.foot_positions[-1, swing]
    flight_knots = params.knots - params.support_knots
    apex = swing_spline(lift_off, landing, params.swing_apex_height_m, flight_knots,
                        params.approach_knots)[flight_knots // 2]
    return {
        "pass": pass_index, "index": index,
        "q0": q0.tolist(), "v0": velocity_from_momentum(robot, q0, h0, standing).tolist(), "h0": h0.tolist(),
        "stance_legs": [legs[i] for i in stance], "stance_positions_m": traj.foot_positions[0, stance].tolist(),
        "swing_leg": swing_leg, "lift_off_m": lift_off.tolist(), "landing_target_m": landing.tolist(),
        "apex_knot": params.support_knots + flight_knots // 2, "apex_m": apex.tolist(),
        "ours": {"solver": result.solver, "time_s": result.solve_time_s, "iterations": result.iterations},
    }


def transitions_document(robot: RobotModel, params: TOParameters, records: list[dict], threads: int = 1) -> dict:
    """The whole file: the robot, the horizon and model settings, the peer's weights and threads (crocoddyl
    evaluates knots in parallel; our TO solves on one thread), and the transitions."""
    return {
        "threads": threads,
        "version": FORMAT_VERSION, "urdf_path": str(robot.config.urdf_path), "joint_names": list(robot.joint_names),
        "foot_frames": dict(robot.config.foot_frames), "horizon_s": params.horizon_s, "knots": params.knots,
        "support_knots": params.support_knots, "friction_coefficient": params.friction_coefficient,
        "min_stance_force_n": params.min_stance_force_n, "gravity_mps2": params.gravity_mps2,
        "terminal_weight_factor": params.terminal_weight_factor, "max_iterations": params.max_iterations,
        "tolerance": params.tolerance, "peer": asdict(PeerWeights.from_parameters(params)), "transitions": records,
    }


def peer_python(venv: Path = PEER_VENV) -> Path:
    """The peer venv's python; PeerUnavailable with how to make it when it is not there."""
    python = venv / "bin" / "python"
    if not python.exists():
        raise PeerUnavailable(f"no peer venv at {venv}: make it with scripts/peer_venv.sh "
                              "(crocoddyl 3.2.1, mim-solvers 0.3, pinocchio 4.0.0 from requirements/peer.txt)")
    return python


def run_peer(document: dict, path: Path, timeout_s: float, venv: Path = PEER_VENV) -> dict:
    """Write ``document`` to ``path``, run bench/peer_crocoddyl.py on it in the peer venv, return its JSON."""
    python = peer_python(venv)
    path.write_text(json.dumps(document))
    try:
        done = subprocess.run([str(python), str(PEER_SCRIPT), str(path)], capture_output=True, text=True,
                              timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        raise PeerUnavailable(f"the peer ran past {timeout_s:.0f} s") from None
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
        raise PeerUnavailable(f"the peer exited with {done.returncode}: {' | '.join(tail)}")
    return json.loads(done.stdout.strip().splitlines()[-1])
