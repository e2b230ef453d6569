"""The report's figures (matplotlib, Agg backend), like the paper's Figs. 2–7.

Each ``fig_*`` function returns a :class:`matplotlib.figure.Figure`;
:func:`render_figures` renders all of them to PNG bytes by name. Traces are
decimated to min/max per pixel column; gaps between signal segments stay gaps.
Text from the log (joint names, parameter names) is passed through
:func:`plain` so matplotlib never interprets it as mathtext.

Layout: every time-series figure has the same width and the same fixed margins
(:data:`LEFT_IN`, :data:`RIGHT_IN`) and the log's time range, so the time axes line
up down the page; one panel per joint (small multiples), the joint's name in the
panel title and the legend in the right margin, never cut. Colours are the
Okabe–Ito palette (safe for colour-blind readers): residuals blue, fault level
vermillion, warning level orange (thinner, dotted), true faults grey.
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")  # no display, no GUI event loop: files only

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from numpy.typing import NDArray

from fdi_replay.report.decimate import column_stats, minmax_indices
from fdi_replay.report.model import ReportInput
from fdi_replay.results import SchemeOutcome

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "FIGURE_TITLES",
    "fig_event_zooms",
    "fig_parameters",
    "fig_positions",
    "fig_residuals",
    "fig_timeline",
    "fig_torques",
    "fig_velocities",
    "figure_png",
    "plain",
    "render_figures",
    "time_range",
]

FloatArray = NDArray[np.float64]

#: figure width in inches and resolution; the decimation uses the pixel width.
WIDTH_IN = 9.0
DPI = 110
PIXELS = int(WIDTH_IN * DPI)
#: fixed margins [in]: the plotting area is the same on every time-series figure
LEFT_IN = 0.95
RIGHT_IN = 1.85
TOP_IN = 0.55
BOTTOM_IN = 0.5
#: vertical room between stacked panels [in] (the next panel's title)
GAP_IN = 0.42
#: font size of the panel titles (all set at the left)
TITLE_SIZE = 9

#: Okabe–Ito colours (black instead of yellow, which is faint on white)
COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
STYLES = ("-", "--", ":", "-.")
SIGNAL_COLOR = "#0072B2"
TRUE_COLOR = "#7f7f7f"
FAULT_COLOR = "#D55E00"
WARN_COLOR = "#E69F00"
# kept for callers of the old names
DETECT_COLOR = FAULT_COLOR
FAULT_H_COLOR = FAULT_COLOR
WARN_H_COLOR = WARN_COLOR

FIGURE_TITLES: dict[str, str] = {
    "positions": "Joint positions",
    "torques": "Commanded torques",
    "velocities": "Estimated velocities",
}


def plain(text: object) -> str:
    """``text`` safe for matplotlib: ``$`` escaped (no mathtext), length bounded."""
    s = str(text).replace("\\", "\\\\").replace("$", r"\$")
    s = "".join(c if c.isprintable() else "?" for c in s)
    return s if len(s) <= 80 else s[:77] + "..."


def time_range(data: ReportInput) -> tuple[float, float]:
    """The log's time range [s]: the x-range of every time-series figure."""
    t_ns = data.signals.t_ns
    if not t_ns.shape[0]:
        return (0.0, 1.0)
    # the ends of Signals.t_s, without building the whole array
    lo, hi = 0.0, float(np.float64(t_ns[-1] - t_ns[0]) * 1e-9)
    return (lo, hi if hi > lo else lo + 1.0)


def _segments(data: ReportInput) -> list[tuple[int, int]]:
    n = data.signals.n_samples
    segs = [(max(0, a), min(n, b)) for a, b in data.signals.segments if b > a]
    return segs or [(0, n)]


def _trace(
    t: FloatArray, y: FloatArray, segments: Sequence[tuple[int, int]], pixels: int = PIXELS
) -> tuple[FloatArray, FloatArray]:
    """Decimated ``(t, y)`` for a plot ``pixels`` wide, segments joined by a NaN so
    gaps are not bridged."""
    ts: list[FloatArray] = []
    ys: list[FloatArray] = []
    total = max(sum(b - a for a, b in segments), 1)
    for a, b in segments:
        width = max(int(pixels * (b - a) / total), 8)
        idx = minmax_indices(y[a:b], width) + a
        if ts:
            ts.append(np.array([np.nan]))
            ys.append(np.array([np.nan]))
        ts.append(t[idx])
        ys.append(y[idx])
    return np.concatenate(ts), np.concatenate(ys)


