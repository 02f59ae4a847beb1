"""Writing a rosbag2 directory as Jazzy's ``ros2 bag record -s mcap`` does.

Layout: ``<bag>/metadata.yaml`` and ``<bag>/<bag>_<n>.mcap``. Each MCAP file has profile
``ros2``, one ``ros2msg`` schema per type (full dependency text), one channel per topic with
``offered_qos_profiles`` and ``topic_type_hash`` metadata, CDR payloads in compressed chunks, and a
``rosbag2`` metadata record (``serialized_metadata``) at open, split and close. The file splits
by size or duration. Crash safety: every committed chunk is followed on disk by a valid end of
file (``mcap_file``), and ``metadata.yaml`` is rewritten atomically at open, on each new topic,
each chunk commit, split and close, so a killed recorder leaves a bag that opens.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rebar_planner.bag import schemas
from rebar_planner.bag.errors import BagError
from rebar_planner.bag.mcap_file import COMPRESSIONS, McapStorageFile
from rebar_planner.bag.metadata import (
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    write_metadata_file,
)

DEFAULT_CHUNK_SIZE_BYTES = 768 * 1024  # libmcap's default, which rosbag2's MCAP plugin keeps
MIN_SPLIT_SIZE_BYTES = 64 * 1024


@dataclass
class WriterOptions:
    """How the bag is stored: chunk compression and size, splitting (0 = never), extra metadata."""

    compression: str = "zstd"
    chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES
    max_bagfile_size_bytes: int = 0
    max_bagfile_duration_s: float = 0.0
    fsync: bool = False
    ros_distro: str = "jazzy"
    custom_data: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.compression not in COMPRESSIONS:
            raise BagError(f"compression {self.compression!r} is not one of {sorted(COMPRESSIONS)}")
        if self.chunk_size_bytes <= 0:
            raise BagError(f"chunk_size_bytes must be positive, got {self.chunk_size_bytes}")
        if self.max_bagfile_size_bytes and self.max_bagfile_size_bytes < MIN_SPLIT_SIZE_BYTES:
            raise BagError(
                f"max_bagfile_size_bytes {self.max_bagfile_size_bytes} is below the minimum {MIN_SPLIT_SIZE_BYTES}"
            )
        if self.max_bagfile_duration_s < 0:
            raise BagError(f"max_bagfile_duration_s must be >= 0, got {self.max_bagfile_duration_s}")

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> WriterOptions:
        """Options from a mapping (YAML, node parameters); unknown keys are errors."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - known)
        if unknown:
            raise BagError(f"unknown writer option(s) {unknown}; known: {sorted(known)}")
        return cls(**values)


