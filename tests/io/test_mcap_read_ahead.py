"""The MCAP reader decompresses chunks ahead of its caller: in order, bounded, errors in place."""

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


def test_batches_come_in_file_order_whatever_the_look_ahead(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = _log(tmp_path / "a.mcap")
    seen = {}
    for ahead in (-1, 1 << 24):  # one chunk at a time, then the default window
        monkeypatch.setattr(mf, "_AHEAD_BYTES", ahead)
        with open_log(p) as r:
            assert len(_chunk_starts(r)) >= 20
            times = [b.log_ns for b in r.batches({"/joint_states"})]
        seen[ahead] = np.concatenate(times)
    for got in seen.values():  # every message once, in time order
        np.testing.assert_array_equal(got, T0 + DT * np.arange(N))


def test_look_ahead_stays_within_its_byte_window(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = _log(tmp_path / "a.mcap", compression="none")
    with open_log(p) as r:
        starts = _chunk_starts(r)
    chunk_bytes = starts[1] - starts[0]  # compressed and decompressed sizes are the same
    window = 3 * 2 * chunk_bytes  # three chunks' worth of bytes read ahead
    monkeypatch.setattr(mf, "_AHEAD_BYTES", window)
    started: list[int] = []
    chunk = mf.McapReader._chunk

    def counted(self: mf.McapReader, content: bytes, where: str, scan: object) -> object:
        started.append(1)
        return chunk(self, content, where, scan)  # type: ignore[arg-type]

    monkeypatch.setattr(mf.McapReader, "_chunk", counted)
    most_ahead = 0
    with open_log(p) as r:
        for done, _ in enumerate(r._iter_buffers(), start=1):
            most_ahead = max(most_ahead, len(started) - done)
    assert len(started) == len(starts)
    # the window admits chunks while less than `window` bytes are ahead: at most four
    # beyond the one being yielded, and some read-ahead did happen
    assert 1 <= most_ahead <= 4


def test_a_bad_chunk_fails_when_the_caller_reaches_it(tmp_path: Path) -> None:
    p = _log(tmp_path / "a.mcap", compression="none")
    with open_log(p) as r:
        starts = _chunk_starts(r)
    bad = starts[5]
    data = bytearray(p.read_bytes())
    end = bad + 9 + int.from_bytes(data[bad + 1 : bad + 9], "little")
    data[end - 20] ^= 0xFF  # inside the records of the sixth chunk
    p.write_bytes(bytes(data))
    got = []
    with open_log(p) as r, pytest.raises(LogReadError, match=f"byte {bad}.*CRC"):
        for buf, _ in r._iter_buffers():
            got.append(buf.shape[0])
    assert len(got) == 5  # the five chunks before it, read ahead or not, came out first
    with pytest.raises(LogReadError, match="CRC"):
        load_signals(p)
