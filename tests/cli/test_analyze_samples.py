"""The paper's experiments on the committed sample logs (realistic sensors).

Skipped where ``sample_logs/`` has not been generated. Each asserts what the paper
shows for the nominal scheme with the exact model: every fault found on its own
joint (the residuals are decoupled, (5)), of the right type, soon after its start
(a first-order lag with 1/K = 20 ms reaches half a 0.05 N·m fault in 14 ms), and
the concurrent faults reported as two events.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from fdi_replay.config import Settings
from fdi_replay.pipeline import analyze_log

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _log(name: str) -> Path:
    path = SAMPLES / name
    if not path.exists():
        pytest.skip(f"{path} not generated (python -m fdi_replay.sim.samples sample_logs/)")
    return path


@pytest.mark.parametrize("name", ["experiment1.mcap", "experiment2.mcap", "experiment1_ros1.bag"])
def test_nominal_scheme_detects_and_isolates_every_fault(name: str) -> None:
    res = analyze_log(_log(name), Settings(scheme=("nominal",), quiet=True))
    assert res.truth is not None
    (o,) = res.outcomes
    faults = o.fault_events
    for true in res.truth.faults:
        hits = [
            e
            for e in faults
            if e.joint == true.joint and e.start_s <= true.end_s and e.end_s >= true.start_s
        ]
        assert hits, f"{true.joint} {true.kind} fault at {true.start_s} s missed"
        first = min(hits, key=lambda e: e.start_s)
        assert first.start_s - true.start_s < 0.05
        assert first.kind == true.kind
    # the concurrent faults are two events, one per joint
    a, b = res.truth.faults
    lo, hi = max(a.start_s, b.start_s), min(a.end_s, b.end_s)
    overlapping = {e.joint for e in faults if e.start_s < hi and e.end_s > lo}
    assert overlapping == {a.joint, b.joint}
    # no false alarm after the first second (an event must overlap a true fault of its
    # joint, allowing the residual's decay after the fault ends: 5/K = 0.1 s)
    for e in faults:
        if e.start_s <= 1.0:
            continue
        assert any(
            f.joint == e.joint and e.start_s <= f.end_s + 0.1 and e.end_s >= f.start_s
            for f in res.truth.faults
        ), f"false alarm on {e.joint} at {e.start_s:.3f} s"
