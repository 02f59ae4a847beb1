"""Experience: the penalty map and the per-edge distributions D (paper section V)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rebar_planner.core.experience import (
    Experience,
    ExperienceParameters,
    ObstacleProximityPrior,
    edge_coparameter,
    mode_from_dict,
    mode_to_dict,
    penalty,
)
from rebar_planner.core.grid import load_grid
from rebar_planner.core.modes import Mode, ModeFamily

ROOT = Path(__file__).resolve().parents[1]
CASE1 = ROOT / "test" / "data" / "experience_grid.yaml"  # fixed layout: the tests name its obstacles
PARAMS_FILE = ROOT / "config" / "params" / "contact_planner.yaml"

# A walking step on case 1: along-x bars 4 (y = 0.60 m) and 6 (y = 0.90 m), chi = x / 2 m.
SOURCE = ModeFamily((("FR", 4), ("RL", 6), ("RR", 4)), "FL")
DESTINATION = ModeFamily((("FL", 6), ("FR", 4), ("RL", 6)), "RR")
OTHER_DESTINATION = ModeFamily((("FL", 5), ("FR", 4), ("RL", 6)), "RR")
# Go1 nominal foot offsets in the base frame (m), leg order FL FR RL RR.
NOMINAL_FEET = np.array([[0.188, 0.127, -0.297], [0.188, -0.127, -0.297], [-0.188, 0.127, -0.297],
                         [-0.188, -0.127, -0.297]])


def modes(chi_source, chi_destination, source=SOURCE, destination=DESTINATION) -> tuple[Mode, Mode]:
    return Mode(source, tuple(chi_source)), Mode(destination, tuple(chi_destination))


def d_at(experience: Experience, chi_source, chi_destination, destination=DESTINATION) -> float:
    return float(experience.edge_weight(SOURCE, destination, np.array([chi_source]), np.array([chi_destination]))[0])


A_SRC, A_DST = (0.27, 0.08, 0.08), (0.30, 0.27, 0.08)
FAR_SRC, FAR_DST = (0.60, 0.45, 0.45), (0.65, 0.60, 0.45)


def test_penalty_maps_costs_to_finite_increasing_penalties():
    params = ExperienceParameters()
    costs = np.array([0.0, 1.0, 10.0, 100.0, 300.0, math.inf])
    deltas = penalty(costs, params)
    assert np.all(np.isfinite(deltas))
    assert np.all(np.diff(deltas) > 0.0)
    assert deltas[0] == pytest.approx(params.penalty_w1 * math.tanh(params.penalty_w3))
    assert deltas[-1] == params.penalty_w1
    assert deltas[3] == pytest.approx(params.penalty_w1 * math.tanh(params.penalty_w2 * 100.0 + params.penalty_w3))


@pytest.mark.parametrize("bad", [math.nan, -1.0])
def test_penalty_rejects_nan_and_negative_costs(bad):
    with pytest.raises(ValueError, match="cost"):
        penalty(bad)


def test_a_high_cost_raises_d_near_the_attempt_and_not_far_away():
    experience = Experience()
    before_near, before_far = d_at(experience, A_SRC, A_DST), d_at(experience, FAR_SRC, FAR_DST)
    assert before_near == before_far == pytest.approx(0.01)
    experience.update(*modes(A_SRC, A_DST), 5000.0)
    near_src = np.array(A_SRC) + 0.01
    assert d_at(experience, A_SRC, A_DST) > before_near + 0.1
    assert d_at(experience, near_src, A_DST) > before_near + 0.1
    assert d_at(experience, FAR_SRC, FAR_DST) == pytest.approx(before_far, abs=1e-9)
    # Another edge (a different destination family) learns nothing from it.
    assert d_at(experience, A_SRC, A_DST, OTHER_DESTINATION) == pytest.approx(0.01)


def test_a_low_cost_lowers_d_after_costly_attempts():
    experience = Experience(ExperienceParameters(uniform_prior=0.3))
    experience.update(*modes(FAR_SRC, FAR_DST), math.inf)
    experience.update(*modes(FAR_SRC, FAR_DST), math.inf)
    before = d_at(experience, A_SRC, A_DST)
    attempt = experience.update(*modes(A_SRC, A_DST), 0.0)
    assert attempt.rbf_weight < 0.0
    assert d_at(experience, A_SRC, A_DST) < before - 0.1
    assert d_at(experience, A_SRC, A_DST) >= 0.0


def test_rbf_weight_is_the_penalty_deviation_from_the_edge_mean():
    params = ExperienceParameters()
    experience = Experience(params)
    first = experience.update(*modes(A_SRC, A_DST), 50.0)
    assert first.rbf_weight == pytest.approx(first.penalty - params.initial_mean_penalty)
    second = experience.update(*modes(FAR_SRC, FAR_DST), 500.0)
    assert second.rbf_weight == pytest.approx(second.penalty - first.penalty)
    third = experience.update(*modes(A_SRC, A_DST), math.inf)
    assert third.rbf_weight == pytest.approx(params.penalty_w1 - 0.5 * (first.penalty + second.penalty))
    # Eq. 11 at the attempt itself and one sigma away (the other RBFs are far).
    sigma = params.rbf_sigma
    expected_at = params.uniform_prior + first.rbf_weight + third.rbf_weight
    assert d_at(experience, A_SRC, A_DST) == pytest.approx(expected_at, rel=1e-6)
    shifted = np.array(A_SRC) + np.array([sigma, 0.0, 0.0])
    expected_shifted = params.uniform_prior + (first.rbf_weight + third.rbf_weight) * math.exp(-0.5)
    assert d_at(experience, shifted, A_DST) == pytest.approx(expected_shifted, rel=1e-6)


def test_infinite_cost_is_learned_with_a_finite_penalty():
    experience = Experience()
    attempt = experience.update(*modes(A_SRC, A_DST), math.inf)
    assert attempt.cost == math.inf and attempt.penalty == experience.params.penalty_w1
    value = d_at(experience, A_SRC, A_DST)
    assert math.isfinite(value) and value > 0.4


def test_edge_weight_is_vectorised_over_rows():
    rng = np.random.default_rng(3)
    experience = Experience()
    for _ in range(20):
        experience.update(*modes(rng.random(3), rng.random(3)), float(rng.choice([0.0, 10.0, math.inf])))
    chi_s, chi_d = rng.random((40, 3)), rng.random((40, 3))
    batch = experience.edge_weight(SOURCE, DESTINATION, chi_s, chi_d)
    assert batch.shape == (40,)
    single = [d_at(experience, s, d) for s, d in zip(chi_s, chi_d, strict=True)]
    np.testing.assert_allclose(batch, single, rtol=1e-12)
    with pytest.raises(ValueError, match="edge coparameters"):
        experience.edge_weight(SOURCE, DESTINATION, chi_s[:, :2], chi_d)
    chi_s[3, 1] = math.nan
    with pytest.raises(ValueError, match="finite"):
        experience.edge_weight(SOURCE, DESTINATION, chi_s, chi_d)


coparameter = st.floats(0.0, 1.0)
chi3 = st.tuples(coparameter, coparameter, coparameter)
cost = st.one_of(st.floats(0.0, 1e6), st.just(math.inf))


@settings(max_examples=60, deadline=None)
@given(updates=st.lists(st.tuples(chi3, chi3, cost), max_size=25), queries=st.lists(st.tuples(chi3, chi3),
       min_size=1, max_size=10), prior=st.floats(0.0, 0.05))
def test_d_is_never_negative(updates, queries, prior):
    experience = Experience(ExperienceParameters(uniform_prior=prior))
    for chi_s, chi_d, j in updates:
        experience.update(*modes(chi_s, chi_d), j)
    chi_s = np.array([q[0] for q in queries])
    chi_d = np.array([q[1] for q in queries])
    values = experience.edge_weight(SOURCE, DESTINATION, chi_s, chi_d)
    assert np.all(values >= 0.0) and np.all(np.isfinite(values))


def test_obstacle_prior_is_high_where_a_foothold_touches_an_obstacle():
    grid = load_grid(CASE1)
    params = ExperienceParameters(prior="obstacle")
    experience = Experience.for_grid(grid, params)
    assert isinstance(experience.prior, ObstacleProximityPrior)
    # FR on bar 4 at x = 0.68 m stands inside obstacle 0 (centre 0.68, 0.62); at x = 0.1 m it is clear.
    touching = d_at(experience, (0.34, 0.08, 0.08), (0.30, 0.34, 0.08))
    clear = d_at(experience, (0.05, 0.02, 0.02), (0.06, 0.05, 0.02))
    assert touching == pytest.approx(params.uniform_prior + params.obstacle_prior_scale)
    assert clear == pytest.approx(params.uniform_prior)
    # A foothold a few cm from the obstacle lies in between.
    prior = experience.prior
    clearance = prior.foothold_clearance(4, np.array([0.30]))[0]
    assert 0.0 < clearance < params.obstacle_prior_range_m
    between = d_at(experience, (0.30, 0.08, 0.08), (0.05, 0.30, 0.08))
    assert params.uniform_prior < between < touching


def test_foothold_clearance_profile_matches_direct_gjk_queries():
    grid = load_grid(CASE1)
    prior = ObstacleProximityPrior(grid, ExperienceParameters(prior="obstacle"))
    chis = np.array([0.0, 0.2, 0.313, 0.33, 0.5, 0.6, 0.77, 1.0])
    direct = [grid.obstacle_clearance(prior.foot_centre(4, c), 0.02) for c in chis]
    capped = np.minimum(direct, prior.params.obstacle_prior_range_m)
    assert np.min(direct) < 0.0 < np.max(capped)  # the samples cover touching, near and far
    np.testing.assert_allclose(prior.foothold_clearance(4, chis), capped, atol=0.005)


def test_swing_path_through_an_obstacle_raises_the_prior():
    grid = load_grid(CASE1)
    params = ExperienceParameters(prior="obstacle")
    prior = ObstacleProximityPrior(grid, params, NOMINAL_FEET)
    # A capsule through obstacle 0 penetrates it; one 0.2 m to the side clears it by its gap.
    through = prior.segment_clearance(np.array([0.5, 0.62, 0.03]), np.array([0.9, 0.62, 0.03]))
    beside = prior.segment_clearance(np.array([0.5, 0.3, 0.03]), np.array([0.6, 0.3, 0.03]))
    assert through < 0.0
    assert beside > 0.1
    # FR steps over obstacle 0 (x 0.64..0.72 m on bar 4): every foothold clears it by at least
    # the prior's range, but the straight swing path from lift-off to landing runs through it.
    family_s = ModeFamily((("FL", 6), ("RL", 6), ("RR", 4)), "FR")
    family_d = ModeFamily((("FL", 6), ("FR", 4), ("RR", 4)), "RL")
    z = np.array([[0.355, 0.165, 0.165, 0.355, 0.42, 0.165]])
    without_swing = ObstacleProximityPrior(grid, params)(family_s, family_d, z)
    assert without_swing[0] == pytest.approx(params.uniform_prior)
    assert prior.swing_clearance(family_s, family_d, z)[0] < 0.0
    assert prior(family_s, family_d, z)[0] == pytest.approx(params.uniform_prior + params.obstacle_prior_scale)
    # The sampled field agrees with an exact capsule query along the estimated path.
    lift_off, landing = prior.swing_paths(family_s, family_d, z)
    exact = prior.segment_clearance(lift_off[0], landing[0])
    assert prior.swing_clearance(family_s, family_d, z)[0] == pytest.approx(exact, abs=0.02)
    # The same step 0.3 m further back stays clear of it.
    z_short = np.array([[0.205, 0.015, 0.015, 0.205, 0.27, 0.015]])
    assert prior.swing_clearance(family_s, family_d, z_short)[0] > 0.0


def test_parameters_come_from_the_yaml_file_and_are_checked():
    params = ExperienceParameters.from_yaml(PARAMS_FILE)
    assert params.uniform_prior == 0.01
    assert params.prior in ("uniform", "obstacle")
    with pytest.raises(ValueError, match="rbf_sigma"):
        ExperienceParameters(rbf_sigma=0.0)
    with pytest.raises(ValueError, match="prior"):
        ExperienceParameters(prior="gaussian")


def test_modes_round_trip_through_dicts():
    source, destination = modes(A_SRC, A_DST)
    assert mode_from_dict(mode_to_dict(source)) == source
    np.testing.assert_array_equal(edge_coparameter(source, destination), [*A_SRC, *A_DST])
    with pytest.raises(ValueError, match="malformed mode"):
        mode_from_dict({"stance": [["FL", 1]]})


def test_obstacle_prior_batches_agree_with_single_rows():
    grid = load_grid(CASE1)
    prior = ObstacleProximityPrior(grid, ExperienceParameters(prior="obstacle"), NOMINAL_FEET)
    family_s = ModeFamily((("FL", 6), ("RL", 6), ("RR", 4)), "FR")
    family_d = ModeFamily((("FL", 6), ("FR", 4), ("RR", 4)), "RL")
    rng = np.random.default_rng(7)
    source = np.array([0.205, 0.015, 0.015])  # FR's nominal foothold is near x = 0.41 m
    shared = np.column_stack([np.tile(source, (12, 1)), np.full(12, 0.205), np.linspace(0.2, 0.45, 12),
                              np.full(12, 0.015)])
    mixed = shared.copy()
    mixed[:, :3] += rng.uniform(-0.1, 0.1, (12, 3))
    for z in (shared, mixed):
        batch = prior(family_s, family_d, z)
        single = np.array([prior(family_s, family_d, row[None])[0] for row in z])
        np.testing.assert_allclose(batch, single, rtol=1e-12)
    values = prior(family_s, family_d, shared)
    assert values[-1] == pytest.approx(0.51)  # the long step crosses obstacle 0
    assert values[0] < 0.2  # the short one does not (FL stands 5 cm from obstacle 3)
