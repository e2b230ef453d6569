"""The MCAP summary section read in place: the same schemas, channels, chunk index and
statistics as ``mcap``'s own record reader gives, and None (the linear scan) for a
damaged one."""

from __future__ import annotations

import io
import struct
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.io.mcap_format import _FOOTER_LEN, _parse_summary, _Summary

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
REAL = Path(__file__).resolve().parents[3] / "shared" / "realdata"
LOGS = sorted(SAMPLES.rglob("*.mcap")) + sorted(REAL.rglob("*.mcap"))


def _summary_bytes(path: Path) -> bytes:
    data = path.read_bytes()
    start = struct.unpack_from("<Q", data, len(data) - 8 - _FOOTER_LEN + 9)[0]
    assert start > 0, f"{path} has no summary section"
    return data[start:]


def _by_mcap(data: bytes) -> _Summary | None:
    """The reference: ``mcap``'s StreamReader over the same bytes."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, ChunkIndex, Footer, Schema, Statistics
    from mcap.stream_reader import StreamReader

    reader = StreamReader(
        io.BytesIO(data), skip_magic=True, emit_chunks=True, record_size_limit=len(data)
    )
    stats, schemas, channels, index = None, {}, {}, []
    bounds: dict[int, list[int]] = {}
    try:
        for rec in reader.records:
            if isinstance(rec, Footer):
                break
            if isinstance(rec, Schema):
                schemas[rec.id] = (rec.name, rec.encoding, bytes(rec.data))
            elif isinstance(rec, Channel):
                channels[rec.id] = (rec.topic, rec.schema_id, rec.message_encoding)
            elif isinstance(rec, Statistics):
                stats = rec
            elif isinstance(rec, ChunkIndex):
                t0, t1 = rec.message_start_time, rec.message_end_time
                index.append((t0, rec.chunk_start_offset, frozenset(rec.message_index_offsets)))
                for cid in rec.message_index_offsets:
                    b = bounds.setdefault(cid, [t0, t1])
                    b[0], b[1] = min(b[0], t0), max(b[1], t1)
    except (McapError, struct.error, UnicodeDecodeError, ValueError):
        return None
    if stats is None:
        return None
    return _Summary(
        schemas,
        channels,
        tuple(sorted(index)),
        dict(stats.channel_message_counts),
        {cid: (lo, hi) for cid, (lo, hi) in bounds.items()},
        (stats.message_start_time, stats.message_end_time),
    )


@pytest.mark.parametrize("log", LOGS, ids=lambda p: p.name)
def test_the_summary_is_what_mcaps_reader_reads(log: Path) -> None:
    data = _summary_bytes(log)
    ours = _parse_summary.__wrapped__(data)  # type: ignore[attr-defined]
    assert ours is not None
    assert ours == _by_mcap(data)
    assert ours.chunk_index and ours.counts  # the check can fail: a summary was read


def test_a_damaged_summary_is_not_used() -> None:
    """Cut anywhere before its footer ends, or with a record's map or length broken, the
    summary is refused (the reader then scans the data section), never misread."""
    data = _summary_bytes(SAMPLES / "experiment1.mcap")
    parse = _parse_summary.__wrapped__  # type: ignore[attr-defined]
    rng = np.random.default_rng(7)
    footer_end = len(data) - 8  # the summary, then the footer, then the magic
    for cut in sorted(set(rng.integers(0, footer_end, 60).tolist())):
        assert parse(data[:cut]) is None, cut
    # cut between two records, just before the footer: every record whole, no footer
    assert parse(data[: _first_record(data, 0x02)]) is None
    assert _by_mcap(data[: _first_record(data, 0x02)]) is None
    # a record whose declared length runs past the end
    head = bytearray(data)
    head[1:9] = struct.pack("<Q", len(data))
    assert parse(bytes(head)) is None
    # a chunk index whose map length is not a whole number of entries
    at = _first_record(data, 0x08)
    broken = bytearray(data)
    struct.pack_into("<I", broken, at + 9 + 32, 7)
    assert parse(bytes(broken)) is None
    assert _by_mcap(bytes(broken)) is None  # mcap's reader refuses it too
    assert parse(data) is not None  # the intact one is read


def _first_record(data: bytes, op: int) -> int:
    i = 0
    while data[i] != op:
        i += 9 + struct.unpack_from("<Q", data, i + 1)[0]
    return i
