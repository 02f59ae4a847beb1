"""Transition TO (paper eq. 9-10): solutions pass the independent checker; failures are J = inf."""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.grid import Obstacle, RebarGrid, load_grid
from rebar_planner.core.modes import Mode, ModeFamily
from rebar_planner.core.to.check import CheckTolerances, check_transition
from rebar_planner.core.to.clearance import (
    clear_along_segment,
    clearance_planes,
    distance_lower_bounds,
    min_clearance,
    path_is_clear,
    sphere_distance,
    supporting_plane,
    swing_foot_bodies,
)
from rebar_planner.core.to.desired import swing_spline
from rebar_planner.core.to.example_lead import straight_lead, with_landing
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.solve import (
    INFEASIBLE,
    OK,
    TransitionSolver,
    configuration_from_state,
    state_from_configuration,
    validate_transition,
)
from rebar_planner.core.to.symbolic import euler_zyx_from_quaternion, quaternion_from_euler_zyx

GRID = Path(__file__).resolve().parents[1] / "config" / "grids" / "case1.yaml"


@pytest.fixture(scope="module")
def grid():
    return load_grid(GRID)


# ------------------------------------------------------------------ fast unit tests

def test_parameters_reject_unknown_solver_and_keys(tmp_path):
    with pytest.raises(ValueError, match="solver 'snopt'"):
        TOParameters(solver="snopt")
    with pytest.raises(ValueError, match="bogus"):
        TOParameters.from_dict({"bogus": 1})
    with pytest.raises(ValueError, match="support_knots"):
        TOParameters(knots=10, support_knots=10)
    with pytest.raises(ValueError, match="diagonal_margin_m"):
        TOParameters(support_knots=0)  # the default margin needs a support phase to cross the diagonal
    with pytest.raises(ValueError, match="approach_knots"):
        TOParameters(knots=20, support_knots=15, approach_knots=5)
    with pytest.raises(ValueError, match="min_stance_force_n"):
        TOParameters(min_stance_force_n=-1.0)
    path = tmp_path / "to.yaml"
    path.write_text("/**:\n  ros__parameters:\n    knots: 20\n    support_knots: 5\n    approach_knots: 2\n"
                    "    service_name: x\n")
    params = TOParameters.from_yaml(path)
    assert params.knots == 20 and math.isclose(params.dt_s, 0.025)


def test_swing_spline_starts_lands_and_clears_the_apex():
    lift_off, landing = np.array([0.0, 0.0, 0.03]), np.array([0.15, 0.02, 0.04])
    path = swing_spline(lift_off, landing, 0.08, 50)
    assert np.allclose(path[0], lift_off) and np.allclose(path[-1], landing)
    assert math.isclose(path[:, 2].max(), 0.04 + 0.08, abs_tol=1e-12)
    assert np.all(np.diff(path[:, 0]) >= 0.0)


def test_clearance_half_spaces_are_conservative(grid):
    """Any sphere centre on the free side of a body's half-space does not touch that body."""
    bodies = swing_foot_bodies(grid, landing_bar_id=13)
    rng = np.random.default_rng(0)
    centers = rng.uniform([0.4, 0.5, 0.0], [1.4, 1.0, 0.15], size=(40, 3))
    planes = clearance_planes(centers, 0.02, bodies, slots=len(bodies), activation_m=np.inf)
    for k, center in enumerate(centers):
        plane = planes[k, 0]  # the nearest body at this centre
        probes = center + rng.normal(0.0, 0.05, size=(30, 3))
        nearest = min(bodies, key=lambda b: sphere_distance(center, 0.02, b)[0])
        for probe in probes:
            if plane[:3] @ probe - plane[3] >= 0.0:
                assert sphere_distance(probe, 0.02, nearest)[0] >= -1e-9


