"""Reading a log never creates or changes anything beside it.

A WAL-mode sqlite3 bag opened with ``mode=ro`` alone gets ``-shm``/``-wal`` files
created next to it; the reader must not do that, and ``info``, an analysis and a
batch must leave every real log's folder exactly as it was (names and bytes).
"""

from __future__ import annotations

import hashlib
import shutil
import sqlite3
from pathlib import Path

import pytest

from fdi_replay.cli import main
from fdi_replay.io.ros2 import SqliteReader

#: ``../shared/realdata`` beside the project checkout
REALDATA = Path(__file__).resolve().parents[3] / "shared" / "realdata"


def _snapshot(root: Path) -> dict[str, str]:
    """Relative path → SHA-256 (``dir`` for folders) of everything under ``root``."""
    out: dict[str, str] = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        out[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _rosbag2_db(path: Path, rows: int, *, keep_open: bool = False) -> sqlite3.Connection | None:
    """A minimal rosbag2 sqlite3 file in WAL mode with ``rows`` messages on /chatter."""
    db = sqlite3.connect(path)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA wal_autocheckpoint=0")
    db.execute(
        "CREATE TABLE topics (id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
        "serialization_format TEXT, offered_qos_profiles TEXT)"
    )
    db.execute(
        "CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, "
        "timestamp INTEGER, data BLOB)"
    )
    db.execute("INSERT INTO topics VALUES (1, '/chatter', 'std_msgs/msg/String', 'cdr', '')")
    db.executemany(
        "INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)",
        [(1_000_000 * (k + 1), b"\x00\x01\x00\x00" + bytes(8)) for k in range(rows)],
    )
    db.commit()
    if keep_open:
        return db
    db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    db.close()
    return None


def _read_all(path: Path) -> int:
    reader = SqliteReader(path)
    try:
        return sum(int(b.log_ns.shape[0]) for b in reader.batches({"/chatter"}))
    finally:
        reader.close()


def test_wal_mode_bag_is_read_without_side_files(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    _rosbag2_db(src / "bag.db3", 5)
    bag = tmp_path / "bag"
    bag.mkdir()
    shutil.copy(src / "bag.db3", bag / "bag.db3")
    (bag / "bag.db3").chmod(0o444)
    with open(bag / "bag.db3", "rb") as fh:
        assert fh.read(20)[18:20] == b"\x02\x02"  # the header says WAL mode
    before = _snapshot(bag)
    assert _read_all(bag / "bag.db3") == 5
    assert _snapshot(bag) == before  # no bag.db3-shm, no bag.db3-wal


def test_messages_only_in_the_wal_are_read_from_a_private_copy(tmp_path: Path) -> None:
    live = tmp_path / "live"
    live.mkdir()
    db = _rosbag2_db(live / "bag.db3", 7, keep_open=True)  # a recorder that never checkpointed
    assert db is not None
    try:
        bag = tmp_path / "bag"
        bag.mkdir()
        for name in ("bag.db3", "bag.db3-wal"):
            shutil.copy(live / name, bag / name)
    finally:
        db.close()
    assert (bag / "bag.db3-wal").stat().st_size > 0
    before = _snapshot(bag)
    assert _read_all(bag / "bag.db3") == 7  # the rows live in the WAL only
    assert _snapshot(bag) == before


def _realdata_logs() -> list[Path]:
    logs = sorted((REALDATA / "ros1").glob("*.bag"))
    logs += sorted(p.parent for p in (REALDATA / "ros2").glob("*/*/metadata.yaml"))
    logs += sorted((REALDATA / "ros2").glob("*/*/*.db3"))  # a bare storage file, too
    logs += sorted((REALDATA / "dfki_pendubot").glob("*.csv"))
    return logs


@pytest.mark.slow
@pytest.mark.skipif(not REALDATA.is_dir(), reason="the shared realdata folder is absent")
@pytest.mark.xdist_group("fleet-cluster")  # the batch runs on conftest's dask_cluster
def test_info_analysis_and_batch_leave_every_real_log_unchanged(
    tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    logs = _realdata_logs()
    assert len(logs) >= 20  # ROS 1 bags, ROS 2 folders (sqlite3 and mcap), bare .db3, CSVs
    assert (REALDATA / "ros2/talker_db3/talker/talker.db3-shm").is_file()  # shipped so
    before = _snapshot(REALDATA)
    for log in logs:
        rc = main(["info", str(log)])
        assert rc in (0, 2), log
        # most of these logs hold no joints: the analysis stops with exit 2 after reading
        rc = main([str(log), "-q", "--out", str(tmp_path / "single"), "--format", "json"])
        assert rc in (0, 2), log
    assert _snapshot(REALDATA) == before
    pytest.importorskip("distributed")
    scheduler = request.getfixturevalue("dask_cluster")
    csvs = sorted(str(p) for p in (REALDATA / "dfki_pendubot").glob("*.csv"))
    inputs = [str(REALDATA / "ros1"), str(REALDATA / "ros2"), *csvs]
    # events.json only: the reports are drawn from what was read, and reading is the point here
    batch = ["batch", *inputs, "-q", "--out", str(tmp_path / "batch"), "--scheduler", scheduler]
    rc = main([*batch, "--format", "json"])
    assert rc in (0, 1)  # logs without joints fail; the batch finishes
    assert (tmp_path / "batch" / "summary.json").is_file()
    assert _snapshot(REALDATA) == before


def test_simulate_refuses_an_existing_output_unless_forced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.mcap"
    out.write_bytes(b"the user's own log")
    rc = main(["simulate", "experiment1", "-o", str(out), "--duration", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "--force" in err and str(out) in err and "Traceback" not in err
    assert out.read_bytes() == b"the user's own log"
    assert not (tmp_path / "run.truth.json").exists()
    # an existing truth file alone is refused too (it would be overwritten)
    fresh = tmp_path / "fresh.mcap"
    (tmp_path / "fresh.truth.json").write_text("{}")
    assert main(["simulate", "experiment1", "-o", str(fresh), "--duration", "1"]) == 2
    assert not fresh.exists()
    assert main(["simulate", "experiment1", "-o", str(out), "--duration", "1", "--force"]) == 0
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert (tmp_path / "run.truth.json").is_file()
