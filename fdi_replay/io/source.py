"""The container layer: one :class:`Source` protocol behind every log format.

A container (MCAP, ROS 1 bag, ROS 2 bag, CSV/Parquet table) lists its topics
and yields raw message batches (:class:`Batch`: one topic, log times, one byte
buffer with message offsets). Decoding is the next layer
(:mod:`fdi_replay.io.decode`); the signals stage (:mod:`fdi_replay.io.streams`,
:mod:`fdi_replay.io.align`) asks a source for its streams through
:meth:`Source.read_streams`, which tables implement with their columns.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from fdi_replay.budgets import Tally
from fdi_replay.errors import LogReadError, TopicError
from fdi_replay.io.typesys import Decoder
from fdi_replay.signals import QualityFinding

if TYPE_CHECKING:
    from fdi_replay.io.choice import SignalOptions
    from fdi_replay.io.decode import FieldArrays, JointStateArrays
    from fdi_replay.io.streams import RawStreams

__all__ = [
    "BaseReader",
    "Batch",
    "Message",
    "ProgressCallback",
    "Source",
    "TopicInfo",
    "clip_batch",
    "disk_size",
    "make_batch",
    "printable",
]

#: called with the fraction of the log read so far (a caller's progress bar)
ProgressCallback = Callable[[float], None]
#: called with each note about how the signals were chosen (a caller prints them)
NoteCallback = Callable[[str], None]


@dataclass(frozen=True)
class TopicInfo:
    """One topic: type (``pkg/Name``), message encoding, count and first/last log time."""

    name: str
    msgtype: str
    encoding: str
    count: int
    start_ns: int | None = None
    end_ns: int | None = None

    @property
    def rate_hz(self) -> float | None:
        """Mean message rate from count and time span (None if it cannot be told)."""
        if self.start_ns is None or self.end_ns is None or self.count < 2:
            return None
        span = (self.end_ns - self.start_ns) * 1e-9
        return (self.count - 1) / span if span > 0 else None

    def merged(self, other: TopicInfo) -> TopicInfo:
        """This topic and ``other`` (the same name in another connection or file) as one:
        counts added, time spans joined; the type and encoding seen first are kept."""
        lo = [x for x in (self.start_ns, other.start_ns) if x is not None]
        hi = [x for x in (self.end_ns, other.end_ns) if x is not None]
        return TopicInfo(
            self.name,
            self.msgtype,
            self.encoding,
            self.count + other.count,
            min(lo) if lo else None,
            max(hi) if hi else None,
        )

    def as_dict(self) -> dict[str, object]:
        """Plain dict for JSON."""
        rate = self.rate_hz
        return {
            "name": self.name,
            "msgtype": self.msgtype,
            "encoding": self.encoding,
            "count": self.count,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "rate_hz": None if rate is None or not math.isfinite(rate) else rate,
        }


@dataclass
class Batch:
    """Raw messages of one topic: ``buf[offsets[k] : offsets[k] + lengths[k]]`` at ``log_ns[k]``."""

    topic: str
    log_ns: NDArray[np.int64]
    buf: NDArray[np.uint8]
    offsets: NDArray[np.int64]
    lengths: NDArray[np.int64]


def make_batch(topic: str, times: list[int] | NDArray[np.int64], datas: list[bytes]) -> Batch:
    """A :class:`Batch` of ``datas`` (one message each) logged at ``times``."""
    lengths = np.fromiter((len(d) for d in datas), np.int64, len(datas))
    offsets = np.zeros(len(datas), np.int64)
    np.cumsum(lengths[:-1], out=offsets[1:])
    buf = np.frombuffer(b"".join(datas), np.uint8)
    return Batch(topic, np.asarray(times, np.int64), buf, offsets, lengths)


@dataclass(frozen=True)
class Message:
    """One raw message."""

    topic: str
    log_ns: int
    data: bytes


@runtime_checkable
class Source(Protocol):
    """What every container offers (see :class:`BaseReader`)."""

    format: str
    path: Path
    quality: list[QualityFinding]
    window_ns: tuple[int, int] | None

    @property
    def topics(self) -> Mapping[str, TopicInfo]: ...

    @property
    def start_ns(self) -> int | None: ...

    @property
    def end_ns(self) -> int | None: ...

    def batches(self, topics: set[str]) -> Iterator[Batch]: ...

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[Message]: ...

    def first_message(self, topic: str) -> Message | None: ...

    def decode(self, topic: str, data: bytes) -> Any: ...

    def load_joint_states(
        self,
        topics: Iterable[str],
        *,
        fast: bool = True,
        fields: Mapping[str, Sequence[str]] | None = None,
    ) -> dict[str, JointStateArrays]: ...

    def load_field(self, topic: str, field_path: str, *, fast: bool = True) -> FieldArrays: ...

    def read_streams(
        self,
        options: SignalOptions,
        quality: list[QualityFinding],
        meta: dict[str, object],
        on_note: NoteCallback | None = None,
    ) -> RawStreams: ...

    def describe_signals(self, options: SignalOptions, notes: list[str]) -> dict[str, object]: ...

    def close(self) -> None: ...

    def __enter__(self) -> Source: ...

    def __exit__(self, *exc: object) -> None: ...


class BaseReader:
    """Shared behaviour of message containers; subclasses set ``format``, ``_topics`` and
    implement :meth:`batches`."""

    format: str = "?"

    def __init__(
        self,
        path: str | Path,
        *,
        msg_dir: str | Path | None = None,
        strict: bool = False,
        on_progress: ProgressCallback | None = None,
    ) -> None:
        self.path = Path(path)
        self.strict = strict
        self.quality: list[QualityFinding] = []
        self._topics: dict[str, TopicInfo] = {}
        self._msgdefs: dict[str, str] = {}
        self.decoder = Decoder(msg_dir)
        #: the caller's progress callback (fraction of the log read), if any
        self.on_progress = on_progress
        #: what one read of this log may use (fdi_replay/budgets.py)
        self.tally = Tally(disk_size(self.path), str(self.path))
        #: read only the messages logged in [lo, hi) ns (one piece of a long log); a
        #: container that can tell where its data lie skips the rest unread
        self.window_ns: tuple[int, int] | None = None

    @property
    def topics(self) -> Mapping[str, TopicInfo]:
        """Topic name -> TopicInfo."""
        return self._topics

    @property
    def msgdefs(self) -> Mapping[str, str]:
        """Topic name -> message definition text carried by the log (where it has one)."""
        return self._msgdefs

    @property
    def start_ns(self) -> int | None:
        """First log time over all topics."""
        vals = [t.start_ns for t in self._topics.values() if t.start_ns is not None and t.count]
        return min(vals) if vals else None

    @property
    def end_ns(self) -> int | None:
        """Last log time over all topics."""
        vals = [t.end_ns for t in self._topics.values() if t.end_ns is not None and t.count]
        return max(vals) if vals else None

    def close(self) -> None:
        """Release file handles."""

    def __enter__(self) -> BaseReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add_topic(self, info: TopicInfo) -> None:
        """Register ``info``, merged with a topic of the same name seen before."""
        old = self._topics.get(info.name)
        self._topics[info.name] = info if old is None else old.merged(info)

    def batches(self, topics: set[str]) -> Iterator[Batch]:
        """Raw message batches of ``topics`` in log order per topic."""
        raise NotImplementedError

    def read_batches(self, topics: set[str]) -> Iterator[Batch]:
        """:meth:`batches` of ``topics`` within :attr:`window_ns` (all of them without one)."""
        if self.window_ns is None:
            yield from self.batches(topics)
            return
        for b in self.batches(topics):
            clipped = clip_batch(b, self.window_ns)
            if clipped is not None:
                yield clipped

    def check_topics(self, topics: Iterable[str]) -> set[str]:
        """``topics`` as a set; TopicError naming the first one the log lacks."""
        wanted = set(topics)
        missing = sorted(wanted - set(self._topics))
        if missing:
            have = ", ".join(sorted(self._topics)) or "none"
            raise TopicError(f"{self.path}: topic {missing[0]!r} not in the log; it has: {have}")
        return wanted

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[Message]:
        """Raw messages of ``topics`` (all topics if None), batch by batch."""
        wanted = self.check_topics(self._topics if topics is None else topics)
        for b in self.read_batches(wanted):
            raw = b.buf.tobytes() if b.buf.size < (1 << 16) else None
            for k in range(b.log_ns.shape[0]):
                off, ln = int(b.offsets[k]), int(b.lengths[k])
                data = raw[off : off + ln] if raw is not None else b.buf[off : off + ln].tobytes()
                yield Message(b.topic, int(b.log_ns[k]), data)

    def first_message(self, topic: str) -> Message | None:
        """The first raw message of ``topic`` (None if it has none)."""
        return next(iter(self.messages([topic])), None)

    def decode(self, topic: str, data: bytes) -> Any:
        """Decode one raw message of ``topic`` with the generic decoder."""
        info = self._topics[topic]
        try:
            return self.decoder.decode(
                info.encoding, info.msgtype, data, self._msgdefs.get(topic, "")
            )
        except LogReadError as err:  # name the log and the topic
            raise LogReadError(f"{self.path}: topic {topic!r}: {err}") from None

    def load_joint_states(
        self,
        topics: Iterable[str],
        *,
        fast: bool = True,
        fields: Mapping[str, Sequence[str]] | None = None,
    ) -> dict[str, JointStateArrays]:
        """Load JointState topics in one pass; ``fast=False`` forces the generic decoder;
        ``fields`` (per topic) keeps only those JointState fields."""
        from fdi_replay.io.decode import load_joint_states

        return load_joint_states(self, topics, fast=fast, fields=fields)

    def load_field(self, topic: str, field_path: str, *, fast: bool = True) -> FieldArrays:
        """Load a numeric array field (dotted path, e.g. ``data``) of every message of ``topic``."""
        from fdi_replay.io.decode import load_field

        return load_field(self, topic, field_path, fast=fast)

    def read_streams(
        self,
        options: SignalOptions,
        quality: list[QualityFinding],
        meta: dict[str, object],
        on_note: NoteCallback | None = None,
    ) -> RawStreams:
        """Positions and commands of the chosen topics (see :mod:`fdi_replay.io.streams`)."""
        from fdi_replay.io.streams import message_streams

        return message_streams(self, options, quality, meta, on_note)

    def describe_signals(self, options: SignalOptions, notes: list[str]) -> dict[str, object]:
        """What ``info`` shows about the topics an analysis would use."""
        from fdi_replay.io.streams import describe_message_signals

        return describe_message_signals(self, options, notes)


def clip_batch(b: Batch, window_ns: tuple[int, int]) -> Batch | None:
    """The messages of ``b`` logged in ``[lo, hi)`` (``b`` itself when all are; None
    when none are). The buffer is shared, not copied."""
    lo, hi = window_ns
    t = b.log_ns
    if t.shape[0] == 0:
        return None
    if lo <= int(t.min()) and int(t.max()) < hi:
        return b
    inside = (t >= lo) & (t < hi)
    if not inside.any():
        return None
    return Batch(b.topic, t[inside], b.buf, b.offsets[inside], b.lengths[inside])


def disk_size(path: Path) -> int:
    """Bytes of a log on disk: a file's size, or the files directly inside a bag folder."""
    try:
        if path.is_dir():
            return sum(f.stat().st_size for f in path.iterdir() if f.is_file())
        return path.stat().st_size
    except OSError:
        return 0


def printable(text: str) -> str:
    """Log-provided text safe for a terminal: control characters escaped, length capped."""
    s = "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))
    return s if len(s) <= 200 else s[:200] + "..."
