"""Bad and hostile logs: one FdiReplayError with a clear line, recovery where possible."""

from __future__ import annotations

import os
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from fuzzing import mutate, read_checked, snapshot
from hostile import mcap_without_summary
from logfixtures import JS, write_mcap, write_ros1_bag, write_ros2_bag

from fdi_replay.cli import main
from fdi_replay.errors import (
    FdiReplayError,
    LogFormatError,
    LogReadError,
    SignalError,
    TopicError,
    UsageError,
)
from fdi_replay.io import SignalOptions, load_signals, open_log
from fdi_replay.io.mcap_records import MAGIC

T0 = 1_600_000_000_000_000_000
DT = 1_000_000


def topics(n: int = 400, nan_at: int | None = None) -> dict[str, list]:  # type: ignore[type-arg]
    pos, cmd = [], []
    for k in range(n):
        t = T0 + k * DT
        q = (float("nan") if k == nan_at else 0.001 * k, -0.002 * k)
        pos.append(JS(t, ("joint1", "joint2"), position=q, stamp_ns=t))
        cmd.append(JS(t, ("joint1", "joint2"), effort=(0.01 * k, 0.0), stamp_ns=t))
    return {"/joint_states": pos, "/joint_commands": cmd}


def chunk_offsets(data: bytes) -> list[tuple[int, int]]:
    """(offset, total length) of top-level chunk records."""
    out, p = [], 8
    while p + 9 <= len(data):
        op, length = data[p], struct.unpack_from("<Q", data, p + 1)[0]
        if op == 0x06:
            out.append((p, 9 + length))
        if op == 0x0F:
            break
        p += 9 + length
    return out


def one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.startswith("fdi-replay: error: ") and "\n" not in err
    assert "Traceback" not in err
    return err


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(LogReadError, match="no such file"):
        open_log(tmp_path / "nope.mcap")
    one_line_error(["info", str(tmp_path / "nope.mcap")], capsys)


def test_directory_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(LogFormatError, match="not a ROS 2 bag"):
        open_log(tmp_path)


@pytest.mark.parametrize("suffix", [".mcap", ".bag", ".db3"])
def test_empty_file(tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / f"empty{suffix}"
    p.write_bytes(b"")
    with pytest.raises(LogReadError, match="empty"):
        open_log(p)
    assert "empty" in one_line_error(["info", str(p)], capsys)


@pytest.mark.parametrize("suffix", [".mcap", ".bag"])
def test_random_bytes(tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / f"noise{suffix}"
    p.write_bytes(np.random.default_rng(3).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(LogFormatError, match="not a recognised log"):
        open_log(p)
    one_line_error(["info", str(p)], capsys)


def test_truncated_mcap_recovers_complete_chunks(tmp_path: Path) -> None:
    p = write_mcap(tmp_path / "full.mcap", topics(), compression="none", chunk_size=4000)
    data = p.read_bytes()
    chunks = chunk_offsets(data)
    assert len(chunks) >= 4
    off, length = chunks[2]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: off + length // 2])  # mid-way through the third chunk
    full = load_signals(p)
    sig = load_signals(cut)
    # exactly the messages of the two complete chunks survive, with their values
    assert 0 < sig.n_samples < full.n_samples
    np.testing.assert_array_equal(sig.q, full.q[: sig.n_samples])
    trunc = [q for q in sig.quality if q.kind == "truncated"]
    assert len(trunc) == 1
    assert f"recovered {off} of {off + length // 2} bytes" in trunc[0].message
    assert trunc[0].count == length // 2
    with pytest.raises(LogReadError, match="cut off"):
        load_signals(cut, SignalOptions(strict=True))


def test_corrupt_chunk_crc(tmp_path: Path) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics(), compression="none", chunk_size=4000)
    data = bytearray(p.read_bytes())
    off, length = chunk_offsets(bytes(data))[1]
    data[off + length - 20] ^= 0xFF  # inside the records of the second chunk
    p.write_bytes(bytes(data))
    with pytest.raises(LogReadError, match="CRC"):
        load_signals(p)


def test_mcap_without_summary_is_scanned(tmp_path: Path) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics())
    q = tmp_path / "nosummary.mcap"
    q.write_bytes(mcap_without_summary(p.read_bytes()))
    with open_log(q) as r:
        assert r.topics["/joint_states"].count == 400
        assert any(f.kind == "no_summary" for f in r.quality)
    np.testing.assert_array_equal(load_signals(q).q, load_signals(p).q)


def test_scanned_topics_equal_the_summary_over_many_chunks(tmp_path: Path) -> None:
    """Counts and first/last times gathered chunk by chunk equal what the summary says."""
    src = Path(__file__).resolve().parents[2] / "sample_logs" / "experiment1.mcap"
    q = tmp_path / "nosummary.mcap"
    q.write_bytes(mcap_without_summary(src.read_bytes()))
    with open_log(src) as a, open_log(q) as b:
        assert any(f.kind == "no_summary" for f in b.quality)
        assert set(a.topics) == set(b.topics)
        for name, info in a.topics.items():
            got = b.topics[name]
            assert (got.count, got.start_ns, got.end_ns) == (info.count, info.start_ns, info.end_ns)


def test_mcap_declared_chunk_size_checked_before_allocation(tmp_path: Path) -> None:
    comp = b""
    content = struct.pack("<QQQI", 0, 0, 1 << 40, 0) + struct.pack("<I", 0) + comp
    content += struct.pack("<Q", len(comp))
    rec = struct.pack("<BQ", 0x06, len(content)) + content
    p = tmp_path / "bomb.mcap"
    p.write_bytes(MAGIC + struct.pack("<BQ", 0x01, 8) + b"\0" * 8 + rec)
    with pytest.raises(LogReadError, match="limit"):
        open_log(p)


def test_huge_array_count_in_a_message(tmp_path: Path) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics(n=50), compression="none", crcs=False)
    data = bytearray(p.read_bytes())
    # position count of the first JointState: after "joint1","joint2" names in the first chunk
    i = data.index(b"joint2\x00")
    at = i + 7 + ((-(i + 7)) % 4)
    struct.pack_into("<I", data, at, 0x7FFFFFFF)
    p.write_bytes(bytes(data))
    # the one corrupt message is skipped and reported; --strict refuses the log
    sig = load_signals(p)
    (skipped,) = [f for f in sig.quality if f.kind == "undecodable"]
    assert skipped.count == 1 and "/joint_states" in skipped.message
    assert sig.n_samples == 49
    with pytest.raises(FdiReplayError, match="cannot be decoded"):
        load_signals(p, SignalOptions(strict=True))