def _random_swing_paths(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Arcs over case1's middle, low enough to graze bars and obstacles."""
    paths = []
    for _ in range(count):
        a = rng.uniform([0.4, 0.3, 0.0], [1.4, 1.2, 0.04])
        b = a + rng.normal(0.0, 0.15, 3)
        lift = rng.uniform(0.0, 0.08) * np.sin(np.linspace(0.0, np.pi, 51))
        paths.append(np.linspace(a, b, 51) + lift[:, None] * [0.0, 0.0, 1.0])
    return paths


def test_clearance_planes_are_the_nearest_supporting_planes_of_each_knot(grid):
    """The batched planes equal, knot by knot, the supporting planes of the nearest bodies in reach."""
    bodies = swing_foot_bodies(grid, landing_bar_id=13)
    rng = np.random.default_rng(1)
    for path in _random_swing_paths(rng, 4):
        by_distance = [sorted((supporting_plane(c, 0.02, body) for body in bodies), key=lambda dp: dp[0]) for c in path]
        for slots, activation in [(4, 0.15), (2, 0.03)]:
            planes = clearance_planes(path, 0.02, bodies, slots, activation)
            for k, candidates in enumerate(by_distance):
                near = [plane for distance, plane in candidates if distance < activation][:slots]
                assert np.allclose(planes[k, :len(near)], np.reshape(near, (-1, 4)), atol=1e-12)
                assert np.all(planes[k, len(near):, 3] <= -1e2)  # the unused slots hold the inactive plane


def test_path_clearance_bounds_agree_with_coal(grid):
    """The cheap lower bounds never exceed coal's distance, and the bounded path check agrees with coal."""
    bodies = swing_foot_bodies(grid, landing_bar_id=13)
    rng = np.random.default_rng(2)
    verdicts = set()
    for path in _random_swing_paths(rng, 12):
        exact = np.array([[sphere_distance(c, 0.02, body)[0] for c in path] for body in bodies])
        assert np.all(distance_lower_bounds(bodies, path, 0.02) <= exact + 1e-12)
        smallest = min(min_clearance(c, 0.02, bodies)[0] for c in path)
        for tolerance in (1e-6, 0.01, -0.01):
            verdict = path_is_clear(path, 0.02, bodies, tolerance)
            assert verdict == (smallest >= -tolerance), (smallest, tolerance)
            verdicts.add(verdict)
    assert verdicts == {True, False}  # the paths exercised both outcomes


def test_clear_landing_points_avoid_an_obstacle_on_the_bar(grid):
    bar = grid.bar(13)
    middle = 0.5 * (bar.start + bar.end)
    block = Obstacle(99, center=middle, size=np.array([0.05, 0.05, 0.05]), yaw_rad=0.3)
    blocked = RebarGrid(grid.name + "_blocked", grid.bars, (*grid.obstacles, block), grid.start, grid.goal,
                        grid.frame_id, grid.bar_diameter_m)
    bodies = swing_foot_bodies(blocked, landing_bar_id=13)
    lift = np.array([0.0, 0.0, 0.5 * bar.diameter_m + 0.02])
    chis, clear = clear_along_segment(bar.start + lift, bar.end + lift, 0.02, bodies, 0.003, 0.005)
    assert chis[0] == 0.0 and chis[-1] == 1.0 and np.all(np.diff(chis) <= 0.005 / bar.length_m + 1e-12)
    assert not clear[np.argmin(np.abs(chis - 0.5))]
    for chi, free in zip(chis, clear, strict=True):
        distance = min_clearance(bar.start + lift + chi * (bar.end - bar.start), 0.02, bodies)[0]
        assert free == (distance >= 0.003)
    assert clear.any()


def test_closed_form_euler_conversions_match_scipy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(4)
    euler = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], size=(200, 3))
    quat = Rotation.from_euler("ZYX", euler).as_quat()
    ours = quaternion_from_euler_zyx(euler)
    assert np.allclose(ours * np.sign(np.sum(ours * quat, axis=1))[:, None], quat, atol=1e-12)
    assert np.allclose(euler_zyx_from_quaternion(quat), euler, atol=1e-9)
    assert np.allclose(euler_zyx_from_quaternion(quat[7]), euler[7], atol=1e-9)  # one, not a stack


def test_state_conversions_of_a_stack_equal_those_of_each_row(robot):
    rng = np.random.default_rng(5)
    qs = np.array([robot.nominal_configuration(*rng.uniform(0.0, 1.0, 2), rng.uniform(-3.0, 3.0)) for _ in range(5)])
    qs[:, 7:] += rng.normal(0.0, 0.1, (5, robot.nj))
    hs = rng.normal(size=(5, 6))
    xs = state_from_configuration(qs, hs, 0.25)
    for q, h, x in zip(qs, hs, xs, strict=True):
        assert np.allclose(state_from_configuration(q, h, 0.25), x)
        q_back, h_back = configuration_from_state(x, robot.nj)
        assert np.allclose(q_back * np.sign(q_back[6] * q[6]), q, atol=1e-12) and np.allclose(h_back, h)
    q_back, h_back = configuration_from_state(xs, robot.nj)
    assert q_back.shape == qs.shape and h_back.shape == hs.shape


