"""Bulk decoding of ``sensor_msgs/JointState`` messages with NumPy.

A recorder publishes the same joints every period, so consecutive messages have
the same byte layout: the same size, frame id, names and array lengths; only
the stamp and the float64 payload change. :func:`parse_layout` reads one
message (ROS 2 little-endian CDR or ROS 1 serialization) into a
:class:`Layout` template; :func:`decode_same_layout` checks every other
message of the same size against the template's fixed bytes and, for those
that match, slices stamps and values out of the raw bytes at once. Messages that
do not match go back to the caller, which decodes them one by one with the
generic (rosbags) decoder, so both paths give identical arrays.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

__all__ = ["FIELDS", "Layout", "decode_same_layout", "parse_f64array_layout", "parse_layout"]

#: float64 array fields of JointState, in message order
FIELDS = ("position", "velocity", "effort")
_MAX_NAMES = 100_000


@dataclass(frozen=True)
class Layout:
    """Byte layout of one JointState message."""

    kind: str  # "cdr" or "ros1"
    size: int
    names: tuple[str, ...]
    stamp_off: int  # sec at stamp_off, nanosec at stamp_off + 4
    arrays: tuple[tuple[int, int], ...]  # (offset, count) for position, velocity, effort
    fixed: NDArray[np.bool_]  # (size,) True where every message must equal the template
    template: NDArray[np.uint8]

    @cached_property
    def fixed_runs(self) -> tuple[NDArray[np.int64], NDArray[np.uint8]]:
        """The runs of fixed bytes, (offset, length) each, and the bytes they must hold."""
        from fdi_replay.io._scan import byte_runs

        return byte_runs(self.fixed), self.template[self.fixed]


class _Cursor:
    def __init__(self, data: bytes, base: int) -> None:
        self.data = data
        self.p = base
        self.base = base  # CDR alignment is relative to the end of the encapsulation header

    def align(self, n: int, cdr: bool) -> None:
        if cdr:
            rel = self.p - self.base
            self.p += (-rel) % n

    def u32(self, cdr: bool) -> int:
        self.align(4, cdr)
        if self.p + 4 > len(self.data):
            raise ValueError("short")
        (v,) = struct.unpack_from("<I", self.data, self.p)
        self.p += 4
        return int(v)

    def string(self, cdr: bool) -> str:
        n = self.u32(cdr)
        if n > len(self.data) - self.p:
            raise ValueError("string length beyond message")
        raw = self.data[self.p : self.p + n]
        self.p += n
        if cdr:
            if not raw.endswith(b"\x00"):
                raise ValueError("string without NUL")
            raw = raw[:-1]
        return raw.decode("utf-8", errors="replace")


def parse_layout(data: bytes, kind: str) -> Layout | None:
    """Template of one JointState message; None if it cannot be read this way."""
    cdr = kind == "cdr"
    try:
        if cdr:
            if len(data) < 4 or data[0:2] != b"\x00\x01":  # little-endian CDR only
                return None
            cur = _Cursor(data, 4)
            stamp_off = 4
        else:
            cur = _Cursor(data, 0)
            stamp_off = 4  # after the uint32 seq
        variable = [(0, 12)] if not cdr else [(4, 12)]
        cur.p = stamp_off + 8
        cur.string(cdr)  # frame_id
        n_names = cur.u32(cdr)
        if n_names > min(_MAX_NAMES, len(data)):
            return None
        names = tuple(cur.string(cdr) for _ in range(n_names))
        arrays = []
        for _ in FIELDS:
            count = cur.u32(cdr)
            if count > (len(data) - cur.p) // 8:
                return None
            if count:
                cur.align(8, cdr)
            arrays.append((cur.p, count))
            variable.append((cur.p, cur.p + 8 * count))
            cur.p += 8 * count
        if cur.p > len(data):
            return None
    except (ValueError, struct.error):
        return None
    size = len(data)
    fixed = np.ones(size, bool)
    for a, b in variable:
        fixed[a:b] = False
    template = np.frombuffer(data, np.uint8).copy()
    return Layout(kind, size, names, stamp_off, tuple(arrays), fixed, template)


def parse_f64array_layout(data: bytes, kind: str) -> Layout | None:
    """Template of one ``std_msgs/Float64MultiArray`` message (its ``data`` varies)."""
    cdr = kind == "cdr"
    try:
        if cdr:
            if len(data) < 4 or data[0:2] != b"\x00\x01":
                return None
            cur = _Cursor(data, 4)
        else:
            cur = _Cursor(data, 0)
        n_dim = cur.u32(cdr)
        if n_dim > len(data):
            return None
        for _ in range(n_dim):
            cur.string(cdr)
            cur.u32(cdr)
            cur.u32(cdr)
        cur.u32(cdr)  # data_offset
        count = cur.u32(cdr)
        if count > (len(data) - cur.p) // 8:
            return None
        if count:
            cur.align(8, cdr)
        off = cur.p
        if off + 8 * count != len(data):
            return None
    except (ValueError, struct.error):
        return None
    fixed = np.ones(len(data), bool)
    fixed[off:] = False
    template = np.frombuffer(data, np.uint8).copy()
    return Layout(kind, len(data), (), -1, ((off, count),), fixed, template)


def decode_same_layout(
    buf: NDArray[np.uint8],
    offsets: NDArray[np.int64],
    layout: Layout,
    keep: tuple[bool, ...] | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.int64], tuple[NDArray[np.float64], ...]]:
    """Decode messages of ``layout.size`` bytes at ``offsets`` in ``buf``.

    Returns ``(ok, stamp_ns, (position, velocity, effort))`` for the rows where
    the fixed bytes match the template (``ok``); the arrays hold only those rows.
    ``keep`` (per field, default all): a field not kept is not copied out and comes
    back with no columns. Each value array is a C-contiguous view of its gathered block,
    for the caller to copy where it keeps it.
    """
    keep = keep if keep is not None else (True,) * len(layout.arrays)
    fixed_runs, fixed_val = layout.fixed_runs
    stamp_span = [(layout.stamp_off, 8)] if layout.stamp_off >= 0 else []
    spans = np.array(
        stamp_span
        + [(off, 8 * count) for (off, count), k in zip(layout.arrays, keep, strict=True) if k],
        dtype=np.int64,
    ).reshape(-1, 2)
    from fdi_replay.io._scan import gather_matching  # compiled: loaded when first used

    ok, blocks = gather_matching(buf, offsets, fixed_runs, fixed_val, spans)
    n_ok = int(np.count_nonzero(ok))
    if layout.stamp_off >= 0:
        head = blocks.pop(0)
        signed = "<i4" if layout.kind == "cdr" else "<u4"
        sec = head[:, 0:4].view(signed)[:, 0].astype(np.int64)
        nsec = head[:, 4:8].view("<u4")[:, 0].astype(np.int64)
        stamp = sec * 1_000_000_000 + nsec
    else:
        stamp = np.zeros(n_ok, np.int64)
    values = []
    taken = iter(blocks)
    for (_, count), k in zip(layout.arrays, keep, strict=True):
        if not k:
            values.append(np.empty((n_ok, 0)))
            continue
        # a view of the gathered block, C-contiguous: the caller copies it in one piece
        v = next(taken).view("<f8").reshape(n_ok, count)
        values.append(v if v.dtype.isnative else v.astype(np.float64))
    return ok, stamp, tuple(values)