def _band(
    ax: Axes,
    t: FloatArray,
    y: FloatArray,
    segments: Sequence[tuple[int, int]],
    *,
    color: str,
    label: str,
    mean_label: str | None = None,
    alpha: float = 0.14,
) -> None:
    """Min/max per pixel column as a faint band; optionally the column mean as a line."""
    total = max(sum(b - a for a, b in segments), 1)
    first = True
    for a, b in segments:
        width = max(int(PIXELS * (b - a) / total), 8)
        tc, lo, hi, mean = column_stats(t[a:b], y[a:b], width)
        ax.fill_between(tc, lo, hi, color=color, alpha=alpha, lw=0, label=label if first else None)
        if mean_label is not None:
            ax.plot(tc, mean, color=color, lw=1.2, label=mean_label if first else None)
        first = False


def _vspans(
    ax: Axes,
    spans: Sequence[tuple[float, float]],
    *,
    ymax: float = 1.0,
    color: str,
    alpha: float,
    label: str | None,
) -> None:
    """Vertical bands over ``[start, end]`` (data x) from the bottom to ``ymax``
    (axes fraction): one collection for all of them, however many, so drawing costs
    the same for ten events as for ten thousand. Like ``axvspan``, no y-limits change."""
    if not spans:
        return
    verts = [((a, 0.0), (a, ymax), (b, ymax), (b, 0.0)) for a, b in spans]
    coll = PolyCollection(
        verts, facecolors=color, edgecolors=color, linewidths=0, alpha=alpha, label=label
    )
    coll.set_transform(ax.get_xaxis_transform(which="grid"))
    ax.add_collection(coll, autolim=False)


def _shade_truth(ax: Axes, data: ReportInput, joint: str | None, *, label: bool) -> bool:
    """Shade true fault intervals (of ``joint``, or all when None) in grey."""
    if data.truth is None:
        return False
    spans = [(f.start_s, f.end_s) for f in data.truth.faults if joint is None or f.joint == joint]
    _vspans(
        ax, spans, color=TRUE_COLOR, alpha=0.22, label="true fault" if label else None
    )  # fmt: skip
    return bool(spans)


def _shade_detected(ax: Axes, outcome: SchemeOutcome, joint: str, *, label: bool) -> bool:
    """Detected intervals of ``joint`` as bars at the bottom: fault full, warning half height."""
    by_level: dict[bool, list[tuple[float, float]]] = {}  # in order of first appearance
    for e in outcome.detection.events:
        if e.joint == joint:
            by_level.setdefault(e.level == "fault", []).append((e.start_s, e.end_s))
    for strong, spans in by_level.items():
        text = "detected: fault" if strong else "detected: warning"
        _vspans(
            ax, spans, ymax=0.08 if strong else 0.04, color=FAULT_COLOR if strong else WARN_COLOR,
            alpha=0.9, label=text if label else None,
        )  # fmt: skip
    return bool(by_level)


def _stack(rows: int, row_in: float, *, top_in: float = TOP_IN) -> tuple[Figure, list[Axes]]:
    """A figure of ``rows`` panels placed at fixed margins (no layout engine: the
    plotting area is identical on every figure, so time axes line up)."""
    height = top_in + rows * row_in + (rows - 1) * GAP_IN + BOTTOM_IN
    fig = Figure(figsize=(WIDTH_IN, height), dpi=DPI)
    left = LEFT_IN / WIDTH_IN
    width = 1.0 - (LEFT_IN + RIGHT_IN) / WIDTH_IN
    axes: list[Axes] = []
    for k in range(rows):
        top = height - top_in - k * (row_in + GAP_IN)
        rect = (left, (top - row_in) / height, width, row_in / height)
        ax = fig.add_axes(rect, sharex=axes[0] if axes else None)
        axes.append(ax)
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    return fig, axes


