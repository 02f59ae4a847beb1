"""One MCAP storage file of a bag, written so that a killed writer leaves a file that opens.

The PyPI ``mcap`` writer streams records into ``CheckpointStream``, which holds them in memory
until a checkpoint. A checkpoint writes the finished chunks and, right behind them, a provisional
end of file (DataEnd, a Footer without summary, the magic) in one ``pwrite``; the next checkpoint
overwrites that tail. So at any moment the file on disk is a valid, summary-less MCAP holding
every chunk completed so far, which readers open by scanning. ``finish`` writes the real summary.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer
from mcap.writer import __version__ as mcap_version

from rebar_planner.bag.errors import BagError

PROFILE = "ros2"
LIBRARY = f"rebar_planner bag (mcap-python {mcap_version})"
_MESSAGE_OVERHEAD_BYTES = 31  # opcode, length, channel id, sequence, two times
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def provisional_tail() -> bytes:
    """DataEnd + a Footer with no summary + magic: a valid end for an unfinished file."""
    builder = RecordBuilder()
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    return builder.end() + MCAP0_MAGIC


class CheckpointStream:
    """A write-only file the ``mcap`` writer can tell() in, committed to disk only at checkpoints."""

    def __init__(self, path: Path, fsync: bool = False) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._committed = 0
        self._pending = bytearray()
        self._tail = provisional_tail()
        self._fsync = fsync

    def write(self, data: bytes) -> int:
        self._pending += data
        return len(data)

    def tell(self) -> int:
        return self._committed + len(self._pending)

    def flush(self) -> None:
        """The mcap writer's flush; data reaches the disk only in ``checkpoint``."""

    @property
    def has_pending(self) -> bool:
        return bool(self._pending)

    def checkpoint(self, final: bool = False) -> None:
        """Write everything pending, followed by a provisional end of file unless this is the end."""
        data = bytes(self._pending) if final else bytes(self._pending) + self._tail
        written = os.pwrite(self._fd, data, self._committed)
        if written != len(data):
            raise BagError(f"short write to fd {self._fd}: {written} of {len(data)} bytes")
        self._committed += len(self._pending)
        self._pending.clear()
        if final:
            os.ftruncate(self._fd, self._committed)
        if self._fsync:
            os.fsync(self._fd)

    def close(self) -> None:
        os.close(self._fd)


@dataclass
class ChannelKey:
    schema_id: int
    channel_id: int


class McapStorageFile:
    """An open ``.mcap`` file with the ros2 profile; messages are CDR bytes on registered topics."""

    def __init__(self, path: Path, compression: str, chunk_size_bytes: int, fsync: bool = False) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f"compression {compression!r} is not one of {sorted(COMPRESSIONS)}")
        self.path = Path(path)
        self._stream = CheckpointStream(self.path, fsync=fsync)
        self._writer = Writer(self._stream, chunk_size=chunk_size_bytes, compression=COMPRESSIONS[compression])
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._unflushed_bytes = 0
        self.closed = False
        self._stream.checkpoint()

    def add_topic(self, topic: str, type_name: str, encoding: str, definition: str, metadata: dict[str, str]) -> None:
        """Register the schema (once per type) and the channel of a topic."""
        if topic in self._channels:
            return
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(type_name, "ros2msg", definition.encode())
            self._schemas[type_name] = schema_id
        self._channels[topic] = self._writer.register_channel(topic, encoding, schema_id, metadata)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> bool:
        """Append one message; True when a chunk was completed and committed to disk."""
        self._writer.add_message(self._channels[topic], log_time_ns, data, publish_time_ns)
        self._unflushed_bytes += len(data) + _MESSAGE_OVERHEAD_BYTES
        if self._stream.has_pending:
            self._commit()
            return True
        return False

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)
        self._commit()

    def flush(self) -> None:
        """Close the chunk in progress and commit it, so a crash from here on loses nothing written."""
        self._writer.flush()
        self._commit()

    def _commit(self) -> None:
        self._stream.checkpoint()
        self._unflushed_bytes = 0

    @property
    def size_bytes(self) -> int:
        """Bytes on disk plus an estimate of the chunk in progress (for splitting by size)."""
        return self._stream.tell() + self._unflushed_bytes

    def finish(self) -> None:
        """Write the summary (schemas, channels, statistics, chunk indexes) and the real footer."""
        if self.closed:
            return
        self._writer.finish()
        self._stream.checkpoint(final=True)
        self._stream.close()
        self.closed = True

    def abandon(self) -> None:
        """Close without a summary; the file stays as of its last checkpoint."""
        if not self.closed:
            self._stream.close()
            self.closed = True
