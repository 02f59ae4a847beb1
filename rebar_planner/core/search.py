"""A* over the mode transition graph: the lead search (paper section IV-B).

Edge weight (paper eq. 6) between modes xi_i and xi_i+1:

    dc = w_D * D(chi_i, chi_i+1) + w_d * d_CoM(xi_i, xi_i+1) + w_tau * d_tau(xi_i, xi_i+1)

with ``D >= 0`` the experience distribution of the edge's family pair (a vectorised
callable, uniform 0.01 by default), ``d_CoM`` the distance between the modes' nominal CoMs
and ``d_tau`` the mean xy distance of the two nominal CoMs from a torso path (off without
a path).

Heuristic: ``h(xi) = w_d * max(0, |c_xy(xi) - c_goal_xy| - goal_tolerance)``. Admissible:
any path from xi to a goal mode xi_g costs at least ``w_d * sum d_CoM >= w_d * |c(xi) - c(xi_g)|``
(triangle inequality, the other terms are >= 0), and a goal mode's CoM is within the
tolerance of the goal CoM, so ``|c(xi) - c(xi_g)| >= |c_xy(xi) - c_goal_xy| - tolerance``. It is
also consistent (``h(a) <= dc(a, b) + h(b)``, for the same reason), so with a closed set no
mode is expanded twice and the first goal mode expanded ends an optimal lead. The paper's
``w_d * d_CoM(xi, goal)`` without the tolerance would overestimate near the goal.

With a torso path the plain heuristic ignores the deviation term and the search floods the
region between the straight line and the path. :class:`TorsoCostToGo` adds a lower bound
of that term: every transition moves the CoM at most ``L = max_com_step_m``, and along an
edge of length ``l <= L`` the deviation ``delta`` is 1-Lipschitz, so the edge costs at least
``integral of (w_d + w_tau * max(0, delta(x) - L/2) / L) ds`` along it. The least such
integral to the goal region is computed on a grid (Dijkstra, scipy) and scaled down by the
8-connected grid's worst-case length overestimate, with a one-cell correction. That bound
is admissible up to the grid's resolution; exact A* (``heuristic_weight = 1``) is proven
for the plain heuristic.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from rebar_planner.core.geometry import point_segment_distance
from rebar_planner.core.mode_graph import ModeGraph, ModeGraphParameters, ModeNode, Successors
from rebar_planner.core.modes import Lead, ModeFamily
from rebar_planner.core.params_doc import param
from rebar_planner.core.params_file import parameters_from_mapping, read_ros_parameters
from rebar_planner.core.reachability import ReachabilityParameters

EdgeWeight = Callable[[ModeFamily, ModeFamily, np.ndarray, np.ndarray], np.ndarray]
"""``D(source_family, destination_family, chi_source (n, 3), chi_destination (n, 3)) -> (n,) >= 0``."""

UNIFORM_PRIOR = 0.01  # the paper's initial experience distribution


class GoalUnreachable(ValueError):
    """No lead from the start mode reaches the goal."""


class SearchBudgetExceeded(GoalUnreachable):
    """The node or time budget ran out before a lead was found."""


@dataclass(frozen=True)
class SearchParameters:
    """Edge weights and budgets (config/params/contact_planner.yaml, group ``search``)."""

    # ours (the paper gives none): D reaches ~1 after failures
    w_D: float = param(0.2, "weight of the experience distribution D (eq. 6)", low=0.0, live=True)  # noqa: N815
    w_d: float = param(1.0, "weight of the CoM distance, per m (eq. 6)", low=0.0, live=True)
    w_tau: float = param(1.0, "weight of the deviation from the torso path, per m (eq. 6)", low=0.0, live=True)
    # epsilon >= 1 inflates h: lead cost <= epsilon * optimal. 1 is the paper's exact A*, which on
    # the full case grids expands 10^4+ modes (the D and torso terms are not in h); 2.5 finds a lead
    # in tens of expansions.
    heuristic_weight: float = param(3.0, "epsilon: lead cost <= epsilon * optimal; 1 = exact A*", low=1.0, live=True)
    field_resolution_m: float = param(0.025, "cell size of the torso cost-to-go grid, m", low=0.0, live=True)
    max_expansions: int = param(50000, "A* expansions before the search gives up", low=1, live=True)
    time_budget_s: float = param(10.0, "A* time budget, s", low=0.0, live=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> SearchParameters:
        """Build from a mapping (validated); a key that is not a field is an error naming it."""
        return parameters_from_mapping(cls, data)

    def validate(self) -> None:
        for name in ("w_D", "w_d", "w_tau"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"search.{name} must be a finite number >= 0, got {value!r}")
        if not (math.isfinite(self.heuristic_weight) and self.heuristic_weight >= 1.0):
            raise ValueError(f"search.heuristic_weight must be >= 1, got {self.heuristic_weight!r}")
        if not (math.isfinite(self.field_resolution_m) and self.field_resolution_m > 0.0):
            raise ValueError(f"search.field_resolution_m must be positive, got {self.field_resolution_m!r}")
        if not (isinstance(self.max_expansions, int) and self.max_expansions > 0):
            raise ValueError(f"search.max_expansions must be a positive integer, got {self.max_expansions!r}")
        if not (self.time_budget_s > 0.0):
            raise ValueError(f"search.time_budget_s must be positive, got {self.time_budget_s!r}")


@dataclass(frozen=True)
class DiscretePlannerParameters:
    """The three discrete-planner groups of config/params/contact_planner.yaml."""

    reachability: ReachabilityParameters
    mode_graph: ModeGraphParameters
    search: SearchParameters


def default_search_file() -> Path:
    """config/params/contact_planner.yaml of the source tree or the installed share directory."""
    from rebar_planner.paths import config_path

    return config_path("params", "contact_planner.yaml")


def load_search_parameters(path: str | Path | None = None) -> DiscretePlannerParameters:
    """The ``reachability``, ``mode_graph`` and ``search`` groups of the contact planner's parameter file
    (config/params/contact_planner.yaml, the file its node takes)."""
    path = Path(path) if path is not None else default_search_file()
    data = read_ros_parameters(path)
    try:
        return DiscretePlannerParameters(
            parameters_from_mapping(ReachabilityParameters, data.get("reachability"), "reachability."),
            ModeGraphParameters.from_dict(data.get("mode_graph")),
            parameters_from_mapping(SearchParameters, data.get("search"), "search."),
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


def uniform_edge_weight(value: float = UNIFORM_PRIOR) -> EdgeWeight:
    """The prior ``D = value`` on every transition."""
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"uniform edge weight must be finite and >= 0, got {value}")

    def weight(src: ModeFamily, dst: ModeFamily, chi_src: np.ndarray, chi_dst: np.ndarray) -> np.ndarray:
        return np.full(len(chi_src), value)

    return weight


def distance_to_polyline(points_xy: np.ndarray, path_xy: np.ndarray) -> np.ndarray:
    """Distance (n,) from points (n, 2) to the polyline (M, 2), m."""
    points_xy = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    path_xy = np.asarray(path_xy, dtype=float)
    if len(path_xy) == 1:
        return np.linalg.norm(points_xy - path_xy[0], axis=1)
    return point_segment_distance(points_xy[:, None, :], path_xy[:-1], path_xy[1:]).min(axis=1)


def _resample_polyline(path_xy: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points along the polyline (M, 2), consecutive ones at most ``spacing_m`` apart."""
    if len(path_xy) == 1:
        return path_xy.copy()
    pieces = [path_xy[:1]]
    for a, b in itertools.pairwise(path_xy):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing_m))
        pieces.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.concatenate(pieces)


