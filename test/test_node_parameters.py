"""Issue #17 part 3: one source of truth for parameters.

The shipped config/params files list exactly the dataclass defaults; every node, started over DDS through the
harness, describes each of its parameters (description, range where one is known, read-only unless live); a
read-only or out-of-range set is refused with a reason; a gain change reaches the running controller; a
grid_map ``grid_file`` set publishes the new grid or is refused.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from rebar_planner.core.accumulate import AccumulateParameters
from rebar_planner.core.control.controller import ControllerParameters
from rebar_planner.core.control.estimator import EstimatorParameters
from rebar_planner.core.control.mpc import MpcParameters
from rebar_planner.core.control.wbc import WbcParameters
from rebar_planner.core.experience import ExperienceParameters
from rebar_planner.core.mode_graph import ModeGraphParameters
from rebar_planner.core.params_doc import field_doc
from rebar_planner.core.params_file import load_parameters, parameters_from_mapping, read_ros_parameters
from rebar_planner.core.projection import ProjectionParameters
from rebar_planner.core.reachability import ReachabilityParameters
from rebar_planner.core.search import SearchParameters
from rebar_planner.core.sim import SimParameters
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.torso import TorsoPlannerParameters
from rebar_planner.nodes.parameters import ros_value
from rebar_planner.paths import config_path

# Which dataclass a node declares under which prefix (the nodes' NodeParameters.declare calls), and the
# fields a node does not declare.
GROUPS: dict[str, list[tuple[str, type, tuple[str, ...]]]] = {
    "controller": [("", ControllerParameters, ()), ("mpc.", MpcParameters, ()),
                   ("wbc.", WbcParameters, ("control_period_s",)), ("estimator.", EstimatorParameters, ())],
    "sim": [("", SimParameters, ())],
    "to_server": [("", TOParameters, ()), ("projection.", ProjectionParameters, ())],
    "torso_planner": [("", TorsoPlannerParameters, ())],
    "contact_planner": [("reachability.", ReachabilityParameters, ()), ("mode_graph.", ModeGraphParameters, ()),
                        ("search.", SearchParameters, ()), ("experience.", ExperienceParameters, ()),
                        ("trial.", AccumulateParameters, ("use_torso_path", "run_name"))],
}
ROS_OWN = {"use_sim_time", "start_type_description_service"}  # declared by rclpy itself


def flatten(mapping: dict, prefix: str = "") -> dict:
    """``{"wbc": {"kp_swing": 1.0}}`` -> ``{"wbc.kp_swing": 1.0}``."""
    flat = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[prefix + key] = value
    return flat


def dataclass_defaults(obj, prefix: str, exclude: tuple[str, ...] = ()) -> dict:
    """Dotted ROS names and ROS values of a dataclass's defaults (nested dataclasses flattened)."""
    flat = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.name in exclude:
            continue
        if dataclasses.is_dataclass(value):
            flat.update(dataclass_defaults(value, f"{prefix}{f.name}."))
        else:
            flat[prefix + f.name] = ros_value(value)
    return flat


def yaml_parameters(node: str) -> dict:
    return flatten(read_ros_parameters(config_path("params", f"{node}.yaml")))


@pytest.mark.parametrize("node", sorted(GROUPS))
def test_the_shipped_yaml_lists_every_dataclass_default_as_it_is(node):
    """config/params/<node>.yaml = the dataclass defaults, value and type (a 0 where a float is due would be a
    type error at start-up), every field listed; no dataclass default lives anywhere else."""
    in_file = yaml_parameters(node)
    for prefix, cls, exclude in GROUPS[node]:
        defaults = dataclass_defaults(cls(), prefix, exclude)
        missing = sorted(set(defaults) - set(in_file))
        assert not missing, f"{node}.yaml lacks {missing}"
        for name, default in defaults.items():
            value = in_file[name]
            assert value == default and type(value) is type(default), \
                f"{node}.yaml {name}: {value!r}, the code's default is {default!r}"
            if isinstance(default, list) and default:
                assert all(type(v) is type(d) for v, d in zip(value, default, strict=True)), name


def test_every_parameter_dataclass_field_is_documented():
    for groups in GROUPS.values():
        for _, cls, exclude in groups:
            for f in dataclasses.fields(cls):
                if f.name in exclude or dataclasses.is_dataclass(f.default_factory if f.default_factory
                                                                 is not dataclasses.MISSING else None):
                    continue
                doc = field_doc(f)
                assert doc is not None and doc.description, f"{cls.__name__}.{f.name} has no description"


