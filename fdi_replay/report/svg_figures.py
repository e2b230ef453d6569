"""The HTML report's static figures as inline SVG: the timeline and the close-ups.

They show the same as the PNG figures of the same name (``--format png``,
:mod:`fdi_replay.report.figures`), drawn by :mod:`fdi_replay.report.svg`: a cost of
milliseconds bounded by the pixels (series decimated to the panel's columns, event
bars merged per pixel), whatever the log's length or its number of events.
"""

from __future__ import annotations

import numpy as np

from fdi_replay.report.decimate import column_stats, minmax_indices
from fdi_replay.report.model import ReportInput
from fdi_replay.report.style import (
    FAULT_COLOR,
    SIGNAL_COLOR,
    TRUE_COLOR,
    WARN_COLOR,
    closeup_events,
    closeup_slice,
    focus_limit,
    time_range,
)
from fdi_replay.report.svg import Chart
from fdi_replay.results import SchemeOutcome

__all__ = ["WIDTH", "svg_closeups", "svg_timeline"]

#: width of every SVG figure [px] (the page's column; it scales down with the page)
WIDTH = 990.0
_LEFT, _RIGHT = 100.0, 130.0


def svg_timeline(data: ReportInput) -> str:
    """The log at a glance: per joint and scheme the events as bars over the log's
    time axis (fault full height, warning half), the true faults on their own row,
    a joint whose model does not fit the log outlined."""
    names = data.joint_names
    schemes = data.outcomes
    per_joint = len(schemes) + (1 if data.truth is not None else 0)
    n_rows = max(len(names) * per_joint, 1)
    row = 22.0 if n_rows <= 12 else max(9.0, 264.0 / n_rows)
    top, bottom = 34.0, 40.0
    height = top + n_rows * row + bottom
    chart = Chart(WIDTH, height, prefix="timeline", label="Timeline: events per joint and scheme")
    lo, hi = time_range(data)
    w = WIDTH - _LEFT - _RIGHT
    panel = chart.panel((_LEFT, top, w, n_rows * row), (lo, hi), (0.0, float(n_rows)))
    used: dict[str, tuple[str, str, str]] = {}
    label_size = int(min(10.0, 0.62 * row))
    k = 0  # rows from the top

    def bars(spans: list[tuple[float, float]], height_frac: float, color: str, opacity: float,
             outline: bool = False) -> None:  # fmt: skip
        mid = 1.0 - (k + 0.5) / n_rows
        half = height_frac / (2 * n_rows)
        panel.spans(spans, color=color, opacity=opacity, bottom=mid - half, top=mid + half,
                    outline=outline)  # fmt: skip

    for j, name in enumerate(names):
        first = k
        if data.truth is not None:
            spans = [(f.start_s, f.end_s) for f in data.truth.faults if f.joint == name]
            if spans:
                bars(spans, 0.7, TRUE_COLOR, 0.6)
                used["truth"] = ("true fault", "bar", TRUE_COLOR)
            chart.text(_LEFT - 6, top + (k + 0.5) * row + 3.5, "truth", anchor="end",
                       size=label_size)  # fmt: skip
            k += 1
        for o in schemes:
            if any(m.joint == name for m in o.detection.mismatch):
                bars([(lo, hi)], 0.8, FAULT_COLOR, 0.08, outline=True)
                used["mismatch"] = ("model mismatch", "band", FAULT_COLOR)
            faults = [(e.start_s, e.end_s) for e in o.detection.events
                      if e.joint == name and e.level == "fault"]  # fmt: skip
            warns = [(e.start_s, e.end_s) for e in o.detection.events
                     if e.joint == name and e.level != "fault"]  # fmt: skip
            if warns:
                bars(warns, 0.4, WARN_COLOR, 1.0)
                used["warning"] = ("detected: warning", "bar", WARN_COLOR)
            if faults:
                bars(faults, 0.8, FAULT_COLOR, 1.0)
                used["fault"] = ("detected: fault", "bar", FAULT_COLOR)
            chart.text(_LEFT - 6, top + (k + 0.5) * row + 3.5, o.scheme, anchor="end",
                       size=label_size)  # fmt: skip
            k += 1
        chart.text(_LEFT + w + 8, top + (first + k) / 2 * row + 4, name, size=11, weight="700")
        if j < len(names) - 1:
            panel.body.append(
                f"<path d='M{_LEFT} {top + k * row:.1f}h{w:.1f}' stroke='#444' stroke-width='0.8'/>"
            )
    panel.frame(xlabel="time [s]", yticks=False)
    chart.text(_LEFT, 14, "Timeline: events per joint and scheme", size=12, weight="600")
    order = ("fault", "warning", "truth", "mismatch")
    items = [used[key] for key in order if key in used]
    if items:
        chart.legend(items, WIDTH - _RIGHT - 140.0 * len(items), 28)
    return chart.svg()


