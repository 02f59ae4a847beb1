"""``/diagnostics`` (diagnostic_msgs/DiagnosticArray) from a node's figures, as ROS 2 tools expect them."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

DIAGNOSTICS_TOPIC = "diagnostics"
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def _text(value: object) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def diagnostic_status(node: Node, name: str, level: bytes, message: str, values: dict[str, object]) -> DiagnosticStatus:
    """One status named ``<node name>: <name>`` with ``values`` as key/value strings."""
    return DiagnosticStatus(level=level, name=f"{node.get_name()}: {name}", message=message,
                            hardware_id=node.get_fully_qualified_name(),
                            values=[KeyValue(key=k, value=_text(v)) for k, v in values.items()])


class DiagnosticsPublisher:
    """Publishes the statuses ``collect()`` returns every ``period_s`` of wall time (steady clock)."""

    def __init__(self, node: Node, collect, period_s: float = 1.0) -> None:
        from rclpy.clock import Clock, ClockType

        self._node, self._collect = node, collect
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        node.create_timer(period_s, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self) -> None:
        """Send the current statuses now."""
        msg = DiagnosticArray(status=list(self._collect()))
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)