def test_the_one_reader_names_an_unknown_key(tmp_path):
    path = tmp_path / "contact_planner.yaml"
    path.write_text("/**:\n  ros__parameters:\n    search:\n      w_DD: 0.2\n")
    with pytest.raises(ValueError, match=r"'search\.w_DD'"):
        load_parameters(SearchParameters, path, "search")
    with pytest.raises(ValueError, match="'bogus'"):
        parameters_from_mapping(TOParameters, {"bogus": 1})
    with pytest.raises(ValueError, match=r"'reachability\.outliers\.margin'"):
        parameters_from_mapping(ReachabilityParameters, {"outliers": {"margin": 1.0}}, "reachability.")
    path.write_text("/**:\n  ros__parameters:\n    latency_s: 0.002\n    lockstep: true\n    bogus: 1\n")
    with pytest.raises(ValueError, match="'bogus'"):
        SimParameters.from_yaml(path)  # the node's own keys (lockstep) are not errors, a typo is
    assert SimParameters.from_yaml(config_path("params", "sim.yaml")) == SimParameters()
    assert TOParameters.from_yaml(config_path("params", "to_server.yaml")) == TOParameters()
    assert ExperienceParameters.from_yaml(config_path("params", "contact_planner.yaml")) == ExperienceParameters()


def test_j_max_is_one_threshold():
    assert TOParameters().cost_max == AccumulateParameters().cost_max


# ---------------------------------------------------------------------------------------- over DDS

def _client(harness, srv_type, node: str, service: str, request, timeout_s: float = 30.0):
    return harness.call(srv_type, f"/{node}/{service}", request, timeout_s)


def list_names(harness, node: str) -> list[str]:
    from rcl_interfaces.srv import ListParameters

    return list(_client(harness, ListParameters, node, "list_parameters", ListParameters.Request()).result.names)


def describe(harness, node: str, names: list[str]) -> dict:
    from rcl_interfaces.srv import DescribeParameters

    request = DescribeParameters.Request(names=names)
    response = _client(harness, DescribeParameters, node, "describe_parameters", request)
    return {d.name: d for d in response.descriptors}


def get(harness, node: str, names: list[str]) -> dict:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    response = _client(harness, GetParameters, node, "get_parameters", GetParameters.Request(names=names))
    return {n: parameter_value_to_python(v) for n, v in zip(names, response.values, strict=True)}


def set_one(harness, node: str, name: str, value):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return _client(harness, SetParameters, node, "set_parameters", request).results[0]


def _bag(tmp_path: Path) -> Path:
    from test.test_player_node import write_bag

    write_bag(tmp_path / "bag")
    return tmp_path / "bag"


