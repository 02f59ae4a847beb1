"""The hierarchical planner of one grid: mode-graph search with experience, then TO per transition.

Ties the discrete planner (paper section IV-B) to the trial loop (section VI): it holds the
mode graph of a grid, searches it with the experience's edge weights, and keeps each
transition request consistent with where the feet really are (the TO may move a landing
foot along its bar, so later modes take the coparameters of the state they start from).
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rebar_planner.core.accumulate import EdgeWeight, TransitionOutcome, TransitionSolver, Trial
from rebar_planner.core.balance import polygon_centroid
from rebar_planner.core.experience import mode_from_dict, mode_to_dict
from rebar_planner.core.experience_store import StoredPlan
from rebar_planner.core.geometry import stance_yaw
from rebar_planner.core.grid import Pose2D, RebarGrid
from rebar_planner.core.mode_graph import ModeGraph
from rebar_planner.core.modes import Foothold, Lead, Mode, stance_footholds
from rebar_planner.core.projection import ProjectionParameters, project_to_contacts
from rebar_planner.core.reachability import ReachabilityModel
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.search import DiscretePlannerParameters, SearchResult, search_lead
from rebar_planner.core.trajectory import WholeBodyTrajectory


class StartStateError(ValueError):
    """The robot cannot stand on the start footholds (contact projection failed)."""


@dataclass
class GridPlanner:
    """Mode graph, search and TO-state bookkeeping for one grid and robot."""

    grid: RebarGrid
    robot: RobotModel
    params: DiscretePlannerParameters
    reachability: ReachabilityModel
    start_pose: Pose2D | None = None
    goal_pose: Pose2D | None = None
    start_footholds: tuple[Foothold, ...] | None = None  # the robot's stance to plan from, overriding start_pose

    def __post_init__(self) -> None:
        self.graph = ModeGraph.for_robot(self.grid, self.robot, self.reachability, self.params.mode_graph,
                                         start_pose=self.start_pose, goal_pose=self.goal_pose,
                                         start_footholds=self.start_footholds)
        self.last_search: SearchResult | None = None

    def search(self, edge_weight: EdgeWeight, torso_path_xy: np.ndarray | None) -> SearchResult:
        """One A* search for a lead (raises GoalUnreachable, a ValueError, when there is none)."""
        self.last_search = search_lead(self.graph, self.params.search, edge_weight=edge_weight,
                                       torso_path=torso_path_xy)
        return self.last_search

    def lead_search(self, torso_path_xy: np.ndarray | None):
        """The ``search(grid, edge_weight, use_torso_path) -> Lead`` callable of the trial loop."""
        def search(grid: RebarGrid, edge_weight: EdgeWeight, use_torso_path: bool) -> Lead:
            if grid is not self.grid:
                raise ValueError("the planner was built for another grid")
            return self.search(edge_weight, torso_path_xy if use_torso_path else None).lead
        return search

    def nominal_coms(self) -> list[np.ndarray]:
        """Nominal CoM of each mode of the last lead, m."""
        if self.last_search is None:
            return []
        return [self.graph.com(node) for node in self.last_search.path]

    def foot_targets(self, footholds: tuple[Foothold, ...]) -> dict[str, np.ndarray]:
        """Foot-frame targets (sphere centres, m) of footholds on their bars."""
        return {f.leg: self.robot.foot_target_above_bar(self.grid.point_on_bar(f.bar_id, f.coparameter),
                                                        self.grid.bar(f.bar_id).diameter_m) for f in footholds}

    def start_state(self, lead: Lead, projection: ProjectionParameters | None = None) -> np.ndarray:
        """TO state [q, h] standing still on the lead's four start footholds (contact projection),
        with the CoM over the centroid of the first swing's support triangle (ready to lift)."""
        targets = self.foot_targets(lead.start_footholds)
        feet = np.array([targets[leg] for leg in self.robot.legs])
        base_xy = feet[:, :2].mean(axis=0)
        yaw = stance_yaw(feet)
        q0 = self.robot.nominal_configuration(base_xy[0], base_xy[1], yaw, ground_z=float(feet[:, 2].mean())
                                              - self.robot.config.foot_radius_m)
        support = np.array([targets[leg] for leg in lead.modes[0].family.stance_legs])[:, :2]
        result = project_to_contacts(self.robot, q0, targets, params=projection or ProjectionParameters(),
                                     com_xy=polygon_centroid(support)[0])
        if not result.success:
            raise StartStateError(f"cannot stand on the start footholds: {result.message}")
        return np.concatenate([result.configuration, np.zeros(6)])

    def aligned(self, mode: Mode, state: np.ndarray | None) -> Mode:
        """``mode`` with each stance coparameter taken from where that foot is in ``state``."""
        if state is None:
            return mode
        feet = self.robot.foot_positions(np.asarray(state[:self.robot.nq], dtype=float))
        legs = list(self.robot.legs)
        chis = []
        for (leg, bar_id), chi in zip(mode.family.stance, mode.coparameters, strict=True):
            bar = self.grid.bar(bar_id)
            lifted = feet[legs.index(leg)] - (self.robot.foot_target_above_bar(bar.start, bar.diameter_m) - bar.start)
            measured = bar.closest_coparameter(lifted)
            chis.append(measured if bar.distance_to(lifted) < 0.01 else chi)  # a foot in the air keeps its plan
        return Mode(mode.family, tuple(chis))

    def executed_lead(self, lead: Lead, segments: list) -> Lead:
        """``lead`` with each landed foot at the coparameter where the solved segments put it.

        The TO chooses each landing coparameter, so the searched modes are only where the
        feet were meant to go. A foot that lands at the end of segment i keeps the
        coparameter measured there in every later mode it stands in (mode 0 stands on the
        lead's start footholds, where the start state was projected).
        """
        if len(segments) != len(lead.modes) - 1:
            raise ValueError(f"{len(lead.modes)} modes need {len(lead.modes) - 1} segments, got {len(segments)}")
        if not segments:
            return lead
        modes = [lead.modes[0]]  # the start state stands on the lead's start footholds
        for mode, segment in zip(lead.modes[1:], segments, strict=True):
            landed = modes[-1].family.swing_leg
            end = np.concatenate([segment.base_pose[-1], segment.joint_positions[-1]])
            measured = self.aligned(mode, end)
            previous = dict(zip(modes[-1].family.stance_legs, modes[-1].coparameters, strict=True))
            modes.append(Mode(mode.family, tuple(
                measured.coparameter_of(leg) if leg == landed else previous[leg] for leg in mode.family.stance_legs)))
        return Lead(lead.start_footholds, tuple(modes), lead.cost)

    def plan_query(self, use_torso_path: bool) -> str:
        """Which planning request a stored plan answers: start pose (mm, mrad) or, when planned from given
        footholds, each foot's bar and place along it (mm); goal pose and torso-path use."""
        footholds = self.graph.start_footholds if self.start_footholds is not None else None
        return plan_query(self.start_pose or self.grid.start, self.goal_pose or self.grid.goal, use_torso_path,
                          footholds, self.grid)

    def stored_plan(self, trial: Trial, use_torso_path: bool) -> StoredPlan:
        """What the experience store keeps of a trial that reached the goal (call right after its search)."""
        lead = self.executed_lead(trial.lead, trial.segments)
        document = {"cost": float(lead.cost),
                    "start_footholds": [[f.leg, int(f.bar_id), float(f.coparameter)] for f in lead.start_footholds],
                    "modes": [mode_to_dict(m) for m in lead.modes],
                    "nominal_coms": [np.asarray(c, dtype=float).tolist() for c in self.nominal_coms()]}
        buffer = io.BytesIO()
        WholeBodyTrajectory.concatenate(trial.segments).save_npz(buffer)
        return StoredPlan(self.plan_query(use_torso_path), float(trial.record.path_cost), document,
                          buffer.getvalue())

    def consistent_solver(self, solve: TransitionSolver) -> TransitionSolver:
        """Wrap a solver so each request's stance coparameters match the state it starts from."""
        def solve_aligned(source: Mode, destination: Mode, state: np.ndarray | None) -> TransitionOutcome:
            aligned_source = self.aligned(source, state)
            kept = {leg: chi for (leg, _), chi in zip(aligned_source.family.stance, aligned_source.coparameters,
                                                      strict=True)}
            aligned_destination = Mode(destination.family, tuple(
                kept.get(leg, chi) for (leg, _), chi in zip(destination.family.stance, destination.coparameters,
                                                             strict=True)))
            return solve(aligned_source, aligned_destination, state)
        return solve_aligned


