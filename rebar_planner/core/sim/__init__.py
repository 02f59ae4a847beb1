"""MuJoCo simulation of the robot on the rebar grid (world building, sensors, joint commands)."""

from rebar_planner.core.sim.parameters import SimParameters
from rebar_planner.core.sim.simulator import JointCommand, RebarSim, SensorReading

__all__ = ["JointCommand", "RebarSim", "SensorReading", "SimParameters"]