@pytest.mark.slow  # starts every node (the TO server builds its problem, the contact planner fits reachability)
def test_every_node_describes_every_parameter_and_defaults_to_its_yaml(harness, tmp_path):
    """list + describe + get over DDS: a description for each parameter, a range for each documented one,
    read-only unless live; started without a file, each node's values are its YAML file's, name for name."""
    starts = {
        "grid_map": {},
        "torso_planner": {},
        "controller": {},
        "sim": {},
        "to_server": {},
        "contact_planner": {"experience_db": str(tmp_path / "experience.sqlite"),
                            "reachability_cache_dir": str(tmp_path / "cache")},
        "recorder": {"bag_path": str(tmp_path / "recorded")},
        "player": {"bag_path": str(_bag(tmp_path)), "exit_when_done": False},
    }
    for node, parameters in starts.items():
        harness.start(node, parameters=parameters, ready_service=f"/{node}/describe_parameters", timeout_s=240.0)
    for node, parameters in starts.items():
        names = [n for n in list_names(harness, node) if n not in ROS_OWN]
        descriptors = describe(harness, node, names)
        assert set(descriptors) == set(names), node
        for name, d in descriptors.items():
            assert d.description, f"{node} {name}: no description"
            assert ("restart" in d.additional_constraints) == d.read_only, f"{node} {name}: {d}"
            assert d.read_only or "live" in d.additional_constraints, f"{node} {name}"
        ranged = sum(bool(d.floating_point_range or d.integer_range) for d in descriptors.values())
        assert ranged > 0, f"{node}: no parameter has a range"
        if node in ("controller", "contact_planner", "grid_map"):
            assert any(not d.read_only for d in descriptors.values()), f"{node}: nothing is live"
        path = config_path("params", f"{node}.yaml")
        assert path.is_file(), f"{node} has no config/params file"
        in_file = {k: v for k, v in yaml_parameters(node).items() if k not in ROS_OWN}
        if node == "sim":
            assert "reset_configuration" not in in_file  # unset: the grid's start (a comment in the file)
            names.remove("reset_configuration")
        assert set(in_file) == set(names), f"{node}: file {sorted(set(in_file) ^ set(names))}"
        # Not compared: those started with another value, and the string arrays unset by default (a YAML file
        # cannot write an empty list of strings: it lists [""], whose empty entries are ignored).
        compared = {name: value for name, value in in_file.items() if name not in parameters
                    and name not in ("remap", "custom_data") and not (node == "player" and name == "topics")}
        values = get(harness, node, sorted(compared))
        for name, value in compared.items():
            assert values[name] == value or (isinstance(value, float) and math.isclose(values[name], value)), \
                f"{node} {name}: node {values[name]!r}, file {value!r}"

    # The contact planner's search weights are live, validated by range and by SearchParameters; its graph is not.
    assert set_one(harness, "contact_planner", "search.w_D", 0.5).successful
    assert get(harness, "contact_planner", ["search.w_D"]) == {"search.w_D": 0.5}
    refused = set_one(harness, "contact_planner", "search.heuristic_weight", 0.5)
    assert not refused.successful and "out of range" in refused.reason
    refused = set_one(harness, "contact_planner", "mode_graph.slice_width_m", 0.1)
    assert not refused.successful and "read-only" in refused.reason
    for node, name, value in (("sim", "latency_s", 0.002), ("to_server", "knots", 40),
                              ("torso_planner", "tau_m", 0.2), ("recorder", "compression", "lz4")):
        refused = set_one(harness, node, name, value)
        assert not refused.successful and "read-only" in refused.reason, (node, name)


@pytest.mark.slow
def test_controller_refuses_read_only_and_out_of_range_sets_and_applies_a_gain(harness):
    """A read-only set is refused with the reason, an out-of-range or invalid one too (the value stays); a live
    gain change reaches the running controller: the next safe-stop command carries the new joint damping."""
    import numpy as np
    from nav_msgs.msg import Odometry
    from rebar_msgs_py.msg import JointCommand
    from sensor_msgs.msg import Imu, JointState

    from rebar_planner.core.robot import RobotModel
    from rebar_planner.nodes.conversions import stamp_msg
    from rebar_planner.nodes.qos import RELIABLE, SENSOR

    harness.start("controller", params_file=config_path("params", "controller.yaml"),
                  parameters={"use_sim_time": False}, ready_service="/controller/describe_parameters")
    d = describe(harness, "controller", ["wbc.hierarchy", "wbc.kp_swing", "safe_stop_kd"])
    assert d["wbc.hierarchy"].read_only and "restart" in d["wbc.hierarchy"].additional_constraints
    assert "strict" in d["wbc.hierarchy"].additional_constraints
    assert not d["wbc.kp_swing"].read_only and d["wbc.kp_swing"].floating_point_range[0].from_value == 0.0
    assert "stiffness" in d["wbc.kp_swing"].description

    refused = set_one(harness, "controller", "wbc.hierarchy", "weighted")
    assert not refused.successful and "read-only" in refused.reason
    refused = set_one(harness, "controller", "wbc.kp_swing", -1.0)
    assert not refused.successful and "out of range" in refused.reason
    refused = set_one(harness, "controller", "fall_tilt_rad", 0.0)  # in range, but the dataclass refuses it
    assert not refused.successful and "tilt_rad must be positive" in refused.reason
    refused = set_one(harness, "controller", "wbc.kp_swing", 10)  # an integer where a double is due
    assert not refused.successful and "type" in refused.reason.lower()
    assert get(harness, "controller", ["wbc.hierarchy", "wbc.kp_swing"]) == {"wbc.hierarchy": "strict",
                                                                             "wbc.kp_swing": 2500.0}

    joints = RobotModel.from_yaml().joint_names
    commands: list = []
    harness.node.create_subscription(JointCommand, "/joint_command", commands.append, RELIABLE)
    publishers = [harness.node.create_publisher(t, topic, SENSOR)
                  for t, topic in ((JointState, "/joint_states"), (Imu, "/imu"), (Odometry, "/odom"))]

    def command_at(t_s: float) -> JointCommand:
        """Publish one state stamped t_s (re-sent until answered) and return the controller's answer to it."""
        step = round(t_s / ControllerParameters().wbc_period_s)
        state = (JointState(name=joints, position=[0.0] * 12, velocity=[0.0] * 12), Imu(), Odometry())
        for msg in state:
            msg.header.stamp = stamp_msg(t_s)
        state[1].orientation.w = state[2].pose.pose.orientation.w = 1.0
        state[2].pose.pose.position.z = 0.3

        def answered() -> bool:
            if not any(c.step == step for c in commands):
                for publisher, msg in zip(publishers, state, strict=True):
                    publisher.publish(msg)
            return any(c.step == step for c in commands)

        harness.spin_until(answered, 20.0, f"a joint command for step {step}")
        return next(c for c in commands if c.step == step)

    before = command_at(1.0)
    assert np.allclose(before.kd, ControllerParameters().safe_stop_kd)
    applied = set_one(harness, "controller", "safe_stop_kd", 3.5)
    assert applied.successful, applied.reason
    after = command_at(1.002)
    assert np.allclose(after.kd, 3.5), list(after.kd)
    applied = set_one(harness, "controller", "wbc.kp_swing", 1800.0)  # rebuilds the WBC with it
    assert applied.successful, applied.reason
    assert np.allclose(command_at(1.004).kd, 3.5)  # still answering, with the new gains
    assert get(harness, "controller", ["safe_stop_kd", "wbc.kp_swing"]) == {"safe_stop_kd": 3.5,
                                                                            "wbc.kp_swing": 1800.0}


