"""The decoding layer: JointState topics and numeric fields in bulk, from raw batches.

Messages of one size usually share one byte layout; :mod:`fdi_replay.io.jointstate`
learns it from one message and slices every message of that layout at once
(the JointState byte templates). What no template matches goes through the
generic decoder (:mod:`fdi_replay.io.typesys`) message by message.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fdi_replay.budgets import Tally
from fdi_replay.errors import LogReadError, TopicError
from fdi_replay.io.jointstate import (
    FIELDS,
    Layout,
    decode_same_layout,
    parse_f64array_layout,
    parse_layout,
)
from fdi_replay.io.source import BaseReader, Batch, printable
from fdi_replay.io.typesys import get_field, short_msgtype

__all__ = ["FieldArrays", "JointStateArrays", "load_field", "load_joint_states", "stamp_ns"]


@dataclass
class JointStateArrays:
    """A JointState topic in bulk, sorted by log time.

    ``names`` is the union of joint names in order of first appearance; value
    arrays are (N, len(names)) with NaN where a message lacks the joint or the
    field, and ``has[field]`` says which entries the message really carried.
    ``values`` and ``has`` hold the fields that were asked for (all of
    :data:`FIELDS` by default). ``header_ns`` is 0 where the stamp was not set.
    """

    topic: str
    log_ns: NDArray[np.int64]
    header_ns: NDArray[np.int64]
    names: tuple[str, ...]
    values: dict[str, NDArray[np.float64]]
    has: dict[str, NDArray[np.bool_]]
    n_fast: int = 0
    n_generic: int = 0
    n_layouts: int = 0
    n_malformed: int = 0
    #: messages the decoder rejected (skipped; ``first_undecodable`` says why)
    n_undecodable: int = 0
    first_undecodable: str = ""

    @property
    def n(self) -> int:
        """Number of messages."""
        return int(self.log_ns.shape[0])


@dataclass
class FieldArrays:
    """A numeric array field (e.g. ``Float64MultiArray.data``) in bulk, sorted by log time."""

    topic: str
    field_path: str
    log_ns: NDArray[np.int64]
    header_ns: NDArray[np.int64]
    values: NDArray[np.float64]  # (N, k), NaN-padded where a message is shorter
    lengths: NDArray[np.int64]
    #: messages the decoder rejected (skipped; ``first_undecodable`` says why)
    n_undecodable: int = 0
    first_undecodable: str = ""


_FieldPart = tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]


@dataclass
class _Part:
    seq: NDArray[np.int64]
    log_ns: NDArray[np.int64]
    header_ns: NDArray[np.int64]
    names: tuple[str, ...]
    values: tuple[NDArray[np.float64], ...]  # per FIELDS, (m, len(names)) or (m, 0)
    fast: bool
    #: per FIELDS, which values the messages carried (None: all those of ``values``)
    has: tuple[NDArray[np.bool_], ...] | None = None


class _Rows:
    """One JointState topic's decoded rows in the order they come.

    When the log tells the topic's message count (``cap``, e.g. an MCAP summary's
    statistics) and every part names the same joints in the same order (the usual
    log), each part is copied straight into arrays of ``cap`` rows, which are the
    result: the parts are not held until the end and copied again (on a 7-joint hour
    they are about 630 MB). Rows never written are never touched, so a count that is
    too large costs no memory. Otherwise — no count, another joint list,
    more rows than counted — the rows so far become one part and the parts are joined
    by :func:`_assemble`, as they would have been."""

    def __init__(self, cap: int, keep: tuple[bool, ...], tally: Tally) -> None:
        self.cap = cap
        self.keep = keep
        self.tally = tally
        self.parts: list[_Part] = []
        self.n = 0
        self.n_fast = 0
        self.n_fast_spilled = 0  # rows of fast parts in the part the arrays became
        self.names: tuple[str, ...] | None = None
        self.seq = self.log_ns = self.header_ns = np.empty(0, np.int64)
        self.values: dict[str, NDArray[np.float64]] = {}
        self.has: dict[str, NDArray[np.bool_]] = {}

    def _open(self, names: tuple[str, ...]) -> bool:
        """Allocate the arrays for ``names`` (within the budgets); False when not."""
        b = self.tally.budgets
        nj = len(names)
        if nj > b.joints or self.cap > b.samples or self.cap * nj > b.cells:
            return False  # _assemble refuses what is really over, with its message
        self._allocate(names)
        return True

    def _allocate(self, names: tuple[str, ...]) -> None:
        """Arrays of ``cap`` rows for the joints ``names``, none of their values had yet."""
        cap, nj = self.cap, len(names)
        self.names = names
        self.seq = np.empty(cap, np.int64)
        self.log_ns = np.empty(cap, np.int64)
        self.header_ns = np.empty(cap, np.int64)
        kept = [f for k, f in enumerate(FIELDS) if self.keep[k]]
        self.values = {f: np.empty((cap, nj)) for f in kept}
        self.has = {f: np.zeros((cap, nj), bool) for f in kept}

    def append(self, p: _Part) -> None:
        """Take part ``p``: into the arrays where it fits them, else as a part."""
        m = int(p.seq.shape[0])
        if not self.parts and self.cap > 0:
            if self.names is None and not self._open(p.names):
                self.cap = 0
            elif p.names == self.names and self.n + m <= self.cap:
                self._write(p)
                return
            self._spill()
        self.parts.append(p)

    def _write(self, p: _Part, at: slice | NDArray[np.int64] = slice(None)) -> None:
        """Part ``p`` as the next rows, its values in the columns ``at`` of the arrays'
        joints (a slice: in their order); NaN and not had where it has none."""
        m = int(p.seq.shape[0])
        sl = slice(self.n, self.n + m)
        self.seq[sl] = p.seq
        self.log_ns[sl] = p.log_ns
        self.header_ns[sl] = p.header_ns
        nj = len(self.names or ())
        for k, f in enumerate(FIELDS):
            if not self.keep[k]:
                continue
            v = p.values[k]
            # in the usual log every message names every joint in one order: a block
            # copy, no row set twice; else the rows are NaN before the values go in
            if not (isinstance(at, slice) and v.shape[1] == nj):
                self.values[f][sl] = np.nan
            if v.shape[1] and p.names:
                self.values[f][sl, at] = v
                self.has[f][sl, at] = True if p.has is None else p.has[k]
        self.n += m
        if p.fast:
            self.n_fast += m

    def _spill(self) -> None:
        """The rows written so far as the first part; the arrays are not written again."""
        if self.names is not None and self.n:
            n, kept = self.n, list(zip(self.keep, FIELDS, strict=True))
            vals = tuple(self.values[f][:n] if k else np.empty((n, 0)) for k, f in kept)
            has = tuple(self.has[f][:n] if k else np.empty((n, 0), bool) for k, f in kept)
            head = _Part(
                self.seq[:n], self.log_ns[:n], self.header_ns[:n], self.names, vals,
                fast=False, has=has,
            )  # fmt: skip
            self.parts.append(head)
            self.n_fast_spilled = self.n_fast
        self.cap = 0

    def result(self, topic: str) -> JointStateArrays:
        """The topic's arrays, sorted by log time (see :func:`_assemble`)."""
        if self.parts or self.names is None:
            arr = _assemble(topic, self.parts, self.tally, self.keep)
            arr.n_fast += self.n_fast_spilled
            arr.n_generic = arr.n - arr.n_fast
            return arr
        _check_size(self.tally, topic, self.n, len(self.names))
        return self._ordered(topic)

    def _ordered(self, topic: str) -> JointStateArrays:
        """The rows written, sorted by (log time, arrival)."""
        n, names = self.n, self.names or ()
        return _in_order(
            topic, self.seq[:n], self.log_ns[:n], self.header_ns[:n], names,
            {f: v[:n] for f, v in self.values.items()},
            {f: h[:n] for f, h in self.has.items()},
            self.n_fast,
        )  # fmt: skip


