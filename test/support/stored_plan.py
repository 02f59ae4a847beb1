"""An experience store that already holds a plan, in seconds: a written test plan committed as a trial.

test/data/plans/case1_seed<S> (an in-process accumulation's first goal-reaching trial, see
accumulated_plan.py) goes into the store as the plan of trial 0 of run ``seeded``, with one
attempt per transition, exactly as the contact planner keeps a goal-reaching trial. A
PlanTraversal between the grid's start and goal is then answered from the store.
"""

from __future__ import annotations

import io
from pathlib import Path

from rebar_planner.core.experience import mode_to_dict
from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore, StoredPlan
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.plan_check import read_plan
from rebar_planner.core.planning import plan_query

PLANS = Path(__file__).resolve().parents[1] / "data" / "plans"
ROBOT = "go1"  # config/robot/go1.yaml's name, the contact planner's ExperienceKey robot
COST_PER_TRANSITION = 1.0  # J the seeded attempts record


def seed_store(db: Path, grid: RebarGrid, plan: str = "case1_seed0", use_torso_path: bool = True,
               run: str = "seeded") -> ExperienceKey:
    """Commit ``plan`` (a test/data/plans directory) to the store at ``db`` as trial 0 of ``run``; returns the key."""
    written = read_plan(PLANS / plan)
    if written.grid_fingerprint != grid.fingerprint():
        raise ValueError(f"{plan} was planned on another grid than {grid.name!r}")
    key = ExperienceKey.of(ROBOT, grid)
    attempts = [(a, b, COST_PER_TRANSITION) for a, b in zip(written.modes[:-1], written.modes[1:], strict=True)]
    buffer = io.BytesIO()
    written.trajectory.save_npz(buffer)
    document = {"cost": COST_PER_TRANSITION * len(attempts),
                "start_footholds": [[f.leg, int(f.bar_id), float(f.coparameter)] for f in written.start_footholds],
                "modes": [mode_to_dict(m) for m in written.modes]}
    stored = StoredPlan(plan_query(grid.start, grid.goal, use_torso_path), document["cost"], document,
                        buffer.getvalue())
    record = {"index": 0, "reached_goal": True, "path_cost": document["cost"], "lead_length": len(attempts),
              "end": "goal", "message": f"seeded from test/data/plans/{plan}"}
    with ExperienceStore(db) as store:
        store.record_trial(key, run, record, attempts, stored)
    return key
