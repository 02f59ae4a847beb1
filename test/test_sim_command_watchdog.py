"""The sim's command watchdog (run before each step by the sim node in real time): a controller that stops
commanding leaves the joints on damping only."""

from __future__ import annotations

import numpy as np
import pytest

from rebar_planner.core.sim import JointCommand, RebarSim, SimParameters

TIMEOUT_S = 0.02


def holding(robot, sim: RebarSim) -> JointCommand:
    """A stiff hold of the joints where they are, with a feed-forward effort."""
    q = sim.configuration()[0][7:]
    n = robot.nj
    return JointCommand(q, np.zeros(n), np.full(n, 1.0), np.full(n, 80.0), np.full(n, 2.0))


def run(sim: RebarSim, duration_s: float) -> None:
    """Step as the sim node does in real time: the watchdog, then the physics step."""
    for _ in range(round(duration_s / sim.params.timestep_s)):
        sim.check_command_timeout()
        sim.step()


def test_no_command_for_the_timeout_switches_to_damping_until_the_next_command(robot, case1_grid):
    params = SimParameters(command_timeout_s=TIMEOUT_S, command_timeout_kd_n_m_s_rad=3.0)
    sim = RebarSim(robot, case1_grid, params)
    run(sim, 0.1)  # before any command: nothing to time out
    assert not sim.command_timed_out
    command = holding(robot, sim)
    sim.set_command(command)
    run(sim, TIMEOUT_S - params.timestep_s)
    assert not sim.command_timed_out and sim.command is command
    run(sim, 3 * params.timestep_s)  # the step that starts a timestep past the timeout trips it
    assert sim.command_timed_out and sim.command_timeouts == 1
    assert sim.command_timed_out_at_s - sim.command_set_s == pytest.approx(TIMEOUT_S + params.timestep_s)
    assert np.all(sim.command.kp == 0.0) and np.all(sim.command.effort == 0.0)
    assert np.all(sim.command.kd == 3.0)
    _, v = sim.configuration()
    sim.step()
    assert np.allclose(sim.read_sensors().joint_efforts, -3.0 * v[6:], atol=1e-9)  # tau = -kd dq, clamped none
    sim.set_command(command)
    assert not sim.command_timed_out and sim.command is command
    sim.reset(sim.configuration()[0])
    run(sim, 0.1)  # a reset forgets the last command: nothing to time out again
    assert not sim.command_timed_out


def test_the_watchdog_is_off_at_zero_and_refuses_nonsense(robot, case1_grid):
    sim = RebarSim(robot, case1_grid, SimParameters(command_timeout_s=0.0))
    sim.set_command(holding(robot, sim))
    run(sim, 0.1)
    assert not sim.command_timed_out
    held = RebarSim(robot, case1_grid)  # a plain RebarSim is a zero-order hold: it never checks by itself
    held.set_command(holding(robot, held))
    held.advance(0.5)
    assert not held.command_timed_out
    for bad in ({"command_timeout_s": -1.0}, {"command_timeout_s": float("nan")},
                {"command_timeout_kd_n_m_s_rad": -0.1}):
        with pytest.raises(ValueError):
            SimParameters(**bad)