def _where(tally: Tally, topic: str) -> str:
    return f"{tally.where}: topic {printable(topic)!r}"


def _check_size(tally: Tally, topic: str, total: int, nj: int) -> None:
    """Refuse a topic of ``total`` messages of ``nj`` joints over the budgets."""
    tally.check("samples", total, _where(tally, topic))
    tally.check("cells", total * nj, _where(tally, topic))


def load_joint_states(
    reader: BaseReader,
    topics: Iterable[str],
    *,
    fast: bool = True,
    fields: Mapping[str, Sequence[str]] | None = None,
) -> dict[str, JointStateArrays]:
    """Load JointState topics in one pass; ``fast=False`` forces the generic decoder.

    ``fields``: per topic, the fields of :data:`FIELDS` to keep (default all); the
    others are neither copied out of the messages nor given arrays. Every field is
    still checked, so a malformed array counts whether it is kept or not."""
    wanted = reader.check_topics(topics)
    keep = {t: _keep(t, fields) for t in wanted}
    for t in wanted:
        if short_msgtype(reader.topics[t].msgtype).split("/")[-1] != "JointState":
            raise TopicError(
                f"{reader.path}: topic {t!r} is {reader.topics[t].msgtype}, not JointState"
            )
    # each topic's rows straight into arrays of its message count, where the log tells
    # it for the whole read (not for one piece of the log)
    whole = reader.window_ns is None
    parts = {
        t: _Rows(reader.topics[t].count if whole else 0, keep[t], reader.tally) for t in wanted
    }
    layouts: dict[str, dict[int, list[Layout]]] = {t: {} for t in wanted}
    seq_base = dict.fromkeys(wanted, 0)
    malformed = dict.fromkeys(wanted, 0)
    undecodable = dict.fromkeys(wanted, 0)
    why: dict[str, str] = {}
    for b in reader.read_batches(wanted):
        m = int(b.log_ns.shape[0])
        if m == 0:
            continue
        seq = np.arange(seq_base[b.topic], seq_base[b.topic] + m, dtype=np.int64)
        seq_base[b.topic] += m
        kind = reader.topics[b.topic].encoding
        rest = np.arange(m)
        if fast and kind in ("cdr", "ros1"):
            rest = _fast_batch(b, kind, seq, layouts[b.topic], parts[b.topic], keep[b.topic])
        for k in rest:
            off, ln = int(b.offsets[k]), int(b.lengths[k])
            try:
                part, bad = _generic_one(reader, b.topic, b.buf[off : off + ln].tobytes())
            except LogReadError as err:
                if reader.strict:  # --strict refuses damaged logs
                    raise
                undecodable[b.topic] += 1  # one corrupt message: skip it and report it
                why.setdefault(b.topic, str(err).removeprefix(f"{reader.path}: "))
                continue
            malformed[b.topic] += bad
            parts[b.topic].append(_Part(seq[k : k + 1], b.log_ns[k : k + 1], *part, fast=False))
    out = {}
    for t in wanted:
        arr = parts[t].result(t)
        arr.n_layouts = sum(len(v) for v in layouts[t].values())
        arr.n_malformed = malformed[t]
        arr.n_undecodable = undecodable[t]
        arr.first_undecodable = why.get(t, "")
        out[t] = arr
    return out


