"""ROS 1 ``.bag`` reader: one owned, bounded record walker for every bag.

An indexed bag gives topics, counts and times from its index (connection and
chunk-info records at ``index_pos``, and the index-data records after each
chunk) without decompressing a chunk; messages are then read chunk by chunk. A bag
whose recording was interrupted has no index (``index_pos = 0``) and may be cut
off; it is read by a linear scan of its records instead, keeping every complete
chunk and reporting the bytes read and lost (``strict=True`` refuses a cut-off
bag). JointState messages are decoded by the NumPy fast path, so old
definitions (``roslib/Header``) work; other types go through rosbags' ROS 1
store or the definitions in the bag. Every declared size is checked against
the file before anything is read or decompressed.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from fdi_replay.errors import LogReadError
from fdi_replay.io.chunks import decompress_chunk
from fdi_replay.io.source import BaseReader, Batch, TopicInfo, make_batch
from fdi_replay.signals import QualityFinding

__all__ = ["Ros1Reader"]

_BATCH = 20_000
_MAGIC = b"#ROSBAG V2.0\n"
_OP_MSG, _OP_BAG_HEADER, _OP_INDEX, _OP_CHUNK, _OP_CHUNK_INFO, _OP_CONN = 2, 3, 4, 5, 6, 7
#: an index-data entry: time (sec u32, nsec u32) and the message's offset in its chunk
_INDEX_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])


def _fields(raw: bytes, where: str) -> dict[str, bytes]:
    """Record header: a sequence of (u32 length, b"name=value")."""
    out: dict[str, bytes] = {}
    p = 0
    while p + 4 <= len(raw):
        (n,) = struct.unpack_from("<I", raw, p)
        p += 4
        if n > len(raw) - p:
            raise LogReadError(f"{where}: a record header field runs past its header")
        name, sep, value = raw[p : p + n].partition(b"=")
        if not sep:
            raise LogReadError(f"{where}: malformed record header field")
        out[name.decode("ascii", errors="replace")] = value
        p += n
    return out


def _u32(fields: dict[str, bytes], name: str, where: str) -> int:
    v = fields.get(name, b"")
    if len(v) < 4:
        raise LogReadError(f"{where}: record lacks its {name!r} field")
    return int(struct.unpack_from("<I", v)[0])


class Ros1Reader(BaseReader):
    """Read a ROS 1 bag (v2.0; uncompressed, bz2 or lz4 chunks)."""

    format = "ros1"

    def __init__(
        self, path: str | Path, *, msg_dir: str | Path | None = None, strict: bool = False
    ) -> None:
        super().__init__(path, msg_dir=msg_dir, strict=strict)
        self._size = self.path.stat().st_size
        self._scan_conns: dict[int, str] = {}
        #: (start time, byte position, end time) of each chunk, from the index; None: no index
        self._chunks: list[tuple[int, int, int]] | None = None
        with open(self.path, "rb") as fh:
            self._chunks = self._read_index(fh)
        if self._chunks is None:
            self._open_by_scan()

    def _read_index(self, fh: BinaryIO) -> list[tuple[int, int, int]] | None:
        """Connections, chunks and per-topic counts and times from the index (None: none)."""
        if fh.read(len(_MAGIC)) != _MAGIC:
            raise LogReadError(f"{self.path}: not a ROS bag v2.0")
        head = _read_head(fh, len(_MAGIC), self._size)
        if head is None or head[0].get("op", b"\0")[0] != _OP_BAG_HEADER:
            raise LogReadError(f"{self.path}: cannot read the ROS 1 bag: no bag header record")
        fields = head[0]
        where = f"{self.path} (bag header)"
        index_pos = _u64(fields, "index_pos", where)
        if index_pos == 0:  # the recorder did not close the bag: no index
            return None
        n_conns, n_chunks = _u32(fields, "conn_count", where), _u32(fields, "chunk_count", where)
        if not len(_MAGIC) <= index_pos <= self._size:
            raise LogReadError(
                f"{self.path}: cannot read the ROS 1 bag: its index lies outside the file"
            )
        pos = index_pos
        chunks: list[tuple[int, int, int]] = []
        for k in range(n_conns + n_chunks):
            rec = _read_record(fh, pos, self._size)
            where = f"{self.path} (index record at byte {pos})"
            if rec is None:
                raise LogReadError(f"{where}: the index runs past the end of the file")
            fields, data, pos = rec
            op = fields.get("op", b"\0")[0]
            if k < n_conns and op == _OP_CONN:
                self._records_one(op, fields, data, where, {})
            elif k >= n_conns and op == _OP_CHUNK_INFO:
                chunks.append(
                    (
                        _time(fields, "start_time", where),
                        _u64(fields, "chunk_pos", where),
                        # a chunk whose end the index does not say is always read
                        _time(fields, "end_time", where) if "end_time" in fields else 2**63 - 1,
                    )
                )
            else:
                raise LogReadError(f"{where}: unexpected record (op {op}) in the bag's index")
        stats: dict[str, list[int]] = {}
        for _, chunk_pos, _ in sorted(chunks, key=lambda c: c[1]):
            self._index_data(fh, chunk_pos, stats)
        for topic, info in list(self._topics.items()):
            n, lo, hi = stats.get(topic, [0, 0, 0])
            self._topics[topic] = TopicInfo(
                topic, info.msgtype, "ros1", n, lo if n else None, hi if n else None
            )
        return sorted(chunks)

    def _index_data(self, fh: BinaryIO, chunk_pos: int, stats: dict[str, list[int]]) -> None:
        """Count the messages of the chunk at ``chunk_pos`` from its index-data records."""
        head = _read_head(fh, chunk_pos, self._size)
        where = f"{self.path} (chunk at byte {chunk_pos})"
        if head is None or head[0].get("op", b"\0")[0] != _OP_CHUNK:
            raise LogReadError(f"{where}: the index points to no chunk; the bag is damaged")
        pos = head[1]
        while (nxt_head := _read_head(fh, pos, self._size)) is not None:
            if nxt_head[0].get("op", b"\0")[0] != _OP_INDEX:
                break  # the next chunk (its data is not read here)
            rec = _read_record(fh, pos, self._size)
            assert rec is not None  # its extent was checked by _read_head
            fields, data, nxt = rec
            cid = _u32(fields, "conn", where)
            topic = self._scan_conns.get(cid)
            if topic is None:
                raise LogReadError(f"{where}: index data for connection {cid}, which is undefined")
            if len(data) % _INDEX_ENTRY.itemsize:
                raise LogReadError(f"{where}: index data of a wrong size; the bag is damaged")
            entries = np.frombuffer(data, _INDEX_ENTRY)
            if entries.size:
                t = entries["sec"].astype(np.int64) * 1_000_000_000 + entries["nsec"]
                s = stats.setdefault(topic, [0, 2**63 - 1, -(2**63)])
                s[0] += int(entries.size)
                s[1] = min(s[1], int(t.min()))
                s[2] = max(s[2], int(t.max()))
            pos = nxt

    def _add(self, topic: str, msgtype: str, n: int, lo: int | None, hi: int | None) -> None:
        self.add_topic(TopicInfo(topic, msgtype, "ros1", n, lo, hi))

    # -- bags without index ---------------------------------------------------------------------
    def _open_by_scan(self) -> None:
        stats: dict[str, list[int]] = {}
        for topic, times, _ in self._scan():
            s = stats.setdefault(topic, [0, 2**63 - 1, -(2**63)])
            s[0] += len(times)
            s[1] = min(s[1], *times)
            s[2] = max(s[2], *times)
        types = {t: self._topics[t].msgtype for t in self._topics}
        self._topics.clear()
        for topic, msgtype in types.items():
            n, lo, hi = stats.get(topic, [0, 0, 0])
            self._add(topic, msgtype, n, lo if n else None, hi if n else None)
        self.quality.insert(
            0,
            QualityFinding(
                "no_index", f"{self.path.name}: ROS 1 bag without index; read by a linear scan"
            ),
        )

    def _scan(self, keep: set[str] | None = None) -> Iterator[tuple[str, list[int], list[bytes]]]:
        """Linear scan: (topic, times, raw messages) in batches (of the ``keep`` topics, or
        all); registers connections."""
        size = self.path.stat().st_size
        pending: dict[str, tuple[list[int], list[bytes]]] = {}
        with open(self.path, "rb") as fh:
            if fh.read(len(_MAGIC)) != _MAGIC:
                raise LogReadError(f"{self.path}: not a ROS bag v2.0")
            pos = len(_MAGIC)
            self.tally.reset("decompressed", "messages")
            while True:
                rec = _read_record(fh, pos, size)
                if rec is None:
                    break
                fields, data, pos = rec
                self.tally.take("messages", 1)
                where = f"{self.path} (record before byte {pos})"
                op = fields.get("op", b"\0")[0]
                if op == _OP_CHUNK:
                    buf = self._decompress(fields, data, where)
                    self._records(buf, where, pending, keep)
                else:
                    self._records_one(op, fields, data, where, pending, keep)
                for topic, (times, datas) in list(pending.items()):
                    if len(times) >= _BATCH:
                        yield topic, times, datas
                        pending[topic] = ([], [])
        for topic, (times, datas) in pending.items():
            if times:
                yield topic, times, datas
        if pos < size and not any(q.kind == "truncated" for q in self.quality):
            if self.strict:
                raise LogReadError(
                    f"{self.path}: the ROS 1 bag is cut off at byte {pos} of {size}; run "
                    "without --strict to analyse the complete chunks"
                )
            self.quality.append(
                QualityFinding(
                    "truncated",
                    f"{self.path.name}: bag cut off; recovered {pos} of {size} bytes "
                    f"(all complete chunks), lost {size - pos} bytes after byte {pos}",
                    count=size - pos,
                )
            )

    def _decompress(self, fields: dict[str, bytes], data: bytes, where: str) -> bytes:
        compression = fields.get("compression", b"none").decode("ascii", errors="replace")
        usize = _u32(fields, "size", where)
        if compression not in ("", "none"):  # checked before anything is decompressed
            self.tally.take("decompressed", usize, where)
        return decompress_chunk(data, compression, usize, where)

    def _chunked(self, keep: set[str]) -> Iterator[tuple[str, list[int], list[bytes]]]:
        """The indexed bag's chunks in time order: (topic, times, raw messages) per chunk
        and topic (the first message costs one chunk, as for MCAP)."""
        assert self._chunks is not None
        self.tally.reset("decompressed", "messages")
        window = self.window_ns
        with open(self.path, "rb") as fh:
            for t0, pos, t1 in self._chunks:
                if window is not None and (t1 < window[0] or t0 >= window[1]):
                    continue  # a chunk of another piece of the log: not read
                rec = _read_record(fh, pos, self._size)
                where = f"{self.path} (chunk at byte {pos})"
                if rec is None or rec[0].get("op", b"\0")[0] != _OP_CHUNK:
                    raise LogReadError(f"{where}: the index points to no complete chunk")
                pending: dict[str, tuple[list[int], list[bytes]]] = {}
                self._records(self._decompress(rec[0], rec[1], where), where, pending, keep)
                for topic, (times, datas) in pending.items():
                    yield topic, times, datas

    def _records(
        self,
        buf: bytes,
        where: str,
        pending: dict[str, tuple[list[int], list[bytes]]],
        keep: set[str] | None = None,
    ) -> None:
        p = 0
        while p < len(buf):
            rec = _split_record(buf, p)
            if rec is None:
                raise LogReadError(f"{where}: chunk records are malformed; the bag is corrupt")
            fields, data, p = rec
            self.tally.take("messages", 1, where)
            self._records_one(fields.get("op", b"\0")[0], fields, data, where, pending, keep)

    def _records_one(  # noqa: PLR0917
        self,
        op: int,
        fields: dict[str, bytes],
        data: bytes,
        where: str,
        pending: dict[str, tuple[list[int], list[bytes]]],
        keep: set[str] | None = None,
    ) -> None:
        """Register a connection record or collect a message record (of ``keep`` topics)."""
        if op == _OP_CONN:
            cid = _u32(fields, "conn", where)
            topic = fields.get("topic", b"").decode("utf-8", errors="replace")
            conn = _fields(data, where)
            msgtype = conn.get("type", b"?").decode("utf-8", errors="replace")
            self._scan_conns[cid] = topic
            if topic not in self._topics:
                self._topics[topic] = TopicInfo(topic, msgtype, "ros1", 0)
            msgdef = conn.get("message_definition", b"").decode("utf-8", errors="replace")
            if msgdef:
                self._msgdefs.setdefault(topic, msgdef)
        elif op == _OP_MSG:
            cid = _u32(fields, "conn", where)
            stamp = fields.get("time", b"")
            if len(stamp) < 8:
                raise LogReadError(f"{where}: message record lacks its time")
            sec, nsec = struct.unpack_from("<II", stamp)
            name = self._scan_conns.get(cid)
            if name is None:
                raise LogReadError(f"{where}: message on connection {cid} before its definition")
            if keep is not None and name not in keep:
                return
            times, datas = pending.setdefault(name, ([], []))
            times.append(sec * 1_000_000_000 + nsec)
            datas.append(data)

    # -- data -----------------------------------------------------------------------------------
    def batches(self, topics: set[str]) -> Iterator[Batch]:
        """Message batches of ``topics``: one per chunk and topic (scanned bags: up to
        20 000 messages each)."""
        parts = self._scan(topics) if self._chunks is None else self._chunked(topics)
        for topic, times, datas in parts:
            if topic in topics:
                yield make_batch(topic, times, datas)


def _u64(fields: dict[str, bytes], name: str, where: str) -> int:
    v = fields.get(name, b"")
    if len(v) < 8:
        raise LogReadError(f"{where}: record lacks its {name!r} field")
    return int(struct.unpack_from("<Q", v)[0])


def _time(fields: dict[str, bytes], name: str, where: str) -> int:
    """A ROS time field (sec u32, nsec u32) in ns."""
    v = fields.get(name, b"")
    if len(v) < 8:
        raise LogReadError(f"{where}: record lacks its {name!r} field")
    sec, nsec = struct.unpack_from("<II", v)
    return int(sec) * 1_000_000_000 + int(nsec)


def _read_head(fh: BinaryIO, pos: int, size: int) -> tuple[dict[str, bytes], int] | None:
    """The header fields of the record at ``pos`` and where the record ends, its data
    unread; None when the record runs past the file."""
    if pos + 4 > size:
        return None
    fh.seek(pos)
    (hlen,) = struct.unpack("<I", fh.read(4))
    if hlen > size - pos - 8:
        return None
    header = fh.read(hlen)
    (dlen,) = struct.unpack("<I", fh.read(4))
    if dlen > size - pos - 8 - hlen:
        return None
    return _fields(header, f"record at byte {pos}"), pos + 8 + hlen + dlen


def _read_record(fh: BinaryIO, pos: int, size: int) -> tuple[dict[str, bytes], bytes, int] | None:
    """One top-level record at ``pos``; None when it is incomplete (end of a cut-off file)."""
    head = _read_head(fh, pos, size)
    if head is None:
        return None
    fields, end = head
    return fields, fh.read(end - fh.tell()), end  # _read_head stopped where the data starts


def _split_record(buf: bytes, p: int) -> tuple[dict[str, bytes], bytes, int] | None:
    if p + 4 > len(buf):
        return None
    (hlen,) = struct.unpack_from("<I", buf, p)
    if hlen > len(buf) - p - 8:
        return None
    header = buf[p + 4 : p + 4 + hlen]
    (dlen,) = struct.unpack_from("<I", buf, p + 4 + hlen)
    start = p + 8 + hlen
    if dlen > len(buf) - start:
        return None
    return _fields(header, f"chunk record at {p}"), buf[start : start + dlen], start + dlen
