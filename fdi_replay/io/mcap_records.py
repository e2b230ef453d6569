"""MCAP record layout: opcodes, bounds-checked field reads, Schema/Channel/Chunk
records, the summary's ChunkIndex and Statistics records, and the grouping of a chunk's
message records by channel.

Records are read in place, where the bulk reader meets them: in the data section
(inside chunks, or between them) and in the summary section.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import LogReadError

__all__ = [
    "MAGIC",
    "ChunkHeader",
    "Fields",
    "by_channel",
    "channel_record",
    "channel_stats",
    "chunk_header",
    "chunk_index_record",
    "declared_size",
    "records",
    "schema_record",
    "statistics_record",
]

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 8, 11, 15
#: channel ids within this span are grouped by comparison, not by sorting
_FEW_CHANNELS = 8

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
#: a ChunkIndex record's head: message start and end time, chunk offset and length, the
#: byte length of its map of message index offsets
_CHUNK_INDEX = struct.Struct("<QQQQI")
#: a Statistics record's head: message count, schema count (u16), channel, attachment,
#: metadata and chunk counts (u32), message start and end time, the byte length of its
#: map of messages per channel
_STATISTICS = struct.Struct("<QHIIIIQQI")
#: one entry of a map<uint16, uint64>
_MAP_ENTRY = 10


class Fields:
    """Bounds-checked little-endian reads from one record's content (bytes or a view)."""

    def __init__(self, data: bytes | memoryview, where: str) -> None:
        self.d = data
        self.p = 0
        self.where = where

    def _at(self, n: int) -> int:
        """Step over ``n`` bytes; their offset."""
        p = self.p
        if n < 0 or p + n > len(self.d):
            raise LogReadError(f"{self.where}: a record field runs past its record")
        self.p = p + n
        return p

    def take(self, n: int) -> bytes:
        p = self._at(n)
        return bytes(self.d[p : p + n])

    def u16(self) -> int:
        return int(_U16.unpack_from(self.d, self._at(2))[0])

    def u32(self) -> int:
        return int(_U32.unpack_from(self.d, self._at(4))[0])

    def u64(self) -> int:
        return int(_U64.unpack_from(self.d, self._at(8))[0])

    def string(self) -> str:
        n = self.u32()
        p = self._at(n)
        return str(self.d[p : p + n], "utf-8", errors="replace")

    def blob32(self) -> bytes:
        return self.take(self.u32())


def records(buf: bytes | memoryview, malformed: str) -> Iterator[tuple[int, int, int]]:
    """(opcode, content offset, content length) of each record of ``buf`` in turn, up
    to its last whole record head; a record whose length runs past the end raises
    :class:`LogReadError` with the message ``malformed``."""
    i, end = 0, len(buf)
    while i + 9 <= end:
        (n,) = _U64.unpack_from(buf, i + 1)
        if n > end - i - 9:
            raise LogReadError(malformed)
        yield buf[i], i + 9, n
        i += 9 + n


def schema_record(content: bytes | memoryview, where: str) -> tuple[int, str, str, bytes]:
    """A Schema record's (id, name, encoding, data)."""
    b = Fields(content, where)
    return b.u16(), b.string(), b.string(), b.blob32()


def channel_record(content: bytes | memoryview, where: str) -> tuple[int, int, str, str]:
    """A Channel record's (id, schema id, topic, message encoding); its metadata map
    is not read."""
    b = Fields(content, where)
    return b.u16(), b.u16(), b.string(), b.string()


def _u16_u64_map(content: bytes | memoryview, at: int, size: int, where: str) -> dict[int, int]:
    """The map<uint16, uint64> of ``size`` bytes at ``at`` in a record's ``content``."""
    if size % _MAP_ENTRY or at + size > len(content):
        raise LogReadError(f"{where}: a record's map runs past its record")
    k = size // _MAP_ENTRY
    vals = struct.unpack_from("<" + "HQ" * k, content, at)
    return dict(zip(vals[0::2], vals[1::2], strict=True))


def chunk_index_record(
    content: bytes | memoryview, where: str
) -> tuple[int, int, int, dict[int, int]]:
    """A ChunkIndex record's (message start time, end time, chunk record offset,
    message index offset per channel id); the fields after the map are not read."""
    if len(content) < _CHUNK_INDEX.size:
        raise LogReadError(f"{where}: a chunk index record is too short")
    t0, t1, offset, _, size = _CHUNK_INDEX.unpack_from(content, 0)
    return t0, t1, offset, _u16_u64_map(content, _CHUNK_INDEX.size, size, where)


def statistics_record(content: bytes | memoryview, where: str) -> tuple[int, int, dict[int, int]]:
    """A Statistics record's (message start time, end time, messages per channel id)."""
    if len(content) < _STATISTICS.size:
        raise LogReadError(f"{where}: a statistics record is too short")
    *_, t0, t1, size = _STATISTICS.unpack_from(content, 0)
    return t0, t1, _u16_u64_map(content, _STATISTICS.size, size, where)


class ChunkHeader(NamedTuple):
    """A Chunk record's fields before its records (start and end times skipped)."""

    uncompressed_size: int
    crc: int
    compression: str
    data: bytes


def chunk_header(content: bytes, where: str) -> ChunkHeader:
    """The fields of a Chunk record, its compressed records included."""
    b = Fields(content, where)
    b.u64()  # message start time
    b.u64()  # message end time
    usize = b.u64()
    crc = b.u32()
    compression = b.string()
    return ChunkHeader(usize, crc, compression, b.take(b.u64()))


def declared_size(content: bytes) -> int:
    """A chunk record's declared uncompressed size (0 when the record is too short)."""
    return int(_U64.unpack_from(content, 16)[0]) if len(content) >= 24 else 0


def channel_runs(
    channel: NDArray[np.int64],
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """The records sorted by channel (stably): that order, the channel ids present and
    where each one's run starts in it."""
    order = np.argsort(channel, kind="stable")
    cids, starts = np.unique(channel[order], return_index=True)
    return order, cids, starts


def channel_stats(
    channel: NDArray[np.int64], log_time: NDArray[np.int64]
) -> list[tuple[int, int, int, int]]:
    """(channel id, records, first and last log time) of each channel present, in one sort."""
    if channel.size == 0:
        return []
    order, cids, starts = channel_runs(channel)
    counts = np.diff(np.append(starts, order.shape[0]))
    times = log_time[order]
    lo = np.minimum.reduceat(times, starts)
    hi = np.maximum.reduceat(times, starts)
    return list(zip(cids.tolist(), counts.tolist(), lo.tolist(), hi.tolist(), strict=True))


def by_channel(channel: NDArray[np.int64]) -> Iterator[tuple[int, NDArray[np.int64]]]:
    """(channel id, indices of its records in order) for each channel, in one sort (or,
    for the few channels of a usual chunk, one comparison each)."""
    if channel.size == 0:
        return
    lo, hi = int(channel.min()), int(channel.max())
    if hi - lo < _FEW_CHANNELS:
        for cid in (lo + np.flatnonzero(np.bincount(channel - lo))).tolist():
            yield cid, np.flatnonzero(channel == cid)
        return
    order, cids, starts = channel_runs(channel)
    ends = [*starts[1:].tolist(), int(order.shape[0])]
    for cid, a, b in zip(cids.tolist(), starts.tolist(), ends, strict=True):
        yield int(cid), order[a:b]