def _finish(ax: Axes, data: ReportInput, *, legend: bool = True) -> None:
    ax.grid(True, alpha=0.3)
    ax.set_xlim(*time_range(data))
    ax.tick_params(labelsize=8)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)


def _row_height(n: int) -> float:
    return 1.7 if n <= 3 else 1.15


def _per_joint_lines(
    data: ReportInput,
    values: FloatArray | None,
    unit: str,
    title: str,
    symbol: str,
    *,
    noisy: bool = False,
) -> Figure:
    names = data.joint_names
    rows = max(len(names), 1)
    fig, axes = _stack(rows, _row_height(rows))
    fig.suptitle(
        title, x=LEFT_IN / WIDTH_IN, ha="left", fontsize=11, y=1 - 0.12 / fig.get_figheight()
    )
    t = data.signals.t_s
    segs = _segments(data)
    for j, ax in enumerate(axes):
        if values is None or j >= len(names):
            ax.text(0.5, 0.5, "not available", ha="center", va="center", transform=ax.transAxes)
            _finish(ax, data, legend=False)
            continue
        name = names[j]
        if noisy:
            _band(
                ax, t, values[:, j], segs, color=SIGNAL_COLOR,
                label="min/max per pixel", mean_label="mean per pixel",
            )  # fmt: skip
        else:
            tt, yy = _trace(t, values[:, j], segs)
            ax.plot(tt, yy, color=SIGNAL_COLOR, lw=1.2, label=f"{symbol}{j + 1}")
        _shade_truth(ax, data, name, label=True)
        ax.set_title(f"{plain(name)}  ({symbol}{j + 1})", fontsize=TITLE_SIZE, loc="left")
        ax.set_ylabel(unit, fontsize=8)
        _finish(ax, data)
    axes[-1].set_xlabel("time [s]")
    return fig


def fig_positions(data: ReportInput) -> Figure:
    """Joint positions q (paper Figs. 2, 5), one panel per joint."""
    return _per_joint_lines(data, data.signals.q, "q [rad]", "Joint positions", "q")


def fig_torques(data: ReportInput) -> Figure:
    """Commanded torques u (paper Figs. 3, 6), one panel per joint."""
    return _per_joint_lines(data, data.signals.u, "u [N·m]", "Commanded torques", "u")


def fig_velocities(data: ReportInput) -> Figure:
    """Velocities estimated by numerical differentiation of q, one panel per joint."""
    return _per_joint_lines(
        data,
        data.signals.qd,
        "q̇ [rad/s]",
        "Estimated velocities (from positions): min/max band and mean per pixel column",
        "q̇",
        noisy=True,
    )


def _mismatched(outcome: SchemeOutcome) -> set[str]:
    return {m.joint for m in outcome.detection.mismatch}


