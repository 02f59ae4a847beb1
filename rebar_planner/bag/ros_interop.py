"""What the recorder and player need from rclpy: QoS conversion and message classes by type name.

The only module of bag/ that imports rclpy; the rest works on bytes and plain data.
"""

from __future__ import annotations

import importlib

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from rebar_planner.bag.errors import BagError
from rebar_planner.bag.qos import QosProfile
from rebar_planner.bag.schemas import split_type_name

_ENUMS = {
    "history": HistoryPolicy,
    "reliability": ReliabilityPolicy,
    "durability": DurabilityPolicy,
    "liveliness": LivelinessPolicy,
}


def _name(policy) -> str:
    return policy.name.lower()


def from_rclpy(profile: QoSProfile) -> QosProfile:
    """What a publisher offers, as reported by ``get_publishers_info_by_topic``."""
    return QosProfile(
        history=_name(profile.history),
        depth=int(profile.depth),
        reliability=_name(profile.reliability),
        durability=_name(profile.durability),
        deadline_ns=profile.deadline.nanoseconds,
        lifespan_ns=profile.lifespan.nanoseconds,
        liveliness=_name(profile.liveliness),
        liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def to_rclpy(profile: QosProfile) -> QoSProfile:
    """An rclpy profile for creating a subscription or publisher; unknown policies become system defaults."""

    def policy(field: str, value: str):
        enum = _ENUMS[field]
        return enum[value.upper()] if value.upper() in enum.__members__ and value != "unknown" else enum.SYSTEM_DEFAULT

    history = policy("history", profile.history)
    return QoSProfile(
        history=history,
        depth=max(profile.depth, 1) if history == HistoryPolicy.KEEP_LAST else profile.depth,
        reliability=policy("reliability", profile.reliability),
        durability=policy("durability", profile.durability),
        deadline=Duration(nanoseconds=profile.deadline_ns),
        lifespan=Duration(nanoseconds=profile.lifespan_ns),
        liveliness=policy("liveliness", profile.liveliness),
        liveliness_lease_duration=Duration(nanoseconds=profile.liveliness_lease_duration_ns),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def message_class(type_name: str) -> type:
    """The generated Python class of ``pkg/msg/Type`` (needed to create typed publishers and subscriptions)."""
    package, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f"{package}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type {type_name} is not importable here: {exc}") from None