def unindex(path: Path) -> bytes:
    data = bytearray(path.read_bytes())
    i = data.index(b"index_pos=") + len(b"index_pos=")
    struct.pack_into("<Q", data, i, 0)
    return bytes(data)


@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
def test_ros1_bag_without_index_is_scanned(tmp_path: Path, compression: str) -> None:
    p = write_ros1_bag(tmp_path / "x.bag", topics(n=300), compression=compression)
    q = tmp_path / "noindex.bag"
    q.write_bytes(unindex(p))
    with open_log(q) as r:
        assert r.topics["/joint_states"].count == 300
        assert r.topics["/joint_states"].msgtype == "sensor_msgs/JointState"
        assert any(f.kind == "no_index" for f in r.quality)
    full, scanned = load_signals(p), load_signals(q)
    np.testing.assert_array_equal(scanned.q, full.q)
    np.testing.assert_array_equal(scanned.u, full.u)
    np.testing.assert_array_equal(scanned.t_ns, full.t_ns)


def test_indexed_ros1_bag_is_listed_from_its_index(tmp_path: Path) -> None:
    """The owned walker reads counts and exact first/last times from the index, and the
    messages chunk by chunk; a bag with its index pointing outside the file is refused."""
    t = topics(n=300)
    p = write_ros1_bag(tmp_path / "x.bag", t, compression="lz4", chunk_size=2000)
    with open_log(p) as r:
        js = r.topics["/joint_states"]
        assert (js.count, js.start_ns, js.end_ns) == (300, t["/joint_states"][0].log_ns,
                                                      t["/joint_states"][-1].log_ns)  # fmt: skip
        assert not r.quality  # nothing scanned, nothing lost
        sizes = [b.log_ns.shape[0] for b in r.batches({"/joint_states"})]
        assert len(sizes) > 1 and sum(sizes) == 300  # one batch per chunk: read lazily
    scanned = tmp_path / "noindex.bag"
    scanned.write_bytes(unindex(p))
    np.testing.assert_array_equal(load_signals(p).q, load_signals(scanned).q)
    data = bytearray(p.read_bytes())
    at = data.index(b"index_pos=") + len(b"index_pos=")
    data[at : at + 8] = struct.pack("<Q", len(data) + 100)
    bad = tmp_path / "bad.bag"
    bad.write_bytes(bytes(data))
    with pytest.raises(LogReadError, match="index lies outside the file"):
        open_log(bad)


def test_ros1_bag_cut_off_while_recording(tmp_path: Path) -> None:
    p = write_ros1_bag(tmp_path / "x.bag", topics(n=400), chunk_size=3000)
    data = unindex(p)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    full = load_signals(p)
    sig = load_signals(cut)
    assert 0 < sig.n_samples < full.n_samples
    np.testing.assert_array_equal(sig.q, full.q[: sig.n_samples])
    trunc = next(f for f in sig.quality if f.kind == "truncated")
    assert f"of {len(data) // 2} bytes" in trunc.message
    with pytest.raises(LogReadError, match="cut off"):
        load_signals(cut, SignalOptions(strict=True))


def test_ros2_folder_without_metadata(tmp_path: Path) -> None:
    p = write_ros2_bag(tmp_path / "bag", topics(n=50))
    os.remove(p / "metadata.yaml")
    with pytest.raises(LogFormatError, match=r"metadata\.yaml"):
        open_log(p)
    # the storage file itself still opens
    (db,) = p.glob("*.db3")
    assert load_signals(db).n_samples == 50


