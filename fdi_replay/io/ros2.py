"""ROS 2 bags: folders with ``metadata.yaml`` (sqlite3 or mcap storage) and bare ``.db3`` files."""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from collections.abc import Iterator
from pathlib import Path

from fdi_replay.budgets import BudgetError, Tally
from fdi_replay.errors import LogFormatError, LogReadError
from fdi_replay.io.mcap_format import McapReader
from fdi_replay.io.source import BaseReader, Batch, Message, TopicInfo, make_batch

__all__ = ["Ros2Reader", "SqliteReader"]

_BATCH = 20_000
_META_CAP = 1 << 24  # bytes of a metadata.yaml (a genuine one has a few KB)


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
            self._limit_work()
            self._check_tables()
            rows = self._db.execute(
                "SELECT id, name, type, serialization_format FROM topics"
            ).fetchall()
            for r in rows:
                if not isinstance(r[0], int) or not all(isinstance(x, str) for x in r[1:]):
                    raise TypeError("a topics row")
            stats = {
                int(r[0]): (int(r[1]), int(r[2]), int(r[3]))
                for r in self._db.execute(
                    "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) "
                    "FROM messages GROUP BY topic_id"
                )
            }
        except sqlite3.Error as err:
            self._close_quietly()
            raise self._sql_error(err, "not a readable rosbag2 sqlite3 file") from None
        except LogReadError:  # an OSError too, but already one clear line (a budget, say)
            self._close_quietly()
            raise
        except OSError as err:
            self._close_quietly()
            raise LogReadError(f"{self.path}: cannot read the sqlite3 bag ({err})") from None
        except (TypeError, ValueError, OverflowError):  # NULL or text where numbers belong
            self._close_quietly()
            raise LogReadError(
                f"{self.path}: the sqlite3 bag's topics or messages table holds non-numeric "
                "topic ids or timestamps (or non-text names); the bag is damaged"
            ) from None
        except BaseException:
            self._close_quietly()
            raise
        self._ids: dict[str, list[int]] = {}
        for tid, name, msgtype, fmt in rows:
            n, lo, hi = stats.get(int(tid), (0, 0, 0))
            span = (lo, hi) if n else (None, None)
            self.add_topic(TopicInfo(str(name), str(msgtype), str(fmt), n, *span))
            self._ids.setdefault(str(name), []).append(int(tid))

    def _check_tables(self) -> None:
        """``topics`` and ``messages`` must be real tables (a view may compute forever)."""
        kinds = dict(
            self._db.execute(
                "SELECT name, type FROM sqlite_master WHERE name IN ('topics', 'messages')"
            ).fetchall()
        )
        for name in ("topics", "messages"):
            kind = kinds.get(name)
            if kind != "table":
                what = "is missing" if kind is None else f"is a {kind}, not a table"
                raise LogReadError(
                    f"{self.path}: the sqlite3 bag's {name!r} {what}; not a rosbag2 file"
                )

    def _limit_work(self) -> None:
        """Interrupt any query that runs more sqlite steps than the log's budget."""
        lim = self.tally.budgets.get("sqlite-steps")
        every = 1 << 16
        steps = [0]

        def progress() -> int:
            steps[0] += every
            return 1 if steps[0] > lim else 0

        self._steps = steps
        self._db.set_progress_handler(progress, every)

    def _interrupted(self) -> bool:
        return bool(self._steps[0] > self.tally.budgets.get("sqlite-steps"))

    def _close_quietly(self) -> None:
        self.close()

    def _sql_error(self, err: sqlite3.Error, what: str) -> LogReadError:
        if getattr(self, "_steps", None) is not None and self._interrupted():
            return BudgetError(
                f"{self.path}: a query of the sqlite3 bag takes more than "
                f"{self.tally.budgets.get('sqlite-steps')} steps, its sqlite-steps budget; "
                f"raise it with --budget sqlite-steps=N if the log is genuine"
            )
        return LogReadError(f"{self.path}: {what} ({err})")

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

    def batches(self, topics: set[str]) -> Iterator[Batch]:
        """Message batches of ``topics`` in log order (at most 20 000 rows each)."""
        names = {tid: t for t in topics for tid in self._ids.get(t, [])}
        if not names:
            return
        marks = ",".join("?" * len(names))
        self._steps[0] = 0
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
                    yield make_batch(topic, times, datas)
        except sqlite3.Error as err:
            raise self._sql_error(err, "the sqlite3 bag is damaged") from None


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

        root = self.path.resolve()
        if root not in meta_path.resolve().parents:  # a symlink out of the bag
            raise LogReadError(f"{meta_path}: a symlink to a file outside the bag folder; refused")
        if meta_path.stat().st_size > _META_CAP:
            raise LogReadError(
                f"{meta_path}: {meta_path.stat().st_size} bytes, not a rosbag2 metadata.yaml "
                f"(at most {_META_CAP})"
            )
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
        except yaml.YAMLError as err:  # its text may quote the file: say only where
            mark = getattr(err, "problem_mark", None)
            at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
            raise LogReadError(f"{meta_path}: not valid YAML{at}") from None
        except RecursionError:
            raise LogReadError(
                f"{meta_path}: YAML nested too deeply; not a rosbag2 metadata.yaml"
            ) from None
        except (KeyError, TypeError, AttributeError, UnicodeDecodeError) as err:
            raise LogReadError(
                f"{meta_path}: not a valid rosbag2 metadata.yaml ({_what(err)})"
            ) from None
        dup = next((f for f in files if files.count(f) > 1), None) if len(files) < 4096 else None
        if dup is not None or len(set(files)) != len(files):
            name = dup if dup is not None else "a storage file"
            raise LogReadError(
                f"{meta_path}: {_clean(name)!r} is listed more than once in relative_file_paths; "
                "the metadata is damaged"
            )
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
            seen: set[Path] = set()
            for rel in files:
                fp = (self.path / rel).resolve()
                if root not in fp.parents:
                    raise LogReadError(
                        f"{meta_path}: file {_clean(rel)!r} lies outside the bag folder"
                    )
                if not fp.is_file():
                    raise LogReadError(f"{self.path}: storage file {_clean(rel)!r} is missing")
                if fp in seen:  # two names (e.g. a symlink) for one storage file
                    raise LogReadError(
                        f"{meta_path}: {_clean(rel)!r} is a second name for a storage file "
                        "already listed; the metadata is damaged"
                    )
                seen.add(fp)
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
            for info in part.topics.values():
                self.add_topic(info)
            for name, d in part.msgdefs.items():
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
        where = str(fp)
        try:
            with open(fp, "rb") as src, open(out, "wb") as dst:
                reader = zstandard.ZstdDecompressor().stream_reader(src)
                while block := reader.read(1 << 20):
                    self.tally.take("decompressed", len(block), where)
                    self.tally.take_temp(len(block), self._tmp.name, where)
                    dst.write(block)
        except zstandard.ZstdError as err:
            raise LogReadError(f"{fp}: zstd decompression failed ({err})") from None
        except LogReadError:  # a budget: an OSError too, but already one clear line
            raise
        except OSError as err:  # a full disk, say
            raise LogReadError(
                f"{fp}: cannot write its decompressed copy in {self._tmp.name} "
                f"({err.strerror or err}); set TMPDIR to a disk with room"
            ) from None
        return out

    def first_message(self, topic: str) -> Message | None:
        """The first message of ``topic``: the first storage file's own quick look.

        An MCAP part finds it in its first chunk without the compiled scan, so ``info``
        on a bag folder does not load numba; zstd-compressed messages take the batches."""
        if self._mode == "message":
            return super().first_message(topic)
        self.check_topics([topic])
        for part in self._parts:
            if topic in part.topics:
                found = part.first_message(topic)
                if found is not None:
                    return found
        return None

    def batches(self, topics: set[str]) -> Iterator[Batch]:
        """Message batches of ``topics``, storage file by storage file."""
        for part in self._parts:
            have = topics & set(part.topics)
            if not have or not _overlaps(part, self.window_ns):
                continue
            part.window_ns = self.window_ns  # an MCAP part skips the chunks outside it
            if self._mode == "message":
                self.tally.reset("decompressed")
            for b in part.batches(have):
                yield _decompress_messages(b, self.tally) if self._mode == "message" else b


