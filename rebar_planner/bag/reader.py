"""Reading bags written by our recorder, by ``ros2 bag record -s mcap``, or single ``.mcap`` files.

The reader trusts ``metadata.yaml`` only as far as the MCAP files agree with it. A recorder that
was killed leaves metadata that lags the files (or files that lack their summary); the reader
then rebuilds the metadata from the files themselves (channels, schemas, counts, times) and says
so in ``metadata_was_stale``. ``reindex`` writes the rebuilt ``metadata.yaml`` back.
"""

from __future__ import annotations

import heapq
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from rebar_planner.bag.errors import BagError
from rebar_planner.bag.metadata import (
    METADATA_FILENAME,
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    read_metadata_file,
    write_metadata_file,
)
from rebar_planner.bag.qos import profiles_from_yaml

_INDEX = re.compile(r"_(\d+)\.mcap$")


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: CDR bytes and the times (ns since the epoch) it was logged and sent."""

    topic: str
    type: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


@dataclass
class _FileContent:
    """What one MCAP file holds, read from its summary or, for an unfinished file, by scanning."""

    info: FileInformation
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    counts: dict[int, int]
    complete: bool
    serialized_metadata: str | None


def _scan(path: Path) -> _FileContent:
    """Read every record up to the end, or up to the first damaged one (a killed writer's tail)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    counts: dict[int, int] = {}
    info = FileInformation(path=path.name)
    serialized = None
    with path.open("rb") as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                    info.add_message(record.log_time)
                elif isinstance(record, Metadata) and record.name == "rosbag2":
                    serialized = record.metadata.get("serialized_metadata")
        except Exception:  # any decoding error (truncation, bad chunk) marks the end of the readable part
            pass
    return _FileContent(info, schemas, channels, counts, False, serialized)


def _summarize(path: Path) -> _FileContent:
    """Use the file's summary when it has one (a finished file), else scan it."""
    try:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return _scan(path)
            serialized = None
            for record in reader.iter_metadata():
                if record.name == "rosbag2":
                    serialized = record.metadata.get("serialized_metadata")
    except (McapError, OSError, ValueError, EOFError, KeyError):
        return _scan(path)
    stats = summary.statistics
    info = FileInformation(path=path.name)
    if stats.message_count:
        info.starting_time_ns = stats.message_start_time
        info.duration_ns = stats.message_end_time - stats.message_start_time
        info.message_count = stats.message_count
    return _FileContent(
        info, dict(summary.schemas), dict(summary.channels), dict(stats.channel_message_counts), True, serialized
    )


def _iter_file(path: Path, topics: set[str] | None) -> Iterator[BagMessage]:
    """Messages of one file in log-time order (indexed) or file order (unfinished file, recorder order)."""
    with path.open("rb") as stream:
        reader = make_reader(stream)
        try:
            summary = reader.get_summary()
        except (McapError, ValueError, EOFError):
            summary = None
        if summary is not None and summary.chunk_indexes:
            for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
                yield BagMessage(channel.topic, schema.name if schema else "", message.data, message.log_time,
                                 message.publish_time)
            return
        stream.seek(0)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        records = StreamReader(stream).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except Exception:  # a damaged tail ends the readable part
                return
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels[record.channel_id]
                if topics is None or channel.topic in topics:
                    schema = schemas.get(channel.schema_id)
                    yield BagMessage(channel.topic, schema.name if schema else "", record.data, record.log_time,
                                     record.publish_time)


def _file_index(path: Path) -> tuple[int, str]:
    match = _INDEX.search(path.name)
    return (int(match.group(1)) if match else -1, path.name)


class BagReader:
    """Opens a bag directory (or one ``.mcap`` file) and iterates its messages in log-time order."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"no bag at {self.path}")
        if self.path.is_file():
            self.directory, files = self.path.parent, [self.path]
            recorded = None
        else:
            self.directory = self.path
            recorded = read_metadata_file(self.path) if (self.path / METADATA_FILENAME).exists() else None
            files = self._storage_files(recorded)
        if not files:
            raise BagError(f"{self.path}: no .mcap files")
        self.files = files
        self._contents = [_summarize(p) for p in files]
        rebuilt = self._rebuild(recorded)
        self.has_metadata_file = recorded is not None
        self.metadata_was_stale = recorded is None or not _agrees(recorded, rebuilt)
        self.metadata: BagMetadata = rebuilt if self.metadata_was_stale else recorded
        self.definitions: dict[str, tuple[str, str]] = {}  # type -> (schema encoding, definition text)
        for content in self._contents:
            for schema in content.schemas.values():
                self.definitions.setdefault(schema.name, (schema.encoding, schema.data.decode()))

    def _storage_files(self, recorded: BagMetadata | None) -> list[Path]:
        names = set(recorded.relative_file_paths) if recorded else set()
        if recorded and recorded.storage_identifier != "mcap":
            raise BagError(f"{self.path}: storage {recorded.storage_identifier!r} is not mcap")
        found = {p.name for p in self.directory.glob("*.mcap")}
        missing = sorted(Path(n).name for n in names if Path(n).name not in found)
        if missing:
            raise BagError(f"{self.path}: files named in metadata.yaml are missing: {missing}")
        return sorted((self.directory / n for n in found | {Path(n).name for n in names}), key=_file_index)

    def _rebuild(self, recorded: BagMetadata | None) -> BagMetadata:
        """Metadata from the MCAP files; distro, custom data and QoS defaults from what was recorded."""
        base = recorded or BagMetadata(ros_distro="")
        if recorded is None:
            for content in reversed(self._contents):
                if content.serialized_metadata:
                    try:
                        base = BagMetadata.from_dict(yaml.safe_load(content.serialized_metadata))
                    except (BagError, yaml.YAMLError, AttributeError):  # the record is only a hint
                        continue
                    break
        topics: dict[str, TopicInformation] = {}
        for content in self._contents:
            for channel_id, channel in content.channels.items():
                schema = content.schemas.get(channel.schema_id)
                info = topics.get(channel.topic)
                if info is None:
                    info = TopicInformation(
                        TopicMetadata(
                            name=channel.topic,
                            type=schema.name if schema else "",
                            serialization_format=channel.message_encoding,
                            offered_qos_profiles=profiles_from_yaml(channel.metadata.get("offered_qos_profiles")),
                            type_description_hash=channel.metadata.get("topic_type_hash", ""),
                        )
                    )
                    topics[channel.topic] = info
                info.message_count += content.counts.get(channel_id, 0)
        metadata = BagMetadata(
            relative_file_paths=[c.info.path for c in self._contents],
            files=[c.info for c in self._contents],
            topics_with_message_count=list(topics.values()),
            version=9,
            storage_identifier="mcap",
            compression_format=base.compression_format,
            compression_mode=base.compression_mode,
            custom_data=base.custom_data,
            ros_distro=base.ros_distro,
        )
        metadata.refresh_totals()
        return metadata

    @property
    def topics(self) -> dict[str, TopicMetadata]:
        return {t.topic_metadata.name: t.topic_metadata for t in self.metadata.topics_with_message_count}

    @property
    def complete(self) -> bool:
        """True when every file was closed properly (has its summary)."""
        return all(c.complete for c in self._contents)

    def messages(
        self, topics: Iterable[str] | None = None, start_ns: int | None = None, stop_ns: int | None = None
    ) -> Iterator[BagMessage]:
        """Messages in log-time order across all files, optionally only some topics and ``[start, stop)``."""
        wanted = set(topics) if topics is not None else None
        if wanted is not None:
            unknown = sorted(wanted - set(self.topics))
            if unknown:
                raise BagError(f"{self.path}: no topic(s) {unknown}; topics: {sorted(self.topics)}")
        streams = [_iter_file(p, wanted) for p in self.files]
        for message in heapq.merge(*streams, key=lambda m: m.log_time_ns):
            if start_ns is not None and message.log_time_ns < start_ns:
                continue
            if stop_ns is not None and message.log_time_ns >= stop_ns:
                continue
            yield message

    def summary(self) -> dict[str, Any]:
        """A JSON-ready description: topics, types, counts, time span, files."""
        m = self.metadata
        return {
            "path": str(self.path),
            "storage_identifier": m.storage_identifier,
            "ros_distro": m.ros_distro,
            "message_count": m.message_count,
            "starting_time_ns": m.starting_time_ns if m.message_count else None,
            "duration_s": m.duration_ns / 1e9,
            "complete": self.complete,
            "has_metadata_file": self.has_metadata_file,
            "metadata_was_stale": self.metadata_was_stale,
            "files": [{"path": c.info.path, "message_count": c.info.message_count} for c in self._contents],
            "topics": [
                {
                    "name": t.topic_metadata.name,
                    "type": t.topic_metadata.type,
                    "message_count": t.message_count,
                    "latched": any(p.latched for p in t.topic_metadata.offered_qos_profiles),
                }
                for t in m.topics_with_message_count
            ],
        }


def _agrees(recorded: BagMetadata, rebuilt: BagMetadata) -> bool:
    """Whether metadata.yaml describes what the files hold (files, counts, topics)."""
    if [Path(p).name for p in recorded.relative_file_paths] != rebuilt.relative_file_paths:
        return False
    if recorded.files and [f.message_count for f in recorded.files] != [f.message_count for f in rebuilt.files]:
        return False  # (metadata before version 5 has no per-file list)
    if recorded.message_count != rebuilt.message_count:
        return False
    counts = {t.topic_metadata.name: t.message_count for t in recorded.topics_with_message_count}
    rebuilt_counts = {t.topic_metadata.name: t.message_count for t in rebuilt.topics_with_message_count}
    # Topics created but never written may be in the yaml without a channel in the files.
    return all(counts.get(name, -1) == n for name, n in rebuilt_counts.items()) and all(
        n == 0 for name, n in counts.items() if name not in rebuilt_counts
    )


def reindex(path: str | Path) -> BagMetadata:
    """Rewrite ``metadata.yaml`` from the MCAP files (after a crash), like ``ros2 bag reindex``."""
    reader = BagReader(path)
    if reader.path.is_file():
        raise BagError(f"reindex needs a bag directory, got the file {reader.path}")
    if reader.metadata_was_stale:
        write_metadata_file(reader.directory, reader.metadata)
    return reader.metadata