def _keep(topic: str, fields: Mapping[str, Sequence[str]] | None) -> tuple[bool, ...]:
    """Which of :data:`FIELDS` to keep for ``topic``."""
    if fields is None or topic not in fields:
        return (True,) * len(FIELDS)
    unknown = set(fields[topic]) - set(FIELDS)
    if unknown:
        raise ValueError(f"unknown JointState fields {sorted(unknown)}; use {', '.join(FIELDS)}")
    return tuple(f in fields[topic] for f in FIELDS)


def _fast_batch(  # noqa: PLR0917
    b: Batch,
    kind: str,
    seq: NDArray[np.int64],
    layouts: dict[int, list[Layout]],
    parts: _Rows,
    keep: tuple[bool, ...],
) -> NDArray[np.int64]:
    """Decode what matches a known layout; return indices left for the generic decoder."""
    leftover: list[NDArray[np.int64]] = []
    lengths = b.lengths
    if lengths.size and lengths.min() == lengths.max():  # one size: no grouping needed
        groups = [(int(lengths[0]), np.arange(lengths.size))]
    else:
        sizes, inverse = np.unique(lengths, return_inverse=True)
        groups = [(int(size), np.flatnonzero(inverse == si)) for si, size in enumerate(sizes)]
    for size, group in groups:
        idx = group
        cands = layouts.setdefault(size, [])
        tried = 0
        while idx.size and tried < 4:
            layout = cands[tried] if tried < len(cands) else None
            if layout is None:
                off = int(b.offsets[idx[0]])
                layout = parse_layout(b.buf[off : off + size].tobytes(), kind)
                if layout is None:
                    break
                cands.append(layout)
            tried += 1
            ok, stamp, vals = decode_same_layout(b.buf, b.offsets[idx], layout, keep)
            if ok.any():
                hit = idx[ok]
                n_names = len(layout.names)
                if all(count in (0, n_names) for _, count in layout.arrays):
                    parts.append(_Part(seq[hit], b.log_ns[hit], stamp, layout.names, vals, True))
                else:  # arrays of a length other than the names: let the generic path judge
                    leftover.append(hit)
            idx = idx[~ok]
        if idx.size:
            leftover.append(idx)
    if not leftover:
        return np.empty(0, np.int64)
    return np.sort(np.concatenate(leftover))


