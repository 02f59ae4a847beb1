"""``metadata.yaml`` of a rosbag2 directory (version 9, as Jazzy writes it), and its reading.

The same mapping, without the ``rosbag2_bagfile_information`` key, is what rosbag2 stores in
each MCAP file's ``rosbag2`` metadata record (key ``serialized_metadata``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rebar_planner.bag import yaml_style
from rebar_planner.bag.errors import BagError
from rebar_planner.bag.qos import QosProfile, profile_to_dict, profiles_from_yaml, profiles_to_yaml

METADATA_FILENAME = "metadata.yaml"
METADATA_VERSION = 9
NO_TIME_NS = 9223372036854775807  # starting time of a bag or file without messages (nanoseconds::max)


@dataclass
class TopicMetadata:
    """What a bag knows of one topic: name, type, encoding, the publishers' QoS and the type hash."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: list[QosProfile] = field(default_factory=list)
    type_description_hash: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "type": self.type,
            "serialization_format": self.serialization_format,
            "offered_qos_profiles": [profile_to_dict(p) for p in self.offered_qos_profiles],
            "type_description_hash": self.type_description_hash,
        }

    @property
    def qos_yaml(self) -> str:
        """The profiles as the YAML string of an MCAP channel's metadata."""
        return profiles_to_yaml(self.offered_qos_profiles)


@dataclass
class TopicInformation:
    topic_metadata: TopicMetadata
    message_count: int = 0


@dataclass
class FileInformation:
    """One storage file of the bag; times in ns since the epoch."""

    path: str
    starting_time_ns: int = NO_TIME_NS
    duration_ns: int = 0
    message_count: int = 0

    def add_message(self, log_time_ns: int) -> None:
        end = self.end_time_ns if self.message_count else log_time_ns
        self.starting_time_ns = min(self.starting_time_ns, log_time_ns)
        self.duration_ns = max(end, log_time_ns) - self.starting_time_ns
        self.message_count += 1

    @property
    def end_time_ns(self) -> int:
        return self.starting_time_ns + self.duration_ns


@dataclass
class BagMetadata:
    """The whole bag: its files, topics with message counts, time span; times in ns."""

    relative_file_paths: list[str] = field(default_factory=list)
    files: list[FileInformation] = field(default_factory=list)
    topics_with_message_count: list[TopicInformation] = field(default_factory=list)
    starting_time_ns: int = NO_TIME_NS
    duration_ns: int = 0
    message_count: int = 0
    version: int = METADATA_VERSION
    storage_identifier: str = "mcap"
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict[str, str] | None = None
    ros_distro: str = "jazzy"

    def topic(self, name: str) -> TopicInformation:
        for info in self.topics_with_message_count:
            if info.topic_metadata.name == name:
                return info
        names = [t.topic_metadata.name for t in self.topics_with_message_count]
        raise BagError(f"topic {name!r} is not in the bag (topics: {names})")

    def refresh_totals(self) -> None:
        """Recompute bag time span and message count from the files."""
        timed = [f for f in self.files if f.message_count]
        self.message_count = sum(f.message_count for f in self.files)
        if timed:
            self.starting_time_ns = min(f.starting_time_ns for f in timed)
            self.duration_ns = max(f.end_time_ns for f in timed) - self.starting_time_ns
        else:
            self.starting_time_ns, self.duration_ns = NO_TIME_NS, 0

    def to_dict(self) -> dict[str, Any]:
        """The mapping in rosbag2's key order (``convert<BagMetadata>::encode``)."""
        return {
            "version": self.version,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": self.duration_ns},
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": t.topic_metadata.to_dict(), "message_count": t.message_count}
                for t in self.topics_with_message_count
            ],
            "compression_format": self.compression_format,
            "compression_mode": self.compression_mode,
            "relative_file_paths": list(self.relative_file_paths),
            "files": [
                {
                    "path": f.path,
                    "starting_time": {"nanoseconds_since_epoch": f.starting_time_ns},
                    "duration": {"nanoseconds": f.duration_ns},
                    "message_count": f.message_count,
                }
                for f in self.files
            ],
            "custom_data": dict(self.custom_data) if self.custom_data else None,
            "ros_distro": self.ros_distro,
        }

    def serialized(self) -> str:
        """The text of the MCAP ``rosbag2`` record's ``serialized_metadata``."""
        return yaml_style.dump(self.to_dict())

    @classmethod
    def from_dict(cls, node: dict[str, Any]) -> BagMetadata:
        """Parse metadata of versions 4 to 9 (older QoS strings and missing newer keys accepted)."""
        try:
            version = int(node["version"])
            topics = [
                TopicInformation(
                    TopicMetadata(
                        name=t["topic_metadata"]["name"],
                        type=t["topic_metadata"]["type"],
                        serialization_format=t["topic_metadata"]["serialization_format"],
                        offered_qos_profiles=profiles_from_yaml(t["topic_metadata"].get("offered_qos_profiles")),
                        type_description_hash=t["topic_metadata"].get("type_description_hash") or "",
                    ),
                    int(t["message_count"]),
                )
                for t in node.get("topics_with_message_count") or []
            ]
            files = [
                FileInformation(
                    path=f["path"],
                    starting_time_ns=int(f["starting_time"]["nanoseconds_since_epoch"]),
                    duration_ns=int(f["duration"]["nanoseconds"]),
                    message_count=int(f["message_count"]),
                )
                for f in node.get("files") or []
            ]
            custom = node.get("custom_data")
            return cls(
                version=version,
                storage_identifier=node["storage_identifier"],
                relative_file_paths=[str(p) for p in node["relative_file_paths"]],
                files=files,
                topics_with_message_count=topics,
                starting_time_ns=int(node["starting_time"]["nanoseconds_since_epoch"]),
                duration_ns=int(node["duration"]["nanoseconds"]),
                message_count=int(node["message_count"]),
                compression_format=node.get("compression_format") or "",
                compression_mode=node.get("compression_mode") or "",
                custom_data={str(k): str(v) for k, v in custom.items()} if custom else None,
                ros_distro=node.get("ros_distro") or "",
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise BagError(f"bag metadata: missing or bad key {exc}") from None


def write_metadata_file(directory: Path, metadata: BagMetadata) -> Path:
    """Write ``metadata.yaml`` atomically (a crash leaves the old file or the new one, never half)."""
    path = Path(directory) / METADATA_FILENAME
    tmp = path.with_name(f".{METADATA_FILENAME}.tmp")
    tmp.write_text(yaml_style.dump({"rosbag2_bagfile_information": metadata.to_dict()}) + "\n")
    os.replace(tmp, path)
    return path


def read_metadata_file(directory: Path) -> BagMetadata:
    """Parse ``<directory>/metadata.yaml``."""
    path = Path(directory) / METADATA_FILENAME
    try:
        node = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise BagError(f"cannot read {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise BagError(f"{path} is not YAML: {exc}") from None
    if not isinstance(node, dict) or "rosbag2_bagfile_information" not in node:
        raise BagError(f"{path}: no rosbag2_bagfile_information mapping")
    return BagMetadata.from_dict(node["rosbag2_bagfile_information"])
