"""The report's interactive figures: uPlot charts with linked time axes.

uPlot (MIT, 51 kB minified; ``vendor/``) draws every chart on a canvas; the page
inlines it and :file:`interactive.js` (this package's glue: linked zoom and pan,
hover values, event bars) and allows exactly those two scripts by their SHA-256
in its Content-Security-Policy (:func:`script_hashes`). Data travel as one JSON
document in a ``<script type="application/json">`` element (never executed),
escaped by :func:`json_for_html` so no string from a log can close that element.

Series are decimated (:func:`chart_indices`): per chart, the samples holding the
minimum and maximum of each shown signal in each of :data:`COLUMNS` columns, at
their exact times, so spikes and onsets survive and a 10-minute 1 kHz log stays
well under the size budget (README: report size).
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
from collections.abc import Callable, Sequence
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fdi_replay.report.decimate import minmax_indices, minmax_indices_columns
from fdi_replay.report.model import ReportInput
from fdi_replay.report.style import (
    FAULT_COLOR,
    SIGNAL_COLOR,
    WARN_COLOR,
    focus_limit,
    same_series,
    series_style,
    time_range,
)
from fdi_replay.results import ResidualResult, SchemeOutcome

__all__ = [
    "COLUMNS",
    "MAX_SPANS",
    "bounded_spans",
    "chart_data",
    "chart_indices",
    "json_for_html",
    "script_hashes",
    "scripts",
    "uplot_css",
]

FloatArray = NDArray[np.float64]

#: decimation columns per chart (min and max of each signal in each)
COLUMNS = 400
#: samples per chart of smooth series (parameter estimates θ̂: no spikes to keep)
SMOOTH_POINTS = 300
#: a series' values at the samples a chart draws (for one derived from a longer array)
Values = Callable[[NDArray[np.intp]], NDArray[np.float64]]
#: event bars of one kind a chart holds as they are (beyond: :func:`bounded_spans`); the
#: page draws about a million a second, and redraws each chart's at every zoom and pan
MAX_SPANS = 2000
#: the order the kinds of bars are drawn in once joined (later ones on top)
_SPAN_ORDER = {"truth": 0, "warning": 1, "fault": 2}


def _asset(name: str) -> str:
    return (resources.files("fdi_replay.report") / name).read_text(encoding="utf-8")


def scripts() -> list[str]:
    """The page's scripts, in order: uPlot, then the glue."""
    return [_asset("vendor/uPlot.iife.min.js"), _asset("interactive.js")]


def uplot_css() -> str:
    """uPlot's style sheet."""
    return _asset("vendor/uPlot.min.css")


def script_hashes(bodies: list[str]) -> list[str]:
    """CSP source expressions (``'sha256-…'``) of inline script bodies."""
    out = []
    for body in bodies:
        digest = hashlib.sha256(body.encode("utf-8")).digest()
        out.append(f"'sha256-{base64.b64encode(digest).decode('ascii')}'")
    return out


