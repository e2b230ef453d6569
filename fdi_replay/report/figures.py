"""The report's figures (matplotlib, Agg backend), like the paper's Figs. 2–7.

Each ``fig_*`` function returns a :class:`matplotlib.figure.Figure`;
:func:`fdi_replay.report.render.render_figures` renders all of them
(and the per-scheme figures) to PNG bytes by name. Traces are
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
from collections.abc import Sequence
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")  # no display, no GUI event loop: files only

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from numpy.typing import NDArray

from fdi_replay.report.decimate import column_stats, minmax_indices
from fdi_replay.report.model import ReportInput
from fdi_replay.report.style import (
    FAULT_COLOR,
    SIGNAL_COLOR,
    TRUE_COLOR,
    WARN_COLOR,
    segments_of,
    time_range,
)
from fdi_replay.results import SchemeOutcome

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "FIGURE_TITLES",
    "fig_positions",
    "fig_timeline",
    "fig_torques",
    "fig_velocities",
    "figure_png",
    "plain",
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


def trace(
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


def draw_band(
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


def shade_truth(ax: Axes, data: ReportInput, joint: str | None, *, label: bool) -> bool:
    """Shade true fault intervals (of ``joint``, or all when None) in grey."""
    if data.truth is None:
        return False
    spans = [(f.start_s, f.end_s) for f in data.truth.faults if joint is None or f.joint == joint]
    _vspans(
        ax, spans, color=TRUE_COLOR, alpha=0.22, label="true fault" if label else None
    )  # fmt: skip
    return bool(spans)


def shade_detected(ax: Axes, outcome: SchemeOutcome, joint: str, *, label: bool) -> bool:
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


def stacked_axes(rows: int, row_in: float, *, top_in: float = TOP_IN) -> tuple[Figure, list[Axes]]:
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


def finish_axes(ax: Axes, data: ReportInput, *, legend: bool = True) -> None:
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
    fig, axes = stacked_axes(rows, _row_height(rows))
    fig.suptitle(
        title, x=LEFT_IN / WIDTH_IN, ha="left", fontsize=11, y=1 - 0.12 / fig.get_figheight()
    )
    t = data.t_s
    segs = segments_of(data)
    for j, ax in enumerate(axes):
        if values is None or j >= len(names):
            ax.text(0.5, 0.5, "not available", ha="center", va="center", transform=ax.transAxes)
            finish_axes(ax, data, legend=False)
            continue
        name = names[j]
        if noisy:
            draw_band(
                ax, t, values[:, j], segs, color=SIGNAL_COLOR,
                label="min/max per pixel", mean_label="mean per pixel",
            )  # fmt: skip
        else:
            tt, yy = trace(t, values[:, j], segs)
            ax.plot(tt, yy, color=SIGNAL_COLOR, lw=1.2, label=f"{symbol}{j + 1}")
        shade_truth(ax, data, name, label=True)
        ax.set_title(f"{plain(name)}  ({symbol}{j + 1})", fontsize=TITLE_SIZE, loc="left")
        ax.set_ylabel(unit, fontsize=8)
        finish_axes(ax, data)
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