@pytest.mark.slow
def test_assembled_constraint_jacobian_matches_casadi_differentiation(robot, monkeypatch):
    """ipopt's jac_g, assembled from the per-stage Jacobians, equals casadi's Jacobian of g."""
    import casadi as cs

    from rebar_planner.core.to.transcription import TransitionProblem

    monkeypatch.setenv("REBAR_TO_NO_COMPILE", "1")  # the assembly is the same on compiled functions
    problem = TransitionProblem(robot, TOParameters(knots=4, support_knots=1, approach_knots=1))
    nlp = problem.nlp
    reference = cs.Function("reference", [nlp["x"], nlp["p"]], [nlp["g"], cs.jacobian(nlp["g"], nlp["x"])])
    assembled = problem.constraint_jacobian()
    rng = np.random.default_rng(6)
    for _ in range(3):
        w, p = rng.normal(scale=0.2, size=problem.n_w), rng.normal(size=nlp["p"].shape[0])
        (g, jac), (g_ref, jac_ref) = assembled(w, p), reference(w, p)
        assert np.abs(g.full() - g_ref.full()).max() <= 1e-12
        assert np.abs(jac.full() - jac_ref.full()).max() <= 1e-9
        assert jac.sparsity() == jac_ref.sparsity()  # no structural zeros added: ipopt factorises this pattern


@pytest.mark.slow
def test_exact_hessian_matches_casadi_differentiation(robot, monkeypatch):
    """The compiled per-stage curvature, assembled, equals casadi's own Hessian of the Lagrangian."""
    import casadi as cs

    from rebar_planner.core.to.transcription import TransitionProblem

    params = TOParameters(knots=4, support_knots=1, approach_knots=1)
    compiled = TransitionProblem(robot, params)
    monkeypatch.setenv("REBAR_TO_NO_COMPILE", "1")
    interpreted = TransitionProblem(robot, params)
    assert compiled.compiled and not interpreted.compiled
    nlp = interpreted.nlp
    lam_f, lam_g = cs.MX.sym("lam_f"), cs.MX.sym("lam_g", nlp["g"].shape[0])
    lagrangian = lam_f * nlp["f"] + cs.dot(lam_g, nlp["g"])
    reference = cs.Function("reference", [interpreted.w_symbol, interpreted.p_symbol, lam_f, lam_g],
                            [cs.hessian(lagrangian, interpreted.w_symbol)[0]])
    rng = np.random.default_rng(3)
    for _ in range(3):
        w = rng.normal(scale=0.2, size=interpreted.n_w)
        p = rng.normal(size=interpreted.p_symbol.shape[0])
        lam = rng.normal(size=nlp["g"].shape[0])
        expected = reference(w, p, 0.7, lam).full()
        assert np.abs(compiled.exact_hessian(False)(w, p, 0.7, lam).full() - expected).max() <= 1e-9
        assert np.abs(interpreted.exact_hessian(False)(w, p, 0.7, lam).full() - expected).max() <= 1e-9
        upper = compiled.exact_hessian(True)(w, p, 0.7, lam).full()
        assert np.allclose(upper, np.triu(expected), atol=1e-9)


def test_inconsistent_modes_are_rejected(robot, grid):
    lead = straight_lead(robot, grid, 2)
    source, destination = lead.modes[0], lead.modes[1]
    validate_transition(source, destination)
    with pytest.raises(ValueError, match="both swing"):
        validate_transition(source, source)
    moved = Mode(destination.family, (destination.coparameters[0] + 0.1, *destination.coparameters[1:]))
    with pytest.raises(ValueError, match="stance foot FR moves"):
        validate_transition(source, moved)


# ------------------------------------------------------------------ solves (slow)

@pytest.fixture(scope="module")
def solver(robot):
    return TransitionSolver(robot, TOParameters(solver="ipopt"))


@pytest.fixture(scope="module")
def chained(robot, grid, solver):
    """The first two transitions of a straight case1 lead, the second from the first's end."""
    modes = list(straight_lead(robot, grid, 2).modes)
    results, state = [], None
    for i in range(2):
        result = solver.solve(grid, modes[i], modes[i + 1], state, seed=i)
        results.append((modes[i], modes[i + 1], result))
        if not result.success:
            break
        modes = with_landing(modes, i, modes[i].family.swing_leg, result.landing_coparameter)
        state = result.final_state
    return results


