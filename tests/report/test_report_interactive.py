"""Interactive charts: vendored uPlot as declared, data escaped, decimated, within budget."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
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


def test_a_flood_of_event_bars_is_joined_across_its_shortest_gaps_and_kept_near_faults() -> None:
    from fdi_replay.report.interactive import MAX_SPANS, bounded_spans

    few = [[10.0, 10.5, "truth"], [10.1, 10.3, "fault"], [20.0, 20.1, "warning"]]
    assert bounded_spans(few) == (few, {})  # an ordinary log's bars: as they are
    rng = np.random.default_rng(3)
    starts = np.cumsum(rng.exponential(2.0, 5000))  # warnings 2 s apart on average
    flood = [
        [a, a + d, "warning"]
        for a, d in zip(starts.tolist(), rng.uniform(0.01, 0.5, 5000).tolist(), strict=True)
    ]
    k = 2500  # a fault right after one of them, the chart at full resolution around it
    fault = [flood[k][1] + 0.05, flood[k][1] + 0.3, "fault"]
    window = (fault[0] - 0.25, fault[0] + 0.25)
    near = [sp for sp in flood if sp[0] <= window[1] and sp[1] >= window[0]]
    got, joined = bounded_spans([[0.0, 5.0, "truth"], *flood, fault], [window])
    bars = [sp for sp in got if sp[2] == "warning"]
    assert joined == {"warning": (5000, len(bars))} and len(bars) <= MAX_SPANS
    assert [sp[2] for sp in got if sp[2] != "warning"] == ["truth", "fault"]
    assert got[0][2] == "truth" and got[-1] == fault  # faults drawn over the warnings
    assert all(sp in bars for sp in near)  # near the fault onset: each as it is
    # every warning under a bar that starts and ends where events do; a joined bar
    # counts its events, and the gaps left are the widest ones
    rest = sorted(sp for sp in flood if sp not in near)
    joined_bars = sorted(sp for sp in bars if sp not in near)
    assert sum(sp[3] if len(sp) > 3 else 1 for sp in joined_bars) == len(rest)
    edges = {x for sp in rest for x in sp[:2]}
    assert all(sp[0] in edges and sp[1] in edges for sp in joined_bars)
    at, inside = 0, []  # inside: the gaps between events that went into one bar
    for bar in joined_bars:
        n = bar[3] if len(bar) > 3 else 1
        group = rest[at : at + n]
        assert all(bar[0] <= a and b <= bar[1] for a, b, _ in group)
        ends = itertools.accumulate((sp[1] for sp in group), max)  # all before it ended
        inside += [b[0] - end for end, b in zip(ends, group[1:], strict=False)]
        at += n
    between = [b[0] - a[1] for a, b in itertools.pairwise(joined_bars)]
    assert inside and min(between) >= max(inside)


def test_a_chart_with_a_flood_of_warnings_draws_bounded_bars_and_says_so() -> None:
    from fdi_replay.report.interactive import MAX_SPANS
    from fdi_replay.results import Event

    data = synthetic_input()
    starts = np.linspace(0.0, 5.9, 20_000)
    data.outcomes[0].detection.events = [
        Event("joint1", float(a), float(a) + 1e-4, 0, 0, 0.1, 0.1, 1, "warning", "bias", {},
              "adapt-detect")
        for a in starts
    ]  # fmt: skip
    first, second = chart_data(data)["groups"][0]["charts"]
    bars = [sp for sp in first["spans"] if sp[2] == "warning"]
    assert len(bars) <= MAX_SPANS and "20,000 warning events in" in first["note"]
    assert "note" not in second  # its bars are as they are


def test_the_estimates_chart_draws_each_ratio_to_its_start_at_the_times_drawn() -> None:
    """θ̂(t)/θ̂(0) is taken at the drawn samples only: each value drawn is the estimate at
    that time over its own θ̂(0), evenly spaced over the log (no spikes to keep)."""
    from fdi_replay.report.interactive import SMOOTH_POINTS

    data = synthetic_input(duration_s=100.0)  # 100 001 samples, many more than drawn
    res = data.outcomes[0].result
    t = res.theta_times
    group = next(g for g in chart_data(data)["groups"] if g["title"].startswith("Parameter"))
    drawn = 0
    for chart in group["charts"]:
        x = np.array(chart["x"])
        assert x.size <= SMOOTH_POINTS + 2 and x[0] == t[0] and x[-1] == pytest.approx(t[-1])
        idx = np.searchsorted(t, x - 1e-7)
        for s in chart["series"]:
            group_of = chart["title"].removeprefix("copies of ")
            name = s["label"] if s["label"] in res.theta else f"{group_of}.{s['label']}"
            want = res.theta[name][idx] / res.theta0[name]
            assert np.array(s["y"], dtype=float) == pytest.approx(want, rel=1e-3)
            drawn += 1
    assert drawn == len(res.theta)


def test_chart_numbers_are_the_values_with_null_where_not_finite() -> None:
    from fdi_replay.report.interactive import _finite_or_none, _times, _values

    rng = np.random.default_rng(2)
    y = rng.normal(size=500) * 1e-3
    y[[0, 7, 499]] = np.nan
    y[[3, 4]] = np.inf, -np.inf
    y[9] = -0.0
    for x in (y, np.zeros(0), np.full(3, np.nan)):
        got = _finite_or_none(x)
        assert got == [v if math.isfinite(v) else None for v in x.tolist()]
        assert all(v is None or type(v) is float for v in got)  # Python floats, for JSON
    assert str(_finite_or_none(y)[9]) == "-0.0"
    vals = _values(y)  # rounded to 4-5 significant digits of the largest finite value
    top = float(np.max(np.abs(y[np.isfinite(y)])))
    for v, x in zip(vals, y.tolist(), strict=True):
        assert (v is None) == (not math.isfinite(x))
        assert v is None or abs(v - x) <= 1e-4 * top
    assert _times(np.array([0.1234567, np.nan])) == [0.123457, None]


def test_the_decimations_picks_hold_the_finite_extremes() -> None:
    from fdi_replay.report.decimate import finite_range, minmax_indices
    from fdi_replay.report.interactive import _extremes

    rng = np.random.default_rng(8)
    for n in (100, 5_000, 123_457):
        y = rng.normal(size=n).cumsum()
        y[rng.random(n) < 0.05] = np.nan
        y[: n // 50] = np.nan  # whole bins of NaN
        idx = minmax_indices(y, COLUMNS)
        assert finite_range(_extremes(y, idx)) == finite_range(y)
        # an infinite value: its bin's pick, which hides the finite extreme beside it
        z = y.copy()
        k = int(np.nanargmax(z))
        z[k + 1 if k + 1 < n else k - 1] = np.inf
        zi = minmax_indices(z, COLUMNS)
        assert _extremes(z, zi) is z
        assert finite_range(_extremes(z, zi)) == finite_range(z)