def svg_closeups(data: ReportInput, outcome: SchemeOutcome) -> str | None:
    """Close-ups of a scheme's first fault events (None: it has none): residual as
    the filtered line over the raw min/max band, ± fault threshold, true fault (grey)
    and the detected interval (bar at the bottom), each over the event ±0.5 s."""
    events = closeup_events(outcome)
    if not events:
        return None
    cols = 2 if len(events) > 1 else 1
    rows = -(-len(events) // cols)
    left, gap_x, right = 62.0, 58.0, 16.0
    top, panel_h, gap_y, bottom = 58.0, 150.0, 62.0, 40.0
    pw = (WIDTH - left - right - (cols - 1) * gap_x) / cols
    height = top + rows * panel_h + (rows - 1) * gap_y + bottom
    label = f"Close-ups of the first fault events, {outcome.scheme} scheme"
    chart = Chart(WIDTH, height, prefix=f"closeups-{outcome.scheme}", label=label)
    chart.text(left, 16, label, size=12, weight="600")
    chart.legend(
        [("raw r (min/max)", "band", SIGNAL_COLOR), ("filtered r", "line", SIGNAL_COLOR),
         ("fault threshold", "dash", FAULT_COLOR), ("detected: fault", "bar", FAULT_COLOR)]
        + ([("true fault", "band", TRUE_COLOR)] if data.truth is not None else []),
        left, 36,
    )  # fmt: skip
    res, det = outcome.result, outcome.detection
    t = res.t_s
    names = list(res.joint_names)
    cols_px = int(pw)
    for k, e in enumerate(events):
        j = names.index(e.joint) if e.joint in names else 0
        sl = closeup_slice(t, e)
        tt = t[sl]
        if not tt.size:
            continue
        raw = res.r[sl, j]
        shown = det.r_filtered[sl, j] if det.r_filtered is not None else raw
        h = det.threshold_fault[sl, j] if det.threshold_fault is not None else None
        lim, note = focus_limit(shown, h, raw)
        if lim is None:
            finite = raw[np.isfinite(raw)]
            lim = float(np.max(np.abs(finite))) * 1.25 if finite.size else 1.0
            lim = lim or 1.0
        x0 = left + (k % cols) * (pw + gap_x)
        y0 = top + (k // cols) * (panel_h + gap_y)
        xlim = (float(tt[0]), float(tt[-1]) if tt[-1] > tt[0] else float(tt[0]) + 1e-3)
        p = chart.panel((x0, y0, pw, panel_h), xlim, (-lim, lim))
        tc, rlo, rhi, _ = column_stats(tt, raw, cols_px)
        p.band(tc, rlo, rhi, color=SIGNAL_COLOR, opacity=0.16)
        if det.r_filtered is not None:
            idx = minmax_indices(shown, cols_px)
            p.line(tt[idx], shown[idx], color=SIGNAL_COLOR, width=1.5)
        if h is not None:
            idx = minmax_indices(h, cols_px)
            p.line(tt[idx], h[idx], color=FAULT_COLOR, width=1.0, dash="5 3")
            p.line(tt[idx], -h[idx], color=FAULT_COLOR, width=1.0, dash="5 3")
        if data.truth is not None:
            spans = [(f.start_s, f.end_s) for f in data.truth.faults if f.joint == e.joint]
            p.spans(spans, color=TRUE_COLOR, opacity=0.22)
        p.spans([(e.start_s, e.end_s)], color=FAULT_COLOR, opacity=0.9, top=0.08)
        p.frame(
            xlabel="time [s]",
            ylabel="r [N·m]",
            title=f"{e.joint}: {e.kind} at {e.start_s:.3f} s, peak {e.peak:+.3f} N·m",
        )
        if note:
            chart.text(x0 + pw - 4, y0 + 12, note, anchor="end", size=9, color="#444")
    return chart.svg()
