"""QoS profiles shared by the nodes (DESIGN section 4)."""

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
