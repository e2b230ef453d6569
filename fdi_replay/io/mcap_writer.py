"""The project's one MCAP writer: ``mcap``'s own writer, opened on a temporary file.

The simulator's logs (:mod:`fdi_replay.io.writers`), the timeseries export
(:mod:`fdi_replay.report.export`) and the tests' fixture logs all write MCAP
through :func:`mcap_file` (or :class:`McapWriter` on an open file): the file
appears whole under its name or not at all.
"""

from __future__ import annotations

import contextlib
import os
import struct
import zlib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC as MAGIC
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray

from fdi_replay.atomic import atomic_path

__all__ = ["COMPRESSION", "CompressionType", "McapWriter", "mcap_file", "write_samples"]

#: chunk compression by name
COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class McapWriter(Writer):
    """``mcap``'s :class:`~mcap.writer.Writer` (zstd chunks of 1 MiB, CRCs, summary, index)."""


@contextlib.contextmanager
def mcap_file(
    path: str | os.PathLike[str],
    *,
    profile: str = "",
    library: str = "fdi-replay",
    compression: str = "zstd",
    chunk_size: int = 1 << 20,
    chunked: bool = True,
    crcs: bool = True,
) -> Iterator[McapWriter]:
    """Yield a started writer on a temporary file; finish it and rename it to ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        w = McapWriter(
            fh,
            compression=COMPRESSION[compression],
            chunk_size=chunk_size,
            use_chunking=chunked,
            enable_crcs=crcs,
        )
        w.start(profile=profile, library=library)
        yield w
        w.finish()  # type: ignore[no-untyped-call]


def _u8(values: NDArray[Any], dtype: str, n: int) -> NDArray[np.uint8]:
    """``values`` (N,) as little-endian ``dtype`` bytes, (N, width)."""
    return np.ascontiguousarray(values, dtype=dtype).view(np.uint8).reshape(n, -1)


def _record(rb: RecordBuilder, rec: Any) -> bytes:
    rec.write(rb)
    out: bytes = rb.end()  # type: ignore[no-untyped-call]
    return out


class _Messages:
    """The message records of a sampled log, one per topic per sample, made on demand:
    message ``m`` is sample ``m // C`` on channel ``m % C + 1``."""

    def __init__(self, t_ns: NDArray[np.int64], payloads: Sequence[NDArray[np.uint8]]) -> None:
        self.t_ns = np.asarray(t_ns, dtype=np.int64)
        self.payloads = payloads
        self.C = len(payloads)
        self.sizes = [31 + int(p.shape[1]) for p in payloads]  # opcode, length, 22, data
        self.row: int = sum(self.sizes)  # bytes of one sample's records
        self.cum = np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.int64)
        self.M: int = int(self.t_ns.shape[0]) * self.C

    def start(self, m: NDArray[np.int64] | int) -> NDArray[np.int64]:
        """Byte offset of message ``m`` in the record stream."""
        m = np.asarray(m, dtype=np.int64)
        return (m // self.C) * self.row + self.cum[m % self.C]

    def first_beyond(self, limit: int) -> int:
        """The first message whose offset is beyond ``limit`` (M + 1 if none)."""
        s = max(limit, 0) // self.row
        c = int(np.searchsorted(self.cum[: self.C], limit - s * self.row, side="right"))
        return min(int(s * self.C + c), self.M + 1)

    def records(self, a: int, b: int) -> bytes:
        """The records of messages ``a … b − 1``, as written."""
        s0, s1 = a // self.C, -(-b // self.C)
        n = s1 - s0
        rows = np.empty((n, self.row), dtype=np.uint8)
        times = _u8(self.t_ns[s0:s1], "<u8", n)
        col = 0
        for c, (size, pay) in enumerate(zip(self.sizes, self.payloads, strict=True)):
            rows[:, col] = int(Opcode.MESSAGE)
            rows[:, col + 1 : col + 9] = np.frombuffer(struct.pack("<Q", size - 9), np.uint8)
            rows[:, col + 9 : col + 11] = np.frombuffer(struct.pack("<H", c + 1), np.uint8)
            rows[:, col + 11 : col + 15] = _u8(np.arange(s0, s1), "<u4", n)  # sequence
            rows[:, col + 15 : col + 23] = times  # log time
            rows[:, col + 23 : col + 31] = times  # publish time
            rows[:, col + 31 : col + size] = pay[s0:s1]
            col += size
        base = s0 * self.row
        lo, hi = int(self.start(a)) - base, int(self.start(b)) - base
        return rows.reshape(-1)[lo:hi].tobytes()


def write_samples(
    path: str | os.PathLike[str],
    *,
    schema: tuple[str, str, bytes],
    topics: Sequence[tuple[str, str]],
    t_ns: NDArray[np.int64],
    payloads: Sequence[NDArray[np.uint8]],
    profile: str = "",
    library: str = "fdi-replay",
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    chunk_size: int = 1 << 20,
) -> Path:
    """Write a sampled log: at each time ``t_ns[k]`` one message on each of ``topics``
    (``(topic, message encoding)``, channel ids 1, 2, … in order, sequence ``k``) with
    the bytes ``payloads[c][k]`` ((N, L_c) each; one length per topic).

    The file is the one :func:`mcap_file` writes for the same calls (schema
    ``(name, encoding, data)``, the channels, each sample's messages in topic order,
    then ``metadata``): zstd chunks cut where mcap's writer cuts them, CRCs, message
    and chunk indexes, statistics, summary and footer, byte for byte (a test holds it
    to that). mcap's record types write the control records; the message records and
    their indexes are built as arrays, a chunk at a time, and the file is written as
    it goes, so memory stays at a chunk beside the payloads.
    """
    N = int(t_ns.shape[0])
    if len(payloads) != len(topics) or any(p.ndim != 2 or p.shape[0] != N for p in payloads):
        raise ValueError("write_samples: one (N, L) payload array per topic")
    msgs = _Messages(t_ns, payloads)
    C, M = msgs.C, msgs.M
    rb = RecordBuilder()
    sch = Schema(id=1, name=schema[0], encoding=schema[1], data=schema[2])
    chans = [
        Channel(id=c + 1, topic=topic, message_encoding=enc, schema_id=1, metadata={})
        for c, (topic, enc) in enumerate(topics)
    ]
    chunk_index: list[ChunkIndex] = []
    meta_index: list[MetadataIndex] = []
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        pos = 0

        def emit(data: bytes) -> int:
            """Write ``data``; return the offset it starts at."""
            nonlocal pos
            fh.write(data)
            pos += len(data)
            return pos - len(data)

        def put_chunk(a: int, b: int, pre: bytes) -> None:
            data = pre + msgs.records(a, b)
            packed = zstandard.compress(data)
            span = msgs.t_ns[a // C : -(-b // C)]
            t0, t1 = int(span.min()), int(span.max())
            at = emit(_record(rb, Chunk(message_start_time=t0, message_end_time=t1,
                      uncompressed_size=len(data), uncompressed_crc=zlib.crc32(data),
                      compression="zstd", data=packed)))  # fmt: skip
            index = ChunkIndex(
                message_start_time=t0, message_end_time=t1, chunk_start_offset=at,
                chunk_length=pos - at, message_index_offsets={}, message_index_length=0,
                compression="zstd", compressed_size=len(packed), uncompressed_size=len(data),
            )  # fmt: skip
            first = pos
            # one message index per channel, in the order the channels first appear
            for k in range(min(C, b - a)):
                sel = np.arange(a + k, b, C, dtype=np.int64)
                pairs = np.empty((sel.shape[0], 2), dtype="<u8")
                pairs[:, 0] = msgs.t_ns[sel // C]
                pairs[:, 1] = len(pre) + msgs.start(sel) - msgs.start(a)
                ch = (a + k) % C + 1
                n16 = 16 * sel.shape[0]
                index.message_index_offsets[ch] = emit(
                    struct.pack("<BQHI", int(Opcode.MESSAGE_INDEX), 6 + n16, ch, n16)
                    + pairs.tobytes()
                )
            index.message_index_length = pos - first
            chunk_index.append(index)

        emit(MAGIC + _record(rb, Header(profile=profile, library=library)))
        # mcap's writer puts the schema and channels in the first chunk, closes a chunk
        # after the message that takes it past chunk_size, and the last one, still
        # open, after the metadata (written outside the chunks)
        pre = _record(rb, sch) + b"".join(_record(rb, ch) for ch in chans)
        a, pending = 0, None
        while a < M:
            b = msgs.first_beyond(chunk_size - len(pre) + int(msgs.start(a)))
            if b > M:
                pending = (a, M, pre)
                break
            b = max(b, a + 1)
            put_chunk(a, b, pre)
            a, pre = b, b""
        for name, values in (metadata or {}).items():
            at = emit(_record(rb, Metadata(name=name, metadata=dict(values))))
            meta_index.append(MetadataIndex(offset=at, length=pos - at, name=name))
        if pending is not None:
            put_chunk(*pending)
        emit(_record(rb, DataEnd(data_section_crc=0)))

        summary_start = pos
        stats = Statistics(
            message_count=M, schema_count=1, channel_count=C, attachment_count=0,
            metadata_count=len(meta_index), chunk_count=len(chunk_index),
            message_start_time=int(msgs.t_ns.min()) if M else 0,
            message_end_time=int(msgs.t_ns.max()) if M else 0,
            channel_message_counts={c + 1: N for c in range(C)} if N else {},
        )  # fmt: skip
        groups: list[tuple[int, Sequence[Any]]] = [
            (Opcode.SCHEMA, [sch]), (Opcode.CHANNEL, chans), (Opcode.STATISTICS, [stats]),
            (Opcode.CHUNK_INDEX, chunk_index), (Opcode.ATTACHMENT_INDEX, []),
            (Opcode.METADATA_INDEX, meta_index),
        ]  # fmt: skip
        summary = bytearray()
        offsets = []
        for opcode, records in groups:
            begin = len(summary)
            for rec in records:
                summary += _record(rb, rec)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=len(summary) - begin))  # fmt: skip
        offset_start = summary_start + len(summary)
        for so in offsets:
            summary += _record(rb, so)
        footer = struct.pack("<BQQQ", int(Opcode.FOOTER), 20, summary_start, offset_start)
        crc = zlib.crc32(footer, zlib.crc32(summary))
        emit(bytes(summary))
        emit(_record(rb, Footer(summary_start=summary_start, summary_offset_start=offset_start,
                                summary_crc=crc)) + MAGIC)  # fmt: skip
    return Path(path)
