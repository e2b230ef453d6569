"""events.json, PNG files, CSV/Parquet/MCAP exports, and atomic writes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fdi_replay.errors import UsageError
from fdi_replay.report import export_timeseries, parse_formats, write_reports
from fdi_replay.report.events_json import events_document
from fdi_replay.report.synthetic import synthetic_input
from fdi_replay.results import ResidualResult, SchemeOutcome


def test_formats_combine_and_names_follow_the_log_stem(tmp_path: Path) -> None:
    written = write_reports(synthetic_input(), tmp_path, ["html", "png", "json"])
    names = sorted(p.name for p in written)
    assert "synthetic.html" in names and "synthetic.events.json" in names
    pngs = [n for n in names if n.endswith(".png")]
    assert "synthetic.residuals-adapt-detect.png" in pngs and len(pngs) == 7
    assert "synthetic.timeline.png" in pngs
    assert "synthetic.closeups-adapt-detect.png" in pngs
    assert all(p.parent == tmp_path for p in written)


def test_parse_formats() -> None:
    assert parse_formats("html, PNG,json,html") == ("html", "png", "json")
    with pytest.raises(UsageError, match="unknown format 'pdf'"):
        parse_formats("html,pdf")


def test_events_json_shape(tmp_path: Path) -> None:
    data = synthetic_input()
    (path,) = write_reports(data, tmp_path, ["json"])
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc["log"] == "synthetic.mcap"
    assert doc["scheme"] == "adapt-detect"
    assert doc["joints"] == ["joint1", "joint2"]
    expected = [e.to_dict() for e in data.outcomes[0].detection.events]
    assert doc["events"] == expected
    assert doc["events"][0]["type"] == "bias" and doc["events"][0]["joint"] == "joint1"
    assert doc["metrics"]["false_alarms"]["count"] == 0
    assert doc["settings"]["K"] == 50.0
    assert doc["truth"]["faults"][0]["start_s"] == 3.0
    assert isinstance(doc["quality"], list)


def test_events_json_puts_one_record_on_each_line(tmp_path: Path) -> None:
    data = synthetic_input()
    (path,) = write_reports(data, tmp_path, ["json"])
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    events = data.outcomes[0].detection.events
    assert events
    # each event is one line of its own, which parses alone to the event's dict
    for e in events:
        expected = json.loads(json.dumps(e.to_dict()))
        hits = [ln for ln in lines if ln.strip().rstrip(",").startswith('{"joint"')]
        assert any(json.loads(ln.strip().rstrip(",")) == expected for ln in hits)
    # the whole text is the document itself, as the standard encoder writes it
    assert json.loads(text) == json.loads(json.dumps(events_document(data)))
    assert lines[0] == "{" and lines[-1] == "}" and text.endswith("}\n")
    assert lines[1].startswith('  "log": ')


def test_events_json_is_strict_json_and_tags_schemes(tmp_path: Path) -> None:
    data = synthetic_input()
    first = data.outcomes[0]
    nominal = ResidualResult(
        scheme="nominal",
        t_s=first.result.t_s,
        r=np.full_like(first.result.r, np.nan),
        joint_names=first.result.joint_names,
    )
    assert first.metrics is not None
    summary = replace(first.metrics.summary, mean_confirm_delay_s=float("nan"))
    metrics = replace(first.metrics, summary=summary)
    data.outcomes.append(SchemeOutcome(nominal, first.detection, metrics))
    (path,) = write_reports(data, tmp_path, ["json"])
    text = path.read_text(encoding="utf-8")
    assert "NaN" not in text
    doc = json.loads(text)
    assert doc["scheme"] == "all"
    assert doc["schemes"] == ["adapt-detect", "nominal"]
    assert doc["metrics"]["nominal"]["summary"]["mean_confirm_delay_s"] is None
    assert len(doc["by_scheme"]["nominal"]["events"]) == 2


def test_an_event_is_the_same_line_in_events_and_by_scheme(tmp_path: Path) -> None:
    """Each event is written twice (the time-ordered list and its scheme's entry) from
    one plain dict: the same text both times, a NaN in its fit null in both."""
    data = synthetic_input()
    event = data.outcomes[0].detection.events[0]
    event.fit["rms_tail"] = float("nan")
    (path,) = write_reports(data, tmp_path, ["json"])
    text = path.read_text(encoding="utf-8")
    doc = json.loads(text)
    scheme = data.outcomes[0].scheme
    assert doc["events"][0]["fit"]["rms_tail"] is None
    assert doc["by_scheme"][scheme]["events"][0] == doc["events"][0]
    line = json.dumps(doc["events"][0], ensure_ascii=False, separators=(", ", ": "))
    assert text.count(line) == 2


def test_each_event_is_its_to_dict_made_plain(tmp_path: Path) -> None:
    """The events are made plain in one pass: the same dicts as ``jsonable`` of
    ``Event.to_dict()`` (keys in its order, ``type`` last), NaN and ±inf null, NumPy
    numbers plain, an empty scheme filled in with the outcome's."""
    from fdi_replay.report.events_json import jsonable

    data = synthetic_input()
    events = data.outcomes[0].detection.events
    events[0] = replace(events[0], peak=float("inf"), scheme="", start_ns=np.int64(5))
    events[0].fit.update(rms_tail=float("nan"), n=np.float64(3.0), flag=np.bool_(True))
    doc = events_document(data)
    scheme = data.outcomes[0].scheme
    expected = []
    for e in events:
        d = jsonable(e.to_dict())
        d["scheme"] = d["scheme"] or scheme
        expected.append(d)
    got = doc["by_scheme"][scheme]["events"]
    assert got == expected
    assert [list(d) for d in got] == [list(d) for d in expected]
    assert got[0]["peak"] is None and got[0]["fit"]["rms_tail"] is None
    assert type(got[0]["start_ns"]) is int and got[0]["fit"]["flag"] is True
    assert list(got[0])[-1] == "type" and got[0]["scheme"] == scheme


@pytest.mark.parametrize(
    "odd",
    ["plain", "nan", "inf", "numpy-int", "numpy-float", "joint named NaN", "empty scheme"],
)
def test_events_json_text_is_the_document_written_out(odd: str) -> None:
    """``dumps`` encodes each plain event's line straight from its values: the text is
    exactly that of the document ``events_document`` makes, also for an event that has
    to be made plain first (a NaN, ±inf, a NumPy number) or whose text merely holds
    "NaN" (a joint of that name)."""
    from fdi_replay.jsontext import pretty_json
    from fdi_replay.report.events_json import dumps

    data = synthetic_input()
    events = data.outcomes[0].detection.events
    change: dict[str, object] = {
        "plain": {},
        "nan": {"mean": float("nan")},
        "inf": {"peak": -float("inf")},
        "numpy-int": {"start_ns": np.int64(5)},
        "numpy-float": {"peak": np.float64(0.125)},
        "joint named NaN": {"joint": "NaN-Infinity"},
        "empty scheme": {"scheme": ""},
    }[odd]
    events[0] = replace(events[0], **change)  # type: ignore[arg-type]
    text = dumps(data)
    assert text == pretty_json(events_document(data)) + "\n"

    def refuse(token: str) -> None:
        raise AssertionError(f"{token} in events.json")

    json.loads(text, parse_constant=refuse)  # strict JSON: no NaN or Infinity token


def test_csv_and_parquet_columns(tmp_path: Path) -> None:
    data = synthetic_input(duration_s=1.0)
    for name in ("ts.csv", "ts.parquet"):
        path = export_timeseries(data, tmp_path / name)
        df = pd.read_csv(path) if name.endswith(".csv") else pd.read_parquet(path)
        cols = list(df.columns)
        assert cols[:2] == ["t_s", "t_ns"]
        for j in ("joint1", "joint2"):
            for prefix in ("q_", "qd_", "u_", "r_", "h_", "hw_"):
                assert f"{prefix}{j}" in cols
        assert {"theta_joint1_a4", "theta_joint1_a5", "theta_joint2_a5"} <= set(cols)
        assert len(df) == data.signals.n_samples
        np.testing.assert_allclose(df["u_joint1"], data.signals.u[:, 0], rtol=1e-8, atol=1e-12)
        assert df["t_ns"].iloc[-1] == data.signals.t_ns[-1]


def test_export_rejects_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match=r"\.csv, \.parquet, \.mcap"):
        export_timeseries(synthetic_input(duration_s=0.1), tmp_path / "x.xlsx")


