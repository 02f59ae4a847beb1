"""Peer of bench/to.py: crocoddyl FDDP and mim-solvers CSQP on the transitions our TO solved.

Runs in the peer venv (scripts/peer_venv.sh: crocoddyl 3.2.1, mim-solvers 0.3, pinocchio 4.0.0), not the
product's. Reads the JSON file bench/to.py writes (bench/peer_transitions.py) and builds, per transition,
one crawl step: floating-base rigid-body dynamics with 3D point contacts holding the stance feet (and the
swing foot through the support phase), time step T/N, state and torque regularisation, the swing foot's
position at mid-flight (the apex) and at the last knot (the landing target) as costs. The friction cone
is a cost (quadratic barrier) for FDDP and a hard inequality for CSQP. Solves each transition cold
(FDDP, CSQP) and warm (FDDP from its solution of the previous step of the same pass, shifted in space to
the new start), and prints one JSON object: per transition and solver the solve time, iterations,
convergence, swing-foot error at the last knot (m) and the largest friction-cone violation (N).

    .peer-venv/bin/python bench/peer_crocoddyl.py TRANSITIONS.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import crocoddyl  # before mim_solvers: its module needs the boost libraries crocoddyl loads
import mim_solvers
import numpy as np
import pinocchio as pin

CONE_FACETS = 4  # a pyramid, as our TO's


def load_model(spec: dict) -> pin.Model:
    """The Go1 of the project (its URDF, a free-flyer base), joints checked against bench/to.py's order."""
    model = pin.buildModelFromUrdf(spec["urdf_path"], pin.JointModelFreeFlyer())
    names = [model.names[i] for i in range(2, model.njoints)]
    if names != spec["joint_names"]:
        raise ValueError(f"joint order {names} differs from the transitions' {spec['joint_names']}")
    model.gravity.linear = np.array([0.0, 0.0, -spec["gravity_mps2"]])
    return model


