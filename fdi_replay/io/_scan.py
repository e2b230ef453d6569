"""Compiled scan of a decompressed MCAP chunk: where each record starts and what it is.

A chunk holds thousands of small records; walking them in Python costs about a
microsecond each, so the walk is compiled with numba (``cache=True``). The scan
only reads the 9-byte record heads and, for Message records (opcode 0x05), the
channel id and log time; the payload is left in place and addressed by offset.
Every declared length is checked against the bytes that remain, so a crafted
chunk cannot make the scan read out of bounds or loop forever.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np
from numpy.typing import NDArray

from fdi_replay.runs import true_runs

__all__ = ["ChunkRecords", "byte_runs", "gather_matching", "scan_records"]

_OP_MESSAGE = 0x05
_MSG_HEAD = 2 + 4 + 8 + 8  # channel_id u16, sequence u32, log_time u64, publish_time u64


@numba.njit(cache=True, nogil=True)
def _u64(buf: NDArray[np.uint8], i: int) -> int:  # pragma: no cover - compiled
    v = 0
    for k in range(8):
        v |= int(buf[i + k]) << (8 * k)
    return v


@numba.njit(cache=True, nogil=True)
def _count(
    buf: NDArray[np.uint8], start: int, end: int
) -> tuple[int, int, int]:  # pragma: no cover
    """(messages, other records, offset where the scan stopped)."""
    i = start
    n_msg = 0
    n_other = 0
    while i + 9 <= end:
        length = _u64(buf, i + 1)
        if length < 0 or length > end - i - 9:  # u64 above 2**63 reads as negative
            break
        if buf[i] == _OP_MESSAGE:
            if length < _MSG_HEAD:
                break
            n_msg += 1
        else:
            n_other += 1
        i += 9 + length
    return n_msg, n_other, i


@numba.njit(cache=True, nogil=True)
def _fill(  # noqa: PLR0917 - numba: positional only
    buf: NDArray[np.uint8],
    start: int,
    stop: int,
    channel: NDArray[np.int64],
    log_time: NDArray[np.int64],
    data_off: NDArray[np.int64],
    data_len: NDArray[np.int64],
    other: NDArray[np.int64],
) -> None:  # pragma: no cover - compiled
    i = start
    m = 0
    o = 0
    while i < stop:
        length = _u64(buf, i + 1)
        if buf[i] == _OP_MESSAGE:
            channel[m] = int(buf[i + 9]) | (int(buf[i + 10]) << 8)
            log_time[m] = _u64(buf, i + 15)
            data_off[m] = i + 9 + _MSG_HEAD
            data_len[m] = length - _MSG_HEAD
            m += 1
        else:
            other[o, 0] = buf[i]
            other[o, 1] = i + 9
            other[o, 2] = length
            o += 1
        i += 9 + length


class ChunkRecords:
    """Message records of one buffer (arrays) and its other records (opcode, offset, length)."""

    __slots__ = ("channel", "data_len", "data_off", "log_time", "other", "stop")

    def __init__(  # noqa: PLR0917
        self,
        channel: NDArray[np.int64],
        log_time: NDArray[np.int64],
        data_off: NDArray[np.int64],
        data_len: NDArray[np.int64],
        other: NDArray[np.int64],
        stop: int,
    ) -> None:
        self.channel = channel
        self.log_time = log_time
        self.data_off = data_off
        self.data_len = data_len
        self.other = other
        self.stop = stop


def scan_records(
    buf: NDArray[np.uint8],
    start: int = 0,
    end: int | None = None,
    *,
    before_alloc: Callable[[int], None] | None = None,
) -> ChunkRecords:
    """Scan records in ``buf[start:end]``; ``stop`` < ``end`` means the tail is incomplete.

    ``before_alloc`` is called with the number of records found before the arrays
    that describe them are allocated (a budget check may refuse them there).
    """
    end_i = int(buf.shape[0]) if end is None else end
    n_msg, n_other, stop = _count(buf, start, end_i)
    if before_alloc is not None:
        before_alloc(int(n_msg) + int(n_other))
    channel = np.empty(n_msg, np.int64)
    log_time = np.empty(n_msg, np.int64)
    data_off = np.empty(n_msg, np.int64)
    data_len = np.empty(n_msg, np.int64)
    other = np.empty((n_other, 3), np.int64)
    _fill(buf, start, stop, channel, log_time, data_off, data_len, other)
    return ChunkRecords(channel, log_time, data_off, data_len, other, stop)


@numba.njit(cache=True, nogil=True)
def _gather(  # noqa: PLR0917 - numba: positional only
    buf: NDArray[np.uint8],
    offsets: NDArray[np.int64],
    fixed: NDArray[np.int64],
    fixed_val: NDArray[np.uint8],
    spans: NDArray[np.int64],
    out: NDArray[np.uint8],
    ok: NDArray[np.bool_],
) -> int:  # pragma: no cover - compiled
    # unsigned offsets (no negative-index wraparound to check) and a compare without an
    # early exit let LLVM vectorise the byte loops: three times the speed of a
    # byte-by-byte compare that stops at the first difference. Span s of row n goes to
    # out[rows · start_s + n · length_s]: each span's rows are one contiguous block
    rows = np.uint64(offsets.shape[0])
    n_ok = 0
    for r in range(offsets.shape[0]):
        o = np.uint64(offsets[r])
        diff = np.uint8(0)
        v = np.uint64(0)
        for c in range(fixed.shape[0]):
            a = o + np.uint64(fixed[c, 0])
            n = np.uint64(fixed[c, 1])
            for b in range(n):
                diff |= buf[a + b] ^ fixed_val[v + b]
            v += n
        good = diff == 0
        ok[r] = good
        if good:
            w = np.uint64(0)
            for s in range(spans.shape[0]):
                a = o + np.uint64(spans[s, 0])
                n = np.uint64(spans[s, 1])
                d = rows * w + np.uint64(n_ok) * n
                for b in range(n):
                    out[d + b] = buf[a + b]
                w += n
            n_ok += 1
    return n_ok


def byte_runs(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """(offset, length) of each run of True in ``mask``: a (k, 2) array."""
    starts, stops = true_runs(mask)
    return np.stack([starts, stops - starts], axis=1)


def gather_matching(
    buf: NDArray[np.uint8],
    offsets: NDArray[np.int64],
    fixed: NDArray[np.int64],
    fixed_val: NDArray[np.uint8],
    spans: NDArray[np.int64],
) -> tuple[NDArray[np.bool_], list[NDArray[np.uint8]]]:
    """Rows whose bytes in the ``fixed`` runs equal ``fixed_val``, and their ``spans`` bytes.

    ``fixed`` and ``spans`` are (k, 2): (offset, length) byte ranges inside each message
    (every message at ``offsets`` must hold them all). ``fixed_val`` is the expected bytes
    of the ``fixed`` runs one after the other. Per span, a C-contiguous (rows, length)
    block of the matching rows' bytes, so a span of values is viewed as an array that
    copies in one block.
    """
    rows = offsets.shape[0]
    lengths = spans[:, 1].tolist() if spans.size else []
    out = np.empty(rows * sum(lengths), np.uint8)
    ok = np.empty(rows, np.bool_)
    n_ok = _gather(buf, offsets, fixed, fixed_val, spans, out, ok)
    blocks, at = [], 0
    for n in lengths:
        blocks.append(out[at : at + n_ok * n].reshape(n_ok, n))
        at += rows * n
    return ok, blocks
