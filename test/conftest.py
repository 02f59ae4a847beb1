"""Shared fixtures: localhost-only DDS, an isolated ROS domain per test, the launch-free harness."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from rebar_planner.offscreen_gl import choose_offscreen_gl

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"  # no shared memory: see rebar_planner/harness.py
choose_offscreen_gl()  # test_video.py renders offscreen: chosen before any test module imports mujoco

REPO = Path(__file__).resolve().parents[1]
GRIDS = REPO / "config" / "grids"


@pytest.fixture
def harness(tmp_path):
    """A Harness in its own ROS_DOMAIN_ID; every node it started is stopped after the test."""
    from rebar_planner.harness import Harness

    with Harness(log_dir=tmp_path / "logs") as h:
        yield h


@pytest.fixture
def ros_domain():
    """An exclusive ROS_DOMAIN_ID for in-process nodes (rclpy.init(context=ctx, domain_id=...))."""
    from rebar_planner.harness import DomainLease

    lease = DomainLease()
    yield lease.domain_id
    lease.release()


@pytest.fixture
def grid_file():
    """Path of a shipped scenario: grid_file('case1')."""
    return lambda name: GRIDS / f"{name}.yaml"


@pytest.fixture(scope="session")
def robot_and_reach(tmp_path_factory):
    """The Go1 model and its fitted reachability regions, fitted once per test session."""
    from rebar_planner.core.reachability import ReachabilityParameters, load_or_fit_reachability
    from rebar_planner.core.robot import RobotModel

    robot = RobotModel.from_yaml()
    cache = tmp_path_factory.mktemp("reachability")
    return robot, load_or_fit_reachability(robot, ReachabilityParameters(), cache)


@pytest.fixture(scope="session")
def robot():
    """The Go1 model of config/robot/go1.yaml (pinocchio data is scratch space; tests share it)."""
    from rebar_planner.core.robot import RobotModel

    return RobotModel.from_yaml()


@pytest.fixture(scope="session")
def case1_grid():
    from rebar_planner.core.grid import load_grid

    return load_grid(GRIDS / "case1.yaml")


@pytest.fixture(scope="session")
def crawl_references(robot, case1_grid):
    """(robot, crawl, stand): a two-bar crawl on case1 and the standing reference at its start."""
    from rebar_planner.core.control.reference import (
        Reference,
        crawl_reference,
        standing_reference,
        two_bar_crawl_footholds,
    )

    start, landings = two_bar_crawl_footholds(7, 5, 0.1125, 0.2625, 0.075)
    crawl = Reference(crawl_reference(robot, case1_grid, start, landings, stand_up=False), robot)
    stand = Reference(standing_reference(robot, case1_grid, start, from_crouch=False), robot)
    return robot, crawl, stand