class StepProblem:
    """Builds the crocoddyl shooting problem of one crawl step, friction as a cost or as a constraint."""

    def __init__(self, model: pin.Model, spec: dict) -> None:
        self.model, self.spec, self.w = model, spec, spec["peer"]
        self.state = crocoddyl.StateMultibody(model)
        self.actuation = crocoddyl.ActuationModelFloatingBase(self.state)
        self.nu = self.actuation.nu
        self.frames = {leg: model.getFrameId(name) for leg, name in spec["foot_frames"].items()}
        self.dt_s = spec["horizon_s"] / spec["knots"]

    def _contacts(self, feet: dict[str, np.ndarray]) -> crocoddyl.ContactModelMultiple:
        """3D point contacts holding each of ``feet`` at its world position (m)."""
        contacts = crocoddyl.ContactModelMultiple(self.state, self.nu)
        for leg, position in feet.items():
            contact = crocoddyl.ContactModel3D(self.state, self.frames[leg], np.asarray(position),
                                               pin.LOCAL_WORLD_ALIGNED, self.nu, np.asarray(self.w["contact_gains"]))
            contacts.addContact(f"{leg}_contact", contact)
        return contacts

    def _cone(self, min_force_n: float) -> crocoddyl.FrictionCone:
        """Pyramid inscribed in the cone about world z (bars are level), normal force at least ``min_force_n``."""
        return crocoddyl.FrictionCone(np.eye(3), self.spec["friction_coefficient"], CONE_FACETS, True, min_force_n)

    def _regularisation(self, costs: crocoddyl.CostModelSum, x_ref: np.ndarray, factor: float,
                        terminal: bool) -> None:
        """State regularisation (our TO's block weights, x ``factor``) and, on running knots, torque's."""
        weights = np.concatenate([np.full(3, self.w["base_position"]), np.full(3, self.w["base_orientation"]),
                                  np.full(self.model.nv - 6, self.w["joints"]), np.full(6, self.w["base_velocity"]),
                                  np.full(self.model.nv - 6, self.w["joint_velocity"])]) * factor
        residual = crocoddyl.ResidualModelState(self.state, x_ref, self.nu)
        costs.addCost("state", crocoddyl.CostModelResidual(
            self.state, crocoddyl.ActivationModelWeightedQuad(weights), residual), 1.0)
        if not terminal:
            costs.addCost("torque", crocoddyl.CostModelResidual(
                self.state, crocoddyl.ResidualModelControl(self.state, self.nu)), self.w["torque"])

    def _foot_target(self, costs: crocoddyl.CostModelSum, leg: str, target: np.ndarray, weight: float,
                     name: str) -> None:
        """A cost on the foot frame's distance from ``target`` (m)."""
        residual = crocoddyl.ResidualModelFrameTranslation(self.state, self.frames[leg], np.asarray(target), self.nu)
        costs.addCost(name, crocoddyl.CostModelResidual(self.state, residual), weight)

    def _knot(self, transition: dict, k: int, x_ref: np.ndarray, hard_friction: bool, terminal: bool):
        """Action model of knot k (the terminal one when ``terminal``)."""
        stance = dict(zip(transition["stance_legs"], transition["stance_positions_m"], strict=True))
        swing = transition["swing_leg"]
        feet = dict(stance)
        if not terminal and k < self.spec["support_knots"]:
            feet[swing] = transition["lift_off_m"]  # the support phase: it still stands and may push
        contacts = self._contacts(feet)
        costs = crocoddyl.CostModelSum(self.state, self.nu)
        self._regularisation(costs, x_ref, self.spec["terminal_weight_factor"] if terminal else 1.0, terminal)
        if terminal:
            self._foot_target(costs, swing, transition["landing_target_m"], self.w["landing"], "landing")
        elif k == transition["apex_knot"]:
            self._foot_target(costs, swing, transition["apex_m"], self.w["apex"], "apex")
        constraints = crocoddyl.ConstraintModelManager(self.state, self.nu)
        if not terminal:
            for leg in feet:
                cone = self._cone(self.spec["min_stance_force_n"] if leg != swing else 0.0)
                residual = crocoddyl.ResidualModelContactFrictionCone(self.state, self.frames[leg], cone, self.nu)
                if hard_friction:
                    constraints.addConstraint(f"{leg}_friction", crocoddyl.ConstraintModelResidual(
                        self.state, residual, cone.lb, cone.ub))
                else:
                    activation = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(cone.lb,
                                                                                                      cone.ub))
                    costs.addCost(f"{leg}_friction", crocoddyl.CostModelResidual(self.state, activation, residual),
                                  self.w["friction"])
        if hard_friction:
            dynamics = crocoddyl.DifferentialActionModelContactFwdDynamics(
                self.state, self.actuation, contacts, costs, constraints, 0.0, True)
        else:
            dynamics = crocoddyl.DifferentialActionModelContactFwdDynamics(
                self.state, self.actuation, contacts, costs, 0.0, True)
        return crocoddyl.IntegratedActionModelEuler(dynamics, 0.0 if terminal else self.dt_s)

    def build(self, transition: dict, hard_friction: bool) -> crocoddyl.ShootingProblem:
        """N running knots from the transition's start state and a terminal one with the landing cost."""
        x0 = np.concatenate([transition["q0"], transition["v0"]])
        x_ref = np.concatenate([transition["q0"], np.zeros(self.model.nv)])  # the start posture, at rest
        running = [self._knot(transition, k, x_ref, hard_friction, False) for k in range(self.spec["knots"])]
        problem = crocoddyl.ShootingProblem(x0, running, self._knot(transition, self.spec["knots"], x_ref,
                                                                    hard_friction, True))
        # crocoddyl evaluates the knots on one OpenMP thread per core by default; on a shared machine a
        # descheduled thread stalls the other at every barrier (solves 10-40x slower), and our TO uses one.
        problem.nthreads = self.spec["threads"]
        return problem


def contact_forces(problem: crocoddyl.ShootingProblem) -> list[np.ndarray]:
    """World-aligned force (n_contacts, 3) of each running knot's contacts after a solve (N)."""
    forces = []
    for data in problem.runningDatas:
        contacts = data.differential.multibody.contacts.contacts
        forces.append(np.array([contact.f.linear for contact in contacts.todict().values()]))
    return forces


