"""Every bundled sample log: fast and generic decoding agree; ``info`` describes it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdi_replay.cli import main
from fdi_replay.io import open_log

SAMPLES = Path(__file__).parents[2] / "sample_logs"


def sample_logs() -> list[Path]:
    if not SAMPLES.is_dir():
        return []
    return sorted(
        p
        for p in SAMPLES.iterdir()
        if p.suffix in (".mcap", ".bag") or (p / "metadata.yaml").is_file()
    )


#: one sample log per byte layout (container, message encoding, joints); the other
#: sample logs repeat one of these layouts with other values, which the generic decoder
#: reads the same way (the test below holds this list to the folder)
ONE_PER_LAYOUT = [
    "experiment1.mcap", "experiment1_ros1.bag", "experiment1_ros2", "experiment1_ros2mcap",
    "panda_faults.mcap",
]  # fmt: skip


def _layout(log: Path) -> tuple[str, str, int]:
    with open_log(log) as r:
        enc = r.topics["/joint_states"].encoding
        names = r.load_joint_states(["/joint_states"])["/joint_states"].names
        return r.format, enc, len(names)


@pytest.mark.skipif(not sample_logs(), reason="no sample_logs/ in this checkout")
@pytest.mark.parametrize("name", ONE_PER_LAYOUT)
def test_sample_log_fast_equals_generic(name: str) -> None:
    log = SAMPLES / name
    with open_log(log) as r:
        js = [t for t, i in r.topics.items() if i.msgtype.endswith("JointState") and i.count]
        assert js
        fast = r.load_joint_states(js)
        slow = r.load_joint_states(js, fast=False)
    for t in js:
        assert fast[t].n_fast == fast[t].n  # the simulator writes one layout per topic
        assert fast[t].names == slow[t].names
        np.testing.assert_array_equal(fast[t].log_ns, slow[t].log_ns)
        np.testing.assert_array_equal(fast[t].header_ns, slow[t].header_ns)
        for f in fast[t].values:
            np.testing.assert_array_equal(fast[t].values[f], slow[t].values[f])


def test_every_sample_log_layout_is_compared() -> None:
    if not sample_logs():
        pytest.skip("no sample_logs/ in this checkout")
    compared = {_layout(SAMPLES / name) for name in ONE_PER_LAYOUT}
    for log in sample_logs():
        assert _layout(log) in compared, f"{log.name}: a layout the comparison leaves out"


@pytest.mark.skipif(not sample_logs(), reason="no sample_logs/ in this checkout")
@pytest.mark.parametrize("log", sample_logs(), ids=lambda p: p.name)
def test_info_reads_every_sample_log(log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(log)]) == 0
    assert "positions: " in capsys.readouterr().out
