"""The HTML report's inline SVG figures: ticks, bounded cost, scaling, escaping."""

from __future__ import annotations

import itertools
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.report.style import focus_limit
from fdi_replay.report.svg import merge_spans, nice_ticks, tick_label
from fdi_replay.report.svg_figures import svg_closeups, svg_timeline
from fdi_replay.report.synthetic import synthetic_input
from fdi_replay.results import Event


@pytest.mark.parametrize(
    ("lo", "hi", "target", "expected"),
    [
        (0.0, 6.0, 6, [0, 1, 2, 3, 4, 5, 6]),
        (3.02, 5.06, 4, [3.5, 4.0, 4.5, 5.0]),
        (-0.0625, 0.0625, 3, [-0.05, 0.0, 0.05]),
        (-0.0625, 0.0625, 5, [-0.06, -0.04, -0.02, 0.0, 0.02, 0.04, 0.06]),
        (0.0, 3600.0, 10, [500.0 * k for k in range(8)]),
    ],
)
def test_ticks_are_round_and_inside_the_range(
    lo: float, hi: float, target: int, expected: list[float]
) -> None:
    ticks = nice_ticks(lo, hi, target)
    assert ticks == pytest.approx(expected)
    assert all(lo <= v <= hi for v in ticks)


def test_tick_labels_carry_the_decimals_of_the_step() -> None:
    ticks = [-0.05, -0.025, 0.0, 0.025, 0.05]
    assert [tick_label(v, ticks) for v in ticks] == ["−0.050", "−0.025", "0", "0.025", "0.050"]
    assert [tick_label(v, [0.0, 0.5]) for v in (0.0, 0.5, 1.0)] == ["0", "0.5", "1.0"]


def test_spans_merge_to_at_most_one_a_pixel_and_cover_every_input() -> None:
    rng = np.random.default_rng(3)
    starts = np.sort(rng.uniform(0, 3600, 20_000))
    spans = [
        (float(a), float(a + d)) for a, d in zip(starts, rng.exponential(0.05, 20_000), strict=True)
    ]
    per_px = 3600 / 760
    merged = merge_spans(spans, per_px)
    assert len(merged) <= 760
    assert all(b1 + 0.5 * per_px < a2 for (_, b1), (a2, _) in itertools.pairwise(merged))
    lo = np.array([a for a, _ in merged])
    k = np.searchsorted(lo, [a for a, _ in spans], side="right") - 1
    assert all(merged[i][0] <= a and b <= merged[i][1] for i, (a, b) in zip(k, spans, strict=True))


def _event(joint: str, start: float, end: float, level: str = "fault") -> Event:
    return Event(joint, start, end, 0, 0, 0.1, 0.1, 1, level, "bias", {}, "adapt-detect")


def test_timeline_size_does_not_grow_with_the_number_of_events() -> None:
    few, many = synthetic_input(), synthetic_input()
    starts = np.linspace(0.0, 5.9, 20_000)
    many.outcomes[0].detection.events = [
        _event(f"joint{1 + k % 2}", float(a), float(a) + 1e-4, "fault" if k % 3 else "warning")
        for k, a in enumerate(starts)
    ]
    small, large = svg_timeline(few), svg_timeline(many)
    # one bar per pixel column at most: 2 joints × 2 levels × the panel's 760 columns
    assert large.count("<rect") <= small.count("<rect") + 4 * 760
    assert len(large) < 250_000


def test_closeups_scale_to_their_window_not_the_whole_log() -> None:
    data = synthetic_input()
    det = data.outcomes[0].detection
    h = det.threshold_fault.copy()
    h[:500] = 5.0  # a wide threshold at the start, far from both events
    r = data.outcomes[0].result.r
    data.outcomes[0] = replace(
        data.outcomes[0], detection=replace(det, threshold_fault=h, r_filtered=r)
    )
    svg = svg_closeups(data, data.outcomes[0])
    assert svg is not None
    yticks = [
        float(v.replace("−", "-"))
        for v in re.findall(r"text-anchor='end' font-size='10' fill='#333'>([^<]+)<", svg)
    ]
    assert yticks, "no y tick labels"
    # the residual settles at the fault sizes (0.05 N·m): 1.25 × that, not 1.25 × 5
    assert max(abs(v) for v in yticks) <= 1.25 * 0.05 + 1e-9
    assert "joint1: bias at 3." in svg and "joint2: total at 3." in svg


def test_focus_limit_notes_raw_r_beyond_the_axes() -> None:
    shown = np.array([0.0, 0.04, -0.02])
    lim, note = focus_limit(shown, np.full(3, 0.02), raw=np.array([0.0, 0.3, -0.1]))
    assert lim == pytest.approx(0.05)
    assert "+0.3" in note and "-0.1" in note
    assert focus_limit(np.zeros(3), None) == (None, "")


def test_text_from_the_log_is_escaped_in_the_svg() -> None:
    evil = "j</text></svg><script>alert(1)</script>"
    data = synthetic_input(joints=(evil, "joint2"))
    for svg in (svg_timeline(data), svg_closeups(data, data.outcomes[0])):
        assert svg is not None
        assert "<script" not in svg and svg[-6:] == "</svg>" and svg.count("</svg>") == 1
        assert "&lt;script&gt;" in svg


def test_an_html_report_draws_nothing_with_matplotlib(tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "from fdi_replay.report import write_reports\n"
        "from fdi_replay.report.synthetic import synthetic_input\n"
        f"write_reports(synthetic_input(), {str(tmp_path)!r}, ['html', 'json'])\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    assert (tmp_path / "synthetic.html").stat().st_size > 0


def test_a_path_holds_each_finite_point_to_a_tenth_of_a_pixel_with_gaps_at_nans() -> None:
    from fdi_replay.report.svg import Chart

    panel = Chart(400.0, 200.0, prefix="t", label="t").panel(
        (10.0, 20.0, 300.0, 100.0), (0.0, 3.0), (-1.0, 1.0)
    )
    x = np.array([0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    y = np.array([0.0, 0.5, np.nan, -0.35, 1.0, -1.0, 0.125, 0.05])
    d = panel._path(panel.px(x), panel.py(y))
    # x → 10 + 100·x px, y → 20 + 100 − 50·(y + 1) px; "M" after the NaN, ".0" dropped
    assert d == "M10 70L35 45M110 87.5L160 20L210 120L260 63.8L310 67.5"