_OCTILE_OVERESTIMATE = 1.0 / math.cos(math.pi / 8.0)  # 8-connected grid path length / Euclidean, at most


class TorsoCostToGo:
    """Lower bound of the cost to go with the torso deviation term (see the module docstring)."""

    def __init__(self, goal_xy: np.ndarray, tolerance_m: float, torso_path: np.ndarray,
                 bounds: tuple[np.ndarray, np.ndarray], w_d: float, w_tau: float, max_step_m: float,
                 resolution_m: float) -> None:
        lo, hi = bounds
        pad = max_step_m
        self.origin = np.asarray(lo, dtype=float) - pad
        self.resolution = resolution_m
        shape = tuple(int(v) for v in np.ceil((np.asarray(hi) + pad - self.origin) / resolution_m) + 1)
        ix, iy = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
        cells = self.origin + resolution_m * np.column_stack([ix.ravel(), iy.ravel()])
        half_diagonal = resolution_m * math.sqrt(0.5)
        # Deviation of every cell from the path, from the path resampled every `spacing`
        # (a KD-tree query); the true distance is at most spacing / 2 smaller.
        spacing = 0.25 * resolution_m
        dense = _resample_polyline(torso_path, spacing)
        delta = np.maximum(cKDTree(dense).query(cells)[0] - 0.5 * spacing, 0.0)
        integrand_low = w_d + w_tau * np.maximum(delta - half_diagonal - 0.5 * max_step_m, 0.0) / max_step_m
        integrand_high = w_d + w_tau * np.maximum(delta + half_diagonal - 0.5 * max_step_m, 0.0) / max_step_m
        index = np.arange(cells.shape[0]).reshape(shape)
        rows, cols, weights = [], [], []
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
            a = index[max(0, -dx):shape[0] - max(0, dx), max(0, -dy):shape[1] - max(0, dy)].ravel()
            b = index[max(0, dx):shape[0] - max(0, -dx) or None, max(0, dy):shape[1] - max(0, -dy) or None].ravel()
            rows.append(a)
            cols.append(b)
            weights.append(math.hypot(dx, dy) * resolution_m * np.minimum(integrand_low[a], integrand_low[b]))
        graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(cells.shape[0],) * 2).tocsr()
        sources = np.flatnonzero(np.linalg.norm(cells - goal_xy, axis=1) <= tolerance_m + half_diagonal)
        if len(sources) == 0:
            sources = np.array([int(np.argmin(np.linalg.norm(cells - goal_xy, axis=1)))])
        cost = dijkstra(graph, directed=False, indices=sources, min_only=True)
        bound = cost / _OCTILE_OVERESTIMATE - 2.0 * half_diagonal * integrand_high
        self.shape = shape
        self.values = np.where(np.isfinite(bound), np.maximum(bound, 0.0), 0.0).reshape(shape)

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        """Lower bound (n,) for CoM positions xy (n, 2); 0 outside the grid."""
        ij = np.rint((xy - self.origin) / self.resolution).astype(int)
        inside = np.all((ij >= 0) & (ij < np.array(self.shape)), axis=1)
        out = np.zeros(len(xy))
        out[inside] = self.values[ij[inside, 0], ij[inside, 1]]
        return out


