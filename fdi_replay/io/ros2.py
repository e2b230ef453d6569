"""ROS 2 bags: folders with ``metadata.yaml`` (sqlite3 or mcap storage) and bare ``.db3`` files."""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from fdi_replay.errors import LogFormatError, LogReadError
from fdi_replay.io.base import BaseReader, Batch, TopicInfo
from fdi_replay.io.mcap_format import McapReader

__all__ = ["Ros2Reader", "SqliteReader"]

_BATCH = 20_000
_MIN_CAP = 1 << 30  # a decompressed storage file may be this large whatever its ratio
_RATIO_CAP = 200  # ... or this many times its compressed size
_MSG_CAP = 1 << 26  # one decompressed message


class SqliteReader(BaseReader):
    """One rosbag2 sqlite3 storage file (``.db3``), opened read-only."""

    format = "ros2-sqlite3"

    def __init__(
        self, path: str | Path, *, msg_dir: str | Path | None = None, strict: bool = False
    ) -> None:
        super().__init__(path, msg_dir=msg_dir, strict=strict)
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        try:
            self._db = self._connect()
            rows = self._db.execute(
                "SELECT id, name, type, serialization_format FROM topics"
            ).fetchall()
            stats = {
                int(r[0]): (int(r[1]), int(r[2]), int(r[3]))
                for r in self._db.execute(
                    "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) "
                    "FROM messages GROUP BY topic_id"
                )
            }
        except sqlite3.Error as err:
            self.close()
            raise LogReadError(
                f"{self.path}: not a readable rosbag2 sqlite3 file ({err})"
            ) from None
        except OSError as err:
            self.close()
            raise LogReadError(f"{self.path}: cannot read the sqlite3 bag ({err})") from None
        except (TypeError, ValueError, OverflowError):  # NULL or text where numbers belong
            self.close()
            raise LogReadError(
                f"{self.path}: the sqlite3 bag's messages table holds non-numeric "
                "timestamps or topic ids; the bag is damaged"
            ) from None
        self._ids: dict[str, list[int]] = {}
        for tid, name, msgtype, fmt in rows:
            n, lo, hi = stats.get(int(tid), (0, 0, 0))
            old = self._topics.get(name)
            if old is not None and old.count:
                n, lo, hi = n + old.count, min(lo, old.start_ns or lo), max(hi, old.end_ns or hi)
            self._topics[name] = TopicInfo(
                str(name), str(msgtype), str(fmt), n, lo if n else None, hi if n else None
            )
            self._ids.setdefault(str(name), []).append(int(tid))

    def _connect(self) -> sqlite3.Connection:
        """Open the database so that nothing is created or changed beside it.

        ``mode=ro`` alone still creates ``-shm``/``-wal`` files next to a WAL-mode
        database. Without pending WAL content the file is opened ``immutable=1``
        (no locks, no side files); a non-empty ``-wal`` beside it (a recorder that
        did not checkpoint, or one still writing) holds messages the main file
        lacks, so both are copied into a private temporary folder and read there.
        """
        src = self.path.resolve()
        wal = src.with_name(src.name + "-wal")
        if wal.is_file() and wal.stat().st_size > 0:
            self._tmp = tempfile.TemporaryDirectory(prefix="fdi-replay-")
            copy = Path(self._tmp.name) / src.name
            shutil.copyfile(src, copy)
            shutil.copyfile(wal, copy.with_name(copy.name + "-wal"))
            return sqlite3.connect(f"{copy.as_uri()}?mode=ro", uri=True)
        return sqlite3.connect(f"{src.as_uri()}?mode=ro&immutable=1", uri=True)

    def close(self) -> None:
        """Close the database (and remove a private copy)."""
        db = getattr(self, "_db", None)
        if db is not None:
            db.close()
        tmp = getattr(self, "_tmp", None)
        if tmp is not None:
            tmp.cleanup()
            self._tmp = None

    def _batches(self, topics: set[str]) -> Iterator[Batch]:
        names = {tid: t for t in topics for tid in self._ids.get(t, [])}
        if not names:
            return
        marks = ",".join("?" * len(names))
        try:
            cur = self._db.execute(
                f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({marks}) "
                "ORDER BY timestamp, id",
                list(names),
            )
            while rows := cur.fetchmany(_BATCH):
                per: dict[str, tuple[list[int], list[bytes]]] = {}
                for tid, stamp, data in rows:
                    # a damaged row may hold NULL or text; bytes(int) would allocate int bytes
                    topic = names.get(tid) if isinstance(tid, int) else None
                    if topic is None or not isinstance(stamp, int) or not isinstance(data, bytes):
                        raise LogReadError(
                            f"{self.path}: a message row (topic id {tid!r}) has a "
                            f"{type(stamp).__name__} timestamp and {type(data).__name__} data "
                            "(need an integer and a blob); the bag is damaged"
                        )
                    times, datas = per.setdefault(topic, ([], []))
                    times.append(stamp)
                    datas.append(data)
                for topic, (times, datas) in per.items():
                    lengths = np.fromiter((len(d) for d in datas), np.int64, len(datas))
                    offsets = np.zeros(len(datas), np.int64)
                    np.cumsum(lengths[:-1], out=offsets[1:])
                    buf = np.frombuffer(b"".join(datas), np.uint8)
                    yield Batch(topic, np.asarray(times, np.int64), buf, offsets, lengths)
        except sqlite3.Error as err:
            raise LogReadError(f"{self.path}: the sqlite3 bag is damaged ({err})") from None