def fig_timeline(data: ReportInput) -> Figure:
    """The log at a glance: per joint and scheme the events as bars over the log's
    time axis (fault full height, warning half), the true faults on their own row."""
    names = data.joint_names
    schemes = [o.scheme for o in data.outcomes]
    per_joint = len(schemes) + (1 if data.truth is not None else 0)
    n_rows = max(len(names) * per_joint, 1)
    row_in = 0.22 if n_rows <= 12 else max(0.1, 2.6 / n_rows)
    height = 0.4 + n_rows * row_in + BOTTOM_IN
    fig = Figure(figsize=(WIDTH_IN, height), dpi=DPI)
    ax = fig.add_axes(
        (
            LEFT_IN / WIDTH_IN,
            BOTTOM_IN / height,
            1.0 - (LEFT_IN + RIGHT_IN) / WIDTH_IN,
            n_rows * row_in / height,
        )
    )
    labels: list[str] = []
    seen: set[str] = set()

    def lab(text: str) -> str | None:
        if text in seen:
            return None
        seen.add(text)
        return text

    lo, hi = time_range(data)
    y = n_rows - 1
    for j, name in enumerate(names):
        top = y
        if data.truth is not None:
            # one collection per row and kind: the cost does not grow with the events
            true_spans = [
                (f.start_s, max(f.end_s - f.start_s, 1e-9))
                for f in data.truth.faults
                if f.joint == name
            ]
            if true_spans:
                ax.broken_barh(
                    true_spans, (y - 0.35, 0.7), facecolors=TRUE_COLOR, alpha=0.6,
                    label=lab("true fault"),
                )  # fmt: skip
            labels.append("truth")
            y -= 1
        for o in data.outcomes:
            if name in _mismatched(o):
                ax.broken_barh(
                    [(lo, hi - lo)], (y - 0.4, 0.8), facecolors="none", edgecolors=FAULT_COLOR,
                    hatch="///", lw=0, alpha=0.5, label=lab("model mismatch"),
                )  # fmt: skip
            bars: dict[bool, list[tuple[float, float]]] = {}  # in order of first appearance
            for e in o.detection.events:
                if e.joint == name:
                    width = max(e.end_s - e.start_s, (hi - lo) / PIXELS)
                    bars.setdefault(e.level == "fault", []).append((e.start_s, width))
            for strong, xranges in bars.items():
                ax.broken_barh(
                    xranges,
                    (y - 0.4, 0.8) if strong else (y - 0.2, 0.4),
                    facecolors=FAULT_COLOR if strong else WARN_COLOR,
                    label=lab("detected: fault" if strong else "detected: warning"),
                )
            labels.append(o.scheme)
            y -= 1
        ax.text(
            1.01, (top + y + 1) / 2 / n_rows + 0.5 / n_rows, plain(name), transform=ax.transAxes,
            va="center", ha="left", fontsize=8, fontweight="bold",
        )  # fmt: skip
        if j < len(names) - 1:
            ax.axhline(y + 0.5, color="#444", lw=0.8)
    ax.set_yticks(
        range(n_rows - 1, n_rows - 1 - len(labels), -1), labels, fontsize=min(7.0, 60 * row_in)
    )
    ax.set_ylim(-0.5, n_rows - 0.5)
    ax.set_xlim(lo, hi)
    ax.grid(True, axis="x", alpha=0.3)
    ax.tick_params(axis="x", labelsize=8)
    ax.set_xlabel("time [s]", fontsize=8)
    fig.suptitle(
        "Timeline: events per joint and scheme",
        x=LEFT_IN / WIDTH_IN,
        ha="left",
        va="top",
        fontsize=10,
        y=1 - 0.06 / height,
    )
    if seen:
        ax.legend(
            loc="lower right",
            bbox_to_anchor=(1.0, 1.0),
            fontsize=7,
            ncols=4,
            frameon=False,
            borderaxespad=0.2,
            handlelength=1.2,
        )
    return fig


def fig_residuals(data: ReportInput, outcome: SchemeOutcome) -> Figure:
    """Residuals per joint with thresholds, true and detected faults (Figs. 4, 7)."""
    names = data.joint_names
    fig, axes = _stack(len(names), 1.9 if len(names) <= 3 else 1.3)
    fig.suptitle(
        f"Residuals, {plain(outcome.scheme)} scheme", x=LEFT_IN / WIDTH_IN, ha="left",
        fontsize=11, y=1 - 0.12 / fig.get_figheight(),
    )  # fmt: skip
    res = outcome.result
    t = res.t_s
    segs = _segments(data) if t.shape[0] == data.signals.n_samples else [(0, t.shape[0])]
    det = outcome.detection
    mismatch = {m.joint: m for m in det.mismatch}
    for j, (ax, name) in enumerate(zip(axes, names, strict=True)):
        rj = res.r[:, j]
        rf = det.r_filtered[:, j] if det.r_filtered is not None else None
        filtered = rf is not None and not np.allclose(rf, rj, equal_nan=True)
        if filtered and rf is not None:
            _band(ax, t, rj, segs, color=SIGNAL_COLOR, label="raw r (min/max)", alpha=0.10)
            tt, yy = _trace(t, rf, segs)
            ax.plot(tt, yy, color=SIGNAL_COLOR, lw=1.4, label="filtered r (thresholded)")
            _focus(ax, rj, rf, det.threshold_fault, j)
        else:
            tt, yy = _trace(t, rj, segs)
            ax.plot(tt, yy, color=SIGNAL_COLOR, lw=1.2, label=f"r{j + 1}")
        for h, color, ls, lab in (
            (det.threshold_fault, FAULT_COLOR, "--", "fault threshold"),
            (det.threshold_warning, WARN_COLOR, ":", "warning threshold"),
        ):
            if h is None:
                continue
            tt, hh = _trace(t, h[:, j], segs)
            ax.plot(tt, hh, color=color, lw=1.0, ls=ls, label=lab)
            ax.plot(tt, -hh, color=color, lw=1.0, ls=ls)
        _shade_truth(ax, data, name, label=True)
        _shade_detected(ax, outcome, name, label=True)
        ax.set_ylabel(f"r{j + 1} [N·m]", fontsize=8)
        title = f"{plain(name)}  (r{j + 1})"
        if name in mismatch:
            title += f"  — model mismatch: typical |r| {abs(mismatch[name].size):.3g} N·m"
        ax.set_title(title, fontsize=TITLE_SIZE, loc="left")
        _finish(ax, data)
    axes[-1].set_xlabel("time [s]")
    return fig