def friction_violation_n(forces: list[np.ndarray], mu: float) -> float:
    """Largest excess of a contact force over the true cone |f_t| <= mu f_z (N); 0 inside it."""
    worst = 0.0
    for f in forces:
        excess = np.maximum(np.linalg.norm(f[:, :2], axis=1) - mu * f[:, 2], -f[:, 2])
        worst = max(worst, float(np.max(excess, initial=0.0)))
    return worst


def swing_error_m(model: pin.Model, transition: dict, frame_id: int, x_final: np.ndarray) -> float:
    """Distance of the swing foot from its landing target at the last knot (m)."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, x_final[:model.nq])
    return float(np.linalg.norm(data.oMf[frame_id].translation - np.asarray(transition["landing_target_m"])))


def make_solver(name: str, problem: crocoddyl.ShootingProblem, spec: dict):
    """FDDP (crocoddyl's defaults) or CSQP (mim-solvers' defaults, our TO's termination tolerance)."""
    if name == "csqp":
        solver = mim_solvers.SolverCSQP(problem)
        solver.termination_tolerance = spec["tolerance"]
        return solver
    return crocoddyl.SolverFDDP(problem)


def solve(builder: StepProblem, transition: dict, name: str, guess: tuple[list, list] | None) -> tuple[dict, tuple]:
    """One solve; ``time_s`` covers the solver's iterations, ``build_s`` the models' construction."""
    spec = builder.spec
    built = time.perf_counter()
    problem = builder.build(transition, hard_friction=name == "csqp")
    build_s = time.perf_counter() - built
    solver = make_solver(name, problem, spec)
    if guess is None:
        xs = [problem.x0] * (problem.T + 1)
        us = list(problem.quasiStatic(xs[:-1]))
    else:
        xs, us = guess
    started = time.perf_counter()
    converged = bool(solver.solve(xs, us, spec["max_iterations"], False))
    elapsed = time.perf_counter() - started
    # Copied at once: an element of mim-solvers' xs read on its own can be a dangling view.
    xs, us = [np.array(x) for x in solver.xs], [np.array(u) for u in solver.us]
    swing = builder.frames[transition["swing_leg"]]
    record = {"time_s": elapsed, "build_s": build_s, "iterations": int(solver.iter), "converged": converged,
              "swing_error_m": swing_error_m(builder.model, transition, swing, xs[-1]),
              "friction_violation_n": friction_violation_n(contact_forces(problem), spec["friction_coefficient"])}
    return record, (xs, us)


def shifted(solution: tuple[list, list], x0: np.ndarray) -> tuple[list, list]:
    """A previous step's solution moved so that it starts at ``x0``: base positions translated, xs[0] = x0."""
    xs, us = solution
    offset = x0[:3] - xs[0][:3]
    moved = [np.concatenate([x[:3] + offset, x[3:]]) for x in xs]
    moved[0] = np.array(x0)
    return moved, list(us)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("transitions", type=Path, help="JSON file written by bench/to.py --peer")
    args = parser.parse_args()
    spec = json.loads(args.transitions.read_text())
    model = load_model(spec)
    builder = StepProblem(model, spec)
    rows: dict[str, list[dict]] = {"fddp": [], "fddp:warm": [], "csqp": []}
    previous: dict[int, tuple[int, tuple]] = {}  # pass -> (index, FDDP solution) of the step solved last
    for transition in spec["transitions"]:
        tag = {"pass": transition["pass"], "index": transition["index"]}
        record, solution = solve(builder, transition, "fddp", None)
        rows["fddp"].append({**tag, **record})
        last = previous.get(transition["pass"])
        if last is not None and last[0] == transition["index"] - 1:
            x0 = np.concatenate([transition["q0"], transition["v0"]])
            warm, _ = solve(builder, transition, "fddp", shifted(last[1], x0))
            rows["fddp:warm"].append({**tag, **warm})
        previous[transition["pass"]] = (transition["index"], solution)
        rows["csqp"].append({**tag, **solve(builder, transition, "csqp", None)[0]})
    versions = {"crocoddyl": crocoddyl.__version__, "pinocchio": pin.__version__,
                "python": sys.version.split()[0]}
    print(json.dumps({"peer": "crocoddyl", "versions": versions, "rows": rows}))


if __name__ == "__main__":
    main()