@pytest.mark.slow
def test_case1_transitions_pass_the_checker(robot, grid, solver, chained):
    assert len(chained) == 2
    for source, destination, result in chained:
        assert result.success and result.status == OK, result.message
        assert math.isfinite(result.cost) and result.cost <= solver.params.cost_max
        assert 0 < result.iterations <= solver.params.max_iterations * solver.params.clearance_rounds
        assert result.trajectory.knots == solver.params.knots + 1
        assert result.final_state.shape == (robot.nq + 6,)
        report = check_transition(robot, grid, source, destination, result.trajectory,
                                  result.landing_coparameter, solver.params.friction_coefficient)
        assert report.ok, report.failures
    first, second = chained[0][2], chained[1][2]
    start = np.concatenate([second.trajectory.base_pose[0], second.trajectory.joint_positions[0]])
    assert np.allclose(start, first.final_state[:robot.nq], atol=1e-9)


@pytest.mark.slow
def test_a_roll_bound_keeps_every_standing_ball_foot_on_its_crest(robot, grid, chained):
    """Unbounded, a standing foot turns with its calf about its bar's axis (a rigid ball foot would roll off
    the crest); with ``max_stance_roll_m`` the same transitions keep that roll within the bound, and the
    checker (pinocchio, exact angles) agrees."""
    mu = TOParameters().friction_coefficient
    free = [check_transition(robot, grid, source, destination, result.trajectory, result.landing_coparameter,
                             mu).stance_roll_m for source, destination, result in chained]
    bound_m = 0.5 * min(free)
    assert bound_m > 1e-4
    bounded = TransitionSolver(robot, TOParameters(solver="ipopt", max_stance_roll_m=bound_m))
    modes = list(straight_lead(robot, grid, 2).modes)
    state = None
    for i in range(2):
        result = bounded.solve(grid, modes[i], modes[i + 1], state, seed=i)
        assert result.success, result.message
        report = check_transition(robot, grid, modes[i], modes[i + 1], result.trajectory,
                                  result.landing_coparameter, bounded.params.friction_coefficient,
                                  max_stance_roll_m=bound_m)
        assert report.ok, report.failures
        tol = CheckTolerances()
        assert report.stance_roll_m <= bound_m * (1.0 + tol.roll_relative) + tol.roll_m
        modes = with_landing(modes, i, modes[i].family.swing_leg, result.landing_coparameter)
        state = result.final_state
    tampered = check_transition(robot, grid, *chained[0][:2], chained[0][2].trajectory,
                                chained[0][2].landing_coparameter, mu, max_stance_roll_m=bound_m)
    assert any("rolls" in failure for failure in tampered.failures)


@pytest.mark.slow
def test_a_transition_opens_with_its_swing_foot_down_and_keeps_every_stance_foot_loaded(robot, solver, chained):
    """The support phase: the swing foot stands still and bears weight for ``support_knots``, then
    lifts off, and comes straight down over its last ``approach_knots``; every stance foot carries at
    least ``min_stance_force_n`` throughout."""
    p, legs = solver.params, list(robot.legs)
    for source, _, result in chained:
        traj = result.trajectory
        swing = legs.index(source.family.swing_leg)
        stance = [legs.index(leg) for leg in source.family.stance_legs]
        assert traj.contact[:p.support_knots, swing].all() and not traj.contact[p.support_knots:-1, swing].any()
        assert traj.contact_forces[:p.support_knots, swing, 2].min() >= -1e-9
        assert np.abs(traj.contact_forces[p.support_knots:-1, swing]).max() <= 1e-9
        held = traj.foot_positions[:p.support_knots + 1, swing]
        assert np.abs(held - held[0]).max() <= 1e-6
        assert traj.contact_forces[:-1, stance, 2].min() >= p.min_stance_force_n - 1e-6
        descent = traj.foot_positions[-1 - p.approach_knots:, swing]
        assert np.abs(descent[:, :2] - descent[-1, :2]).max() <= 1e-6
        assert np.all(np.diff(descent[:, 2]) < 0.0)  # down all the way
    # The second transition starts where the first landed: its swing foot carries weight before lift-off.
    second = chained[1][2].trajectory.contact_forces[:p.support_knots, legs.index(chained[1][0].family.swing_leg), 2]
    assert second.max() > 1.0