class Ros2Reader(BaseReader):
    """A rosbag2 folder: ``metadata.yaml`` plus one or more storage files (split bags)."""

    def __init__(
        self, path: str | Path, *, msg_dir: str | Path | None = None, strict: bool = False
    ) -> None:
        super().__init__(path, msg_dir=msg_dir, strict=strict)
        meta_path = self.path / "metadata.yaml"
        if not meta_path.is_file():
            packed = sorted(f.name for f in self.path.glob("*.zstd"))
            hint = (
                f"; {packed[0]} is zstd-compressed: decompress a copy (zstd -d) and pass that"
                if packed
                else ""
            )
            raise LogFormatError(
                f"{self.path}: folder has no metadata.yaml; run 'ros2 bag reindex' on a copy, "
                f"or pass one .db3/.mcap storage file instead of the folder{hint}"
            )
        import yaml  # type: ignore[import-untyped]

        try:
            meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
            info = meta["rosbag2_bagfile_information"]
            storage = _text(info.get("storage_identifier", ""), "storage_identifier")
            files = info.get("relative_file_paths", [])
            if not isinstance(files, list):
                raise TypeError("relative_file_paths is not a list")
            files = [_text(f, "relative_file_paths") for f in files]
            compression = _text(info.get("compression_format") or "", "compression_format")
            mode = _text(info.get("compression_mode") or "", "compression_mode")
        except (yaml.YAMLError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as err:
            raise LogReadError(f"{meta_path}: not a valid rosbag2 metadata.yaml ({err})") from None
        self._mode = mode.lower() if compression else ""
        if compression and (compression != "zstd" or self._mode not in ("file", "message")):
            raise LogReadError(
                f"{self.path}: rosbag2 compression {compression!r} (mode {self._mode!r}) is not "
                "supported; decompress with 'ros2 bag convert'"
            )
        self.format = f"ros2-{storage or 'unknown'}"
        self._parts: list[BaseReader] = []
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        try:
            for rel in files:
                fp = (self.path / rel).resolve()
                if self.path.resolve() not in fp.parents:
                    raise LogReadError(f"{meta_path}: file {rel!r} lies outside the bag folder")
                if not fp.is_file():
                    raise LogReadError(f"{self.path}: storage file {rel!r} is missing")
                if self._mode == "file":
                    fp = self._decompress_file(fp)
                part: BaseReader
                if storage == "mcap":
                    part = McapReader(fp, msg_dir=msg_dir, strict=strict)
                elif storage == "sqlite3":
                    part = SqliteReader(fp, msg_dir=msg_dir, strict=strict)
                else:
                    raise LogFormatError(f"{self.path}: unknown rosbag2 storage {storage!r}")
                self._parts.append(part)
        except BaseException:
            self.close()
            raise
        for part in self._parts:
            self.quality.extend(part.quality)
            for name, info in part.topics.items():
                t = info
                old = self._topics.get(name)
                if old is not None:
                    lo = [x for x in (old.start_ns, t.start_ns) if x is not None]
                    hi = [x for x in (old.end_ns, t.end_ns) if x is not None]
                    t = TopicInfo(
                        name,
                        old.msgtype,
                        old.encoding,
                        old.count + t.count,
                        min(lo) if lo else None,
                        max(hi) if hi else None,
                    )
                self._topics[name] = t
            for name, d in part._msgdefs.items():
                self._msgdefs.setdefault(name, d)
        self.decoder = self._parts[0].decoder if self._parts else self.decoder

    def close(self) -> None:
        """Close every storage file (and remove decompressed copies)."""
        for p in getattr(self, "_parts", []):
            p.close()
        tmp = getattr(self, "_tmp", None)
        if tmp is not None:
            tmp.cleanup()
            self._tmp = None

    def _decompress_file(self, fp: Path) -> Path:
        """Decompress a zstd storage file into a private temporary folder (size-capped)."""
        import zstandard

        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="fdi-replay-")
        out = Path(self._tmp.name) / fp.name.removesuffix(".zstd")
        cap = max(_MIN_CAP, _RATIO_CAP * fp.stat().st_size)
        written = 0
        try:
            with open(fp, "rb") as src, open(out, "wb") as dst:
                reader = zstandard.ZstdDecompressor().stream_reader(src)
                while block := reader.read(1 << 20):
                    written += len(block)
                    if written > cap:
                        raise LogReadError(
                            f"{fp}: decompresses to more than {cap} bytes; refusing (a damaged "
                            "or hostile file)"
                        )
                    dst.write(block)
        except zstandard.ZstdError as err:
            raise LogReadError(f"{fp}: zstd decompression failed ({err})") from None
        return out

    def _batches(self, topics: set[str]) -> Iterator[Batch]:
        for part in self._parts:
            have = topics & set(part.topics)
            if not have:
                continue
            for b in part._batches(have):
                yield _decompress_messages(b) if self._mode == "message" else b


