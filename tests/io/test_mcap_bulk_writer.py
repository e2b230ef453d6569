"""The array writer of sampled logs makes the file mcap's own writer makes, byte for byte."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding

from fdi_replay.io.mcap_writer import mcap_file, write_samples
from fdi_replay.io.writers import (
    _LIBRARY,
    COMMANDS_TOPIC,
    JOINT_STATE,
    STATES_TOPIC,
    JointLog,
    _msgdef,
    serialize_arrays,
    write_log,
)


def _log(n: int, joints: int = 2, seed: int = 0) -> JointLog:
    rng = np.random.default_rng(seed)
    t_ns = 1_700_000_000 * 10**9 + np.cumsum(rng.integers(500_000, 1_500_000, n)).astype(np.int64)
    names = tuple(f"joint{j + 1}" for j in range(joints))
    return JointLog(t_ns, names, positions=rng.normal(size=(n, joints)),
                    efforts=rng.normal(size=(n, joints)))  # fmt: skip


def _by_mcap(path: Path, log: JointLog, chunk_size: int, meta: dict[str, dict[str, str]]) -> None:
    """The same log through mcap's writer, one call a message."""
    states, commands = serialize_arrays(log, 2)
    with mcap_file(path, profile=Profile.ROS2, library=_LIBRARY, chunk_size=chunk_size) as w:
        schema = w.register_schema(JOINT_STATE, SchemaEncoding.ROS2, _msgdef(2)[0].encode())
        ch_s = w.register_channel(STATES_TOPIC, MessageEncoding.CDR, schema)
        ch_c = w.register_channel(COMMANDS_TOPIC, MessageEncoding.CDR, schema)
        for k, t in enumerate(log.t_ns.tolist()):
            w.add_message(ch_s, log_time=t, data=states[k].tobytes(), publish_time=t, sequence=k)
            w.add_message(ch_c, log_time=t, data=commands[k].tobytes(), publish_time=t, sequence=k)
        for name, data in meta.items():
            w.add_metadata(name, data)


@pytest.mark.parametrize(
    ("n", "joints", "chunk_size", "meta"),
    [
        (20_000, 2, 256 * 1024, {"fdi_replay_truth": {"truth": "{}"}}),  # several chunks
        (3_001, 7, 4_000, {"a": {"k": "v"}, "b": {}}),  # chunks cut between two topics
        (1, 2, 10, {}),  # one sample, a chunk past its size at once
        (5, 2, 0, {"m": {}}),  # a chunk per message
        (7, 3, 1 << 20, {}),  # one open chunk, closed at the end
    ],
)
def test_array_writer_makes_mcaps_file_byte_for_byte(
    tmp_path: Path, n: int, joints: int, chunk_size: int, meta: dict[str, dict[str, str]]
) -> None:
    log = _log(n, joints, seed=n)
    _by_mcap(tmp_path / "mcap.mcap", log, chunk_size, meta)
    states, commands = serialize_arrays(log, 2)
    write_samples(
        tmp_path / "bulk.mcap",
        schema=(JOINT_STATE, SchemaEncoding.ROS2, _msgdef(2)[0].encode()),
        topics=[(STATES_TOPIC, MessageEncoding.CDR), (COMMANDS_TOPIC, MessageEncoding.CDR)],
        t_ns=log.t_ns, payloads=[states, commands], profile=Profile.ROS2, library=_LIBRARY,
        metadata=meta, chunk_size=chunk_size,
    )  # fmt: skip
    assert (tmp_path / "bulk.mcap").read_bytes() == (tmp_path / "mcap.mcap").read_bytes()


def test_written_log_reads_back_with_crcs_checked(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    log = _log(5_000)
    path = write_log(tmp_path / "l.mcap", log)
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 2 * 5_000
        times = [m.log_time for _, _, m in reader.iter_messages(topics=[STATES_TOPIC])]
    assert times == log.t_ns.tolist()


def test_payloads_must_match_the_topics(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="one \\(N, L\\) payload array per topic"):
        write_samples(
            tmp_path / "x.mcap", schema=("s", "", b""), topics=[("/a", "cdr")],
            t_ns=np.zeros(3, np.int64), payloads=[np.zeros((2, 4), np.uint8)],
        )  # fmt: skip
    assert not (tmp_path / "x.mcap").exists()
