"""Issue 18: read budgets that bound any log, linear readers, one line for every bad input.

Every case crafts a small hostile file (see ``tests/hostile.py``) and runs the real
CLI in a subprocess under a 2 GiB address-space limit and a timeout: it must end
with exit 0, or exit 2 and exactly one ``fdi-replay: error:`` line, and never a
traceback. A refusal by a budget names the budget and ``--budget NAME=N``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hostile import (
    assert_clean,
    assert_refused,
    bag_file,
    mcap_channel,
    mcap_chunk,
    mcap_file,
    mcap_message,
    mcap_schema,
    record,
    ros2_metadata,
    run_limited,
    sqlite_bag,
    write,
    zstd_zeros,
)

JS_JSON = "sensor_msgs/msg/JointState"
SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
MCAP = SAMPLES / "experiment1.mcap"
ROS2 = SAMPLES / "experiment1_ros2"


def js_json(t_ns: int, names: list[str], pos: list[float], effort: list[float] | None = None,
            sec: object = None) -> bytes:  # fmt: skip
    """A JSON JointState message (header stamp = log time unless ``sec`` is given)."""
    stamp = {"sec": t_ns // 10**9 if sec is None else sec, "nanosec": t_ns % 10**9}
    d = {"header": {"stamp": stamp, "frame_id": ""}, "name": names, "position": pos,
         "velocity": [], "effort": effort or []}  # fmt: skip
    return json.dumps(d).encode()


def json_log(n: int = 600, extra: dict[int, bytes] | None = None, chunked: bool = True) -> bytes:
    """A JSON MCAP log: /joint_states and /joint_commands at 1 kHz for two joints.

    ``extra`` replaces the position message at an index by other bytes.
    """
    recs = [mcap_schema(1, JS_JSON, "jsonschema", b"{}")]
    recs += [
        mcap_channel(1, 1, "/joint_states", "json"),
        mcap_channel(2, 1, "/joint_commands", "json"),
    ]
    names = ["joint1", "joint2"]
    for k in range(n):
        t = 10**9 + k * 10**6
        q = [0.1 * np.sin(k / 100), 0.2 * np.cos(k / 100)]
        data = (extra or {}).get(k, js_json(t, names, q))
        recs.append(mcap_message(1, t, data, k))
        recs.append(mcap_message(2, t, js_json(t, names, [], [0.01, 0.02]), k))
    body = b"".join(recs)
    return mcap_file(mcap_chunk(body) if chunked else body)


# -- 1. budgets -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("mib", "budget"), [(96, "decompressed"), (24, "messages")], ids=["bytes", "records"]
)
def test_zstd_chunk_of_zero_length_records(tmp_path: Path, mib: int, budget: str) -> None:
    """A chunk of tens of MiB of 9-byte empty records, a few KB compressed (issue: 5 GB)."""
    body = record(0x80, b"") * ((mib << 20) // 9)
    log = write(tmp_path / "zero.mcap", mcap_file(mcap_chunk(body)))
    assert log.stat().st_size < 64 << 10
    for argv in (["info", str(log)], [str(log), "-q"]):
        line = assert_refused(run_limited(argv), f"{budget} budget", f"--budget {budget}=")
        assert str(log) in line


def test_budget_can_be_raised(tmp_path: Path) -> None:
    """The same file passes the records budget once it is raised (then fails elsewhere)."""
    body = record(0x80, b"") * ((24 << 20) // 9)
    log = write(tmp_path / "zero.mcap", mcap_file(mcap_chunk(body)))
    proc = run_limited(["info", str(log), "--budget", "messages=1e7"])
    assert_refused(proc, "holds no messages")
    assert "messages budget" not in proc.stderr
    cfg = tmp_path / "c.toml"
    cfg.write_text('budget = ["messages=1e7"]\n')
    proc = run_limited([str(log), "--config", str(cfg), "-q"])
    assert_refused(proc, "holds no messages")
    env = {**os.environ, "FDI_REPLAY_BUDGET": "messages=1e7"}
    assert_refused(run_limited([str(log), "-q"], env=env), "holds no messages")


def test_twenty_thousand_new_joint_names(tmp_path: Path) -> None:
    """Each message names a new joint: the N×N arrays are refused by the joints budget."""
    recs = [
        mcap_schema(1, JS_JSON, "jsonschema", b"{}"),
        mcap_channel(1, 1, "/joint_states", "json"),
    ]
    for k in range(20_000):
        t = 10**9 + k * 10**6
        recs.append(mcap_message(1, t, js_json(t, [f"j{k}"], [0.0]), k))
    log = write(tmp_path / "names.mcap", mcap_file(mcap_chunk(b"".join(recs))))
    assert log.stat().st_size < 1 << 20
    argv = [str(log), "--command-topic", "/joint_states", "-q"]
    line = assert_refused(run_limited(argv), "joints budget", "--budget joints=")
    assert "/joint_states" in line


def test_ros1_encoded_mcap_with_a_huge_count_of_empty_elements(tmp_path: Path) -> None:
    """std_msgs/Empty[] with count 2**32-1 in an 88-byte message: refused, not looped over."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    js_def, _ = ts.generate_msgdef("sensor_msgs/msg/JointState", ros_version=1)
    recs = [
        mcap_schema(1, "sensor_msgs/JointState", "ros1msg", js_def.encode()),
        mcap_schema(2, "test_msgs/Bomb", "ros1msg", b"std_msgs/Empty[] data\n"),
        mcap_channel(1, 1, "/joint_states", "ros1"),
        mcap_channel(2, 2, "/bomb", "ros1"),
    ]
    time_t, hdr_t = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"]
    js_t = ts.types["sensor_msgs/msg/JointState"]
    for k in range(400):
        t = 10**9 + k * 10**6
        hdr = hdr_t(seq=k, stamp=time_t(sec=t // 10**9, nanosec=t % 10**9), frame_id="")
        msg = js_t(header=hdr, name=["joint1", "joint2"], position=np.array([0.1, 0.2]),
                   velocity=np.array([]), effort=np.array([0.0, 0.0]))  # fmt: skip
        recs.append(mcap_message(1, t, bytes(ts.serialize_ros1(msg, "sensor_msgs/msg/JointState"))))
        recs.append(mcap_message(2, t, struct.pack("<I", 2**32 - 1)))
    log = write(tmp_path / "bomb.mcap", mcap_file(mcap_chunk(b"".join(recs))))
    proc = run_limited([str(log), "--command-topic", "/bomb.data", "-q"])
    line = assert_refused(proc, "/bomb")
    assert "zero-size elements" in line


@pytest.fixture(scope="module")
def bz2_bomb() -> bytes:
    """96 MiB of zeros in bz2 (about a hundred bytes)."""
    import bz2

    return bz2.compress(bytes(96 << 20), 9)


def test_unindexed_ros1_bag_of_bz2_bombs(tmp_path: Path, bz2_bomb: bytes) -> None:
    """Four chunks of a few hundred bytes each holding 96 MiB: refused before decompressing."""
    log = write(tmp_path / "bombs.bag", bag_file([(bz2_bomb, 96 << 20, "bz2")] * 4))
    assert log.stat().st_size < 8192
    for argv in (["info", str(log)], [str(log), "-q"]):
        assert_refused(run_limited(argv), str(log), "decompressed budget", "--budget decompressed=")


@pytest.mark.slow
def test_parquet_of_twenty_million_constant_rows(tmp_path: Path) -> None:
    """Under a MB of Parquet that expands to 20 M rows (one joint; the samples budget is
    max(2**24, file size) rows): refused from the footer."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    n = 4_000_000
    block = pa.table({"time": np.zeros(n), "q1": np.zeros(n), "u1": np.zeros(n)})
    log = tmp_path / "rows.parquet"
    with pq.ParquetWriter(log, block.schema, compression="zstd") as w:
        for _ in range(5):
            w.write_table(block, row_group_size=n)
    assert log.stat().st_size < 1 << 20
    assert_refused(run_limited([str(log), "-q"]), "samples budget", "--budget samples=")


def test_parquet_with_a_huge_schema(tmp_path: Path) -> None:
    """20 000 columns: refused by the column count; a small footer budget refuses it first."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = {"time": np.arange(3.0)} | {f"c{i}": np.zeros(3) for i in range(20_000)}
    log = tmp_path / "wide.parquet"
    pq.write_table(pa.table(cols), log)
    assert_refused(run_limited([str(log), "-q"]), "20001 columns", "--budget joints=")
    env = {**os.environ, "FDI_REPLAY_BUDGET": "table-footer=1e5"}
    assert_refused(run_limited(["info", str(log)], env=env), "table-footer budget")


def test_ros2_message_mode_zstd_frames_of_64_mib(tmp_path: Path) -> None:
    """200 messages, each a 64 MiB zstd frame of a few KB: refused by the decompressed budget."""
    bag = tmp_path / "bag"
    bag.mkdir()
    frame = zstd_zeros(64 << 20)
    sqlite_bag(bag / "b.db3", [(1, 10**9 + k * 10**6, frame) for k in range(200)])
    (bag / "metadata.yaml").write_text(ros2_metadata(["b.db3"], mode="message"))
    for argv in (["info", str(bag)], [str(bag), "--command-topic", "/joint_states", "-q"]):
        proc = run_limited(argv)
        if argv[0] == "info":  # info reads no message data
            assert_clean(proc)
        else:
            assert_refused(proc, "decompressed budget", "--budget decompressed=")


def test_ros2_file_mode_zstd_parts_bounded_on_disk(tmp_path: Path) -> None:
    """Eight small parts of 256 MiB each: refused after the budget, temp folder left empty."""
    bag = tmp_path / "bag"
    bag.mkdir()
    frame = zstd_zeros(256 << 20)
    names = [f"p{k}.db3.zstd" for k in range(8)]
    for name in names:
        (bag / name).write_bytes(frame)
    (bag / "metadata.yaml").write_text(ros2_metadata(names, mode="file"))
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp)}
    proc = run_limited(["info", str(bag)], env=env)
    assert_refused(proc, "decompressed budget", "p0.db3.zstd")
    assert list(tmp.iterdir()) == []  # no decompressed data left behind


