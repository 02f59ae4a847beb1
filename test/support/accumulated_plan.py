"""Write the first goal-reaching plan of an in-process experience accumulation (test data).

The same core pieces the contact_planner node runs (GridPlanner's lead search, TransitionSolver,
ExperienceAccumulator), in one process and without a store; TO seeds ``1000 * seed + n``. It
wrote test/data/plans/case1_seed<S> (S = 0, 3):

    .venv/bin/python -m test.support.accumulated_plan --grid case1 --seed S --out test/data/plans/case1_seedS
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml

from rebar_planner.core.accumulate import AccumulateParameters, ExperienceAccumulator, TransitionOutcome
from rebar_planner.core.experience import Experience, ExperienceParameters
from rebar_planner.core.grid import load_grid
from rebar_planner.core.planning import GridPlanner
from rebar_planner.core.reachability import load_or_fit_reachability
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.search import load_search_parameters
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.solve import TransitionSolver
from rebar_planner.core.torso import plan_torso_path
from rebar_planner.core.trajectory import WholeBodyTrajectory

CONFIG = Path(__file__).resolve().parents[2] / "config"


def accumulated_plan(grid_name: str, seed: int, trials: int, to_changes: dict | None = None
                     ) -> tuple[dict, WholeBodyTrajectory] | None:
    """plan.json's document and the trajectory of the first trial that reaches the goal (None: none did);
    ``to_changes`` override TO parameters of config/params/to_server.yaml."""
    robot, grid = RobotModel.from_yaml(), load_grid(CONFIG / "grids" / f"{grid_name}.yaml")
    params = load_search_parameters()
    planner = GridPlanner(grid, robot, params, load_or_fit_reachability(robot, params.reachability))
    experience = Experience.for_grid(grid, ExperienceParameters.from_yaml(CONFIG / "params" / "contact_planner.yaml"),
                                     robot.nominal_foot_offsets)
    to = TOParameters.from_yaml(CONFIG / "params" / "to_server.yaml")
    to = to.replace(**{k: type(getattr(to, k))(v) for k, v in (to_changes or {}).items()})
    solver = TransitionSolver(robot, to)
    count = [1000 * seed]

    def solve(source, destination, state):
        count[0] += 1
        r = solver.solve(grid, source, destination, state, seed=count[0])
        return TransitionOutcome(r.success, r.cost if r.success else float("inf"), r.solve_time_s, r.final_state,
                                 r.trajectory, r.message)

    aligned = planner.consistent_solver(solve)

    def first_state_then(source, destination, state):
        return aligned(source, destination, planner.start_state(planner.last_search.lead) if state is None else state)

    accumulator = ExperienceAccumulator(grid, experience, planner.lead_search(plan_torso_path(grid).points_xy),
                                        first_state_then, AccumulateParameters(cost_max=to.cost_max))
    for index in range(trials):
        trial = accumulator.run_trial(index)
        print(f"trial {index}: {trial.record.message}", flush=True)
        if trial.record.reached_goal:
            lead = planner.executed_lead(trial.lead, trial.segments)

            def foothold(leg: str, bar_id: int, chi: float) -> dict:
                return {"leg": leg, "bar_id": bar_id, "coparameter": chi}

            document = {
                "grid_fingerprint": grid.fingerprint(), "trial": index, "seed": seed,
                "start_footholds": [foothold(f.leg, f.bar_id, f.coparameter) for f in lead.start_footholds],
                "modes": [{"swing_leg": m.family.swing_leg,
                           "stance": [foothold(leg, bar, chi) for (leg, bar), chi in zip(m.family.stance,
                                                                                         m.coparameters, strict=True)]}
                          for m in lead.modes]}
            return document, WholeBodyTrajectory.concatenate(trial.segments)
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", default="case1")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=15)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--to", nargs="*", default=[], metavar="NAME=VALUE", help="TO parameters to override")
    args = parser.parse_args()
    changes = {name: yaml.safe_load(value) for name, value in (item.split("=", 1) for item in args.to)}
    found = accumulated_plan(args.grid, args.seed, args.trials, changes)
    if found is None:
        raise SystemExit(f"no trial of {args.trials} reached the goal")
    document, trajectory = found
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "plan.json").write_text(json.dumps(document, indent=1))
    trajectory.save_npz(args.out / "trajectory.npz")


if __name__ == "__main__":
    main()