@dataclass
class SearchStatistics:
    """What one search cost: expanded and generated modes, wall time (s), lead cost."""

    expanded_nodes: int
    generated_nodes: int
    time_s: float
    cost: float
    lead_length: int


@dataclass
class SearchResult:
    lead: Lead
    statistics: SearchStatistics
    path: list[ModeNode]
    expansion_order: list[ModeNode] = field(default_factory=list)  # filled when recorded


class TransitionCost:
    """Edge weights (paper eq. 6) and heuristic of one search problem, vectorised per expansion."""

    def __init__(
        self,
        graph: ModeGraph,
        params: SearchParameters,
        edge_weight: EdgeWeight | None = None,
        torso_path: np.ndarray | None = None,
    ) -> None:
        self.graph = graph
        self.params = params
        self.edge_weight = edge_weight or uniform_edge_weight()
        self.torso_path = None
        if torso_path is not None:
            path = np.asarray(torso_path, dtype=float)
            if path.ndim != 2 or path.shape[1] < 2 or len(path) == 0 or not np.all(np.isfinite(path)):
                raise ValueError(f"torso path must be a non-empty (M, 2) or (M, 3) array of finite numbers, "
                                 f"got shape {path.shape}")
            self.torso_path = path[:, :2]
        self.use_torso = self.torso_path is not None and params.w_tau > 0.0
        self._goal_xy = graph.goal_com[:2]
        self._tolerance = graph.params.goal_tolerance_m
        self.torso_bound = None
        if self.use_torso:
            lo, hi = graph.grid.extent()
            self.torso_bound = TorsoCostToGo(self._goal_xy, self._tolerance, self.torso_path, (lo, hi), params.w_d,
                                             params.w_tau, graph.params.max_com_step_m, params.field_resolution_m)

    def torso_deviation(self, com: np.ndarray) -> np.ndarray:
        """Distance (n,) of nominal CoMs (n, 3) from the torso path; zeros without one."""
        if not self.use_torso:
            return np.zeros(len(com))
        return distance_to_polyline(com[:, :2], self.torso_path)

    def heuristic(self, com: np.ndarray) -> np.ndarray:
        """Admissible cost-to-go (n,) for nominal CoMs (n, 3); see the module docstring."""
        distance = np.linalg.norm(com[:, :2] - self._goal_xy, axis=1)
        h = self.params.w_d * np.maximum(distance - self._tolerance, 0.0)
        if self.torso_bound is not None:
            h = np.maximum(h, self.torso_bound(com[:, :2]))
        return h

    def priority_heuristic(self, com: np.ndarray) -> np.ndarray:
        """The heuristic as the queue uses it: inflated by ``heuristic_weight``."""
        return self.params.heuristic_weight * self.heuristic(com)

    def is_goal(self, com: np.ndarray) -> np.ndarray:
        return np.linalg.norm(com[:, :2] - self._goal_xy, axis=1) <= self._tolerance

    def edge_costs(self, source: ModeNode, source_tau: float, succ: Successors, dest_tau: np.ndarray) -> np.ndarray:
        """Edge weights (n,) from ``source`` to each successor."""
        p = self.params
        cost = p.w_d * np.linalg.norm(succ.com - self.graph.com(source), axis=1)
        if self.use_torso:
            cost += p.w_tau * 0.5 * (source_tau + dest_tau)
        if p.w_D > 0.0:
            src_family = self.graph.family(source)
            if len(succ.families) == 1:
                d = np.asarray(self.edge_weight(src_family, succ.families[0], succ.chi_source, succ.chi_destination))
            else:
                d = np.empty(len(succ.nodes))
                for k, family in enumerate(succ.families):
                    rows = succ.destination_family == k
                    d[rows] = self.edge_weight(src_family, family, succ.chi_source[rows], succ.chi_destination[rows])
            if d.shape != (len(succ.nodes),) or not np.all(d >= 0.0) or not np.all(np.isfinite(d)):
                raise ValueError(f"edge weight D must return {len(succ.nodes)} finite values >= 0, got {d!r}")
            cost += p.w_D * d
        return cost