def _focus(ax: Axes, raw: FloatArray, shown: FloatArray, h: FloatArray | None, j: int) -> None:
    """Scale the axes to the thresholded residual and its thresholds, noting clipped raw r."""
    finite = shown[np.isfinite(shown)]
    top = float(np.max(np.abs(finite))) if finite.size else 0.0
    if h is not None:
        hj = h[:, j][np.isfinite(h[:, j])]
        if hj.size:
            top = max(top, float(np.max(hj)))
    if top <= 0:
        return
    lim = 1.25 * top
    ax.set_ylim(-lim, lim)
    rr = raw[np.isfinite(raw)]
    if rr.size and (rr.min() < -lim or rr.max() > lim):
        ax.text(
            0.995,
            0.97,
            f"raw r beyond the axes: {rr.min():+.3g} … {rr.max():+.3g} N·m",
            transform=ax.transAxes,
            fontsize=7,
            va="top",
            ha="right",
            color="#444",
        )


#: close-ups drawn per scheme (the first fault events in time)
MAX_ZOOMS = 6


def fig_event_zooms(data: ReportInput, outcome: SchemeOutcome) -> Figure | None:
    """Close-ups of the first fault events: residual, thresholds, true and detected spans.

    Each panel spans the event ±0.5 s (at least 1 s), so on hour-long logs the
    onset and the detection delay stay visible.
    """
    events = sorted(outcome.fault_events, key=lambda e: e.start_s)[:MAX_ZOOMS]
    if not events:
        return None
    cols = 2 if len(events) > 1 else 1
    rows = -(-len(events) // cols)
    panel_in, gap_in, top_in, bottom_in = 1.9, 0.55, 0.45, 0.45
    height = top_in + rows * panel_in + (rows - 1) * gap_in + bottom_in
    fig = Figure(figsize=(WIDTH_IN, height), dpi=DPI)
    fig.suptitle(
        f"Close-ups of the first fault events, {plain(outcome.scheme)} scheme",
        x=LEFT_IN / WIDTH_IN, ha="left", fontsize=11, y=1 - 0.1 / height,
    )  # fmt: skip
    fig.subplots_adjust(
        left=0.7 / WIDTH_IN, right=1 - 0.2 / WIDTH_IN, top=1 - top_in / height,
        bottom=bottom_in / height, hspace=gap_in / panel_in, wspace=0.22,
    )  # fmt: skip
    res = outcome.result
    det = outcome.detection
    t = res.t_s
    names = list(res.joint_names)
    for k, e in enumerate(events):
        ax = fig.add_subplot(rows, cols, k + 1)
        j = names.index(e.joint) if e.joint in names else 0
        pad = max(0.5, 0.5 * (1.0 - (e.end_s - e.start_s)))
        a = int(np.searchsorted(t, e.start_s - pad))
        b = int(np.searchsorted(t, e.end_s + pad, side="right"))
        sl = slice(a, max(b, a + 2))
        tt = t[sl]
        # a long event costs no more to draw than a short one: min/max per quarter
        # pixel column of the panel (a close-up of up to 8 samples a column is whole)
        px = 4 * max(int(ax.get_position().width * PIXELS), 8)
        whole = [(0, tt.shape[0])]
        ax.plot(
            *_trace(tt, res.r[sl, j], whole, px), color=SIGNAL_COLOR, lw=0.5, alpha=0.25,
            label="raw r",
        )  # fmt: skip
        if det.r_filtered is not None:
            ax.plot(
                *_trace(tt, det.r_filtered[sl, j], whole, px), color=SIGNAL_COLOR, lw=1.4,
                label="filtered r",
            )  # fmt: skip
        if det.threshold_fault is not None:
            th, h = _trace(tt, det.threshold_fault[sl, j], whole, px)
            ax.plot(th, h, color=FAULT_COLOR, lw=1.0, ls="--", label="fault threshold")
            ax.plot(th, -h, color=FAULT_COLOR, lw=1.0, ls="--")
        _shade_truth(ax, data, e.joint, label=True)
        ax.axvspan(
            e.start_s, e.end_s, ymin=0, ymax=0.08, color=FAULT_COLOR, alpha=0.9, lw=0,
            label="detected: fault",
        )  # fmt: skip
        if det.r_filtered is not None:
            _focus(ax, res.r[sl, j], det.r_filtered[sl, j], det.threshold_fault, j)
        if tt.size:
            ax.set_xlim(float(tt[0]), float(tt[-1]))
        ax.set_title(
            f"{plain(e.joint)}: {e.kind} at {e.start_s:.3f} s, peak {e.peak:+.3f} N·m",
            fontsize=TITLE_SIZE,
            loc="left",
        )
        ax.set_ylabel("r [N·m]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(loc="lower left", fontsize=6, ncols=2)
    return fig


def _theta_groups(outcome: SchemeOutcome, joints: Iterable[str]) -> dict[str, list[str]]:
    """Parameter names grouped per joint copy (``joint.param``) or ``shared``."""
    groups: dict[str, list[str]] = {}
    joint_set = set(joints)
    for name in outcome.result.theta:
        head, sep, _ = name.partition(".")
        key = head if sep and head in joint_set else "shared"
        groups.setdefault(key, []).append(name)
    return groups


def series_style(k: int) -> tuple[str, str]:
    """Colour and line style of the ``k``-th series of a panel: no two alike
    up to ``len(COLORS) * len(STYLES)`` series."""
    return COLORS[k % len(COLORS)], STYLES[(k // len(COLORS)) % len(STYLES)]


def fig_parameters(data: ReportInput, outcome: SchemeOutcome) -> Figure | None:
    """Parameter estimates over time relative to θ̂(0): θ̂(t)/θ̂(0) per parameter."""
    res = outcome.result
    if not res.theta:
        return None
    groups = _theta_groups(outcome, data.joint_names)
    most = max(len(v) for v in groups.values())
    fig, axes = _stack(len(groups), max(1.5 if len(groups) <= 3 else 1.2, 0.13 * most))
    fig.suptitle(
        f"Parameter estimates θ̂(t)/θ̂(0), {plain(outcome.scheme)} scheme",
        x=LEFT_IN / WIDTH_IN, ha="left", fontsize=11, y=1 - 0.12 / fig.get_figheight(),
    )  # fmt: skip
    t = res.theta_times
    segs = [(0, t.shape[0])]
    for ax, (group, names) in zip(axes, groups.items(), strict=True):
        for k, name in enumerate(names):
            theta = np.asarray(res.theta[name], dtype=np.float64)
            th0 = res.theta0.get(name, float(theta[0]) if theta.size else 1.0)
            ratio = theta / th0 if th0 != 0 else theta - th0
            tt, yy = _trace(t, ratio, segs)
            short = name.partition(".")[2] if group != "shared" else name
            color, ls = series_style(k)
            ax.plot(tt, yy, color=color, ls=ls, lw=1.2, label=plain(short))
        _shade_truth(ax, data, None if group == "shared" else group, label=False)
        ax.axhline(1.0, color="grey", lw=0.8)
        ax.set_ylabel("θ̂ / θ̂(0)", fontsize=8)
        title = "shared parameters" if group == "shared" else f"copies of {plain(group)}"
        ax.set_title(title, fontsize=TITLE_SIZE, loc="left")
        _finish(ax, data, legend=False)
        ax.legend(
            loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False,
            ncols=1 if len(names) <= 10 else 2, handlelength=1.6,
            columnspacing=0.8,
        )  # fmt: skip
    axes[-1].set_xlabel("time [s]")
    return fig


def _pin_titles(fig: Figure) -> None:
    """Fix each panel title at its default place where matplotlib would not move it.

    Matplotlib lifts an axes title above the x-axis decorations on top and the y-axis
    offset text (e.g. ``1e-6``, ``+1``) when they overlap it, measuring every tick
    label to find out, on each draw. Our panels have their x ticks at the bottom, so
    only an offset text could lift a title: where the y formatter has none for the
    final ticks, the title is pinned at y = 1 (the same pixels, without the measuring).
    """
    for ax in fig.axes:
        text = ax.get_title(loc="left")
        if not text or ax.get_title() or ax.get_title(loc="right"):
            continue
        ticks = ax.xaxis.get_tick_params(which="major")
        if ticks.get("top") or ticks.get("labeltop") or ax.xaxis.get_label_position() == "top":
            continue
        formatter = ax.yaxis.get_major_formatter()
        # as the axis does when it draws: the formatter sees all the locator's ticks
        formatter.set_locs(ax.yaxis.get_majorticklocs())  # type: ignore[arg-type]
        if formatter.get_offset():
            continue
        ax.set_title(text, loc="left", y=1.0, fontsize=TITLE_SIZE)


def figure_png(fig: Figure) -> bytes:
    """PNG bytes of ``fig``, reduced to a 128-colour palette (a third of the size).

    Drawn once on an Agg canvas; its pixel buffer is quantized directly (no PNG
    encoded and decoded in between), with Pillow's fast octree and plain zlib.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=DPI)
        return buf.getvalue()
    _pin_titles(fig)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()  # type: ignore[no-untyped-call]
    rgba = np.asarray(canvas.buffer_rgba())  # type: ignore[no-untyped-call]
    im = Image.fromarray(rgba[..., :3])
    small = im.quantize(colors=128, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    out = io.BytesIO()
    small.save(out, format="PNG")
    return out.getvalue()


def render_figures(data: ReportInput) -> dict[str, tuple[str, bytes]]:
    """All figures as PNG: ``{name: (caption, png_bytes)}`` in report order
    (the timeline first)."""
    out: dict[str, tuple[str, bytes]] = {}
    out["timeline"] = (
        "Timeline: events per joint and scheme over the log (fault: full bar, warning: "
        "half bar; true faults grey)",
        figure_png(fig_timeline(data)),
    )
    for o in data.outcomes:
        out[f"residuals-{o.scheme}"] = (
            f"Residuals, {o.scheme} scheme: filtered r (line), raw r (faint band), "
            "thresholds (dashed: fault, dotted: warning), true faults (grey), "
            "detected intervals (bars at the bottom)",
            figure_png(fig_residuals(data, o)),
        )
        zf = fig_event_zooms(data, o)
        if zf is not None:
            out[f"closeups-{o.scheme}"] = (
                f"Close-ups of the first fault events, {o.scheme} scheme "
                "(bar at the bottom: detected interval; grey: true fault)",
                figure_png(zf),
            )
    out["positions"] = ("Joint positions q", figure_png(fig_positions(data)))
    out["torques"] = ("Commanded torques u", figure_png(fig_torques(data)))
    out["velocities"] = (
        "Velocities estimated from positions",
        figure_png(fig_velocities(data)),
    )
    for o in data.outcomes:
        pf = fig_parameters(data, o)
        if pf is not None:
            out[f"parameters-{o.scheme}"] = (
                f"Parameter estimates relative to θ̂(0), {o.scheme} scheme",
                figure_png(pf),
            )
    return out
