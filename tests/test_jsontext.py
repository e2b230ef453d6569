"""Indented JSON with one line per record: the same value back, strict unless asked."""

from __future__ import annotations

import json
import math

import pytest

from fdi_replay.jsontext import pretty_json


def test_records_one_per_line_and_the_value_round_trips() -> None:
    records = [{"name": f"/t{k}", "count": k, "rate_hz": k / 3} for k in range(1000)]
    doc = {"path": "x.mcap", "topics": records, "quality": [], "notes": ["a", "b"]}
    text = pretty_json(doc)
    assert json.loads(text) == doc
    lines = text.splitlines()
    # the outline on its own lines, each record on exactly one
    assert lines[0] == "{" and lines[-1] == "}"
    assert sum(line.lstrip().startswith('{"name": ') for line in lines) == len(records)
    assert '  "notes": ["a", "b"]' in lines  # a list of scalars stays on one line


def test_one_dict_listed_twice_is_written_twice() -> None:
    event = {"joint": "joint1", "peak": 0.5}
    doc = {"events": [event], "by_scheme": {"nominal": {"events": [event]}}}
    assert json.loads(pretty_json(doc)) == doc


def test_nan_is_refused_unless_allowed_and_ascii_on_request() -> None:
    with pytest.raises(ValueError):
        pretty_json({"x": [math.nan]})
    assert "NaN" in pretty_json({"x": [math.nan]}, allow_nan=True)
    assert pretty_json({"j": "gelenk\u00e4"}, ensure_ascii=True) == '{"j": "gelenk\\u00e4"}'
    assert "\u00e4" in pretty_json({"j": "gelenk\u00e4"})
