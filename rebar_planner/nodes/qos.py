"""QoS profiles shared by the nodes (docs/interfaces.md)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

# Latched data (grid, plans, paths): late joiners get the last message.
LATCHED = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# Sensor streams, as a real driver publishes them.
SENSOR = qos_profile_sensor_data

# Commands and reports: reliable, volatile.
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# /tf as tf2's broadcaster sends it (reliable, a deep volatile history); /tf_static and /robot_description are
# LATCHED, as tf2's static broadcaster and robot_state_publisher send them.
TF = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# Services and actions: a request burst waits in the server's reader until a callback takes it, and the
# answers wait in its writer until each client has them. rmw's default (KEEP_LAST 10) drops a burst's
# eleventh request without a word; every service and action of the project keeps this many instead
# (the parameter service_queue_depth of contact_planner.yaml and to_server.yaml). Clients that burst
# should use the same profile: a client's writer drops its own unsent requests beyond its depth.
SERVICE_QUEUE_DEPTH = 1000


def service_qos(depth: int = SERVICE_QUEUE_DEPTH) -> QoSProfile:
    """Reliable, volatile, KEEP_LAST ``depth``: the requests (and answers) of a burst that are kept."""
    if depth < 1:
        raise ValueError(f"service_queue_depth must be >= 1, got {depth}")
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def action_qos(depth: int = SERVICE_QUEUE_DEPTH) -> dict[str, QoSProfile]:
    """ActionServer / ActionClient keyword arguments: the goal, result and cancel services sized like a service."""
    profile = service_qos(depth)
    return {"goal_service_qos_profile": profile, "result_service_qos_profile": profile,
            "cancel_service_qos_profile": profile}
