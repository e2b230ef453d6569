"""ROS 1 ``.bag`` reader: rosbags' indexed reader, and a linear scan for bags without index.

An indexed bag gives topics, counts and times without reading messages. A bag
whose recording was interrupted has no index (``index_pos = 0``) and may be cut
off; it is read by a linear scan of its records instead, keeping every complete
chunk and reporting the bytes read and lost (``strict=True`` refuses a cut-off
bag). JointState messages are decoded by the NumPy fast path, so old
definitions (``roslib/Header``) work; other types go through rosbags' ROS 1
store or the definitions in the bag. Every declared size is checked against
the file before anything is read or decompressed.
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO, cast

import numpy as np

from fdi_replay.errors import LogReadError
from fdi_replay.io.base import BaseReader, Batch, TopicInfo
from fdi_replay.io.chunks import decompress_chunk
from fdi_replay.io.typesys import short_msgtype
from fdi_replay.signals import QualityFinding

__all__ = ["Ros1Reader"]

_BATCH = 20_000
_MAGIC = b"#ROSBAG V2.0\n"
_OP_MSG, _OP_BAG_HEADER, _OP_CHUNK, _OP_CONN = 0x02, 0x03, 0x05, 0x07
#: largest chunk the scan will decompress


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
        from rosbags.rosbag1 import Reader, ReaderError

        # rosbags reads declared sizes with plain read(n), which allocates n bytes first:
        # hand it a file whose reads never ask for more than remains, and cap its chunks
        self._reader: Reader | None = Reader(cast(Any, _BoundedPath(self.path)))
        self._conns: dict[str, list[object]] = {}
        self._scan_conns: dict[int, str] = {}
        try:
            self._reader.open()
        except ReaderError as err:
            text = str(err).rstrip(".")
            self._reader = None
            if "not indexed" not in text:
                raise LogReadError(f"{self.path}: cannot read the ROS 1 bag: {text}") from None
            self._open_by_scan()
            return
        except Exception as err:  # rosbags may raise struct/Index/Unicode errors on damage
            raise LogReadError(f"{self.path}: cannot read the ROS 1 bag: {_what(err)}") from None
        self._cap_chunks()
        for conn in self._reader.connections:
            times = [e.time for e in self._reader.indexes.get(conn.id, [])]
            self._add(
                conn.topic,
                short_msgtype(conn.msgtype),
                len(times),
                min(times) if times else None,
                max(times) if times else None,
            )
            self._conns.setdefault(conn.topic, []).append(conn)
            if conn.msgdef.data:
                self._msgdefs.setdefault(conn.topic, conn.msgdef.data)

    def _cap_chunks(self) -> None:
        """Decompress the indexed reader's chunks to their declared size (bounded)."""
        from rosbags.rosbag1 import reader as rb

        assert self._reader is not None
        names = {id(fn): name for name, fn in rb.decompressors.items()}
        size = self.path.stat().st_size
        with open(self.path, "rb") as fh:
            for pos, chunk in list(self._reader.chunks.items()):
                rec = _read_header(fh, pos, size)
                where = f"{self.path} (chunk at byte {pos})"
                if rec is None:
                    raise LogReadError(f"{where}: the chunk header runs past the end of the file")
                fields = _fields(rec, where)
                compression = names.get(id(chunk.decompressor), "?")

                def capped(
                    data: bytes, f: dict[str, bytes] = fields, w: str = where, c: str = compression
                ) -> bytes:
                    return self._decompress({**f, "compression": c.encode()}, data, w)

                self._reader.chunks[pos] = chunk._replace(decompressor=capped)

    def _add(self, topic: str, msgtype: str, n: int, lo: int | None, hi: int | None) -> None:
        old = self._topics.get(topic)
        if old is not None:
            los = [x for x in (old.start_ns, lo) if x is not None]
            his = [x for x in (old.end_ns, hi) if x is not None]
            n += old.count
            lo = min(los) if los else None
            hi = max(his) if his else None
            msgtype = old.msgtype
        self._topics[topic] = TopicInfo(topic, msgtype, "ros1", n, lo, hi)

    def close(self) -> None:
        """Close the bag."""
        if self._reader is not None and self._reader.bio is not None:
            self._reader.close()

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

    def _scan(self) -> Iterator[tuple[str, list[int], list[bytes]]]:
        """Linear scan: (topic, times, raw messages) in batches; registers connections."""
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
                    self._records(buf, where, pending)
                else:
                    self._records_one(op, fields, data, where, pending)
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

    def _records(
        self, buf: bytes, where: str, pending: dict[str, tuple[list[int], list[bytes]]]
    ) -> None:
        p = 0
        while p < len(buf):
            rec = _split_record(buf, p)
            if rec is None:
                raise LogReadError(f"{where}: chunk records are malformed; the bag is corrupt")
            fields, data, p = rec
            self.tally.take("messages", 1, where)
            self._records_one(fields.get("op", b"\0")[0], fields, data, where, pending)

    def _records_one(
        self,
        op: int,
        fields: dict[str, bytes],
        data: bytes,
        where: str,
        pending: dict[str, tuple[list[int], list[bytes]]],
    ) -> None:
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
            times, datas = pending.setdefault(name, ([], []))
            times.append(sec * 1_000_000_000 + nsec)
            datas.append(data)

    # -- data -----------------------------------------------------------------------------------
    def _batches(self, topics: set[str]) -> Iterator[Batch]:
        if self._reader is None:
            for topic, times, datas in self._scan():
                if topic in topics:
                    yield _batch(topic, times, datas)
            return
        from rosbags.rosbag1 import ReaderError

        conns = [c for t in sorted(topics) for c in self._conns.get(t, [])]
        pending: dict[str, tuple[list[int], list[bytes]]] = {}
        self.tally.reset("decompressed", "messages")
        try:
            for conn, stamp, raw in self._reader.messages(conns):  # type: ignore[arg-type]
                self.tally.take("messages", 1)
                times, datas = pending.setdefault(conn.topic, ([], []))
                times.append(stamp)
                datas.append(raw)
                if len(times) >= _BATCH:
                    yield _batch(conn.topic, times, datas)
                    pending[conn.topic] = ([], [])
        except ReaderError as err:
            raise LogReadError(f"{self.path}: the ROS 1 bag is damaged: {err}") from None
        except LogReadError:
            raise
        except Exception as err:  # damaged chunks: bz2/lz4/struct errors from the library
            raise LogReadError(f"{self.path}: the ROS 1 bag is damaged ({_what(err)})") from None
        for topic, (times, datas) in pending.items():
            if times:
                yield _batch(topic, times, datas)