def _generic_one(
    reader: BaseReader, topic: str, data: bytes
) -> tuple[tuple[NDArray[np.int64], tuple[str, ...], tuple[NDArray[np.float64], ...]], int]:
    msg = reader.decode(topic, data)
    try:
        names = tuple(str(x) for x in get_field(msg, "name"))
        stamp = stamp_ns(msg)
        vals = []
        bad = 0
        for f in FIELDS:
            try:
                raw = get_field(msg, f)
            except KeyError:
                raw = []
            v = np.asarray(raw if raw is not None else [], dtype=np.float64).reshape(1, -1)
            if v.shape[1] not in (0, len(names)):
                bad = 1
                v = np.empty((1, 0))
            vals.append(v)
    except (KeyError, TypeError, ValueError, OverflowError) as err:
        raise LogReadError(
            f"{reader.path}: a message on {topic!r} is not a usable JointState "
            f"({printable(str(err))[:120]})"
        ) from None
    return (np.array([stamp], np.int64), names, tuple(vals)), bad


# -- generic numeric field ------------------------------------------------------------------
def load_field(
    reader: BaseReader, topic: str, field_path: str, *, fast: bool = True
) -> FieldArrays:
    """Load a numeric array field (dotted path, e.g. ``data``) of every message of ``topic``.

    ``Float64MultiArray.data`` of CDR/ROS 1 messages takes the NumPy fast path
    (same layout -> sliced at once); everything else is decoded message by message.
    """
    reader.check_topics([topic])
    path = [p for p in field_path.split(".") if p]
    if not path:
        raise TopicError(f"empty field path for topic {topic!r}")
    info = reader.topics[topic]
    use_fast = (
        fast
        and path == ["data"]
        and info.msgtype.split("/")[-1] == "Float64MultiArray"
        and info.encoding in ("cdr", "ros1")
    )
    rows: list[_FieldPart] = []
    seq = 0
    layouts: dict[int, Layout] = {}
    undecodable, why = 0, ""
    for b in reader.read_batches({topic}):
        m = int(b.log_ns.shape[0])
        seqs = np.arange(seq, seq + m, dtype=np.int64)
        seq += m
        rest = np.arange(m)
        if use_fast:
            rest = _fast_f64(b, info.encoding, seqs, layouts, rows)
        for k in rest.tolist():
            off, ln = int(b.offsets[k]), int(b.lengths[k])
            try:
                msg = reader.decode(topic, b.buf[off : off + ln].tobytes())
            except LogReadError as err:
                if reader.strict:  # --strict refuses damaged logs
                    raise
                undecodable += 1  # one corrupt message: skip it and report it
                why = why or str(err).removeprefix(f"{reader.path}: ")
                continue
            val = _field_value(reader, msg, topic, field_path, path)
            try:
                stamp = stamp_ns(msg)
            except (KeyError, TypeError, ValueError):
                stamp = 0
            stamp_a = np.array([stamp], np.int64)
            rows.append((b.log_ns[k : k + 1], seqs[k : k + 1], stamp_a, val[None, :]))
    empty = np.empty(0, np.int64)
    log_ns = np.concatenate([r[0] for r in rows]) if rows else empty
    seq_all = np.concatenate([r[1] for r in rows]) if rows else empty
    stamps = np.concatenate([r[2] for r in rows]) if rows else empty
    k_max = max((r[3].shape[1] for r in rows), default=0)
    where = f"{reader.path}: topic {printable(topic)!r}"
    reader.tally.check("samples", int(log_ns.shape[0]), where)
    reader.tally.check("cells", int(log_ns.shape[0]) * k_max, where)
    values = np.full((log_ns.shape[0], k_max), np.nan)
    lengths = np.empty(log_ns.shape[0], np.int64)
    at = 0
    for r in rows:
        m, w = r[3].shape
        values[at : at + m, :w] = r[3]
        lengths[at : at + m] = w
        at += m
    order = np.lexsort((seq_all, log_ns))
    return FieldArrays(
        topic, field_path, log_ns[order], stamps[order], values[order], lengths[order],
        n_undecodable=undecodable, first_undecodable=why,
    )  # fmt: skip


