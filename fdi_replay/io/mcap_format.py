"""MCAP reader: summary for instant topic listing, chunk-level bulk reads, damage recovery.

Record layout follows the MCAP specification (opcode u8, length u64, content).
With a summary section (Statistics + ChunkIndex records) topics, counts and
times come from it without touching the data. Without one — no footer, cut
off, or written without summary — the data section is read by a linear scan.
A file cut off mid-record keeps every complete chunk before the cut; the
bytes read and lost go into ``reader.quality`` (``strict=True`` refuses such a
file instead). A chunk whose CRC does not match, a decompression error or a
declared size out of bounds is a :class:`LogReadError`.
"""

from __future__ import annotations

import functools
import io
import struct
import zlib
from collections import deque
from collections.abc import Callable, Generator, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, NamedTuple

import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import LogFormatError, LogReadError
from fdi_replay.io.chunks import decompress_chunk
from fdi_replay.io.mcap_records import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_SCHEMA,
    OP_STATISTICS,
    by_channel,
    channel_record,
    channel_stats,
    chunk_header,
    chunk_index_record,
    declared_size,
    records,
    schema_record,
    statistics_record,
)
from fdi_replay.io.source import BaseReader, Batch, Message, TopicInfo
from fdi_replay.signals import QualityFinding

__all__ = ["McapReader"]

#: largest chunk the reader will decompress (declared size checked before allocation)
_FOOTER_LEN = 1 + 8 + 20
_RUN_BYTES = 1 << 22  # unchunked files are read in blocks of this many bytes
#: chunk bytes (compressed and decompressed) handed to the worker at once and decoded
#: as one buffer: fewer, larger batches for the decoder
_GROUP_BYTES = 1 << 20
#: chunk bytes (compressed and decompressed) read ahead of the caller, beyond the first group
_AHEAD_BYTES = 1 << 24
#: records that end a run of unchunked messages (a chunk, or the end of the data)
_RUN_ENDS = np.array([OP_CHUNK, OP_DATA_END, OP_FOOTER], np.int64)

if TYPE_CHECKING:
    from fdi_replay.io._scan import ChunkRecords

    #: one buffer of joined chunks: (bytes, records, the chunks' schema and channel
    #: records to take first as (chunk, records, where), offset after the last chunk),
    #: or the error of the chunk that failed
    _Piece = (
        tuple[
            NDArray[np.uint8],
            ChunkRecords,
            list[tuple[NDArray[np.uint8], NDArray[np.int64], str]],
            int,
        ]
        | Exception
    )


class _Summary(NamedTuple):
    """What an MCAP summary section says, as :meth:`McapReader._read_summary` uses it."""

    schemas: dict[int, tuple[str, str, bytes]]
    channels: dict[int, tuple[str, int, str]]
    #: (first log time, chunk record offset, channel ids) per chunk, sorted
    chunk_index: tuple[tuple[int, int, frozenset[int]], ...]
    counts: dict[int, int]  # messages per channel id
    bounds: dict[int, tuple[int, int]]  # first and last log time per channel id
    span: tuple[int, int]  # the statistics' first and last log time


@functools.lru_cache(maxsize=2)
def _parse_summary(data: bytes) -> _Summary | None:
    """The summary section ``data`` (through the footer) read record by record; None
    when it is unusable (a record past the end, a malformed one, no footer or no
    statistics). Kept for the same bytes: one command opens a log more than once (to
    plan its pieces, then to read it). Callers copy what they keep (the dicts are
    shared)."""
    where = "the MCAP summary section"
    stats: tuple[int, int, dict[int, int]] | None = None
    schemas: dict[int, tuple[str, str, bytes]] = {}
    channels: dict[int, tuple[str, int, str]] = {}
    chunk_index: list[tuple[int, int, frozenset[int]]] = []
    bounds: dict[int, list[int]] = {}
    view = memoryview(data)
    footer = False
    try:
        for op, at, n in records(data, f"{where}: a record runs past its end"):
            content = view[at : at + n]
            if op == OP_FOOTER:
                footer = True
                break
            if op == OP_SCHEMA:
                sid, name, enc, sdata = schema_record(content, where)
                schemas[sid] = (name, enc, sdata)
            elif op == OP_CHANNEL:
                cid, sid, topic, enc = channel_record(content, where)
                channels[cid] = (topic, sid, enc)
            elif op == OP_STATISTICS:
                stats = statistics_record(content, where)
            elif op == OP_CHUNK_INDEX:
                t0, t1, offset, index = chunk_index_record(content, where)
                chunk_index.append((t0, offset, frozenset(index)))
                for cid in index:
                    lo_hi = bounds.setdefault(cid, [t0, t1])
                    lo_hi[0] = min(lo_hi[0], t0)
                    lo_hi[1] = max(lo_hi[1], t1)
    except LogReadError:
        return None  # a damaged summary: the scan reads the data section instead
    if stats is None or not footer:
        return None
    chunk_index.sort()
    return _Summary(
        schemas,
        channels,
        tuple(chunk_index),
        stats[2],
        {cid: (lo, hi) for cid, (lo, hi) in bounds.items()},
        (stats[0], stats[1]),
    )


