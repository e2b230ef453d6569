"""Indented JSON with one line per record: the same value back, strict unless asked."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path

import pytest

from fdi_replay.jsontext import RawJSON, pretty_json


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


def test_jsonable_makes_plain_json_types_at_every_depth() -> None:
    from pathlib import Path

    import numpy as np

    from fdi_replay.report.events_json import jsonable

    value = {
        "f": 1.5, "nan": math.nan, "inf": -math.inf, "i": 3, "b": True, "s": "x", "none": None,
        "np": [np.float64(0.25), np.int64(7), np.bool_(False), np.float32(math.inf)],
        "arr": np.array([[1.0, math.nan], [2.0, 3.0]]),
        "tuple": (1, (2.0, math.nan)), "set": {4},
        "fit": {"r2": math.nan, "rms_bias": 0.1, 2: "int key", "path": Path("/a/b")},
        "rows": [{"x": math.inf}, [math.nan, "y"]],
    }  # fmt: skip
    assert jsonable(value) == {
        "f": 1.5, "nan": None, "inf": None, "i": 3, "b": True, "s": "x", "none": None,
        "np": [0.25, 7, False, None],
        "arr": [[1.0, None], [2.0, 3.0]],
        "tuple": [1, [2.0, None]], "set": [4],
        "fit": {"r2": None, "rms_bias": 0.1, "2": "int key", "path": "/a/b"},
        "rows": [{"x": None}, [None, "y"]],
    }  # fmt: skip
    plain = jsonable(value)
    assert type(plain["np"][1]) is int and type(plain["np"][0]) is float
    assert type(plain["np"][2]) is bool
    json.dumps(plain, allow_nan=False)  # strict JSON


def test_a_raw_record_is_written_as_it_is_on_its_own_line() -> None:
    record = RawJSON('{"joint": "j1", "peak": 0.5}')
    doc = {"events": [record, record], "n": 2}
    text = pretty_json(doc)
    assert text.count("\n    " + record) == 2  # each record on a line of its own
    assert json.loads(text) == {"events": [{"joint": "j1", "peak": 0.5}] * 2, "n": 2}


def test_parts_written_a_batch_at_a_time_are_the_whole_text(tmp_path: Path) -> None:
    from fdi_replay.atomic import atomic_write_parts
    from fdi_replay.jsontext import pretty_json_parts

    records = [{"joint": "gelenk\u00e4", "k": k, "x": k / 7} for k in range(5000)]
    doc = {"events": records, "by_scheme": {"nominal": {"events": records}}}
    assert "".join(pretty_json_parts(doc)) == pretty_json(doc)
    target = tmp_path / "events.json"
    target.write_text("the user's old file")
    # batches far smaller than the text: many writes, the same bytes as one
    atomic_write_parts(target, pretty_json_parts(doc), batch=4096)
    assert target.read_bytes() == pretty_json(doc).encode("utf-8")
    assert [p.name for p in tmp_path.iterdir()] == ["events.json"]  # no temporary left


def test_a_failed_parts_write_leaves_the_old_file(tmp_path: Path) -> None:
    from fdi_replay.atomic import atomic_write_parts

    target = tmp_path / "events.json"
    target.write_text("the user's old file")

    def parts() -> Iterator[str]:
        yield "x" * 5000
        raise RuntimeError("stopped half way")

    with pytest.raises(RuntimeError):
        atomic_write_parts(target, parts(), batch=1024)
    assert target.read_text() == "the user's old file"
    assert [p.name for p in tmp_path.iterdir()] == ["events.json"]