def test_missing_topics_are_listed(tmp_path: Path) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics(n=50))
    with pytest.raises(TopicError, match=r"it has: /joint_commands, /joint_states"):
        load_signals(p, SignalOptions(position_topic="/arm/joint_states"))
    with pytest.raises(TopicError, match="/joint_commands"):
        load_signals(p, SignalOptions(command_topic="/cmd"))


def test_unknown_joint_names_name_both_sides(tmp_path: Path) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics(n=50))
    with pytest.raises(SignalError, match=r"'shoulder'.*joint1, joint2"):
        load_signals(p, SignalOptions(joints=("shoulder", "joint2")))


def test_nan_samples_dropped_and_reported(tmp_path: Path) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics(n=100, nan_at=40))
    sig = load_signals(p)
    assert sig.n_samples == 99 and np.isfinite(sig.q).all()
    nan = [q for q in sig.quality if q.kind == "nan"]
    assert len(nan) == 1 and nan[0].count == 1 and nan[0].start_s == pytest.approx(0.040)


def test_repeated_and_backward_stamps(tmp_path: Path) -> None:
    t = topics(n=100)
    pos = t["/joint_states"]
    pos[50].stamp_ns = pos[49].stamp_ns  # repeat
    pos[70].stamp_ns, pos[71].stamp_ns = pos[71].stamp_ns, pos[70].stamp_ns  # backwards
    p = write_mcap(tmp_path / "x.mcap", t)
    sig = load_signals(p)
    assert (np.diff(sig.t_ns) > 0).all()
    kinds = {q.kind: q for q in sig.quality}
    assert kinds["duplicate"].count == 1 and kinds["non_monotonic"].count == 1
    assert sig.n_samples == 99


def test_command_late_start_and_early_end(tmp_path: Path) -> None:
    t = topics(n=300)
    t["/joint_commands"] = t["/joint_commands"][100:200]
    p = write_mcap(tmp_path / "x.mcap", t)
    sig = load_signals(p, SignalOptions(max_gap_s=0.01))
    # samples 100..209: a held command counts as current for max_gap_s = 10 ms after 199
    assert sig.t_ns[0] == T0 + 100 * DT and sig.t_ns[-1] == T0 + 209 * DT
    kinds = {q.kind: q for q in sig.quality}
    assert kinds["before_first_command"].count == 100
    assert kinds["stale_command"].count == 90


def test_too_few_samples(tmp_path: Path) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics(n=1))
    with pytest.raises(SignalError, match="at least 2"):
        load_signals(p)


@pytest.mark.parametrize(
    "opts",
    [
        SignalOptions(start_s=2.0, end_s=1.0),
        SignalOptions(start_s=-1.0),
        SignalOptions(rate_hz=-5.0),
        SignalOptions(max_gap_s=0.0),
        SignalOptions(time_base="gps"),
    ],
)
def test_options_out_of_range(tmp_path: Path, opts: SignalOptions) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics(n=20))
    with pytest.raises(UsageError):
        load_signals(p, opts)


def test_log_is_not_modified(tmp_path: Path) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics(n=50))
    before = p.read_bytes()
    os.chmod(p, 0o444)
    load_signals(p)
    assert p.read_bytes() == before


_BASES: dict[str, bytes] = {}


def _base(kind: str, tmp: Path) -> bytes:
    if kind not in _BASES:
        t = topics(n=40)
        if kind == "mcap-nocrc":
            p = write_mcap(tmp / "b.mcap", t, compression="none", crcs=False, chunk_size=1500)
        elif kind == "mcap-zstd":
            p = write_mcap(tmp / "b.mcap", t)
        elif kind == "ros1-noindex":
            p = write_ros1_bag(tmp / "b-noindex.bag", t, chunk_size=800)
            p.write_bytes(unindex(p))
        else:
            p = write_ros1_bag(tmp / "b.bag", t)
        _BASES[kind] = p.read_bytes()
    return _BASES[kind]


@pytest.mark.parametrize("kind", ["mcap-nocrc", "mcap-zstd", "ros1", "ros1-noindex"])
def test_fuzz_mutated_logs(tmp_path: Path, kind: str) -> None:
    """A fixed number of seeded mutations; each read keeps the properties of tests/fuzzing.py."""
    base = _base(kind, tmp_path)
    case = tmp_path / "case"
    case.mkdir()
    p = case / ("f.mcap" if kind.startswith("mcap") else "f.bag")
    p.write_bytes(base)
    intact = load_signals(p).n_samples
    rng = np.random.default_rng(["mcap-nocrc", "mcap-zstd", "ros1", "ros1-noindex"].index(kind))
    seen: dict[str, int] = {}
    for _ in range(40):
        data, cut = mutate(base, rng)
        p.write_bytes(data)
        before = snapshot(case)
        got = read_checked(p, cut=cut, intact=intact)
        assert snapshot(case) == before
        seen[got.kind] = seen.get(got.kind, 0) + 1
    assert sum(seen.values()) == 40


def test_cli_info_on_a_good_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = write_mcap(tmp_path / "x.mcap", topics(n=50))
    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "format:   mcap" in out
    assert "/joint_states" in out and "joints: joint1, joint2" in out
    assert "/joint_commands.effort" in out
    shutil.rmtree(tmp_path, ignore_errors=True)