def _what(err: Exception) -> str:
    """A readable cause for an error the bag library raised on damaged data."""
    if isinstance(err, AssertionError):
        return "a record does not match the bag's index"
    if isinstance(err, KeyError):
        return f"a record names connection {err}, which the bag does not define"
    return str(err) or type(err).__name__


class _BoundedFile(io.BufferedReader):
    """A binary file whose ``read(n)`` never asks for more bytes than remain."""

    def __init__(self, raw: io.FileIO) -> None:
        super().__init__(raw)
        self._end = os.fstat(raw.fileno()).st_size

    def read(self, size: int | None = -1, /) -> bytes:
        """Read at most ``size`` bytes, and never more than the rest of the file."""
        if size is not None and size > 0:
            size = min(size, max(self._end - self.tell(), 0))
        return super().read(size)


class _BoundedPath:
    """The bag's path for rosbags' reader: ``open`` gives a :class:`_BoundedFile`."""

    def __init__(self, path: Path) -> None:
        self._path = path

    def exists(self) -> bool:
        return self._path.exists()

    def open(self, mode: str = "rb") -> BinaryIO:
        if mode != "rb":
            raise LogReadError(f"{self._path}: logs are opened read-only")
        return _BoundedFile(io.FileIO(self._path, "r"))

    def __str__(self) -> str:
        return str(self._path)

    def __fspath__(self) -> str:
        return str(self._path)


def _read_header(fh: BinaryIO, pos: int, size: int) -> bytes | None:
    """The header bytes of the record at ``pos``; None when it runs past the file."""
    if pos + 4 > size:
        return None
    fh.seek(pos)
    (hlen,) = struct.unpack("<I", fh.read(4))
    if hlen > size - pos - 8:
        return None
    return fh.read(hlen)


def _read_record(fh: BinaryIO, pos: int, size: int) -> tuple[dict[str, bytes], bytes, int] | None:
    """One top-level record at ``pos``; None when it is incomplete (end of a cut-off file)."""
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
    data = fh.read(dlen)
    return _fields(header, f"record at byte {pos}"), data, pos + 8 + hlen + dlen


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


def _batch(topic: str, times: list[int], datas: list[bytes]) -> Batch:
    lengths = np.fromiter((len(d) for d in datas), np.int64, len(datas))
    offsets = np.zeros(len(datas), np.int64)
    np.cumsum(lengths[:-1], out=offsets[1:])
    buf = np.frombuffer(b"".join(datas), np.uint8)
    return Batch(topic, np.asarray(times, np.int64), buf, offsets, lengths)
