"""Topic choice (defaults, the obvious topic, ambiguity), Parquet tables and ``info --json``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from logfixtures import JS, F64Array, write_mcap

from fdi_replay.cli import main
from fdi_replay.errors import TopicError
from fdi_replay.io import SignalOptions, detect_format, load_signals

T0 = 2_000_000_000_000_000_000


def arm_log(path: Path, extra_state_topic: bool = False) -> Path:
    pos: list[JS | F64Array] = [
        JS(T0 + k * 10**6, ("j1", "j2"), position=(0.1 * k, 0.2 * k), stamp_ns=T0 + k * 10**6)
        for k in range(30)
    ]
    cmd: list[JS | F64Array] = [F64Array(T0 + k * 10**6, (float(k), -float(k))) for k in range(30)]
    topics = {"/arm/joint_states": pos, "/arm/effort_controller/commands": cmd}
    if extra_state_topic:
        topics["/gripper/joint_states"] = list(pos)
    return write_mcap(path, topics)


def test_obvious_topics_are_picked_and_said(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    notes: list[str] = []
    sig = load_signals(arm_log(tmp_path / "x.mcap"), on_note=notes.append)
    assert capsys.readouterr().err == ""  # the library prints nothing; the caller does
    assert any("using /arm/joint_states as positions" in n for n in notes)
    assert any(
        "using /arm/effort_controller/commands.data as commanded torques" in n for n in notes
    )
    assert sorted(notes) == sorted(q.message for q in sig.quality if q.kind == "topic_choice")
    assert sig.joint_names == ("j1", "j2")
    np.testing.assert_array_equal(sig.u[:, 0], np.arange(30.0))
    assert sig.meta["command_topic"] == "/arm/effort_controller/commands.data"


def test_ambiguous_positions_list_the_candidates(tmp_path: Path) -> None:
    path = arm_log(tmp_path / "x.mcap", extra_state_topic=True)
    with pytest.raises(TopicError, match=r"/arm/joint_states, /gripper/joint_states"):
        load_signals(path)
    sig = load_signals(path, SignalOptions(position_topic="/gripper/joint_states"))
    assert sig.n_samples == 30


def test_parquet_table(tmp_path: Path) -> None:
    t = np.arange(200) * 2e-3
    df = pd.DataFrame(
        {
            "time": t,
            "pos_meas1": np.sin(t),
            "pos_meas2": np.cos(t),
            "tau_con1": 0.1 * t,
            "tau_con2": -0.1 * t,
        }
    )
    path = tmp_path / "run.data"  # the suffix says nothing; the content does
    df.to_parquet(path)
    assert detect_format(path) == "parquet"
    sig = load_signals(path)
    np.testing.assert_array_equal(sig.q[:, 0], np.sin(t))
    np.testing.assert_array_equal(sig.u[:, 1], -0.1 * t)
    assert sig.meta["format"] == "parquet"


def test_info_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = arm_log(tmp_path / "x.mcap")
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "mcap"
    assert info["positions"] == {"topic": "/arm/joint_states", "joints": ["j1", "j2"]}
    assert info["commands"]["topic"] == "/arm/effort_controller/commands.data"
    counts = {t["name"]: t["count"] for t in info["topics"]}
    assert counts == {"/arm/joint_states": 30, "/arm/effort_controller/commands": 30}
    assert info["duration_s"] == pytest.approx(0.029)


def test_info_escapes_control_characters(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pos: list[JS | F64Array] = [
        JS(T0 + k * 10**6, ("j1\x1b[31m", "j2"), position=(0.0, 0.0)) for k in range(5)
    ]
    path = write_mcap(tmp_path / "x.mcap", {"/joint_states": pos})
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "j1\\x1b[31m" in out
