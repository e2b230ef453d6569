"""Round trips through every format: values, joint mapping, time bases, fast == generic."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from logfixtures import JS, F64Array, write_mcap, write_ros1_bag, write_ros2_bag

from fdi_replay.io import SignalOptions, load_signals, open_log

T0 = 1_700_000_000_000_000_000
DT = 1_000_000  # 1 kHz


def q_true(j: int, t_s: float) -> float:
    return 0.5 * math.sin(2 * math.pi * (0.7 + j) * t_s) + 0.1 * j


def u_true(j: int, t_s: float) -> float:
    return 0.1 * math.cos(3.0 * t_s) - 0.02 * j


def make_topics(
    n: int = 300,
    *,
    shuffle: bool = False,
    extra: tuple[str, ...] = (),
    array_cmd: bool = False,
    stamps: bool = True,
    skip: range | None = None,
    layout_change_at: int | None = None,
) -> dict[str, list[JS | F64Array]]:
    rng = np.random.default_rng(1)
    pos: list[JS | F64Array] = []
    cmd: list[JS | F64Array] = []
    for k in range(n):
        t_ns = T0 + k * DT
        t_s = k * DT * 1e-9
        if skip is not None and k in skip:
            continue
        names = ["joint1", "joint2", *extra]
        if layout_change_at is not None and k >= layout_change_at:
            names.append("gripper")
        values = {nm: q_true(i, t_s) for i, nm in enumerate(names)}
        if shuffle:
            names = [names[i] for i in rng.permutation(len(names))]
        pos.append(
            JS(
                t_ns,
                tuple(names),
                position=tuple(values[nm] for nm in names),
                stamp_ns=t_ns if stamps else None,
            )
        )
        if array_cmd:
            cmd.append(F64Array(t_ns, (u_true(0, t_s), u_true(1, t_s))))
        else:
            cnames = ["joint2", "joint1"] if shuffle else ["joint1", "joint2"]
            cmd.append(
                JS(
                    t_ns,
                    tuple(cnames),
                    effort=tuple(u_true(int(c[-1]) - 1, t_s) for c in cnames),
                    stamp_ns=t_ns if stamps else None,
                )
            )
    return {"/joint_states": pos, "/joint_commands": cmd}


WRITERS = {
    "mcap-zstd": lambda p, t: write_mcap(p / "x.mcap", t),
    "mcap-lz4-small-chunks": lambda p, t: write_mcap(
        p / "x.mcap", t, compression="lz4", chunk_size=2000
    ),
    "mcap-none-unchunked": lambda p, t: write_mcap(
        p / "x.mcap", t, compression="none", chunked=False
    ),
    "mcap-ros1": lambda p, t: write_mcap(p / "x.mcap", t, encoding="ros1"),
    "mcap-json": lambda p, t: write_mcap(p / "x.mcap", t, encoding="json"),
    "ros1": lambda p, t: write_ros1_bag(p / "x.bag", t),
    "ros1-bz2": lambda p, t: write_ros1_bag(p / "x.bag", t, compression="bz2"),
    "ros2-sqlite3": lambda p, t: write_ros2_bag(p / "bag", t),
    "ros2-mcap": lambda p, t: write_ros2_bag(p / "bag", t, storage="mcap"),
    "ros2-sqlite3-zstd-file": lambda p, t: write_ros2_bag(p / "bag", t, compression="file"),
    "ros2-mcap-zstd-message": lambda p, t: write_ros2_bag(
        p / "bag", t, storage="mcap", compression="message"
    ),
}


def check_values(sig, joints=("joint1", "joint2")) -> None:  # type: ignore[no-untyped-def]
    t_s = (sig.t_ns - T0) * 1e-9
    for j, name in enumerate(joints):
        idx = int(name[-1]) - 1
        expect_q = np.array([q_true(idx, t) for t in t_s])
        expect_u = np.array([u_true(idx, t) for t in t_s])
        # positions and commands are copied bit for bit (same stamp for both streams)
        np.testing.assert_array_equal(sig.q[:, j], expect_q)
        np.testing.assert_array_equal(sig.u[:, j], expect_u)


def same_arrays(path: Path) -> None:
    with open_log(path) as r:
        js = [t for t, i in r.topics.items() if i.msgtype.endswith("JointState")]
        fast = r.load_joint_states(js)
        slow = r.load_joint_states(js, fast=False)
    for t in js:
        assert slow[t].n_fast == 0
        assert fast[t].names == slow[t].names
        np.testing.assert_array_equal(fast[t].log_ns, slow[t].log_ns)
        np.testing.assert_array_equal(fast[t].header_ns, slow[t].header_ns)
        for f in fast[t].values:
            np.testing.assert_array_equal(fast[t].values[f], slow[t].values[f])
            np.testing.assert_array_equal(fast[t].has[f], slow[t].has[f])


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_round_trip_every_format(tmp_path: Path, fmt: str) -> None:
    path = WRITERS[fmt](tmp_path, make_topics())
    sig = load_signals(path)
    assert sig.joint_names == ("joint1", "joint2")
    assert sig.n_samples == 300
    check_values(sig)
    assert sig.segments == [(0, 300)]
    assert sig.meta["position_topic"] == "/joint_states"
    assert math.isclose(float(sig.meta["rate_hz"]), 1000.0, rel_tol=1e-9)  # type: ignore[arg-type]
    same_arrays(path)
    if fmt not in ("mcap-json",):
        assert sig.meta["decoded_generic"] == 0  # one layout: everything on the fast path


@pytest.mark.parametrize("fmt", ["mcap-zstd", "ros1", "ros2-sqlite3"])
def test_shuffled_order_and_extra_joints(tmp_path: Path, fmt: str) -> None:
    path = WRITERS[fmt](tmp_path, make_topics(shuffle=True, extra=("finger",)))
    sig = load_signals(path, SignalOptions(joints=("joint1", "joint2")))
    check_values(sig)
    same_arrays(path)


def test_joint_map_renames(tmp_path: Path) -> None:
    path = WRITERS["mcap-zstd"](tmp_path, make_topics())
    opts = SignalOptions(
        joints=("shoulder", "elbow"), joint_map={"shoulder": "joint1", "elbow": "joint2"}
    )
    sig = load_signals(path, opts)
    assert sig.joint_names == ("shoulder", "elbow")
    check_values(sig)
    # order of the robot's joints decides the column order, not the log's
    opts = SignalOptions(joints=("joint2", "joint1"))
    sig2 = load_signals(path, opts)
    check_values(sig2, joints=("joint2", "joint1"))


@pytest.mark.parametrize("fmt", ["mcap-zstd", "ros2-mcap", "ros1"])
def test_float64_multiarray_commands(tmp_path: Path, fmt: str) -> None:
    path = WRITERS[fmt](tmp_path, make_topics(array_cmd=True))
    sig = load_signals(path)
    check_values(sig)
    assert any(q.kind == "command_order" for q in sig.quality)
    # a user-given order swaps the columns
    sig2 = load_signals(path, SignalOptions(command_joint_order=("joint2", "joint1")))
    np.testing.assert_array_equal(sig2.u[:, 0], sig.u[:, 1])
    # the same through a field path
    sig3 = load_signals(path, SignalOptions(command_topic="/joint_commands.data"))
    np.testing.assert_array_equal(sig3.u, sig.u)


def test_missing_header_stamps_fall_back_to_log_time(tmp_path: Path) -> None:
    path = WRITERS["mcap-zstd"](tmp_path, make_topics(stamps=False))
    sig = load_signals(path)
    check_values(sig)
    assert any(q.kind == "time_base" and "log time" in q.message for q in sig.quality)


def test_header_and_log_time_bases_differ(tmp_path: Path) -> None:
    topics = make_topics(n=100)
    for msgs in topics.values():
        for m in msgs:
            assert isinstance(m, JS)
            m.log_ns += 3_000_000  # recorder receives 3 ms after the stamp
    path = write_mcap(tmp_path / "x.mcap", topics)
    head = load_signals(path)
    log = load_signals(path, SignalOptions(time_base="log"))
    np.testing.assert_array_equal(log.t_ns - head.t_ns, np.full(100, 3_000_000))
    np.testing.assert_array_equal(log.q, head.q)


def test_gap_splits_segments_and_is_reported(tmp_path: Path) -> None:
    path = WRITERS["mcap-zstd"](tmp_path, make_topics(n=400, skip=range(150, 250)))
    sig = load_signals(path, SignalOptions(max_gap_s=0.05))
    assert sig.n_samples == 300
    assert sig.segments == [(0, 150), (150, 300)]
    gaps = [q for q in sig.quality if q.kind == "gap"]
    assert len(gaps) == 1
    assert gaps[0].start_s == pytest.approx(0.149) and gaps[0].end_s == pytest.approx(0.250)
    # a gap shorter than the limit is reported but does not split
    sig2 = load_signals(path, SignalOptions(max_gap_s=0.2))
    assert sig2.segments == [(0, 300)]
    assert len([q for q in sig2.quality if q.kind == "gap"]) == 1


@pytest.mark.parametrize("fmt", ["mcap-zstd", "ros1", "ros2-sqlite3", "mcap-lz4-small-chunks"])
def test_layout_change_mid_log(tmp_path: Path, fmt: str) -> None:
    path = WRITERS[fmt](tmp_path, make_topics(n=300, layout_change_at=120, shuffle=True))
    same_arrays(path)
    with open_log(path) as r:
        a = r.load_joint_states(["/joint_states"])["/joint_states"]
    assert a.names[:2] == ("joint1", "joint2") or set(a.names) == {"joint1", "joint2", "gripper"}
    assert set(a.names) == {"joint1", "joint2", "gripper"}
    g = a.names.index("gripper")
    assert not a.has["position"][:120, g].any() and a.has["position"][120:, g].all()
    sig = load_signals(path, SignalOptions(joints=("joint1", "joint2")))
    check_values(sig)


def test_time_window(tmp_path: Path) -> None:
    path = WRITERS["mcap-zstd"](tmp_path, make_topics(n=500))
    sig = load_signals(path, SignalOptions(start_s=0.1, end_s=0.2))
    assert sig.t_ns[0] == T0 + 100 * DT and sig.t_ns[-1] == T0 + 200 * DT
    check_values(sig)


@pytest.mark.parametrize("fmt", ["mcap-zstd", "mcap-ros1", "ros1", "ros2-sqlite3", "mcap-json"])
def test_float64_multiarray_fast_equals_generic(tmp_path: Path, fmt: str) -> None:
    t = make_topics(n=200, array_cmd=True)
    for k, m in enumerate(t["/joint_commands"]):
        if k >= 120:  # the array grows mid-log: a second layout
            assert isinstance(m, F64Array)
            m.data = (*m.data, 9.0)
    path = WRITERS[fmt](tmp_path, t)
    with open_log(path) as r:
        fast = r.load_field("/joint_commands", "data")
        slow = r.load_field("/joint_commands", "data", fast=False)
    np.testing.assert_array_equal(fast.values, slow.values)
    np.testing.assert_array_equal(fast.lengths, slow.lengths)
    np.testing.assert_array_equal(fast.log_ns, slow.log_ns)
    assert (fast.lengths[:120] == 2).all() and (fast.lengths[120:] == 3).all()
    assert np.isnan(fast.values[:120, 2]).all() and (fast.values[120:, 2] == 9.0).all()


@pytest.mark.parametrize(
    ("encoding", "compression", "chunked"),
    [("cdr", "zstd", True), ("ros1", "lz4", True), ("json", "none", True), ("cdr", "none", False)],
)
def test_first_message_is_the_first_of_the_bulk_read(
    tmp_path: Path, encoding: str, compression: str, chunked: bool
) -> None:
    """``info`` takes each topic's first message through the summary's chunk index (a short
    walk of one chunk); it must be the message the bulk read yields first."""
    topics = make_topics(n=500, shuffle=True, extra=("/other",))
    path = write_mcap(
        tmp_path / "log.mcap",
        topics,
        encoding=encoding,
        compression=compression,
        chunk_size=4096,  # many chunks: the topic's first chunk must be looked up
        chunked=chunked,
    )
    with open_log(path) as reader:
        assert reader.topics
        for topic in reader.topics:
            first = reader.first_message(topic)
            assert first is not None
            assert first == next(iter(reader.messages([topic])))


def test_the_robots_columns_are_taken_once_and_contiguous() -> None:
    from fdi_replay.io.streams import _take_columns

    a = np.arange(24.0).reshape(6, 4)
    assert _take_columns(a, [0, 1, 2, 3]) is a  # every column in order: no copy
    for cols in ([2, 0], [3, 2, 1, 0], [1]):
        got = _take_columns(a, cols)
        assert got.flags.c_contiguous  # not the strided result of a[:, cols]
        np.testing.assert_array_equal(got, a[:, cols])
    has = a > 5
    assert _take_columns(has, [1, 3]).dtype == np.bool_
