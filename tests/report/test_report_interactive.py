"""Interactive charts: vendored uPlot as declared, data escaped, decimated, within budget."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.report import write_reports
from fdi_replay.report.interactive import COLUMNS, chart_data, chart_indices, json_for_html
from fdi_replay.report.synthetic import synthetic_input

VENDOR = Path(__file__).parents[2] / "fdi_replay" / "report" / "vendor"


def test_vendored_files_match_their_declared_checksums_and_licence() -> None:
    readme = (VENDOR / "README.md").read_text(encoding="utf-8")
    declared = dict(
        (name, digest) for digest, name in re.findall(r"^\s+([0-9a-f]{64})\s+(\S+)$", readme, re.M)
    )
    assert set(declared) == {"uPlot.iife.min.js", "uPlot.min.css"}
    for name, digest in declared.items():
        assert hashlib.sha256((VENDOR / name).read_bytes()).hexdigest() == digest, name
    licence = (VENDOR / "uPlot.LICENSE").read_text(encoding="utf-8")
    assert "MIT License" in licence and "Leon Sorokin" in licence
    assert "(v1.6.32)" in (VENDOR / "uPlot.iife.min.js").read_text(encoding="utf-8")[:80]


def test_json_cannot_close_its_script_element() -> None:
    text = json_for_html({"name": "</script><script>alert(1)</script>", "x": "a & b \u2028"})
    assert "<" not in text and ">" not in text and "&" not in text and "\u2028" not in text
    assert json.loads(text) == {"name": "</script><script>alert(1)</script>", "x": "a & b \u2028"}
    with pytest.raises(ValueError):
        json_for_html({"v": float("nan")})


def test_decimation_keeps_each_signals_spikes_at_their_times() -> None:
    n = 600_000
    a = np.zeros(n)
    b = np.zeros(n)
    a[123_457] = 5.0
    b[400_001] = -2.0
    idx = chart_indices([a, b], n)
    assert idx.size <= 2 * 2 * COLUMNS + 2
    assert 123_457 in idx and 400_001 in idx
    assert idx[0] == 0 and idx[-1] == n - 1


def test_chart_data_shares_one_time_range_and_breaks_lines_at_gaps() -> None:
    data = synthetic_input()
    data.signals.segments = [(0, 3000), (3100, data.signals.n_samples)]
    doc = chart_data(data)
    assert doc["xr"] == [0.0, pytest.approx(6.0)]
    residuals = doc["groups"][0]["charts"][0]
    ys = residuals["series"][0]["y"]
    assert None in ys  # the gap between the segments is not bridged
    assert any(s["kind"] == "fault" for s in [{"kind": sp[2]} for sp in residuals["spans"]])


@pytest.mark.slow
def test_a_ten_minute_log_stays_under_the_size_budget(tmp_path: Path) -> None:
    data = synthetic_input(duration_s=600.0, rate_hz=1000.0)  # 600 001 samples
    (page,) = write_reports(data, tmp_path, ["html"])
    size = page.stat().st_size
    assert size < 2_000_000, size


def test_full_resolution_around_each_fault_onset_and_y_focused_on_filtered_r() -> None:
    data = synthetic_input(duration_s=100.0)  # 100 001 samples: decimated elsewhere
    o = data.outcomes[0]
    o.detection.r_filtered = o.result.r * 0.5
    doc = chart_data(data)
    chart = doc["groups"][0]["charts"][0]  # joint1: fault from about 3.01 s
    x = np.array(chart["x"])
    onset = next(e.start_s for e in o.detection.events if e.joint == "joint1")
    near = x[(x >= onset - 0.2) & (x <= onset + 0.2)]
    assert np.allclose(np.diff(near), 1e-3)  # every 1 kHz sample there
    assert x.size < 0.05 * data.signals.n_samples  # and few elsewhere
    # y range: ±1.25 × max(|filtered r|, fault threshold) = ±1.25 × 0.025 N·m
    assert chart["yr"] == pytest.approx([-1.25 * 0.025, 1.25 * 0.025], rel=1e-3)


def _covered(spans: list[list[object]], x: float) -> bool:
    return any(float(a) <= x <= float(b) for a, b, _ in spans)  # type: ignore[arg-type]


def test_a_flood_of_event_bars_is_joined_to_the_charts_columns_and_kept_near_faults() -> None:
    from fdi_replay.report.interactive import MAX_SPANS, bounded_spans

    t = np.arange(0.0, 3600.0, 0.001)
    column = 3600.0 / COLUMNS
    few = [[10.0, 10.5, "truth"], [10.1, 10.3, "fault"], [20.0, 20.1, "warning"]]
    assert bounded_spans(few, t) is few  # an ordinary log's bars: as they are
    # a flood: a 20 ms warning every 0.5 s in the first half hour, one every 4 columns
    # in the second, a fault and a lone warning beside it in a window kept whole
    early = [[k * 0.5, k * 0.5 + 0.02, "warning"] for k in range(3600)]
    late = [[1800.0 + 4 * k * column, 1800.0 + 4 * k * column + 0.02, "warning"]
            for k in range(1, COLUMNS // 8)]  # fmt: skip
    near = [2988.5, 2988.52, "warning"]  # 0.5 s after a late one (at 1800 + 132 columns)
    spans = [*early, *late, [2988.7, 2989.0, "fault"], near, [5.0, 7.0, "truth"]]
    got = bounded_spans(spans, t, [(2988.45, 2988.95)])
    warnings = [s for s in got if s[2] == "warning"]
    assert len(early) > MAX_SPANS and len(warnings) <= 2 * COLUMNS + 1
    # beside a fault onset, where the chart holds full resolution: not joined to the
    # warning before it
    assert near in warnings and [2988.0, 2988.02, "warning"] in warnings
    assert [s for s in got if s[2] != "warning"] == [[5.0, 7.0, "truth"], [2988.7, 2989.0, "fault"]]
    kinds = [s[2] for s in got]
    assert kinds.index("truth") < kinds.index("warning") < kinds.index("fault")  # faults on top
    # every warning's time still under a bar; the half hour of warnings 0.5 s apart one
    # bar (gaps under half a column join), the late ones 4 columns apart each its own
    for a, b, _ in early + late:
        assert _covered(warnings, a) and _covered(warnings, b)
    assert [s for s in warnings if s[0] < 1800.0] == [[0.0, 1799.52, "warning"]]
    assert len([s for s in warnings if s[0] >= 1800.0 and s != near]) == len(late)
    assert not _covered(warnings, 1800.0 + 6 * column)  # a gap of columns stays a gap