def _text(value: object, key: str) -> str:
    """A metadata value that must be a string (never ``str()`` of a nested, aliased YAML node)."""
    if not isinstance(value, str):
        raise TypeError(f"{key} must be text, not {type(value).__name__}")
    return value


def _decompress_messages(b: Batch) -> Batch:
    """rosbag2 'message' compression: every message is its own zstd frame."""
    import zstandard

    dec = zstandard.ZstdDecompressor()
    datas = []
    for k in range(b.log_ns.shape[0]):
        off, ln = int(b.offsets[k]), int(b.lengths[k])
        raw = b.buf[off : off + ln].tobytes()
        try:
            size = zstandard.frame_content_size(raw)
            if size > _MSG_CAP:
                raise LogReadError(f"a compressed message on {b.topic!r} declares {size} bytes")
            datas.append(dec.decompress(raw, max_output_size=_MSG_CAP))
        except zstandard.ZstdError as err:
            raise LogReadError(f"a message on {b.topic!r} does not decompress ({err})") from None
    lengths = np.fromiter((len(d) for d in datas), np.int64, len(datas))
    offsets = np.zeros(len(datas), np.int64)
    np.cumsum(lengths[:-1], out=offsets[1:])
    return Batch(b.topic, b.log_ns, np.frombuffer(b"".join(datas), np.uint8), offsets, lengths)