def test_storage_file_listed_many_times(tmp_path: Path) -> None:
    """One storage file listed 500 times in metadata.yaml: refused in one line."""
    bag = tmp_path / "bag"
    shutil.copytree(ROS2, bag)
    meta = bag / "metadata.yaml"
    lines = meta.read_text().splitlines()
    at = lines.index("  - experiment1_ros2.db3.zstd")
    lines[at : at + 1] = ["  - experiment1_ros2.db3.zstd"] * 500
    meta.write_text("\n".join(lines) + "\n")
    assert_refused(run_limited(["info", str(bag)]), "listed more than once")


def test_one_sample_thirty_days_late_with_rate(tmp_path: Path) -> None:
    """--rate 1000 over a 30-day span is 2.6 G grid points: refused by the samples budget."""
    late = 10**9 + 30 * 86400 * 10**9
    log = write(
        tmp_path / "late.mcap",
        json_log(extra={599: js_json(late, ["joint1", "joint2"], [0.0, 0.0])}),
    )
    proc = run_limited([str(log), "--rate", "1000", "--time", "header", "-q"])
    assert_refused(proc, "samples budget", "--rate 1000", "--budget samples=")


def test_rate_beyond_sane_range_in_a_config(tmp_path: Path) -> None:
    """rate = 1e9 in a config cannot be meant: refused, naming the file and key."""
    cfg = tmp_path / "c.toml"
    cfg.write_text("rate = 1e9\n")
    proc = run_limited([str(MCAP), "--config", str(cfg), "-q"])
    assert_refused(proc, str(cfg), "rate", "at most")