def test_mcap_export_reads_back_with_json_schemas(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    data = synthetic_input(duration_s=0.2)
    path = export_timeseries(data, tmp_path / "res.mcap")
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: c for c in summary.channels.values()}
        assert {
            "/fdi_replay/joint_states",
            "/fdi_replay/adapt-detect/residual",
            "/fdi_replay/adapt-detect/theta",
            "/fdi_replay/adapt-detect/events",
        } <= set(topics)
        for ch in topics.values():
            assert ch.message_encoding == "json"
            assert summary.schemas[ch.schema_id].encoding == "jsonschema"
            json.loads(summary.schemas[ch.schema_id].data)
        residuals = []
        for _schema, _channel, message in reader.iter_messages(
            topics=["/fdi_replay/adapt-detect/residual"]
        ):
            residuals.append((message.log_time, json.loads(message.data)))
    n = data.signals.n_samples
    assert len(residuals) == n
    stamps = [s for s, _ in residuals]
    assert stamps == [int(x) for x in data.signals.t_ns]  # aligned with the log's own clock
    last = residuals[-1][1]
    assert last["name"] == ["joint1", "joint2"]
    assert last["r"][0] == pytest.approx(float(data.outcomes[0].result.r[-1, 0]))
    assert last["joints"]["joint2"]["threshold_fault"] == pytest.approx(0.02)


