"""Superquadric reachability fit (paper section IV-A): enclosure, IK reach, outliers, cache."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rebar_planner.core import reachability as rc
from rebar_planner.core.reachability import (
    OutlierRules,
    ReachabilityParameters,
    Superquadric,
    fit_reachability,
    load_or_fit_reachability,
    solve_leg_ik,
    superquadric_area,
)

PARAMS = ReachabilityParameters(samples_per_leg=16000)


@pytest.fixture(scope="module")
def fitted(robot):
    return fit_reachability(robot, PARAMS)


@pytest.mark.slow  # shares the ~5 s fit of the module fixture
def test_kept_samples_touch_the_ground_within_epsilon(robot, fitted):
    for leg in robot.legs:
        feet = fitted.samples[leg].foot_xyz
        assert len(feet) > 50, leg
        assert np.all(np.abs(feet[:, 2] - robot.config.foot_radius_m) <= PARAMS.epsilon_m + 1e-12)


@pytest.mark.slow  # shares the ~5 s fit of the module fixture
def test_superquadrics_enclose_99_percent_of_kept_samples(robot, fitted):
    for leg in robot.legs:
        s = fitted.samples[leg]
        inliers = s.foot_xyz[~s.outlier, :2]
        assert fitted.regions[leg].contains(inliers).mean() >= PARAMS.coverage, leg


@pytest.mark.slow  # shares the ~5 s fit of the module fixture
def test_fit_is_tight_not_just_enclosing(robot, fitted):
    """Shrinking the region by 5 % must lose more than 1 % of the samples (smallest area)."""
    for leg in robot.legs:
        r = fitted.regions[leg]
        s = fitted.samples[leg]
        smaller = Superquadric(r.x0, r.y0, 0.95 * r.A, 0.95 * r.B, r.a, r.b)
        assert smaller.contains(s.foot_xyz[~s.outlier, :2]).mean() < PARAMS.coverage, leg


@pytest.mark.slow  # shares the ~5 s fit of the module fixture
def test_outlier_rules_hold_for_every_inlier(robot, fitted):
    rules = PARAMS.outliers
    for i, leg in enumerate(robot.legs):
        s = fitted.samples[leg]
        hip = robot.nominal_hip_offsets[i]
        inliers = s.foot_xyz[~s.outlier]
        assert s.outlier.any(), f"{leg}: the rules should reject some samples"
        assert np.all(np.sign(hip[1]) * inliers[:, 1] >= rules.lateral_margin_m)
        assert np.all(np.sign(hip[0]) * inliers[:, 0] >= rules.longitudinal_margin_m)


@pytest.mark.slow  # shares the ~5 s fit of the module fixture
def test_regions_are_centred_on_the_hips(robot, fitted):
    for i, leg in enumerate(robot.legs):
        r = fitted.regions[leg]
        assert (r.x0, r.y0) == pytest.approx(tuple(robot.nominal_hip_offsets[i, :2]))


@pytest.mark.slow  # shares the ~5 s fit of the module fixture
def test_ik_reaches_random_points_inside_each_region(robot, fitted):
    rng = np.random.default_rng(7)
    for i, leg in enumerate(robot.legs):
        region = fitted.regions[leg]
        points = []
        while len(points) < 60:
            p = rng.uniform([region.x0 - region.A, region.y0 - region.B], [region.x0 + region.A, region.y0 + region.B])
            if region.contains(p):
                points.append(p)
        kept = fitted.samples[leg]
        reached = 0
        for p in points:
            target = np.array([p[0], p[1], robot.config.foot_radius_m])
            nearest = int(np.argmin(np.linalg.norm(kept.foot_xyz[:, :2] - p, axis=1)))
            q0 = robot.nominal_configuration(0.0, 0.0, 0.0)
            joints, _ = rc.leg_joint_indices(robot, i)
            q0[[robot.model.joints[j].idx_q for j in joints]] = kept.joints[nearest]
            q, error = solve_leg_ik(robot, i, q0, target)
            lower, upper = robot.lower_joint_limits - 1e-9, robot.upper_joint_limits + 1e-9
            within = np.all(q[7:] >= lower) and np.all(q[7:] <= upper)
            reached += bool(error < 1e-3 and within)
        assert reached / len(points) >= 0.95, f"{leg}: reached {reached} of {len(points)}"


def test_superquadric_area_of_a_disc_and_a_square():
    assert superquadric_area(1.0, 1.0, 2.0, 2.0) == pytest.approx(math.pi)
    assert superquadric_area(0.5, 2.0, 1.0, 1.0) == pytest.approx(2.0)  # a rhombus of diagonals 1 and 4


def test_cache_is_written_then_used(robot, tmp_path, monkeypatch):
    params = ReachabilityParameters(samples_per_leg=3000, outliers=OutlierRules(max_extension_fraction=1.0))
    first = load_or_fit_reachability(robot, params, tmp_path)
    files = list(tmp_path.glob("reachability_go1_*.json"))
    assert len(files) == 1 and json.loads(files[0].read_text())["key"] == first.key

    def refit(*args, **kwargs):
        raise AssertionError("the cached fit should have been used")

    monkeypatch.setattr(rc, "fit_reachability", refit)
    again = load_or_fit_reachability(robot, params, tmp_path)
    assert again.regions == first.regions
    other = ReachabilityParameters(samples_per_leg=3001)
    assert rc.cache_key(robot, other) != first.key


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="epsilon_m"):
        ReachabilityParameters.from_dict({"epsilon_m": 0.0})
    with pytest.raises(ValueError, match="unknown parameter 'epsilon'"):
        ReachabilityParameters.from_dict({"epsilon": 0.01})
    with pytest.raises(ValueError, match="outliers"):
        ReachabilityParameters.from_dict({"outliers": {"margin": 1.0}})


@pytest.mark.slow  # fits four legs
def test_reachability_command_writes_figure_and_parameters(tmp_path):
    from rebar_planner.cli import main

    params = tmp_path / "search.yaml"
    params.write_text("/**:\n  ros__parameters:\n    reachability: {samples_per_leg: 6000}\n")
    out = tmp_path / "out"
    assert main(["reachability", "--out", str(out), "--params", str(params), "--cache-dir", str(tmp_path / "c")]) == 0
    summary = json.loads((out / "reachability.json").read_text())
    assert set(summary["legs"]) == {"FL", "FR", "RL", "RR"}
    assert all(leg["enclosed_fraction"] >= 0.99 and leg["area_m2"] > 0 for leg in summary["legs"].values())
    assert (out / "reachability.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list((tmp_path / "c").glob("reachability_go1_*.json"))) == 1


def test_reachability_command_fails_with_a_reason(tmp_path, capsys):
    from rebar_planner.cli import main

    params = tmp_path / "search.yaml"
    params.write_text("/**:\n  ros__parameters:\n    reachability: {epsilon_m: -1.0}\n")
    assert main(["reachability", "--out", str(tmp_path / "out"), "--params", str(params)]) == 1
    assert "epsilon_m must be positive" in capsys.readouterr().err
