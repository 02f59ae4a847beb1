"""The newest ``/diagnostics`` values of every status, as the harness node receives them."""

from __future__ import annotations


class DiagnosticsWatch:
    """Subscribes ``/diagnostics``; ``values[name]`` is the newest key/value dict of the status ``name``."""

    def __init__(self, harness, topic: str = "/diagnostics") -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.values: dict[str, dict[str, str]] = {}
        self._harness = harness
        self._subscription = harness.node.create_subscription(DiagnosticArray, topic, self._on_message, 10)

    def _on_message(self, msg) -> None:
        for status in msg.status:
            self.values[status.name] = {kv.key: kv.value for kv in status.values}

    def wait_for(self, name: str, predicate=lambda values: True, timeout_s: float = 10.0) -> dict[str, str]:
        """Spin until status ``name`` arrives with values that satisfy ``predicate``; returns them."""
        self._harness.spin_until(lambda: name in self.values and predicate(self.values[name]), timeout_s,
                                 f"/diagnostics status {name!r}")
        return self.values[name]

    def close(self) -> None:
        self._harness.node.destroy_subscription(self._subscription)