class McapReader(BaseReader):
    """Read an MCAP file (ROS 2 CDR, ROS 1 or JSON message encodings)."""

    format = "mcap"

    def __init__(
        self,
        path: str | Path,
        *,
        msg_dir: str | Path | None = None,
        strict: bool = False,
        fh: BinaryIO | None = None,
    ) -> None:
        super().__init__(path, msg_dir=msg_dir, strict=strict)
        self._fh = fh if fh is not None else open(self.path, "rb")  # noqa: SIM115
        try:
            self._fh.seek(0, 2)
            self.size = self._fh.tell()
            self._schemas: dict[int, tuple[str, str, bytes]] = {}
            self._channels: dict[int, tuple[str, int, str]] = {}
            self.has_summary = False
            #: (first log time, chunk record offset, channel ids) per chunk, from the summary
            self._chunk_index: list[tuple[int, int, frozenset[int]]] = []
            self._open()
        except BaseException:
            self._fh.close()
            raise

    def close(self) -> None:
        """Close the file."""
        self._fh.close()

    # -- opening --------------------------------------------------------------------------------
    def _open(self) -> None:
        if self.size == 0:
            raise LogReadError(f"{self.path}: the file is empty (0 bytes)")
        self._fh.seek(0)
        if self._fh.read(8) != MAGIC:
            raise LogFormatError(f"{self.path}: not an MCAP file (bad magic bytes)")
        if not self._read_summary():
            self._scan_all()

    def _read_summary(self) -> bool:
        """Topics, counts and times from the summary section; False when there is none
        or it is unusable (the scan reads then)."""
        if self.size < 8 + _FOOTER_LEN + 8:
            return False
        footer_at = self.size - 8 - _FOOTER_LEN
        self._fh.seek(footer_at)
        tail = self._fh.read(_FOOTER_LEN + 8)
        if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
            return False
        summary_start = struct.unpack_from("<Q", tail, 9)[0]
        if summary_start == 0 or not 8 <= summary_start < footer_at:
            return False
        self._fh.seek(summary_start)
        # the summary and the footer after it, read once (no declared size is trusted)
        summary = _parse_summary(self._fh.read(self.size - summary_start))
        if summary is None:
            return False
        self._chunk_index = list(summary.chunk_index)
        self.has_summary = True
        self._schemas.update(summary.schemas)
        self._channels.update(summary.channels)
        for cid, (topic, schema_id, enc) in self._channels.items():
            n = summary.counts.get(cid, 0)
            lo, hi = summary.bounds.get(cid, summary.span)
            self._merge_topic(
                topic, schema_id, enc, n, int(lo) if n else None, int(hi) if n else None
            )
        return True

    def _add_schema(self, content: bytes | memoryview, where: str) -> None:
        sid, name, enc, data = schema_record(content, where)
        self._schemas[sid] = (name, enc, data)

    def _add_channel(self, content: bytes | memoryview, where: str) -> None:
        cid, sid, topic, enc = channel_record(content, where)
        self._channels[cid] = (topic, sid, enc)

    def _merge_topic(  # noqa: PLR0917
        self, topic: str, schema_id: int, enc: str, n: int, lo: int | None, hi: int | None
    ) -> None:
        name, _, sdata = self._schemas.get(schema_id, ("", "", b""))
        self.add_topic(TopicInfo(topic, name or "?", enc, n, lo, hi))
        if sdata:
            self._msgdefs[topic] = sdata.decode("utf-8", errors="replace")

    def _scan_all(self) -> None:
        """No usable summary: count messages by reading every chunk."""
        counts: dict[int, list[int]] = {}
        for buf, recs in self._iter_buffers():
            # per channel of this buffer at once: count, first and last log time
            for cid, n, lo, hi in channel_stats(recs.channel, recs.log_time):
                c = counts.get(cid)
                if c is None:
                    counts[cid] = [n, lo, hi]
                else:
                    c[0] += n
                    c[1] = min(c[1], lo)
                    c[2] = max(c[2], hi)
            del buf
        for cid, (topic, sid, enc) in self._channels.items():
            n, lo, hi = counts.get(cid, [0, 0, 0])
            self._merge_topic(topic, sid, enc, n, lo if n else None, hi if n else None)
        self.quality.append(
            QualityFinding(
                "no_summary", f"{self.path.name}: no MCAP summary; read by a linear scan"
            )
        )

    def _count_records(self, where: str) -> Callable[[int], None]:
        def take(n: int) -> None:
            self.tally.take("messages", n, where)

        return take

    def _register(self, buf: NDArray[np.uint8], other: NDArray[np.int64], where: str) -> None:
        """Add the Schema and Channel records among ``other`` (opcode, offset, length)."""
        keep = other[(other[:, 0] == OP_SCHEMA) | (other[:, 0] == OP_CHANNEL)]
        view = buf.data  # records read in place, not copied one by one
        for o_op, o_off, o_len in keep.tolist():
            add = self._add_schema if o_op == OP_SCHEMA else self._add_channel
            add(view[o_off : o_off + o_len], where)

    # -- data -----------------------------------------------------------------------------------
    def _iter_buffers(self) -> Iterator[tuple[NDArray[np.uint8], ChunkRecords]]:
        """Yield (buffer, scanned records) for each chunk and each top-level message run.

        Chunks are decompressed, CRC-checked and scanned in a worker thread ahead of the
        caller (the codecs, ``crc32`` and the compiled scan release the GIL), at most
        :data:`_AHEAD_BYTES` at once, and consecutive ones come out joined into one buffer
        (:meth:`_chunks`). Records are still taken in file order, and a chunk's error is
        raised when the caller reaches it, after the chunks before it."""
        # the compiled scan (numba) is loaded only when a chunk is read, not by `info`
        from fdi_replay.io._scan import scan_records

        report = not self.quality or all(q.kind != "truncated" for q in self.quality)
        self.tally.reset("decompressed", "messages")
        pool = ThreadPoolExecutor(1, thread_name_prefix="mcap-chunks")
        try:
            pos, ended = yield from self._walk(pool, scan_records)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        if not ended and report:
            lost = self.size - pos
            if self.has_summary:  # the end is there: a record in the middle is damaged
                what = f"a record at byte {pos} runs past the end of the file (corrupt length)"
            else:
                what = f"the MCAP file is cut off at byte {pos} of {self.size} (no summary/footer)"
            if self.strict:
                raise LogReadError(
                    f"{self.path}: {what}; run without --strict to analyse the complete chunks"
                )
            cause = "file cut off" if not self.has_summary else what
            self.quality.append(
                QualityFinding(
                    "truncated",
                    f"{self.path.name}: {cause}; recovered {pos} of {self.size} bytes "
                    f"(all complete chunks), lost {lost} bytes after byte {pos}",
                    count=lost,
                )
            )

    def _walk(
        self, pool: ThreadPoolExecutor, scan: Callable[..., ChunkRecords]
    ) -> Generator[tuple[NDArray[np.uint8], ChunkRecords], None, tuple[int, bool]]:
        """The record walk of :meth:`_iter_buffers`; returns (where it stopped, whether
        the data section's end was reached). Consecutive chunks go to the worker in
        groups of about :data:`_GROUP_BYTES`, decoded as one buffer (see :meth:`_chunks`)."""
        fh = self._fh
        # (file offset, opcode, bytes ahead, a schema's or channel's content or a group)
        ahead: deque[tuple[int, int, int, Future[list[_Piece]] | bytes]] = deque()
        ahead_bytes = 0
        at = 8  # the next record head the look-ahead reads
        stop = ""  # why the look-ahead stopped: "" not yet, "run", "end" or "short"
        group: list[tuple[int, bytes]] = []  # chunks (offset, content) not yet submitted
        group_bytes = 0

        def submit() -> None:
            nonlocal group, group_bytes, ahead_bytes
            if group:
                job = pool.submit(self._chunks, group, scan)
                ahead.append((group[0][0], OP_CHUNK, group_bytes, job))
                ahead_bytes += group_bytes
                group, group_bytes = [], 0

        while True:
            while not stop and (not ahead or ahead_bytes < _AHEAD_BYTES):
                if at + 9 > self.size:
                    stop = "short"
                    break
                fh.seek(at)
                head = fh.read(9)
                op = head[0]
                (length,) = struct.unpack_from("<Q", head, 1)
                if length > self.size - at - 9:
                    stop = "short"
                elif op in (OP_DATA_END, OP_FOOTER):
                    stop = "end"
                elif op == OP_MESSAGE:
                    stop = "run"  # unchunked messages: read here, when the caller gets there
                if stop:
                    break
                if op == OP_CHUNK and self._outside_window(length):
                    at += 9 + length  # a chunk of another piece of the log: not read
                    continue
                if op == OP_CHUNK:
                    content = fh.read(length)
                    group.append((at, content))
                    group_bytes += length + declared_size(content)
                    if group_bytes >= _GROUP_BYTES:
                        submit()
                elif op in (OP_SCHEMA, OP_CHANNEL):
                    submit()  # the chunks before it come out before it is taken
                    ahead.append((at, op, 0, fh.read(length)))
                at += 9 + length
            submit()
            if ahead:
                rec_at, op, size, item = ahead.popleft()
                if isinstance(item, bytes):
                    where = f"{self.path} (record at byte {rec_at})"
                    add = self._add_schema if op == OP_SCHEMA else self._add_channel
                    add(item, where)
                    continue
                ahead_bytes -= size
                for piece in item.result():
                    if isinstance(piece, Exception):
                        raise piece  # a bad chunk: the ones before it have come out
                    buf, recs, registered, end_at = piece
                    for r_buf, r_other, r_where in registered:
                        self._register(r_buf, r_other, r_where)
                    yield buf, recs
                    if self.on_progress is not None:
                        self.on_progress(end_at / self.size)
                continue
            if stop != "run":
                return at, stop == "end"
            at = yield from self._run(at, scan)
            stop = ""

    def _outside_window(self, length: int) -> bool:
        """Whether the chunk whose content the file is at holds no message of
        :attr:`window_ns` (its head's message start and end times tell). Only with a
        summary: its channels and schemas are known without the chunks' own records."""
        if self.window_ns is None or not self.has_summary or length < 16:
            return False
        t0, t1 = struct.unpack("<QQ", self._fh.read(16))
        self._fh.seek(-16, io.SEEK_CUR)  # back to the content, for a chunk that is read
        return bool(t1 < self.window_ns[0] or t0 >= self.window_ns[1])

    def _chunks(
        self, group: list[tuple[int, bytes]], scan: Callable[..., ChunkRecords]
    ) -> list[_Piece]:
        """Consecutive chunks decompressed, CRC-checked and scanned one by one (in the
        worker thread), then joined into as few buffers as keep every schema and channel
        record where it was: a chunk holding one starts a new buffer. A chunk that fails
        ends the list with its error, after the buffers of the chunks before it."""
        from fdi_replay.io._scan import ChunkRecords

        out: list[_Piece] = []
        run: list[tuple[NDArray[np.uint8], ChunkRecords, str, int]] = []

        def flush() -> None:
            if not run:
                return
            if len(run) == 1:
                buf, recs = run[0][0], run[0][1]
            else:
                bases = np.cumsum([0] + [b.shape[0] for b, *_ in run[:-1]])
                buf = np.concatenate([b for b, *_ in run])
                recs = ChunkRecords(
                    np.concatenate([r.channel for _, r, *_ in run]),
                    np.concatenate([r.log_time for _, r, *_ in run]),
                    np.concatenate(
                        [r.data_off + o for (_, r, *_), o in zip(run, bases, strict=True)]
                    ),
                    np.concatenate([r.data_len for _, r, *_ in run]),
                    run[0][1].other[:0],
                    int(buf.shape[0]),
                )
            registered = [(b, r.other, w) for b, r, w, _ in run if r.other.shape[0]]
            out.append((buf, recs, registered, run[-1][3]))
            run.clear()

        for at, content in group:
            where = f"{self.path} (record at byte {at})"
            try:
                buf = self._decompress(content, where)
                recs = scan(buf, before_alloc=self._count_records(where))
                if recs.stop != buf.shape[0]:
                    raise LogReadError(f"{where}: chunk records are malformed; the log is corrupt")
            except Exception as err:  # handed to the caller in its place
                flush()
                out.append(err)
                return out
            if recs.other.shape[0] and run:
                flush()  # its schemas and channels are taken before its messages
            run.append((buf, recs, where, at + 9 + len(content)))
        flush()
        return out

    def _run(
        self, pos: int, scan: Callable[..., ChunkRecords]
    ) -> Generator[tuple[NDArray[np.uint8], ChunkRecords], None, int]:
        """The run of unchunked message records at ``pos``, taken at once; returns the
        offset after it."""
        from fdi_replay.io._scan import ChunkRecords

        fh = self._fh
        fh.seek(pos)
        head = fh.read(9)
        (length,) = struct.unpack_from("<Q", head, 1)
        fh.seek(pos)
        block = fh.read(max(9 + length, min(self.size - pos, _RUN_BYTES)))
        raw = np.frombuffer(block, np.uint8)
        where = f"{self.path} (records from byte {pos})"
        recs = scan(raw, before_alloc=self._count_records(where))
        # the run goes on over schemas, channels and other records (taken or skipped
        # here, not one block read each) up to a chunk or the end of the data
        stops = np.flatnonzero(np.isin(recs.other[:, 0], _RUN_ENDS))
        cut = int(stops[0]) if stops.size else recs.other.shape[0]
        limit = int(recs.other[cut, 1]) - 9 if stops.size else recs.stop
        self._register(raw, recs.other[:cut], where)
        if limit <= 0:  # the message record here is malformed: nothing to step over
            raise LogReadError(
                f"{self.path} (record at byte {pos}): a message record is malformed "
                f"(declares {length} bytes); the log is corrupt"
            )
        keep = recs.data_off < limit
        yield (
            raw,
            ChunkRecords(
                recs.channel[keep],
                recs.log_time[keep],
                recs.data_off[keep],
                recs.data_len[keep],
                recs.other[:0],
                limit,
            ),
        )
        pos += limit
        if self.on_progress is not None:
            self.on_progress(pos / self.size)
        return pos

    def _decompress(self, content: bytes, where: str) -> NDArray[np.uint8]:
        usize, crc, compression, data = chunk_header(content, where)
        if compression not in ("", "none"):  # checked before anything is decompressed
            self.tally.take("decompressed", usize, where)
        out = decompress_chunk(data, compression, usize, where)
        if crc and zlib.crc32(out) != crc:
            raise LogReadError(f"{where}: chunk fails its CRC check; the log is corrupt")
        return np.frombuffer(out, np.uint8)

    def first_message(self, topic: str) -> Message | None:
        """The first message of ``topic``: the summary's index names the chunk, which is
        decompressed and walked here record by record up to that message (no bulk scan,
        so ``info`` stays light); without an index, the bulk read's first message."""
        self.check_topics([topic])
        cids = {cid for cid, ch in self._channels.items() if ch[0] == topic}
        chunk = next((off for _, off, chans in self._chunk_index if chans & cids), None)
        if chunk is None or not 8 <= chunk <= self.size - 9:
            return super().first_message(topic)
        where = f"{self.path} (record at byte {chunk})"
        self._fh.seek(chunk)
        head = self._fh.read(9)
        (length,) = struct.unpack_from("<Q", head, 1)
        if head[0] != OP_CHUNK or length > self.size - chunk - 9:
            return super().first_message(topic)
        buf = self._decompress(self._fh.read(length), where).tobytes()
        malformed = f"{where}: chunk records are malformed; the log is corrupt"
        for op, at, n in records(buf, malformed):
            if op == OP_MESSAGE and n >= 22:  # channel u16, sequence u32, two u64 times
                (cid,) = struct.unpack_from("<H", buf, at)
                if cid in cids:
                    (log_ns,) = struct.unpack_from("<Q", buf, at + 6)
                    return Message(topic, int(log_ns), buf[at + 22 : at + n])
        return super().first_message(topic)

    def batches(self, topics: set[str]) -> Iterator[Batch]:
        """Message batches of ``topics``, chunk by chunk (one batch per topic and chunk)."""
        for buf, recs in self._iter_buffers():
            for cid, idx in by_channel(recs.channel):
                ch = self._channels.get(cid)
                if ch is None or ch[0] not in topics:
                    continue
                yield Batch(ch[0], recs.log_time[idx], buf, recs.data_off[idx], recs.data_len[idx])