def _overlaps(part: BaseReader, window_ns: tuple[int, int] | None) -> bool:
    """Whether a storage file may hold messages of ``window_ns`` (its topics' times)."""
    if window_ns is None or part.start_ns is None or part.end_ns is None:
        return True
    return part.end_ns >= window_ns[0] and part.start_ns < window_ns[1]


def _clean(text: object) -> str:
    """Log-provided text safe for a terminal: control characters escaped, length capped."""
    s = "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))
    return s if len(s) <= 200 else s[:200] + "..."


def _what(err: BaseException) -> str:
    """An exception's kind and the start of its text (never a quote of the file)."""
    return f"{type(err).__name__}: {_clean(err)[:120]}"


def _text(value: object, key: str) -> str:
    """A metadata value that must be a string (never ``str()`` of a nested, aliased YAML node)."""
    if not isinstance(value, str):
        raise TypeError(f"{key} must be text, not {type(value).__name__}")
    return value


def _decompress_messages(b: Batch, tally: Tally) -> Batch:
    """rosbag2 'message' compression: every message is its own zstd frame."""
    import zstandard

    dec = zstandard.ZstdDecompressor()
    datas = []
    cap = tally.budgets.get("message-bytes")
    where = f"{tally.where}: topic {_clean(b.topic)!r}"
    for k in range(b.log_ns.shape[0]):
        off, ln = int(b.offsets[k]), int(b.lengths[k])
        raw = b.buf[off : off + ln].tobytes()
        try:
            size = zstandard.frame_content_size(raw)
            tally.check("message-bytes", size, where)
            tally.take("decompressed", max(size, 0), where)  # before it is decompressed
            data = dec.decompress(raw, max_output_size=cap)
            if size < 0:
                tally.take("decompressed", len(data), where)
            datas.append(data)
        except zstandard.ZstdError as err:
            raise LogReadError(f"{where}: a message does not decompress ({err})") from None
    return make_batch(b.topic, b.log_ns, datas)