class BagWriter:
    """Writes one bag directory; use as a context manager or call ``close()``."""

    def __init__(self, path: str | Path, options: WriterOptions | None = None) -> None:
        self.path = Path(path)
        self.options = options or WriterOptions()
        if self.path.exists():
            raise BagError(f"bag directory already exists ({self.path}), can't overwrite existing bag")
        self.path.mkdir(parents=True)
        self._topics: dict[str, TopicInformation] = {}
        self._definitions: dict[str, str] = {}
        self.metadata = BagMetadata(
            ros_distro=self.options.ros_distro, custom_data=dict(self.options.custom_data) or None
        )
        self._file: McapStorageFile | None = None
        self._open_next_file()

    # --- storage files --------------------------------------------------------------------------
    def _file_name(self, index: int) -> str:
        return f"{self.path.name}_{index}.mcap"

    def _open_next_file(self) -> None:
        name = self._file_name(len(self.metadata.relative_file_paths))
        self._file = McapStorageFile(
            self.path / name, self.options.compression, self.options.chunk_size_bytes, self.options.fsync
        )
        self.metadata.relative_file_paths.append(name)
        self.metadata.files.append(FileInformation(path=name))
        for info in self._topics.values():
            self._register(info.topic_metadata)
        self._write_metadata_record()
        self._write_metadata_yaml()

    def _register(self, topic: TopicMetadata) -> None:
        assert self._file is not None
        channel_metadata = {"offered_qos_profiles": topic.qos_yaml, "topic_type_hash": topic.type_description_hash}
        self._file.add_topic(
            topic.name, topic.type, topic.serialization_format, self._definitions[topic.type], channel_metadata
        )

    def _finalize_metadata(self) -> None:
        self.metadata.topics_with_message_count = list(self._topics.values())
        self.metadata.refresh_totals()

    def _write_metadata_record(self) -> None:
        assert self._file is not None
        self._finalize_metadata()
        self._file.add_metadata("rosbag2", {"serialized_metadata": self.metadata.serialized()})

    def _write_metadata_yaml(self) -> None:
        self._finalize_metadata()
        write_metadata_file(self.path, self.metadata)

    # --- public API -----------------------------------------------------------------------------
    @property
    def topics(self) -> dict[str, TopicMetadata]:
        return {name: info.topic_metadata for name, info in self._topics.items()}

    def create_topic(self, topic: TopicMetadata, definition: str | None = None) -> None:
        """Add a topic; its ``ros2msg`` definition is looked up in the installed interfaces if not given."""
        if self._file is None:
            raise BagError(f"bag {self.path} is closed")
        existing = self._topics.get(topic.name)
        if existing is not None:
            if existing.topic_metadata.type != topic.type:
                raise BagError(
                    f"topic {topic.name}: already recorded as {existing.topic_metadata.type}, not {topic.type}"
                )
            return
        if topic.type not in self._definitions:
            if definition is None:
                definition = schemas.message_definition(topic.type)
            self._definitions[topic.type] = definition
        if not topic.type_description_hash:
            topic.type_description_hash = schemas.type_description_hash(topic.type)
        self._topics[topic.name] = TopicInformation(topic, 0)
        self._register(topic)
        self.flush()  # metadata.yaml then names the topic and counts only messages already on disk

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized message received at ``log_time_ns`` (ns since the epoch)."""
        if self._file is None:
            raise BagError(f"bag {self.path} is closed")
        info = self._topics.get(topic)
        if info is None:
            raise BagError(f"topic {topic!r} was not created in bag {self.path}")
        if log_time_ns < 0:
            raise BagError(f"topic {topic}: negative log time {log_time_ns} ns")
        if self._should_split(log_time_ns):
            self.split()
        sent_ns = log_time_ns if publish_time_ns is None else publish_time_ns
        committed = self._file.write(topic, bytes(data), log_time_ns, sent_ns)
        info.message_count += 1
        self.metadata.files[-1].add_message(log_time_ns)
        if committed:
            self._write_metadata_yaml()

    def _should_split(self, log_time_ns: int) -> bool:
        assert self._file is not None
        current = self.metadata.files[-1]
        if not current.message_count:
            return False
        if self.options.max_bagfile_size_bytes and self._file.size_bytes >= self.options.max_bagfile_size_bytes:
            return True
        max_ns = int(self.options.max_bagfile_duration_s * 1e9)
        return bool(max_ns) and log_time_ns - current.starting_time_ns > max_ns

    def flush(self) -> None:
        """Commit the chunk in progress and refresh ``metadata.yaml``: a crash after this loses nothing."""
        if self._file is None:
            return
        self._file.flush()
        self._write_metadata_yaml()

    def split(self) -> None:
        """Close the current file (with its summary) and continue in the next ``<bag>_<n>.mcap``."""
        if self._file is None:
            raise BagError(f"bag {self.path} is closed")
        self._write_metadata_record()
        self._file.finish()
        self._open_next_file()

    def close(self) -> None:
        """Finish the last file and write the final ``metadata.yaml``."""
        if self._file is None:
            return
        self._write_metadata_record()
        self._file.finish()
        self._file = None
        self._write_metadata_yaml()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