@pytest.mark.parametrize(
    ("option", "value"), [("--gamma", "1e300"), ("--theta0-scale", "1e308"), ("--K", "1e12")]
)
def test_gains_that_cannot_be_meant(option: str, value: str) -> None:
    assert_refused(run_limited([str(MCAP), option, value, "-q"]), option, "at most")


def urdf_chain(n: int, mass: str = "1.0") -> str:
    """A serial chain of ``n`` revolute joints about z, 0.1 m apart (link masses ``mass``)."""
    parts = ['<robot name="chain">', '<link name="base"/>']
    for k in range(n):
        m = mass if k == n - 1 else "1.0"
        parts.append(
            f'<link name="l{k}"><inertial><origin xyz="0.05 0 0"/><mass value="{m}"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
        )
        parent = "base" if k == 0 else f"l{k - 1}"
        parts.append(
            f'<joint name="joint{k + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{k}"/><origin xyz="{0.1 if k else 0} 0 0"/><axis xyz="0 0 1"/>'
            '<limit lower="-3" upper="3" effort="10" velocity="10"/></joint>'
        )
    return "\n".join([*parts, "</robot>"])


@pytest.mark.parametrize(
    ("n", "mass", "needle"),
    [(200, "1.0", "robot-joints budget"), (2, "nan", "mass"), (2, "-1.0", "mass")],
    ids=["200-joint-chain", "nan-mass", "negative-mass"],
)
def test_urdf_refused_before_any_work(tmp_path: Path, n: int, mass: str, needle: str) -> None:
    pytest.importorskip("pinocchio")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(urdf_chain(n, mass))
    assert_refused(run_limited([str(MCAP), "--robot", str(urdf), "-q"]), str(urdf), needle)