@pytest.mark.slow
def test_checker_catches_a_tampered_solution(robot, grid, solver, chained):
    source, destination, result = chained[0]
    traj = dataclasses.replace(result.trajectory, contact_forces=result.trajectory.contact_forces.copy(),
                               joint_positions=result.trajectory.joint_positions.copy())
    swing = list(robot.legs).index(source.family.swing_leg)
    traj.contact_forces[solver.params.support_knots + 10, swing, 2] = 5.0  # in flight
    report = check_transition(robot, grid, source, destination, traj, result.landing_coparameter,
                              solver.params.friction_coefficient)
    assert not report.ok and any("swing foot carries" in f for f in report.failures)
    traj.joint_positions[20] += 0.05
    report = check_transition(robot, grid, source, destination, traj, result.landing_coparameter,
                              solver.params.friction_coefficient)
    assert any("stance foot" in f for f in report.failures)
    assert any("dynamics" in f for f in report.failures)


@pytest.mark.slow
def test_warm_start_from_the_same_edge(grid, solver, chained):
    source, destination, first = chained[0]
    again = solver.solve(grid, source, destination, seed=0, warm_start=first)
    assert again.success, again.message
    assert again.iterations <= first.iterations


@pytest.mark.slow
def test_fatrop_solves_on_the_interpreted_functions_and_is_refused_on_the_compiled_ones(robot, grid, monkeypatch):
    """fatrop differentiates the NLP twice itself: it runs on casadi's interpreted functions (slow),
    matching ipopt's optimum, and the compiled ones refuse it with the reason."""
    modes = straight_lead(robot, grid, 1).modes
    compiled = TransitionSolver(robot, TOParameters(warm_start_cache=0))
    with pytest.raises(ValueError, match="REBAR_TO_NO_COMPILE"):
        compiled.solve(grid, modes[0], modes[1], None, solver="fatrop")
    monkeypatch.setenv("REBAR_TO_NO_COMPILE", "1")
    interpreted = TransitionSolver(robot, TOParameters(warm_start_cache=0))
    by_fatrop = interpreted.solve(grid, modes[0], modes[1], None, seed=0, solver="fatrop")
    by_ipopt = interpreted.solve(grid, modes[0], modes[1], None, seed=0, solver="ipopt")
    assert by_fatrop.success and by_ipopt.success, (by_fatrop.message, by_ipopt.message)
    assert by_fatrop.cost == pytest.approx(by_ipopt.cost, rel=1e-3)


@pytest.mark.slow
def test_a_repeated_edge_starts_from_its_last_solution(robot, grid):
    """The same transition again (another seed) warm-starts from the cached solution: fewer iterations."""
    modes = straight_lead(robot, grid, 1).modes
    fresh = TransitionSolver(robot, TOParameters(warm_start_cache=0))
    cached = TransitionSolver(robot, TOParameters(), problem=fresh.problem)
    first = cached.solve(grid, modes[0], modes[1], None, seed=0)
    again = cached.solve(grid, modes[0], modes[1], None, seed=1)
    cold = fresh.solve(grid, modes[0], modes[1], None, seed=1)
    assert first.success and again.success and cold.success
    assert again.iterations < cold.iterations


@pytest.mark.slow
def test_landing_bar_out_of_reach_fails_with_infinite_cost(robot, grid, solver):
    source = straight_lead(robot, grid, 1).modes[0]  # RL swings
    stance = (*(s for s in source.family.stance if s[0] != "FL"), ("RL", 20))
    stance = tuple(sorted(stance, key=lambda s: ("FL", "FR", "RL", "RR").index(s[0])))
    chis = {leg: source.coparameter_of(leg) for leg in source.family.stance_legs}
    chis["RL"] = chis["FL"]
    destination = Mode(ModeFamily(stance, "FL"), tuple(chis[leg] for leg, _ in stance))
    started = time.perf_counter()
    result = solver.solve(grid, source, destination, seed=0)
    assert not result.success and result.status == INFEASIBLE
    assert result.cost == math.inf and "projection" in result.message
    assert time.perf_counter() - started < 30.0


@pytest.mark.slow
def test_obstacle_on_the_landing_bar_is_never_a_success(robot, grid, solver):
    lead = straight_lead(robot, grid, 1)
    landing_bar = grid.bar(lead.modes[1].family.bar_of("RL"))
    block = Obstacle(99, center=np.array([landing_bar.start[0], 0.75, landing_bar.start[2]]),
                     size=np.array([0.08, 1.6, 0.08]), yaw_rad=0.0)
    blocked = RebarGrid(grid.name + "_blocked", grid.bars, (*grid.obstacles, block), grid.start, grid.goal,
                        grid.frame_id, grid.bar_diameter_m)
    started = time.perf_counter()
    result = solver.solve(blocked, lead.modes[0], lead.modes[1], seed=0)
    assert not result.success and result.cost == math.inf, result.message
    assert time.perf_counter() - started < 120.0