def json_for_html(value: Any) -> str:
    """``value`` as JSON safe inside a ``<script type="application/json">`` element:
    ``<``, ``>`` and ``&`` escaped as ``\\u003c`` …, non-ASCII escaped, no NaN."""
    text = json.dumps(value, ensure_ascii=True, allow_nan=False, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def chart_indices(series: list[FloatArray], n: int, columns: int = COLUMNS) -> NDArray[np.intp]:
    """Sample indices that keep each series' min and max per column (union, sorted)."""
    return _kept(
        [minmax_indices(np.asarray(y, dtype=np.float64), columns) for y in series], n, columns
    )


def _kept(indices: list[NDArray[np.intp]], n: int, columns: int = COLUMNS) -> NDArray[np.intp]:
    """The union of the series' decimation ``indices`` and the first and last sample
    (every sample of a series short enough to draw whole)."""
    if n <= 2 * columns:
        return np.arange(n, dtype=np.intp)
    return np.unique(np.concatenate([*indices, np.array([0, n - 1], dtype=np.intp)]))


def _extremes(y: FloatArray, idx: NDArray[np.intp]) -> FloatArray:
    """The samples ``idx`` of ``y`` its min/max decimation picked: each bin's smallest and
    largest value (NaN aside), so the same finite extremes as ``y`` when no pick is ±∞
    (an infinite value can hide a bin's finite extreme: then all of ``y``)."""
    picked = y[idx]
    return y if np.isinf(picked).any() else picked


def _digits(y: FloatArray) -> int:
    finite = np.abs(y[np.isfinite(y)])
    top = float(finite.max()) if finite.size else 0.0
    if top <= 0:
        return 6
    return max(0, min(12, 4 - math.floor(math.log10(top))))


def _values(y: FloatArray) -> list[float | None]:
    """JSON numbers at 4–5 significant digits of the series' largest value; NaN → null."""
    return _finite_or_none(np.round(y, _digits(y)))


def _times(t: FloatArray) -> list[float | None]:
    return _finite_or_none(np.round(t, 6))


def _finite_or_none(x: FloatArray) -> list[float | None]:
    """``x`` as Python floats, None where a value is not finite (JSON's null)."""
    out: list[float | None] = x.tolist()
    for k in np.flatnonzero(~np.isfinite(x)).tolist():
        out[k] = None
    return out


def _gapped(idx: NDArray[np.intp], segments: list[tuple[int, int]]) -> list[int]:
    """Positions in ``idx`` after which a segment ends (a gap: the line breaks there)."""
    ends = {b - 1 for _, b in segments}
    return [k for k, i in enumerate(idx.tolist()[:-1]) if i in ends]


def _chart(
    title: str,
    unit: str,
    t: FloatArray,
    *,
    series: Sequence[tuple[str, FloatArray | Values, dict[str, Any]]],
    spans: list[list[Any]],
    segments: list[tuple[int, int]],
    key: list[NDArray[np.intp]],
    detail: NDArray[np.intp] | None = None,
    y_range: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """One chart's data; ``key``: the decimation indices of the series whose min and max
    decide the samples drawn (:func:`minmax_indices_columns` of each joint's column). A
    series given as a function is asked for its values at the samples drawn only."""
    n = t.shape[0]
    if key:
        idx = _kept(key, n)
    else:  # smooth series (parameter estimates): evenly spaced samples
        idx = np.unique(np.linspace(0, max(n - 1, 0), min(n, SMOOTH_POINTS)).astype(np.intp))
    if detail is not None and detail.size:
        idx = np.unique(np.concatenate([idx, detail]))
    ends = [b - 1 for _, b in segments if 0 < b <= n]
    if ends:
        idx = np.unique(np.concatenate([idx, np.asarray(ends, dtype=np.intp)]))
    gaps = _gapped(idx, segments)
    out_series = []
    for label, y, style in series:
        vals = _values(y(idx) if callable(y) else np.asarray(y, dtype=np.float64)[idx])
        for k in gaps:  # break the line at a gap between segments
            vals[k] = None
        out_series.append({"label": label, "y": vals, **style})
    out: dict[str, Any] = {
        "title": title,
        "unit": unit,
        "x": _times(t[idx]),
        "series": out_series,
        "spans": spans,
    }
    if y_range is not None:
        out["yr"] = [float(np.round(y_range[0], 6)), float(np.round(y_range[1], 6))]
    return out


#: full resolution this long around each fault event's onset [s] (where zooming goes)
DETAIL_S = 0.25
#: fault events per chart given full-resolution detail
MAX_DETAIL = 20


def _detail_windows(outcome: SchemeOutcome, joint: str) -> list[tuple[float, float]]:
    """The times [s] a chart of ``joint`` holds at full resolution: around the onsets
    of its first :data:`MAX_DETAIL` fault events."""
    faults = [e for e in outcome.detection.events if e.joint == joint and e.level == "fault"]
    first = sorted(faults, key=lambda e: e.start_s)[:MAX_DETAIL]
    return [(e.start_s - DETAIL_S, e.start_s + DETAIL_S) for e in first]


def _detail(t: FloatArray, windows: list[tuple[float, float]]) -> NDArray[np.intp]:
    parts = []
    for lo, hi in windows:
        a = int(np.searchsorted(t, lo))
        b = int(np.searchsorted(t, hi, side="right"))
        parts.append(np.arange(a, b, dtype=np.intp))
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.intp)


def _truth_spans(data: ReportInput, joint: str) -> list[list[Any]]:
    if data.truth is None:
        return []
    return [[f.start_s, f.end_s, "truth"] for f in data.truth.faults if f.joint == joint]


def _event_spans(outcome: SchemeOutcome, joint: str) -> list[list[Any]]:
    return [
        [e.start_s, e.end_s, "fault" if e.level == "fault" else "warning"]
        for e in outcome.detection.events
        if e.joint == joint
    ]


def bounded_spans(
    spans: list[list[Any]], keep: Sequence[tuple[float, float]] = ()
) -> tuple[list[list[Any]], dict[str, tuple[int, int]]]:
    """``spans`` ([start, end, kind]) as a chart draws them, and per kind whose bars
    were joined (its events, the bars drawn). A kind of at most :data:`MAX_SPANS` bars
    is drawn as it is. One with more (a flood of warnings: a day's are 0.76 M, and the
    page redraws every bar at each zoom and pan) has them joined across its shortest
    gaps, as few as keep it to :data:`MAX_SPANS` bars, except those that overlap a window
    of ``keep`` (where the chart holds its series at full resolution); a joined bar is
    [start, end, kind, events in it]. Kinds are drawn truth, warnings, then faults over
    them."""
    kinds: dict[str, list[list[Any]]] = {}
    for sp in spans:
        kinds.setdefault(sp[2], []).append(sp)
    if all(len(v) <= MAX_SPANS for v in kinds.values()):
        return spans, {}
    out: list[list[Any]] = []
    joined: dict[str, tuple[int, int]] = {}
    for kind in sorted(kinds, key=lambda k: _SPAN_ORDER.get(k, len(_SPAN_ORDER))):
        got = kinds[kind]
        if len(got) > MAX_SPANS:
            bars = _joined(got, kind, keep)
            joined[kind] = (len(got), len(bars))
            got = bars
        out += got
    return out, joined


def _joined(
    spans: list[list[Any]], kind: str, keep: Sequence[tuple[float, float]]
) -> list[list[Any]]:
    """The bars of :func:`bounded_spans` for one kind's ``spans`` (more than
    :data:`MAX_SPANS`)."""
    ab = np.array([sp[:2] for sp in spans], dtype=np.float64)
    held = np.zeros(len(spans), dtype=bool)
    for lo, hi in keep:
        held |= (ab[:, 0] <= hi) & (ab[:, 1] >= lo)
    near = [sp for sp, h in zip(spans, held.tolist(), strict=True) if h]
    rest = ab[~held]
    rest = rest[np.argsort(rest[:, 0], kind="stable")]
    n = rest.shape[0]
    budget = MAX_SPANS - len(near)
    if n <= max(budget, 1):
        return [[a, b, kind] for a, b in rest.tolist()] + near
    # the gap before each bar from the end of all before it (overlapping ones: ≤ 0)
    gaps = rest[1:, 0] - np.maximum.accumulate(rest[:-1, 1])
    # the largest budget − 1 gaps stay gaps; the rest are joined (ties: joined too)
    cut = np.partition(gaps, n - 1 - budget)[n - 1 - budget] if budget > 1 else np.inf
    starts = np.flatnonzero(np.concatenate(([True], gaps > cut)))
    ends = np.concatenate((starts[1:], [n]))
    top = np.maximum.reduceat(rest[:, 1], starts)
    bars: list[list[Any]] = []
    for a, b, k0, k1 in zip(rest[starts, 0].tolist(), top.tolist(), starts.tolist(),
                            ends.tolist(), strict=True):  # fmt: skip
        bars.append([a, b, kind] if k1 - k0 == 1 else [a, b, kind, k1 - k0])
    return bars + near


def _segments(data: ReportInput, n: int) -> list[tuple[int, int]]:
    if n != data.signals.n_samples:
        return [(0, n)]
    segs = [(a, b) for a, b in data.signals.segments if b > a]
    return segs or [(0, n)]


def residual_group(data: ReportInput, o: SchemeOutcome) -> dict[str, Any]:
    """The charts of one scheme's residuals: r, r̄ and ±h per joint."""
    res = o.result
    det = o.detection
    t = res.t_s
    segs = _segments(data, t.shape[0])
    charts = []
    # every joint's decimation at once, one pass over each (N, n) array
    r_idx = minmax_indices_columns(res.r, COLUMNS)
    rf_idx = minmax_indices_columns(det.r_filtered, COLUMNS) if det.r_filtered is not None else []
    for j, name in enumerate(res.joint_names):
        r = res.r[:, j]
        series: list[tuple[str, FloatArray, dict[str, Any]]] = []
        key = [r_idx[j]]
        rf = det.r_filtered[:, j] if det.r_filtered is not None else None
        h_f = det.threshold_fault[:, j] if det.threshold_fault is not None else None
        y_range = None
        if rf is not None and not same_series(rf, r):
            series.append(("raw r", r, {"color": SIGNAL_COLOR, "alpha": 0.22, "width": 1}))
            series.append(("filtered r", rf, {"color": SIGNAL_COLOR, "width": 1.6}))
            key = [rf_idx[j], r_idx[j]]
            lim, _ = focus_limit(_extremes(rf, rf_idx[j]), h_f)
            y_range = None if lim is None else (-lim, lim)
        else:
            series.append(("r", r, {"color": SIGNAL_COLOR, "width": 1.4}))
        for h, label, color, dash in (
            (h_f, "fault threshold", FAULT_COLOR, [6, 4]),
            (det.warning_of(j), "warning threshold", WARN_COLOR, [2, 3]),
        ):
            if h is not None:
                # drawn at ±h: the page mirrors it (half the data)
                style = {"color": color, "dash": dash, "width": 1, "mirror": True}
                series.append((f"±{label}", h, style))
        windows = _detail_windows(o, name)
        spans, joined = bounded_spans(_truth_spans(data, name) + _event_spans(o, name), windows)
        charts.append(
            _chart(
                f"{name} (r{j + 1})",
                "N·m",
                t,
                series=series,
                spans=spans,
                segments=segs,
                key=key,
                detail=_detail(t, windows),
                y_range=y_range,
            )
        )
        if joined:
            counts = " and ".join(
                f"{events:,} {kind} events in {bars:,} bars"
                for kind, (events, bars) in joined.items()
            )
            charts[-1]["note"] = (
                f"{counts}; a paler bar joins several (every event is in events.json, "
                "--format json)"
            )
    return {"title": f"Residuals, {o.scheme} scheme", "charts": charts}


def _signal_group(
    data: ReportInput, values: FloatArray | None, title: str, symbol: str, unit: str
) -> dict[str, Any] | None:
    if values is None:
        return None
    t = data.t_s
    segs = _segments(data, t.shape[0])
    charts = []
    every = minmax_indices_columns(values, COLUMNS)  # each joint's, in one pass
    for j, name in enumerate(data.joint_names):
        y = values[:, j]
        charts.append(
            _chart(
                f"{name} ({symbol}{j + 1})",
                unit,
                t,
                series=[(f"{symbol}{j + 1}", y, {"color": SIGNAL_COLOR, "width": 1.3})],
                spans=_truth_spans(data, name),
                segments=segs,
                key=[every[j]],
            )
        )
    return {"title": title, "charts": charts}


def parameter_group(data: ReportInput, res: ResidualResult) -> dict[str, Any] | None:
    """The charts of one scheme's estimates θ̂(t)/θ̂(0) (None without estimates)."""
    if not res.theta:
        return None
    t = res.theta_times
    joints = set(data.joint_names)
    groups: dict[str, list[str]] = {}
    for name in res.theta:
        head, sep, _ = name.partition(".")
        groups.setdefault(head if sep and head in joints else "shared", []).append(name)
    charts = []
    for group, names in groups.items():
        series = []
        key: list[NDArray[np.intp]] = []  # estimates are smooth: evenly spaced samples
        for k, name in enumerate(names):
            theta = np.asarray(res.theta[name], dtype=np.float64)
            th0 = res.theta0.get(name, float(theta[0]) if theta.size else 1.0)

            def ratio(
                idx: NDArray[np.intp], theta: FloatArray = theta, th0: float = th0
            ) -> FloatArray:
                """θ̂/θ̂(0) at the samples drawn (not divided over the whole log)."""
                return theta[idx] / th0 if th0 != 0 else theta[idx] - th0

            color, ls = series_style(k)
            dash = {"-": None, "--": [6, 4], ":": [2, 3], "-.": [6, 3, 2, 3]}[ls]
            short = name.partition(".")[2] if group != "shared" else name
            style: dict[str, Any] = {"color": color, "width": 1.3}
            if dash:
                style["dash"] = dash
            series.append((short, ratio, style))
        title = "shared parameters" if group == "shared" else f"copies of {group}"
        charts.append(
            _chart(title, "θ̂/θ̂(0)", t, series=series, spans=[], segments=[(0, t.shape[0])], key=key)
        )
    return {"title": f"Parameter estimates θ̂(t)/θ̂(0), {res.scheme} scheme", "charts": charts}


def chart_data(data: ReportInput) -> dict[str, Any]:
    """The JSON document the page's charts draw: groups of charts, one per joint."""
    drawn = data.drawn  # schemes whose series the analysis drew and let go
    groups: list[dict[str, Any]] = [
        drawn[o.scheme].residuals if o.scheme in drawn else residual_group(data, o)
        for o in data.outcomes
    ]
    s = data.signals
    for values, title, symbol, unit in (
        (s.q, "Joint positions", "q", "rad"),
        (s.u, "Commanded torques", "u", "N·m"),
        (s.qd, "Estimated velocities (from positions)", "q̇", "rad/s"),
    ):
        g = _signal_group(data, values, title, symbol, unit)
        if g is not None:
            groups.append(g)
    for o in data.outcomes:
        g = drawn[o.scheme].parameters if o.scheme in drawn else parameter_group(data, o.result)
        if g is not None:
            groups.append(g)
    lo, hi = time_range(data)
    return {
        "xr": [lo, hi],
        "colors": {"fault": FAULT_COLOR, "warning": WARN_COLOR, "truth": "#7f7f7f"},
        "groups": groups,
    }
