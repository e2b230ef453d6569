"""Logs read back with the mcap and rosbags libraries give exactly the samples written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.errors import UsageError
from fdi_replay.io.writers import (
    COMMANDS_TOPIC,
    STATES_TOPIC,
    JointLog,
    format_for_path,
    write_log,
    write_ros2_bag,
)
from fdi_replay.sim import simulate
from fdi_replay.sim.output import TRUTH_METADATA, write_sim_log

Samples = dict[str, tuple[list[int], list[int], np.ndarray, list[tuple[str, ...]], str]]


@pytest.fixture(scope="module")
def run() -> object:
    return simulate("experiment1", duration_s=0.4)


def _collect(rows: list[tuple[str, int, object]]) -> Samples:
    out: Samples = {}
    for topic, log_time, msg in rows:
        stamps, logs, vals, names, _ = out.setdefault(topic, ([], [], [], [], ""))  # type: ignore[arg-type]
        stamp = msg.header.stamp  # type: ignore[attr-defined]
        stamps.append(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))
        logs.append(log_time)
        names.append(tuple(msg.name))  # type: ignore[attr-defined]
        pos, vel, eff = (list(msg.position), list(msg.velocity), list(msg.effort))  # type: ignore[attr-defined]
        assert vel == []
        assert msg.header.frame_id == ""  # type: ignore[attr-defined]
        if topic == STATES_TOPIC:
            assert eff == []
            vals.append(pos)  # type: ignore[attr-defined]
        else:
            assert pos == []
            vals.append(eff)  # type: ignore[attr-defined]
    return {k: (s, lt, np.array(v), n, "") for k, (s, lt, v, n, _) in out.items()}


def _read_mcap(path: Path) -> tuple[Samples, dict[str, dict[str, str]], str]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        assert all(c.message_encoding == "cdr" for c in summary.channels.values())
        assert summary.chunk_indexes and all(
            c.compression in ("zstd", "lz4") for c in summary.chunk_indexes
        )
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        rows = [(ch.topic, m.log_time, dec) for _, ch, m, dec in reader.iter_decoded_messages()]
    return _collect(rows), meta, header.profile


def _read_rosbags(path: Path) -> Samples:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        assert {c.msgtype for c in reader.connections} == {"sensor_msgs/msg/JointState"}
        rows = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
    return _collect(rows)


def _check(samples: Samples, log: JointLog) -> None:
    assert set(samples) == {STATES_TOPIC, COMMANDS_TOPIC}
    for topic, ref in ((STATES_TOPIC, log.positions), (COMMANDS_TOPIC, log.efforts)):
        stamps, log_times, vals, names, _ = samples[topic]
        assert stamps == log.t_ns.tolist()
        assert log_times == stamps  # log time = header stamp
        assert set(names) == {("joint1", "joint2")}
        np.testing.assert_array_equal(vals, ref)  # exact: float64 in, float64 out


def _log(r: object) -> JointLog:
    return JointLog(r.t_ns, r.joint_names, r.q_meas, r.u_cmd)  # type: ignore[attr-defined]


def test_mcap_round_trip_and_truth_metadata(tmp_path: Path, run: object) -> None:
    path, truth = write_sim_log(run, tmp_path / "e1.mcap")  # type: ignore[arg-type]
    samples, meta, profile = _read_mcap(path)
    assert profile == "ros2"
    _check(samples, _log(run))
    assert json.loads(meta[TRUTH_METADATA]["json"]) == json.loads(truth.read_text("utf-8"))
    assert truth.name == "e1.truth.json"


def test_ros1_bag_round_trip(tmp_path: Path, run: object) -> None:
    path, truth = write_sim_log(run, tmp_path / "e1.bag")  # type: ignore[arg-type]
    _check(_read_rosbags(path), _log(run))
    assert truth.name == "e1.truth.json"


@pytest.mark.parametrize("compress", [False, True])
def test_ros2_sqlite3_bag_round_trip(tmp_path: Path, run: object, compress: bool) -> None:
    path, truth = write_sim_log(run, tmp_path / "e1_ros2", compress_file=compress)  # type: ignore[arg-type]
    assert path.is_dir() and (path / "metadata.yaml").is_file()
    suffix = ".db3.zstd" if compress else ".db3"
    assert [p.name for p in path.iterdir() if p.name != "metadata.yaml"] == [f"e1_ros2{suffix}"]
    _check(_read_rosbags(path), _log(run))
    assert truth == tmp_path / "e1_ros2.truth.json"


def test_ros2_mcap_bag_round_trip(tmp_path: Path, run: object) -> None:
    path, _ = write_sim_log(run, tmp_path / "e1_ros2mcap", "ros2-mcap")  # type: ignore[arg-type]
    _check(_read_rosbags(path), _log(run))
    (inner,) = path.glob("*.mcap")
    samples, _, _ = _read_mcap(inner)
    _check(samples, _log(run))


def test_arbitrary_values_survive_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    N = 50
    t = (1_600_000_000_123_456_789 + np.cumsum(rng.integers(1, 10**7, N))).astype(np.int64)
    log = JointLog(t, ("a", "b"), rng.normal(size=(N, 2)), rng.normal(size=(N, 2)) * 1e-300)
    write_log(tmp_path / "r.mcap", log)
    write_log(tmp_path / "r.bag", log)
    write_log(tmp_path / "r2", log)
    samples, _, _ = _read_mcap(tmp_path / "r.mcap")
    for s in (samples, _read_rosbags(tmp_path / "r.bag"), _read_rosbags(tmp_path / "r2")):
        for topic, ref in ((STATES_TOPIC, log.positions), (COMMANDS_TOPIC, log.efforts)):
            assert s[topic][0] == t.tolist()
            np.testing.assert_array_equal(s[topic][2], ref)


def test_format_from_path() -> None:
    assert format_for_path("a/x.mcap") == "mcap"
    assert format_for_path("x.BAG") == "bag"
    assert format_for_path("folder") == "ros2"
    assert format_for_path("folder", "ros2-mcap") == "ros2-mcap"
    with pytest.raises(UsageError, match="suffix"):
        format_for_path("x.csv")
    with pytest.raises(UsageError, match="--format"):
        format_for_path("x.mcap", "bag")


def test_bag_folder_is_replaced_only_if_it_is_a_bag(tmp_path: Path, run: object) -> None:
    log = _log(run)
    target = tmp_path / "b"
    write_ros2_bag(target, log)
    write_ros2_bag(target, log)  # replaces the earlier bag
    assert sorted(p.name for p in target.iterdir()) == ["b.db3", "metadata.yaml"]
    other = tmp_path / "notabag"
    other.mkdir()
    (other / "keep.txt").write_text("x")
    with pytest.raises(UsageError, match="not a ROS 2 bag"):
        write_ros2_bag(other, log)
    assert (other / "keep.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "notabag"]  # no temp left


def test_failed_write_leaves_no_file(tmp_path: Path) -> None:
    bad = JointLog(np.array([0, 1], dtype=np.int64), ("j",), np.zeros((2, 1)), np.zeros((2, 1)))
    big = JointLog(np.array([2**62], dtype=np.int64), ("j",), np.zeros((1, 1)), np.zeros((1, 1)))
    write_log(tmp_path / "ok.mcap", bad)
    with pytest.raises(UsageError, match="2038"):
        write_log(tmp_path / "late.mcap", big)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.mcap"]