# -- 2. hangs ---------------------------------------------------------------------------------
def test_db3_whose_messages_is_a_recursive_view(tmp_path: Path) -> None:
    """A view that never ends is not read: only real tables are."""
    view = (
        "WITH RECURSIVE c(id, topic_id, timestamp, data) AS (SELECT 1, 1, 0, x'00' "
        "UNION ALL SELECT id + 1, 1, timestamp + 1, x'00' FROM c) SELECT * FROM c"
    )
    db = sqlite_bag(tmp_path / "view.db3", [], view=view)
    for argv in (["info", str(db)], [str(db), "-q"]):
        assert_refused(run_limited(argv, timeout=60), "'messages' is a view, not a table")


def test_db3_query_work_is_bounded(tmp_path: Path) -> None:
    """Every query runs under the sqlite-steps budget (here set tiny to show it bites)."""
    rows = [(1, 10**9 + k * 10**6, b"\0" * 8) for k in range(5000)]
    db = sqlite_bag(tmp_path / "b.db3", rows)
    env = {**os.environ, "FDI_REPLAY_BUDGET": "sqlite-steps=1000"}
    assert_refused(run_limited(["info", str(db)], env=env), "sqlite-steps budget")


@pytest.mark.parametrize("topic_id", ["abc", None], ids=["text", "null"])
def test_db3_topic_id_not_an_integer(tmp_path: Path, topic_id: object) -> None:
    db = sqlite_bag(tmp_path / "b.db3", [(1, 10**9, b"\0")], topic_id=topic_id)
    assert_refused(run_limited(["info", str(db)]), str(db), "topic ids")


# -- 3. linear readers ------------------------------------------------------------------------
class CountingFile:
    """A read-only file that counts the bytes read from it."""

    def __init__(self, path: Path) -> None:
        self.fh = open(path, "rb")  # noqa: SIM115
        self.read_bytes = 0

    def read(self, n: int = -1) -> bytes:
        data = self.fh.read(n)
        self.read_bytes += len(data)
        return data

    def seek(self, pos: int, whence: int = 0) -> int:
        return self.fh.seek(pos, whence)

    def tell(self) -> int:
        return self.fh.tell()

    def close(self) -> None:
        self.fh.close()