def search_lead(
    graph: ModeGraph,
    params: SearchParameters | None = None,
    edge_weight: EdgeWeight | None = None,
    torso_path: np.ndarray | None = None,
    use_heuristic: bool = True,
    record_expansions: bool = False,
) -> SearchResult:
    """A* from the grid's start mode to a goal mode; ``use_heuristic=False`` gives Dijkstra.

    Raises :class:`GoalUnreachable` when no lead exists, :class:`SearchBudgetExceeded` when
    ``max_expansions`` or ``time_budget_s`` runs out first.
    """
    params = params or SearchParameters()
    params.validate()
    costs = TransitionCost(graph, params, edge_weight, torso_path)
    t0 = time.perf_counter()
    start = graph.start_node()
    start_com = graph.com(start)[None, :]
    tau = {start: float(costs.torso_deviation(start_com)[0])}
    goal = {start: bool(costs.is_goal(start_com)[0])}
    g = {start: 0.0}
    parent: dict[ModeNode, ModeNode | None] = {start: None}
    closed: set[ModeNode] = set()
    h0 = float(costs.priority_heuristic(start_com)[0]) if use_heuristic else 0.0
    heap: list[tuple[float, float, int, ModeNode]] = [(h0, -0.0, 0, start)]
    counter = 1
    expanded: list[ModeNode] = []
    n_expanded = 0
    deadline = t0 + params.time_budget_s

    while heap:
        _, neg_g, _, node = heapq.heappop(heap)
        if node in closed:
            continue  # a stale entry: the node was reached again more cheaply
        closed.add(node)
        n_expanded += 1
        if record_expansions:
            expanded.append(node)
        if goal[node]:
            return _result(graph, node, parent, -neg_g, n_expanded, len(g), time.perf_counter() - t0, expanded)
        if n_expanded >= params.max_expansions:
            raise SearchBudgetExceeded(f"no lead within max_expansions = {params.max_expansions} expanded modes")
        if (n_expanded & 63) == 0 and time.perf_counter() > deadline:
            raise SearchBudgetExceeded(
                f"no lead within time_budget_s = {params.time_budget_s} s ({n_expanded} expanded modes)"
            )
        succ = graph.successors(node)
        if not succ.nodes:
            continue
        dest_tau = costs.torso_deviation(succ.com)
        new_g = (-neg_g) + costs.edge_costs(node, tau[node], succ, dest_tau)
        h = costs.priority_heuristic(succ.com) if use_heuristic else np.zeros(len(succ.nodes))
        is_goal = costs.is_goal(succ.com)
        for dest, gd, hd, td, goal_d in zip(succ.nodes, new_g.tolist(), h.tolist(), dest_tau.tolist(), is_goal.tolist(),
                                            strict=True):
            if dest in closed:
                continue
            old = g.get(dest)
            if old is not None and old <= gd:
                continue
            g[dest] = gd
            parent[dest] = node
            tau[dest] = td
            goal[dest] = goal_d
            heapq.heappush(heap, (gd + hd, -gd, counter, dest))
            counter += 1
    raise GoalUnreachable(
        f"no lead from the start to the goal of grid {graph.grid.name!r}: all {n_expanded} reachable modes expanded"
    )


def _result(graph: ModeGraph, goal_node: ModeNode, parent: dict, cost: float, n_expanded: int, n_generated: int,
            elapsed_s: float, expanded: list[ModeNode]) -> SearchResult:
    path = [goal_node]
    while parent[path[-1]] is not None:
        path.append(parent[path[-1]])
    path.reverse()
    lead = Lead(graph.start_footholds, graph.lead_modes(path), float(cost))
    stats = SearchStatistics(n_expanded, n_generated, elapsed_s, float(cost), len(path))
    return SearchResult(lead, stats, path, expanded)
