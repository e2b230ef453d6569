"""Logs recorded elsewhere (../shared/realdata): every bag opens with ``info`` or fails cleanly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fdi_replay.cli import main
from fdi_replay.errors import LogReadError
from fdi_replay.io import SignalOptions, load_signals, open_log

REAL = Path(__file__).parents[2] / ".." / "shared" / "realdata"
pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason="../shared/realdata is absent")

UNUSABLE = {"empty-file.bag": "empty", "no-messages.bag": "no messages"}


def ros1_bags() -> list[Path]:
    return sorted((REAL / "ros1").glob("*.bag")) if REAL.is_dir() else []


def ros2_folders() -> list[Path]:
    if not REAL.is_dir():
        return []
    return sorted(p.parent for p in (REAL / "ros2").glob("*/*/metadata.yaml"))


@pytest.mark.parametrize("bag", ros1_bags() + ros2_folders(), ids=lambda p: p.name)
def test_info_opens_every_real_log(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["info", str(bag)])
    out, err = capsys.readouterr()
    if bag.name in UNUSABLE:
        assert rc == 2
        line = err.strip()
        assert "\n" not in line and UNUSABLE[bag.name] in line and "Traceback" not in line
        return
    assert rc == 0, err
    assert "format:" in out and "topics (" in out
    with open_log(bag) as r:
        for name, info in r.topics.items():
            assert name in out
            assert info.count >= 0


def test_every_ros2_folder_counts_match_metadata() -> None:
    import yaml

    for folder in ros2_folders():
        meta = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        with open_log(folder) as r:
            for t in meta["topics_with_message_count"]:
                assert r.topics[t["topic_metadata"]["name"]].count == t["message_count"]


@pytest.mark.parametrize(
    ("name", "topic", "n_joints", "first"),
    [
        ("panda_joint_states.bag", "/joint_states", 9, "panda_joint1"),
        ("fetch_calibration_poses.bag", "calibration_joint_states", 15, "base_l_wheel_joint"),
        ("pr2_joint_states_indexed_bz2.bag", "joint_states", 42, "fl_caster_rotation_joint"),
    ],
)
def test_real_joint_bags_show_their_joints(
    name: str, topic: str, n_joints: int, first: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = REAL / "ros1" / name
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("positions:"))
    assert topic in line and first in line
    assert len(line.split("joints:")[1].split(",")) == n_joints
    # bulk decode (fast path) equals the generic decoder, old roslib/Header included
    with open_log(path) as r:
        fast = r.load_joint_states([topic])[topic]
        slow = r.load_joint_states([topic], fast=False)[topic]
    assert fast.n_fast == fast.n and len(fast.names) == n_joints
    for f in fast.values:
        np.testing.assert_array_equal(fast.values[f], slow.values[f])
    np.testing.assert_array_equal(fast.header_ns, slow.header_ns)


def test_panda_loads_with_efforts_as_commands() -> None:
    path = REAL / "ros1" / "panda_joint_states.bag"
    opts = SignalOptions(command_topic="/joint_states", max_gap_s=0.2)
    sig = load_signals(path, opts)
    assert len(sig.joint_names) == 9 and sig.n_samples > 900
    assert 25 < float(sig.meta["rate_hz"]) < 35  # type: ignore[arg-type]
    assert np.isfinite(sig.u).all()


@pytest.mark.parametrize(
    "name",
    [
        "perturbed_experiment01.csv",
        "perturbed_experiment05.csv",
        "unperturbed_ilqr_experiment02.csv",
    ],
)
def test_dfki_csv_positions_and_commands(name: str) -> None:
    path = REAL / "dfki_pendubot" / name
    table = pd.read_csv(path)
    sig = load_signals(path, SignalOptions(max_gap_s=0.05))
    assert sig.joint_names == ("joint1", "joint2")
    t = np.round(table["time"].to_numpy() * 1e9).astype(np.int64)
    rows = np.searchsorted(t, sig.t_ns)
    np.testing.assert_array_equal(sig.q[:, 0], table["pos_meas1"].to_numpy()[rows])
    np.testing.assert_array_equal(sig.q[:, 1], table["pos_meas2"].to_numpy()[rows])
    np.testing.assert_array_equal(sig.u[:, 0], table["tau_con1"].to_numpy()[rows])
    np.testing.assert_array_equal(sig.u[:, 1], table["tau_con2"].to_numpy()[rows])
    assert any(q.kind == "rate" for q in sig.quality)


def test_dfki_csv_explicit_columns() -> None:
    path = REAL / "dfki_pendubot" / "unperturbed_ilqr_experiment02.csv"
    opts = SignalOptions(
        joints=("shoulder", "elbow"),
        time_column="time",
        position_columns=("pos_filt1", "pos_filt2"),
        command_columns=("tau_meas1", "tau_meas2"),
    )
    sig = load_signals(path, opts)
    table = pd.read_csv(path)
    np.testing.assert_array_equal(sig.q[:, 1], table["pos_filt2"].to_numpy()[: sig.n_samples])
    assert sig.joint_names == ("shoulder", "elbow")


def test_unusable_real_bags_raise_log_read_error() -> None:
    for name in UNUSABLE:
        with pytest.raises(LogReadError):
            open_log(REAL / "ros1" / name)