def read_all(log: Path) -> tuple[int, int]:
    """(messages, bytes read) of one full pass over an MCAP file."""
    from fdi_replay.io.mcap_format import McapReader

    fh = CountingFile(log)
    reader = McapReader(log, fh=fh)  # type: ignore[arg-type]
    n = sum(int(b.log_ns.shape[0]) for b in reader.batches(set(reader.topics)))
    reader.close()
    return n, fh.read_bytes


def test_unchunked_mcap_with_an_empty_record_after_each_message(tmp_path: Path) -> None:
    """Each block is read once, not once per message: bytes read stay a few times the file."""
    recs = [
        mcap_schema(1, JS_JSON, "jsonschema", b"{}"),
        mcap_channel(1, 1, "/joint_states", "json"),
    ]
    for k in range(20_000):
        t = 10**9 + k * 10**6
        recs.append(mcap_message(1, t, js_json(t, ["joint1", "joint2"], [0.0, 0.0], [0.0, 0.0])))
        recs.append(record(0x80, b""))
    log = write(tmp_path / "sparse.mcap", mcap_file(b"".join(recs)))
    n, read = read_all(log)
    assert n == 20_000
    assert read < 4 * log.stat().st_size  # the opening scan and this pass, not 20 000 blocks
    argv = [str(log), "--command-topic", "/joint_states", "-q"]
    assert_clean(run_limited(argv))


@pytest.mark.slow
def test_unchunked_mcap_with_65k_channels(tmp_path: Path) -> None:
    """A channel record before each of 65 000 messages: info reads the file a few times over."""
    recs = [mcap_schema(1, JS_JSON, "jsonschema", b"{}")]
    for k in range(1, 65_001):
        t = 10**9 + k * 10**6
        recs.append(mcap_channel(k, 1, f"/t{k}", "json"))
        recs.append(mcap_message(k, t, js_json(t, ["joint1"], [0.0])))
    log = write(tmp_path / "channels.mcap", mcap_file(b"".join(recs)))
    n, read = read_all(log)
    assert n == 65_000
    assert read < 4 * log.stat().st_size
    proc = run_limited(["info", str(log), "--json"])
    assert_clean(proc)
    assert proc.returncode == 0
    assert len(json.loads(proc.stdout)["topics"]) == 65_000


# -- 4. one line, never a traceback -----------------------------------------------------------
BAD_MESSAGES = {
    "nested-200k": b"[" * 200_000 + b"]" * 200_000,
    "int-5000-digits": b'{"header": {"stamp": {"sec": ' + b"9" * 5000 + b', "nanosec": 0}}}',
    "sec-1e999": js_json(10**9, ["joint1", "joint2"], [0.0, 0.0], sec=float("inf")).replace(
        b"Infinity", b"1e999"
    ),
    "sec-1e300": js_json(10**9, ["joint1", "joint2"], [0.0, 0.0], sec=1e300),
}


@pytest.mark.parametrize("name", list(BAD_MESSAGES))
def test_a_hostile_json_message_is_skipped_and_reported(tmp_path: Path, name: str) -> None:
    log = write(tmp_path / "j.mcap", json_log(extra={300: BAD_MESSAGES[name]}))
    out = tmp_path / "out"
    proc = run_limited([str(log), "--format", "json", "--out", str(out), "-q"])
    assert_clean(proc)
    assert proc.returncode == 0
    doc = json.loads((out / "j.events.json").read_text())
    kinds = {f["kind"]: f for f in doc["quality"]}
    assert "undecodable" in kinds, sorted(kinds)
    assert kinds["undecodable"]["count"] == 1


