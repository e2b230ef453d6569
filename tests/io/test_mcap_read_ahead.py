"""The MCAP reader decompresses chunks ahead of its caller, joined into larger buffers:
in order, bounded, schemas and channels where they were, errors in place."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from logfixtures import JS, write_mcap

from fdi_replay.errors import LogReadError
from fdi_replay.io import load_signals, open_log
from fdi_replay.io import mcap_format as mf

T0 = 1_600_000_000_000_000_000
DT = 1_000_000
N = 600


def _log(path: Path, compression: str = "zstd") -> Path:
    pos = [JS(T0 + k * DT, ("joint1",), position=(0.001 * k,)) for k in range(N)]
    cmd = [JS(T0 + k * DT, ("joint1",), effort=(0.01 * k,)) for k in range(N)]
    topics = {"/joint_states": pos, "/joint_commands": cmd}
    return write_mcap(path, topics, compression=compression, chunk_size=3000)


def _chunk_starts(reader: mf.McapReader) -> list[int]:
    return sorted(off for _, off, _ in reader._chunk_index)


def _buffers(path: Path) -> list[int]:
    """Messages in each buffer the reader yields."""
    with open_log(path) as r:
        assert isinstance(r, mf.McapReader)
        return [int(recs.channel.shape[0]) for _, recs in r._iter_buffers()]


def test_batches_come_in_file_order_whatever_the_look_ahead_and_grouping(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = _log(tmp_path / "a.mcap")
    seen = []
    for ahead, group in ((-1, 1), (1 << 24, 1), (1 << 24, 1 << 20), (1 << 14, 1 << 13)):
        monkeypatch.setattr(mf, "_AHEAD_BYTES", ahead)
        monkeypatch.setattr(mf, "_GROUP_BYTES", group)
        with open_log(p) as r:
            assert len(_chunk_starts(r)) >= 20
            times = [b.log_ns for b in r.batches({"/joint_states"})]
        seen.append(np.concatenate(times))
    for got in seen:  # every message once, in time order
        np.testing.assert_array_equal(got, T0 + DT * np.arange(N))


def test_chunks_are_joined_into_fewer_buffers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = _log(tmp_path / "a.mcap")
    monkeypatch.setattr(mf, "_GROUP_BYTES", 1)
    alone = _buffers(p)
    monkeypatch.setattr(mf, "_GROUP_BYTES", 1 << 20)
    joined = _buffers(p)
    assert sum(alone) == sum(joined) == 2 * N
    # every schema and channel is in the first chunk, so all of them join into one buffer
    assert len(alone) >= 20 and len(joined) == 1


def _late_channel_log(path: Path) -> Path:
    """/joint_states from the start; /late's channel registered half-way, so its record
    is inside a later chunk."""
    from logfixtures import _store, to_message

    from fdi_replay.io.mcap_writer import mcap_file

    ts = _store(False)
    mtype = "sensor_msgs/msg/JointState"
    text, _ = ts.generate_msgdef(mtype, ros_version=2)
    with mcap_file(path, chunk_size=3000) as w:
        sid = w.register_schema(mtype, "ros2msg", text.encode())
        first = w.register_channel("/joint_states", "cdr", sid)
        late = None
        for k in range(N):
            t = T0 + k * DT
            if k == N // 2:
                late = w.register_channel("/late", "cdr", sid)
            for cid, m in ((first, JS(t, ("joint1",), position=(0.001 * k,))),
                           (late, JS(t, ("joint1",), effort=(0.01 * k,)))):  # fmt: skip
                if cid is not None:
                    data = bytes(ts.serialize_cdr(to_message(ts, m), mtype))
                    w.add_message(cid, log_time=t, data=data, publish_time=t)
    return path


def test_a_channel_inside_a_later_chunk_starts_a_new_buffer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = _late_channel_log(tmp_path / "b.mcap")
    monkeypatch.setattr(mf, "_GROUP_BYTES", 1)
    with open_log(p) as r:
        alone = r.load_joint_states(["/joint_states", "/late"])
    monkeypatch.setattr(mf, "_GROUP_BYTES", 1 << 20)
    with open_log(p) as r:
        joined = r.load_joint_states(["/joint_states", "/late"])
    for t in ("/joint_states", "/late"):
        np.testing.assert_array_equal(joined[t].log_ns, alone[t].log_ns)
    assert joined["/late"].n == N // 2 and joined["/joint_states"].n == N
    # the chunks up to the one holding /late's channel, then that one and the rest
    assert len(_buffers(p)) == 2


def test_look_ahead_stays_within_its_byte_window(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = _log(tmp_path / "a.mcap", compression="none")
    with open_log(p) as r:
        starts = _chunk_starts(r)
    chunk_bytes = starts[1] - starts[0]  # compressed and decompressed sizes are the same
    monkeypatch.setattr(mf, "_GROUP_BYTES", 1)  # one chunk per task
    monkeypatch.setattr(mf, "_AHEAD_BYTES", 3 * 2 * chunk_bytes)  # three chunks' worth
    started: list[int] = []
    chunks = mf.McapReader._chunks

    def counted(self: mf.McapReader, group: list[tuple[int, bytes]], scan: object) -> object:
        started.extend(at for at, _ in group)
        return chunks(self, group, scan)  # type: ignore[arg-type]

    monkeypatch.setattr(mf.McapReader, "_chunks", counted)
    most_ahead = 0
    with open_log(p) as r:
        for done, _ in enumerate(r._iter_buffers(), start=1):
            most_ahead = max(most_ahead, len(started) - done)
    assert sorted(started) == starts
    # chunks are admitted while less than the window is ahead: at most four beyond the
    # one being yielded, and some read-ahead did happen
    assert 1 <= most_ahead <= 4


@pytest.mark.parametrize("group", [1, 1 << 20])
def test_a_bad_chunk_fails_when_the_caller_reaches_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, group: int
) -> None:
    monkeypatch.setattr(mf, "_GROUP_BYTES", group)
    p = _log(tmp_path / "a.mcap", compression="none")
    with open_log(p) as r:
        starts = _chunk_starts(r)
    monkeypatch.setattr(mf, "_GROUP_BYTES", 1)
    before = sum(_buffers(p)[:5])  # the messages of the five chunks before the bad one
    monkeypatch.setattr(mf, "_GROUP_BYTES", group)
    bad = starts[5]
    data = bytearray(p.read_bytes())
    end = bad + 9 + int.from_bytes(data[bad + 1 : bad + 9], "little")
    data[end - 20] ^= 0xFF  # inside the records of the sixth chunk
    p.write_bytes(bytes(data))
    got = []
    with open_log(p) as r, pytest.raises(LogReadError, match=f"byte {bad}.*CRC"):
        for _, recs in r._iter_buffers():
            got.append(int(recs.channel.shape[0]))
    assert sum(got) == before  # the chunks before it, read ahead or joined, came out first
    with pytest.raises(LogReadError, match="CRC"):
        load_signals(p)


def test_a_summary_is_parsed_once_for_the_same_bytes(tmp_path: Path) -> None:
    """A command opens a log twice (to plan its pieces, then to read it): the second
    open takes the parsed summary of the same bytes; a log whose summary differs gets
    its own; what each reader holds is its own copy."""
    a = _log(tmp_path / "a.mcap")
    b = _log(tmp_path / "b.mcap", compression="lz4")
    mf._parse_summary.cache_clear()
    with open_log(a) as r1:
        first = (dict(r1.topics), _chunk_starts(r1))
        r1._chunk_index.clear()  # a reader's own list: the next one is not changed
        r1._channels.clear()
    with open_log(a) as r2:
        assert (dict(r2.topics), _chunk_starts(r2)) == first
    info = mf._parse_summary.cache_info()
    assert (info.hits, info.misses) == (1, 1)
    with open_log(b) as r3:
        assert len(r3._chunk_index) > 1
    assert mf._parse_summary.cache_info().misses == 2
    sig_a = load_signals(a)
    assert sig_a.n_samples == N
