"""``events.json`` written with each event's line made where it is written (a long log's
many events) is the text written with the lines made once and held."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fdi_replay.config import Settings
from fdi_replay.pipeline import analyze_log
from fdi_replay.report.events_json import dumps, dumps_parts, events_document

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


@pytest.mark.parametrize("name", ["intermittent.mcap", "experiment1_ros1.bag"])
def test_lazy_lines_give_the_same_text(name: str) -> None:
    result = analyze_log(
        SAMPLES / name, Settings(scheme=("nominal", "adaptive", "adapt-detect"), quiet=True)
    )
    data = result.report_input()
    n = sum(len(o.detection.events) for o in data.outcomes)
    assert n > 0
    held = "".join(dumps_parts(data, lazy_from=n + 1))
    lazy = "".join(dumps_parts(data, lazy_from=n))
    assert lazy == held == dumps(data)
    assert json.loads(lazy) == json.loads(json.dumps(events_document(data)))
