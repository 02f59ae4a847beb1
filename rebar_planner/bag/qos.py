"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``), without rclpy.

Metadata version 9 (Jazzy) writes policies by name (``keep_last``, ``reliable``,
``transient_local``) and durations as ``{sec, nsec}``; versions up to 8 wrote the rmw enum
integers. Both are read. The nodes convert to and from ``rclpy.qos.QoSProfile``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml

from rebar_planner.bag import yaml_style
from rebar_planner.bag.errors import BagError

INFINITE_NS = 9223372036854775807  # RMW_DURATION_INFINITE
# "Infinity" as some rmw implementations wrote it before RMW_DURATION_INFINITE existed (Foxy bags).
_FOXY_INFINITIES = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF), (9223372036, 854775807)}

# rmw enum values, in the order of rmw/types.h.
HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown", "best_available")


@dataclass(frozen=True)
class QosProfile:
    """One publisher's offered QoS; durations in ns, ``INFINITE_NS`` for unlimited."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: str = "system_default"
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    @property
    def latched(self) -> bool:
        """True for reliable + transient_local: late subscribers get the last message."""
        return self.durability == "transient_local"


def _duration_to_dict(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _duration_from_dict(node: dict[str, Any]) -> int:
    sec, nsec = int(node["sec"]), int(node["nsec"])
    if (sec, nsec) in _FOXY_INFINITIES:
        return INFINITE_NS
    return sec * 1_000_000_000 + nsec


def _policy(value: Any, names: tuple[str, ...], what: str) -> str:
    if isinstance(value, bool):
        raise BagError(f"QoS {what}: {value!r} is not a policy")
    if isinstance(value, int):
        if not 0 <= value < len(names):
            raise BagError(f"QoS {what}: enum value {value} out of range 0..{len(names) - 1}")
        return names[value]
    name = str(value).lower()
    if name not in names:
        raise BagError(f"QoS {what}: unknown policy {value!r} (expected one of {', '.join(names)})")
    return name


def profile_to_dict(profile: QosProfile) -> dict[str, Any]:
    """The version-9 mapping of one profile, keys in rosbag2's order."""
    return {
        "history": profile.history,
        "depth": profile.depth,
        "reliability": profile.reliability,
        "durability": profile.durability,
        "deadline": _duration_to_dict(profile.deadline_ns),
        "lifespan": _duration_to_dict(profile.lifespan_ns),
        "liveliness": profile.liveliness,
        "liveliness_lease_duration": _duration_to_dict(profile.liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": profile.avoid_ros_namespace_conventions,
    }


def profile_from_dict(node: dict[str, Any]) -> QosProfile:
    """One profile from either the named (v9) or the integer (v4-v8) form."""
    try:
        return QosProfile(
            history=_policy(node["history"], HISTORY, "history"),
            depth=int(node["depth"]),
            reliability=_policy(node["reliability"], RELIABILITY, "reliability"),
            durability=_policy(node["durability"], DURABILITY, "durability"),
            deadline_ns=_duration_from_dict(node["deadline"]),
            lifespan_ns=_duration_from_dict(node["lifespan"]),
            liveliness=_policy(node["liveliness"], LIVELINESS, "liveliness"),
            liveliness_lease_duration_ns=_duration_from_dict(node["liveliness_lease_duration"]),
            avoid_ros_namespace_conventions=bool(node["avoid_ros_namespace_conventions"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise BagError(f"QoS profile {node!r}: missing or bad field {exc}") from None


def profiles_to_yaml(profiles: list[QosProfile]) -> str:
    """The YAML string rosbag2 puts in an MCAP channel's ``offered_qos_profiles``."""
    if not profiles:
        return "[]"  # what YAML::Dump writes for an empty sequence
    return yaml_style.dump([profile_to_dict(p) for p in profiles])


def profiles_from_yaml(value: str | list[Any] | None) -> list[QosProfile]:
    """Profiles from a YAML string (MCAP channel, metadata v4-v8) or an already parsed list (v9)."""
    if not value:
        return []
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise BagError(f"offered_qos_profiles is not YAML: {exc}") from None
    if not isinstance(value, list):
        raise BagError(f"offered_qos_profiles: expected a list, got {type(value).__name__}")
    return [profile_from_dict(node) for node in value]


def request_for_offers(offers: list[QosProfile], depth: int) -> QosProfile:
    """The subscription QoS that connects to every offering publisher (rosbag2 ``adapt_request_to_offers``).

    Reliable only if every publisher is reliable; transient_local only if every publisher is, so
    that latched messages are received without excluding volatile publishers.
    """
    reliable = bool(offers) and all(p.reliability == "reliable" for p in offers)
    latched = bool(offers) and all(p.durability == "transient_local" for p in offers)
    return QosProfile(
        history="keep_last",
        depth=depth,
        reliability="reliable" if reliable else "best_effort",
        durability="transient_local" if latched else "volatile",
    )


def offer_for_playback(recorded: list[QosProfile], depth: int) -> QosProfile:
    """The publisher QoS for replaying a topic: what the recorded publishers offered, latched again.

    Profiles that disagree on reliability or durability fall back to reliable + volatile (as
    rosbag2 ``adapt_offer_to_recorded_offers``). A latched topic keeps one message, like the
    project's LATCHED profile; others keep ``depth``.
    """
    known = [p for p in recorded if p.reliability in ("reliable", "best_effort")]
    reliabilities = {p.reliability for p in known}
    durabilities = {p.durability for p in known if p.durability in ("transient_local", "volatile")}
    reliability = reliabilities.pop() if len(reliabilities) == 1 else "reliable"
    durability = durabilities.pop() if len(durabilities) == 1 else "volatile"
    return QosProfile(
        history="keep_last",
        depth=1 if durability == "transient_local" else depth,
        reliability=reliability,
        durability=durability,
    )