def test_log_provided_names_stay_inside_the_output_folder(tmp_path: Path) -> None:
    data = synthetic_input(log_name="../../escape")
    out = tmp_path / "a" / "b"
    written = write_reports(data, out, ["html", "json"])
    for p in written:
        assert p.resolve().parent == out.resolve()
    assert not list(tmp_path.glob("escape*"))


def test_failure_mid_write_keeps_the_earlier_report(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fdi_replay import atomic

    data = synthetic_input(duration_s=5.0)
    (page,) = write_reports(data, tmp_path, ["html"])
    before = page.read_bytes()
    assert b"<tr><td>joint1</td><td>fault</td>" in before

    def half_then_fail(fh, payload: bytes) -> None:  # type: ignore[no-untyped-def]
        fh.write(payload[: len(payload) // 2])
        fh.flush()
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic, "_write_sync", half_then_fail)
    data.outcomes[0].detection.events.clear()
    with pytest.raises(KeyboardInterrupt):
        write_reports(data, tmp_path, ["html"])
    assert page.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["synthetic.html"]  # no temp file left


def test_killed_run_keeps_the_earlier_report(tmp_path: Path) -> None:
    """A process SIGKILLed in the middle of writing the report leaves the old one whole."""
    out = tmp_path / "out"
    script = textwrap.dedent(
        f"""
        import os, signal, sys
        import fdi_replay.atomic as atomic
        from fdi_replay.report import write_reports
        from fdi_replay.report.synthetic import synthetic_input

        data = synthetic_input(duration_s=5.0)
        write_reports(data, {str(out)!r}, ["html", "json"])
        print("first", flush=True)

        def half_then_die(fh, payload):
            fh.write(payload[: len(payload) // 2])
            fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)

        atomic._write_sync = half_then_die
        data.outcomes[0].detection.events.clear()
        write_reports(data, {str(out)!r}, ["html", "json"])
        print("not reached", flush=True)
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert proc.stdout.split() == ["first"]
    page = (out / "synthetic.html").read_text(encoding="utf-8")
    assert page.rstrip().endswith("</html>")
    assert page.count("<tr><td>joint1</td><td>fault</td>") == 1  # the earlier, complete report
    doc = json.loads((out / "synthetic.events.json").read_text(encoding="utf-8"))
    assert len(doc["events"]) == 2
    leftovers = [p for p in os.listdir(out) if p.endswith(".tmp")]
    assert len(leftovers) <= 1  # the killed write's temp file, never renamed over the report