@pytest.mark.slow
def test_grid_map_grid_file_set_publishes_the_new_grid_or_is_refused(harness):
    from rebar_msgs_py.msg import RebarGrid

    from rebar_planner.core.grid import load_grid
    from rebar_planner.nodes.qos import LATCHED
    from rebar_planner.paths import grid_path

    case1, case2 = (load_grid(grid_path(name)).name for name in ("case1", "case2"))

    harness.start("grid_map", parameters={"grid_file": "case1"}, ready_topic="/rebar_grid")
    names: list[str] = []
    harness.node.create_subscription(RebarGrid, "/rebar_grid", lambda m: names.append(m.name), LATCHED)
    harness.spin_until(lambda: names == [case1], 10.0, "case1 on /rebar_grid")
    result = set_one(harness, "grid_map", "grid_file", "case2")
    assert result.successful, result.reason
    harness.spin_until(lambda: names[-1:] == [case2], 10.0, "case2 on /rebar_grid")
    refused = set_one(harness, "grid_map", "grid_file", "no_such_grid")
    assert not refused.successful and "no_such_grid" in refused.reason
    assert get(harness, "grid_map", ["grid_file"]) == {"grid_file": "case2"}
    harness.spin_once(0.5)
    assert names == [case1, case2]  # the refused file published nothing


def test_retune_rebuilds_the_wbc_and_mpc_with_the_new_gains_keeping_the_widened_cones(robot):
    """The controller's live change: new gains take effect, the friction the reference widened the cones to stays."""
    from rebar_planner.core.control.controller import LocomotionController

    controller = LocomotionController(robot)
    controller.wbc.set_friction(0.5)  # as a reference that uses more friction widens it
    controller.mpc.set_friction(0.45)
    controller.retune(ControllerParameters(safe_stop_kd=3.0), MpcParameters(weight_force=1e-3),
                      WbcParameters(kp_swing=1800.0))
    assert controller.wbc.p.kp_swing == 1800.0 and controller.wbc.friction == 0.5
    assert controller.mpc.p.weight_force == 1e-3 and controller.mpc.friction == 0.45
    assert controller.safe_command().kd.tolist() == [3.0] * robot.nj
    with pytest.raises(ValueError, match="wbc_period_s"):
        controller.retune(ControllerParameters(wbc_period_s=0.004))


def test_a_node_refuses_to_start_on_a_parameter_it_does_not_declare(ros_domain, tmp_path):
    """rclpy ignores an override no one declares; a typo in a user's file must not silently mean the default."""
    import rclpy

    from rebar_planner.nodes.grid_map import GridMapNode

    params = tmp_path / "grid_map.yaml"
    params.write_text("/**:\n  ros__parameters:\n    grid_file: case2\n    tall_obstacle_hieght: 0.2\n")
    rclpy.init(args=["--ros-args", "--params-file", str(params)], domain_id=ros_domain)
    try:
        with pytest.raises(ValueError, match="unknown parameter 'tall_obstacle_hieght'"):
            GridMapNode()
    finally:
        rclpy.try_shutdown()