def plan_query(start: Pose2D, goal: Pose2D, use_torso_path: bool,
               start_footholds: tuple[Foothold, ...] | None = None, grid: RebarGrid | None = None) -> str:
    """The stored-plan query of a request (without a planner): from ``start`` (rounded to mm, mrad) or, given
    ``start_footholds`` on ``grid``'s bars, from each foot's bar and place along it (mm); to ``goal``."""
    query: dict = {"goal": [round(goal.x, 3), round(goal.y, 3), round(goal.yaw, 3)],
                   "torso_path": bool(use_torso_path)}
    if start_footholds is None:
        query["start"] = [round(start.x, 3), round(start.y, 3), round(start.yaw, 3)]
    else:
        query["start_footholds"] = [[f.leg, int(f.bar_id), round(f.coparameter * grid.bar(f.bar_id).length_m, 3)]
                                    for f in stance_footholds(start_footholds)]
    return json.dumps(query, sort_keys=True)


def default_experience_db() -> Path:
    """Where experience lives unless told otherwise (survives restarts)."""
    return Path("~/.local/share/rebar_planner/experience.sqlite").expanduser()


def plan_from_store(stored: StoredPlan) -> tuple[Lead, list[np.ndarray], WholeBodyTrajectory]:
    """The lead, its modes' nominal CoMs (m) and the trajectory of a stored plan."""
    document = stored.lead
    lead = Lead(tuple(Foothold(str(leg), int(bar), float(chi)) for leg, bar, chi in document["start_footholds"]),
                tuple(mode_from_dict(m) for m in document["modes"]), float(document["cost"]))
    coms = [np.asarray(c, dtype=float) for c in document.get("nominal_coms", [])]
    return lead, coms, WholeBodyTrajectory.load_npz(io.BytesIO(stored.trajectory))