def _fast_f64(
    b: Batch,
    kind: str,
    seqs: NDArray[np.int64],
    layouts: dict[int, Layout],
    rows: list[_FieldPart],
) -> NDArray[np.int64]:
    leftover: list[NDArray[np.int64]] = []
    sizes, inverse = np.unique(b.lengths, return_inverse=True)
    for si, size in enumerate(sizes.tolist()):
        idx = np.flatnonzero(inverse == si)
        layout = layouts.get(int(size))
        if layout is None:
            off = int(b.offsets[idx[0]])
            layout = parse_f64array_layout(b.buf[off : off + int(size)].tobytes(), kind)
            if layout is None:
                leftover.append(idx)
                continue
            layouts[int(size)] = layout
        ok, _, (data, *_) = decode_same_layout(b.buf, b.offsets[idx], layout)
        hit = idx[ok]
        if hit.size:
            rows.append((b.log_ns[hit], seqs[hit], np.zeros(hit.size, np.int64), data))
        if (~ok).any():
            leftover.append(idx[~ok])
    if not leftover:
        return np.empty(0, np.int64)
    return np.sort(np.concatenate(leftover))


def _field_value(
    reader: BaseReader, msg: Any, topic: str, field_path: str, path: list[str]
) -> NDArray[np.float64]:
    obj = msg
    try:
        for p in path:
            obj = get_field(obj, p)
        val: NDArray[np.float64] = np.asarray(obj, dtype=np.float64).ravel()
    except KeyError as err:
        raise TopicError(
            f"{reader.path}: messages on {topic!r} ({reader.topics[topic].msgtype}) "
            f"have no field {field_path!r} (missing {err})"
        ) from None
    except (TypeError, ValueError, OverflowError):
        raise TopicError(
            f"{reader.path}: field {field_path!r} of {topic!r} is not numeric"
        ) from None
    return val


def stamp_ns(msg: Any) -> int:
    """Header stamp of a decoded message in ns (ROS 2 sec/nanosec, ROS 1 JSON secs/nsecs)."""
    stamp = get_field(get_field(msg, "header"), "stamp")
    try:
        sec = get_field(stamp, "sec")
    except KeyError:
        sec = get_field(stamp, "secs")
    try:
        nsec = get_field(stamp, "nanosec")
    except KeyError:
        nsec = get_field(stamp, "nsecs")
    for v in (sec, nsec):  # JSON may carry 1e999, 1e300 or text here
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise TypeError(f"a header stamp field is {type(v).__name__}, not a number")
        if not (math.isfinite(v) and 0 <= v < _STAMP_MAX_S):
            raise ValueError("a header stamp is out of range")
    return int(sec) * 1_000_000_000 + int(nsec)


_STAMP_MAX_S = 9.2e9  # seconds: int64 nanoseconds end near 2262


def _assemble(
    topic: str, parts: list[_Part], tally: Tally, keep: tuple[bool, ...]
) -> JointStateArrays:
    """``parts`` joined in their order, on the union of their joint names (in order of
    first appearance): NaN where a message has no value."""
    names: list[str] = []
    index: dict[str, int] = {}
    joints_max = tally.budgets.joints
    for p in parts:
        for nm in p.names:
            if nm not in index:
                index[nm] = len(names)
                names.append(nm)
                if len(names) > joints_max:
                    tally.check("joints", len(names), _where(tally, topic))
    total = sum(int(p.seq.shape[0]) for p in parts)
    nj = len(names)
    _check_size(tally, topic, total, nj)
    rows = _Rows(total, keep, tally)
    rows._allocate(tuple(names))
    parts.reverse()  # taken from the end, each part let go once copied: no second copy held
    while parts:
        p = parts.pop()
        cols = [index[nm] for nm in p.names]
        # the union's own order (the usual case): a block copy, not a scatter by column
        rows._write(p, slice(None) if cols == list(range(nj)) else np.array(cols, np.int64))
    return rows._ordered(topic)


def _in_order(  # noqa: PLR0917
    topic: str,
    seq: NDArray[np.int64],
    log_ns: NDArray[np.int64],
    header_ns: NDArray[np.int64],
    names: tuple[str, ...],
    values: dict[str, NDArray[np.float64]],
    has: dict[str, NDArray[np.bool_]],
    n_fast: int,
) -> JointStateArrays:
    """The rows sorted by (log time, arrival ``seq``): as they are when already so."""
    total = int(seq.shape[0])
    if total < 2 or (
        (np.diff(log_ns) >= 0).all() and ((np.diff(log_ns) > 0) | (np.diff(seq) > 0)).all()
    ):
        order: NDArray[np.int64] | slice = slice(None)  # already in (log time, arrival) order
    else:
        order = np.lexsort((seq, log_ns))
    return JointStateArrays(
        topic,
        log_ns[order],
        header_ns[order],
        names,
        {f: v[order] for f, v in values.items()},
        {f: h[order] for f, h in has.items()},
        n_fast=n_fast,
        n_generic=total - n_fast,
    )