def test_metadata_yaml_nested_deeply(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("a: " + "[" * 20_000 + "]" * 20_000 + "\n")
    line = assert_refused(run_limited(["info", str(bag)]), "metadata.yaml")
    assert "[[[" not in line


def sample_table(tmp_path: Path, n: int = 3000) -> tuple[Path, list[list[str]]]:
    """Rows time,q1,q2,u1,u2 of the first 3 s of experiment 1 (as text cells)."""
    from fdi_replay.io import load_signals

    sig = load_signals(MCAP)
    t = (sig.t_ns[:n] - sig.t_ns[0]) * 1e-9
    rows = [[repr(float(t[k])), *map(repr, map(float, sig.q[k])), *map(repr, map(float, sig.u[k]))]
            for k in range(n)]  # fmt: skip
    return tmp_path / "t.csv", rows


def test_csv_with_a_blank_and_a_text_time_cell(tmp_path: Path) -> None:
    """Those two rows are dropped with a finding; the span stays the log's (about 3 s)."""
    path, rows = sample_table(tmp_path)
    rows[1000][0] = ""
    rows[2000][0] = "abc"
    path.write_text("time,q1,q2,u1,u2\n" + "\n".join(",".join(r) for r in rows) + "\n")
    out = tmp_path / "out"
    proc = run_limited([str(path), "--format", "json", "--out", str(out), "-q"])
    assert_clean(proc)
    assert proc.returncode == 0
    doc = json.loads((out / "t.events.json").read_text())
    kinds = {f["kind"]: f for f in doc["quality"]}
    assert kinds["bad_time"]["count"] == 2
    info = run_limited(["info", str(path), "--json"])
    assert_clean(info)
    duration = json.loads(info.stdout)["duration_s"]
    assert 2.9 < duration < 3.1  # 3000 samples at 1 kHz, not -9e9 s


def test_parquet_time_column_of_lists(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    log = tmp_path / "lists.parquet"
    pq.write_table(pa.table({"time": [[0.0], [0.001]], "q1": [0.0, 0.0], "u1": [0.0, 0.0]}), log)
    assert_refused(run_limited(["info", str(log)]), "time", "not numbers")


def test_out_under_a_file_is_one_line(tmp_path: Path) -> None:
    """--out where a folder cannot be made (OSError): one line naming the path."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = run_limited([str(MCAP), "--report", "--out", str(blocker / "sub"), "-q"])
    assert_refused(proc, str(blocker))


@pytest.mark.slow
@pytest.mark.xdist_group("fleet-cluster")  # on conftest's dask_cluster
def test_batch_folder_with_a_symlink_loop(tmp_path: Path, dask_cluster: str) -> None:
    """loop.mcap -> loop.mcap is reported as a failed log; the other log is analysed."""
    folder = tmp_path / "logs"
    folder.mkdir()
    (folder / "loop.mcap").symlink_to("loop.mcap")
    shutil.copy(MCAP, folder / "ok.mcap")
    argv = ["batch", str(folder), "--out", str(tmp_path / "out"), "--scheduler", dask_cluster]
    proc = run_limited(argv, timeout=300)
    assert "Traceback" not in proc.stdout + proc.stderr
    assert "1 analysed" in proc.stdout + proc.stderr
    assert "loop.mcap" in proc.stdout + proc.stderr
    assert (tmp_path / "out" / "summary.html").is_file()


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("a = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
        ("K = " + "9" * 5000 + "\n", "cannot be read"),
        ('[signals]\njoint_map = "x"\n', "joint-map"),
    ],
    ids=["nested", "int-5000-digits", "joint-map-text"],
)
def test_hostile_config(tmp_path: Path, text: str, needle: str) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    assert_refused(run_limited([str(MCAP), "--config", str(cfg), "-q"]), needle)


def test_truth_file_nested_deeply(tmp_path: Path) -> None:
    truth = tmp_path / "t.json"
    truth.write_text("[" * 100_000 + "]" * 100_000)
    assert_refused(run_limited([str(MCAP), "--truth", str(truth), "-q"]), str(truth), "nested")


# -- 6. SIGTERM -------------------------------------------------------------------------------
def start_stalled(tmp_path: Path, log: Path, out: Path, stall: str) -> subprocess.Popen[str]:
    """The CLI on ``log`` in a child that stalls at ``stall`` (reading, or renaming an output)."""
    patch = {
        "reading": "import fdi_replay.io.source as m; m.BaseReader.load_joint_states = slow",
        "rename": "import fdi_replay.atomic as m; m.os.replace = slow",
    }[stall]
    script = textwrap.dedent(
        f"""
        import sys, time
        from fdi_replay.cli import main

        def slow(*args, **kwargs):
            print("started", file=sys.stderr, flush=True)
            time.sleep(60)

        {patch}
        sys.exit(main([{str(log)!r}, "--report", "--out", {str(out)!r}, "-q"]))
        """
    )
    tmp = tmp_path / "tmp"
    tmp.mkdir(exist_ok=True)
    env = {**os.environ, "TMPDIR": str(tmp)}
    return subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env)  # fmt: skip


@pytest.mark.parametrize("stall", ["reading", "rename"])
def test_sigterm_exits_143_and_leaves_nothing_behind(tmp_path: Path, stall: str) -> None:
    """A zstd file-mode bag (decompressed into TMPDIR) killed by SIGTERM while it is being
    read, or while an output waits in its ``.tmp`` file: nothing is left of either."""
    out = tmp_path / "out"
    proc = start_stalled(tmp_path, ROS2, out, stall)
    assert proc.stderr is not None
    assert proc.stderr.readline().strip() == "started"
    if stall == "reading":
        assert any((tmp_path / "tmp").iterdir())  # the decompressed storage file
    else:
        assert list(out.glob(".*.tmp"))  # an output not yet renamed into place
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143
    assert err.strip() == "fdi-replay: terminated"
    assert list((tmp_path / "tmp").iterdir()) == []
    assert not out.exists() or not list(out.glob("*.tmp")) + list(out.glob(".*.tmp"))


# -- 7. leaks ---------------------------------------------------------------------------------
SECRET = "s3cr3t-token-do-not-print"


@pytest.mark.parametrize("which", ["metadata.yaml", "storage"])
def test_bag_files_symlinked_out_of_the_folder_are_refused(tmp_path: Path, which: str) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(ROS2, bag)
    outside = tmp_path / "outside"
    outside.mkdir()
    if which == "metadata.yaml":
        (outside / "secret.yaml").write_text(f"password: [{SECRET}\n")
        (bag / "metadata.yaml").unlink()
        (bag / "metadata.yaml").symlink_to(outside / "secret.yaml")
    else:
        storage = bag / "experiment1_ros2.db3.zstd"
        shutil.move(storage, outside / storage.name)
        storage.symlink_to(outside / storage.name)
    line = assert_refused(run_limited(["info", str(bag)]), "outside the bag folder")
    assert SECRET not in line


def test_yaml_error_does_not_quote_the_file(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text(f"key: [{SECRET}\n  - : :\n")
    line = assert_refused(run_limited(["info", str(bag)]), "metadata.yaml", "line")
    assert SECRET not in line


def test_control_characters_in_names_are_escaped_in_error_lines(tmp_path: Path) -> None:
    """A joint named with a terminal escape is shown escaped, never sent to the terminal."""
    evil = "\x1b]0;pwned\x07\x1b[31mjoint"
    recs = [
        mcap_schema(1, JS_JSON, "jsonschema", b"{}"),
        mcap_channel(1, 1, "/joint_states", "json"),
    ]
    for k in range(400):
        t = 10**9 + k * 10**6
        recs.append(mcap_message(1, t, js_json(t, [evil, "other"], [0.0, 0.0], [0.0, 0.0])))
    log = write(tmp_path / "evil.mcap", mcap_file(mcap_chunk(b"".join(recs))))
    proc = run_limited([str(log), "--command-topic", "/joint_states", "-q"])
    line = assert_refused(proc)
    assert "\x1b" not in proc.stderr and "\x07" not in proc.stderr
    assert "\\x1b" in line  # the name is still there, escaped


def test_csv_with_a_huge_header(tmp_path: Path) -> None:
    """20 000 columns in a CSV header: refused before pandas parses the table."""
    cols = ["time", *(f"c{i}" for i in range(20_000))]
    log = tmp_path / "wide.csv"
    log.write_text(",".join(cols) + "\n" + ",".join(["0"] * len(cols)) + "\n")
    assert_refused(run_limited(["info", str(log)]), "20001 columns", "--budget joints=")
