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
from rebar_planner.core.to.check import check_transition
from rebar_planner.core.to.clearance import clearance_planes, sphere_distance, swing_foot_bodies
from rebar_planner.core.to.desired import swing_spline
from rebar_planner.core.to.example_lead import straight_lead, with_landing
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.solve import INFEASIBLE, OK, TransitionSolver, validate_transition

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
    path = tmp_path / "to.yaml"
    path.write_text("/**:\n  ros__parameters:\n    knots: 20\n    service_name: x\n")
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


@pytest.mark.slow
def test_exact_hessian_matches_casadi_differentiation(robot, monkeypatch):
    """The compiled per-stage curvature, assembled, equals casadi's own Hessian of the Lagrangian."""
    import casadi as cs

    from rebar_planner.core.to.transcription import TransitionProblem

    params = TOParameters(knots=3)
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
def test_checker_catches_a_tampered_solution(robot, grid, solver, chained):
    source, destination, result = chained[0]
    traj = dataclasses.replace(result.trajectory, contact_forces=result.trajectory.contact_forces.copy(),
                               joint_positions=result.trajectory.joint_positions.copy())
    swing = list(robot.legs).index(source.family.swing_leg)
    traj.contact_forces[10, swing, 2] = 5.0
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
