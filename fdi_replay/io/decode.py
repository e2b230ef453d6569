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
    parts: dict[str, list[_Part]] = {t: [] for t in wanted}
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
        arr = _assemble(t, parts[t], reader.tally, keep[t])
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
    parts: list[_Part],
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
    names: list[str] = []
    index: dict[str, int] = {}
    where = f"{tally.where}: topic {printable(topic)!r}"
    joints_max = tally.budgets.joints
    for p in parts:
        for nm in p.names:
            if nm not in index:
                index[nm] = len(names)
                names.append(nm)
                if len(names) > joints_max:
                    tally.check("joints", len(names), where)
    total = sum(int(p.seq.shape[0]) for p in parts)
    nj = len(names)
    tally.check("samples", total, where)
    tally.check("cells", total * nj, where)
    seq = np.empty(total, np.int64)
    log_ns = np.empty(total, np.int64)
    header_ns = np.empty(total, np.int64)
    kept = [(k, f) for k, f in enumerate(FIELDS) if keep[k]]
    # NaN where a message has no value: the rows of a part that does not fill all of
    # them are set to NaN before its values go in (in the usual log every message names
    # every joint in one order, and no row is filled twice)
    values = {f: np.empty((total, nj)) for _, f in kept}
    has = {f: np.zeros((total, nj), bool) for _, f in kept}
    row = 0
    n_fast = 0
    parts.reverse()  # taken from the end, each part let go once copied: no second copy held
    while parts:
        p = parts.pop()
        m = int(p.seq.shape[0])
        sl = slice(row, row + m)
        seq[sl] = p.seq
        log_ns[sl] = p.log_ns
        header_ns[sl] = p.header_ns
        cols = [index[nm] for nm in p.names]
        # the union's own order (the usual case): a block copy, not a scatter by column
        at: slice | NDArray[np.int64] = (
            slice(None) if cols == list(range(nj)) else np.array(cols, np.int64)
        )
        for k, f in kept:
            v = p.values[k]
            whole = isinstance(at, slice) and v.shape[1] == nj
            if not whole:
                values[f][sl] = np.nan
            if v.shape[1] and cols:
                values[f][sl, at] = v
                has[f][sl, at] = True
        if p.fast:
            n_fast += m
        row += m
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
        tuple(names),
        {f: v[order] for f, v in values.items()},
        {f: h[order] for f, h in has.items()},
        n_fast=n_fast,
        n_generic=total - n_fast,
    )
