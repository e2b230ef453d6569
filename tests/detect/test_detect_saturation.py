"""Saturation is typed as saturation under every scheme, with its limit.

The sample log's joint 1 is clipped at ±0.05 N·m from 2.0 to 3.5 s (its truth file).
Inside the event |u| barely varies, so the clipped excess u − 0.05·sign u and a
partial loss c·u fit alike there; what tells them apart is how the event ends: the
residual returns to zero where |u| falls below the limit while u goes on, which a
saturation predicts and a partial loss does not.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fdi_replay.config import Settings
from fdi_replay.pipeline import analyze_log


@pytest.fixture(scope="module")
def log(samples_dir: Path) -> Path:
    return samples_dir / "saturation_joint1.mcap"


@pytest.fixture(scope="module")
def outcomes(log: Path):  # type: ignore[no-untyped-def]
    result = analyze_log(log, Settings(scheme=("nominal", "adaptive", "adapt-detect")))
    return {o.scheme: o for o in result.outcomes}


@pytest.mark.parametrize("scheme", ["nominal", "adaptive", "adapt-detect"])
def test_saturation_typed_with_its_limit(outcomes, log: Path, scheme: str) -> None:  # type: ignore[no-untyped-def]
    truth = json.loads(log.with_name("saturation_joint1.truth.json").read_text())
    (fault,) = truth["faults"]
    limit = fault["params"]["limit"]
    faults = [
        e for e in outcomes[scheme].detection.events
        if e.level == "fault" and fault["start_s"] <= e.start_s <= fault["end_s"]
    ]  # fmt: skip
    assert faults, f"{scheme}: no fault event in the saturation window"
    first = faults[0]
    assert first.kind == "saturation", (scheme, first.kind, first.fit)
    assert first.fit["r2"] >= 0.5
    assert first.fit["saturation"] == pytest.approx(limit, rel=0.2)