@pytest.mark.slow
def test_chaining_from_the_lead_modes_keeps_the_landed_foot(robot, grid, solver, chained):
    """The next transition may name the lead's coparameter; the foot stays where the TO landed it."""
    modes = list(straight_lead(robot, grid, 2).modes)
    first = chained[0][2]
    result = solver.solve(grid, modes[1], modes[2], first.final_state, seed=1)
    assert result.success, result.message
    landed = robot.foot_positions(first.final_state[:robot.nq])[list(robot.legs).index("RL")]
    stays = result.trajectory.foot_positions[:, list(robot.legs).index("RL")]
    assert np.abs(stays - landed).max() <= 1e-3


@pytest.mark.slow
def test_a_landing_blocked_in_x_des_moves_to_a_free_point_of_its_bar(robot, grid, solver):
    """An obstacle where the contact projection puts the landing foot: x_des lands beside it and
    the TO solves (with the landing inside it the linearised clearance leaves no touch-down)."""
    from rebar_planner.core.to.desired import LandingClearance, desired_trajectory, transition_geometry

    lead = straight_lead(robot, grid, 1)
    source, destination = lead.modes[0], lead.modes[1]
    geometry = transition_geometry(robot, grid, source, destination)
    p = solver.params

    def x_des(on: RebarGrid, landing: LandingClearance | None):
        return desired_trajectory(robot, on, transition_geometry(robot, on, source, destination), None, p.knots,
                                  p.dt_s, p.swing_apex_height_m, np.random.default_rng(0), solver.projection,
                                  balance=p.balance_com, landing=landing)

    sliding = x_des(grid, None)
    assert sliding.success
    landed = geometry.landing_target(sliding.landing_coparameter)
    block = Obstacle(99, center=landed - [0.0, 0.0, 0.02], size=np.array([0.03, 0.03, 0.03]), yaw_rad=0.5)
    blocked = RebarGrid(grid.name + "_blocked", grid.bars, (*grid.obstacles, block), grid.start, grid.goal,
                        grid.frame_id, grid.bar_diameter_m)
    bodies = swing_foot_bodies(blocked, geometry.landing_bar_id)
    radius = robot.config.foot_radius_m
    assert min_clearance(landed, radius, bodies)[0] < 0.0  # the sliding projection lands inside the block
    moved = x_des(blocked, LandingClearance(bodies, radius, p.landing_clearance_m, p.landing_search_step_m))
    assert moved.success
    assert min_clearance(geometry.landing_target(moved.landing_coparameter), radius, bodies)[0] >= p.landing_clearance_m
    result = solver.solve(blocked, source, destination, seed=0)
    assert result.success, result.message
    report = check_transition(robot, blocked, source, destination, result.trajectory, result.landing_coparameter,
                              p.friction_coefficient)
    assert report.ok, report.failures


def test_an_infeasible_nlp_is_told_by_the_solvers_return_code():
    """Issue #17: INFEASIBLE against SOLVER_FAILURE is decided on ipopt's (or casadi's unified) return code."""
    import casadi as cs

    from rebar_planner.core.to.nlp_solvers import reports_infeasible

    x = cs.SX.sym("x", 2)
    nlp = {"x": x, "f": cs.sumsqr(x), "g": cs.vertcat(x[0] + x[1], x[0] + x[1])}
    solver = cs.nlpsol("infeasible", "ipopt", nlp, {"print_time": False, "ipopt.print_level": 0})
    solver(x0=[0.0, 0.0], lbg=[1.0, -cs.inf], ubg=[cs.inf, 0.0])  # x0 + x1 >= 1 and <= 0
    assert reports_infeasible(solver.stats()), solver.stats()["return_status"]
    solver(x0=[0.0, 0.0], lbg=[1.0, -cs.inf], ubg=[cs.inf, 2.0])
    assert not reports_infeasible(solver.stats()), solver.stats()["return_status"]
    assert reports_infeasible({"return_status": "x", "unified_return_status": "SOLVER_RET_INFEASIBLE"})
    assert not reports_infeasible({"return_status": "Maximum_Iterations_Exceeded"})
