"""The report's figures (matplotlib, Agg backend), like the paper's Figs. 2–7.

Each ``fig_*`` function returns a :class:`matplotlib.figure.Figure`;
:func:`render_figures` renders all of them to PNG bytes by name. Traces are
decimated to min/max per pixel column; gaps between signal segments stay gaps.
Text from the log (joint names, parameter names) is passed through
:func:`plain` so matplotlib never interprets it as mathtext.
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")  # no display, no GUI event loop: files only

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from fdi_replay.report.decimate import column_stats, minmax_indices
from fdi_replay.report.model import ReportInput, SchemeOutcome

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "FIGURE_TITLES",
    "fig_event_zooms",
    "fig_parameters",
    "fig_positions",
    "fig_residuals",
    "fig_torques",
    "fig_velocities",
    "figure_png",
    "plain",
    "render_figures",
]

FloatArray = NDArray[np.float64]

#: figure width in inches and resolution; the decimation uses the pixel width.
WIDTH_IN = 9.0
DPI = 110
PIXELS = int(WIDTH_IN * DPI)

COLORS = ("#1f5fbf", "#c8302c", "#2a9d3a", "#8e44ad", "#d68910", "#117a8b", "#6e2c00")
STYLES = ("-", "--", "-.", ":")
TRUE_COLOR = "#f5b041"
DETECT_COLOR = "#1f5fbf"
FAULT_H_COLOR = "#c0392b"
WARN_H_COLOR = "#b7950b"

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


def _segments(data: ReportInput) -> list[tuple[int, int]]:
    n = data.signals.n_samples
    segs = [(max(0, a), min(n, b)) for a, b in data.signals.segments if b > a]
    return segs or [(0, n)]


def _trace(
    t: FloatArray, y: FloatArray, segments: Sequence[tuple[int, int]]
) -> tuple[FloatArray, FloatArray]:
    """Decimated ``(t, y)``, segments joined by a NaN so gaps are not bridged."""
    ts: list[FloatArray] = []
    ys: list[FloatArray] = []
    total = max(sum(b - a for a, b in segments), 1)
    for a, b in segments:
        width = max(int(PIXELS * (b - a) / total), 8)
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
) -> None:
    """Min/max per pixel column as a light band; optionally the column mean as a line."""
    total = max(sum(b - a for a, b in segments), 1)
    first = True
    for a, b in segments:
        width = max(int(PIXELS * (b - a) / total), 8)
        tc, lo, hi, mean = column_stats(t[a:b], y[a:b], width)
        ax.fill_between(tc, lo, hi, color=color, alpha=0.28, lw=0, label=label if first else None)
        if mean_label is not None:
            ax.plot(tc, mean, color=color, lw=1.1, label=mean_label if first else None)
        first = False


def _shade_truth(ax: Axes, data: ReportInput, joint: str | None, *, label: bool) -> bool:
    """Shade true fault intervals (of ``joint``, or all when None)."""
    if data.truth is None:
        return False
    done = False
    for f in data.truth.faults:
        if joint is not None and f.joint != joint:
            continue
        ax.axvspan(
            f.start_s,
            f.end_s,
            color=TRUE_COLOR,
            alpha=0.30,
            lw=0,
            label="true fault" if label and not done else None,
        )
        done = True
    return done


def _shade_detected(ax: Axes, outcome: SchemeOutcome, joint: str, *, label: bool) -> bool:
    """Mark detected intervals of ``joint``: a bar at the bottom; fault events hatched too."""
    labelled: set[str] = set()
    for e in outcome.detection.events:
        if e.joint != joint:
            continue
        strong = e.level == "fault"
        text = "detected (fault)" if strong else "detected (warning)"
        ax.axvspan(
            e.start_s,
            e.end_s,
            ymin=0.0,
            ymax=0.07,
            color=DETECT_COLOR if strong else WARN_H_COLOR,
            alpha=0.85 if strong else 0.5,
            lw=0,
            label=text if label and text not in labelled else None,
        )
        labelled.add(text)
        if strong:
            ax.axvspan(
                e.start_s,
                e.end_s,
                facecolor="none",
                edgecolor=DETECT_COLOR,
                hatch="//",
                alpha=0.35,
                lw=0,
            )
    return bool(labelled)


def _new(rows: int = 1, height: float = 3.2) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(WIDTH_IN, height * rows), dpi=DPI, layout="constrained")
    axes = [fig.add_subplot(rows, 1, k + 1) for k in range(rows)]
    return fig, axes


def _per_joint_lines(
    data: ReportInput,
    values: FloatArray | None,
    ylabel: str,
    title: str,
    symbol: str,
    *,
    noisy: bool = False,
) -> Figure:
    fig, (ax,) = _new(1)
    t = data.signals.t_s
    segs = _segments(data)
    if values is None:
        ax.text(0.5, 0.5, "not available", ha="center", va="center", transform=ax.transAxes)
    else:
        for j, name in enumerate(data.joint_names):
            color = COLORS[j % len(COLORS)]
            label = f"{symbol}{j + 1} ({plain(name)})"
            if noisy:
                _band(
                    ax,
                    t,
                    values[:, j],
                    segs,
                    color=color,
                    label=f"{label} min/max",
                    mean_label=f"{label} mean per pixel",
                )
                continue
            tt, yy = _trace(t, values[:, j], segs)
            ax.plot(tt, yy, color=color, ls=STYLES[j % len(STYLES)], lw=1.2, label=label)
        _shade_truth(ax, data, None, label=True)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7)
    ax.set_title(title)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if t.size:
        ax.set_xlim(float(t[0]), float(t[-1]))
    return fig


def fig_positions(data: ReportInput) -> Figure:
    """Joint positions q (paper Figs. 2, 5)."""
    return _per_joint_lines(data, data.signals.q, "q [rad]", "Joint positions", "q")


def fig_torques(data: ReportInput) -> Figure:
    """Commanded torques u (paper Figs. 3, 6)."""
    return _per_joint_lines(data, data.signals.u, "u [N·m]", "Commanded torques", "u")


def fig_velocities(data: ReportInput) -> Figure:
    """Velocities estimated by numerical differentiation of q."""
    return _per_joint_lines(
        data,
        data.signals.qd,
        "q̇ [rad/s]",
        "Estimated velocities (from positions): min/max band and mean per pixel column",
        "q̇",
        noisy=True,
    )


def fig_residuals(data: ReportInput, outcome: SchemeOutcome) -> Figure:
    """Residuals per joint with thresholds, true and detected faults (Figs. 4, 7)."""
    names = data.joint_names
    fig, axes = _new(len(names), height=2.6)
    res = outcome.result
    t = res.t_s
    segs = _segments(data) if t.shape[0] == data.signals.n_samples else [(0, t.shape[0])]
    det = outcome.detection
    for j, (ax, name) in enumerate(zip(axes, names, strict=True)):
        rj = res.r[:, j]
        color = COLORS[j % len(COLORS)]
        rf = det.r_filtered[:, j] if det.r_filtered is not None else None
        filtered = rf is not None and not np.allclose(rf, rj, equal_nan=True)
        if filtered and rf is not None:
            _band(ax, t, rj, segs, color=color, label=f"r{j + 1} raw (min/max)")
            tt, yy = _trace(t, rf, segs)
            ax.plot(tt, yy, color=color, lw=1.3, label=f"r{j + 1} filtered (thresholded)")
            _focus(ax, rj, rf, det.threshold_fault, j)
        else:
            tt, yy = _trace(t, rj, segs)
            ax.plot(tt, yy, color=color, lw=1.0, label=f"r{j + 1}")
        for h, color, lab in (
            (det.threshold_fault, FAULT_H_COLOR, "fault threshold"),
            (det.threshold_warning, WARN_H_COLOR, "warning threshold"),
        ):
            if h is None:
                continue
            tt, hh = _trace(t, h[:, j], segs)
            ax.plot(tt, hh, color=color, lw=0.9, ls="--", label=lab)
            ax.plot(tt, -hh, color=color, lw=0.9, ls="--")
        _shade_truth(ax, data, name, label=True)
        _shade_detected(ax, outcome, name, label=True)
        ax.set_ylabel(f"r{j + 1} [N·m]")
        ax.set_title(f"{plain(name)} — residual ({plain(outcome.scheme)})", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7)
        if t.size:
            ax.set_xlim(float(t[0]), float(t[-1]))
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
            0.005,
            0.98,
            f"raw r beyond the axes: {rr.min():+.3g} … {rr.max():+.3g} N·m",
            transform=ax.transAxes,
            fontsize=7,
            va="top",
            color="#444",
        )


#: close-ups drawn per scheme (the first fault events in time)
MAX_ZOOMS = 6


def fig_event_zooms(data: ReportInput, outcome: SchemeOutcome) -> Figure | None:
    """Close-ups of the first fault events: residual, thresholds, true and detected spans.

    Each panel spans the event ±0.5 s (at least 1 s), so on hour-long logs the
    onset and the detection delay stay visible.
    """
    events = outcome.fault_events[:MAX_ZOOMS]
    if not events:
        return None
    cols = 2 if len(events) > 1 else 1
    rows = -(-len(events) // cols)
    fig = Figure(figsize=(WIDTH_IN, 2.4 * rows), dpi=DPI, layout="constrained")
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
        color = COLORS[j % len(COLORS)]
        ax.plot(tt, res.r[sl, j], color=color, lw=0.4, alpha=0.15, label="r raw")
        if det.r_filtered is not None:
            ax.plot(tt, det.r_filtered[sl, j], color=color, lw=1.3, label="r filtered")
        if det.threshold_fault is not None:
            h = det.threshold_fault[sl, j]
            ax.plot(tt, h, color=FAULT_H_COLOR, lw=0.9, ls="--", label="fault threshold")
            ax.plot(tt, -h, color=FAULT_H_COLOR, lw=0.9, ls="--")
        _shade_truth(ax, data, e.joint, label=True)
        ax.axvspan(e.start_s, e.end_s, ymin=0, ymax=0.07, color=DETECT_COLOR, alpha=0.85, lw=0)
        if det.r_filtered is not None:
            _focus(ax, res.r[sl, j], det.r_filtered[sl, j], det.threshold_fault, j)
        if tt.size:
            ax.set_xlim(float(tt[0]), float(tt[-1]))
        ax.set_title(
            f"{plain(e.joint)}: {e.kind} at {e.start_s:.3f} s, peak {e.peak:+.3f} N·m",
            fontsize=9,
        )
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(loc="lower left", fontsize=6)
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


def fig_parameters(data: ReportInput, outcome: SchemeOutcome) -> Figure | None:
    """Parameter estimates over time relative to θ̂(0): θ̂(t)/θ̂(0) per parameter."""
    res = outcome.result
    if not res.theta:
        return None
    groups = _theta_groups(outcome, data.joint_names)
    fig, axes = _new(len(groups), height=2.6)
    t = res.theta_times
    segs = [(0, t.shape[0])]
    for ax, (group, names) in zip(axes, groups.items(), strict=True):
        for k, name in enumerate(names):
            theta = np.asarray(res.theta[name], dtype=np.float64)
            th0 = res.theta0.get(name, float(theta[0]) if theta.size else 1.0)
            ratio = theta / th0 if th0 != 0 else theta - th0
            tt, yy = _trace(t, ratio, segs)
            short = name.partition(".")[2] if group != "shared" else name
            ax.plot(
                tt,
                yy,
                color=COLORS[k % len(COLORS)],
                ls=STYLES[(k // len(COLORS)) % len(STYLES)],
                lw=1.1,
                label=plain(short),
            )
        _shade_truth(ax, data, None if group == "shared" else group, label=False)
        ax.axhline(1.0, color="grey", lw=0.8)
        ax.set_ylabel("θ̂(t) / θ̂(0)")
        title = "shared parameters" if group == "shared" else f"copies of {plain(group)}"
        ax.set_title(f"Parameter estimates — {title} ({plain(outcome.scheme)})", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(
            loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, ncols=1 + len(names) // 12
        )
        if t.size:
            ax.set_xlim(float(t[0]), float(t[-1]))
    axes[-1].set_xlabel("time [s]")
    return fig


def figure_png(fig: Figure) -> bytes:
    """PNG bytes of ``fig``, reduced to a 128-colour palette (a third of the size)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        return buf.getvalue()
    buf.seek(0)
    with Image.open(buf) as im:
        small = im.convert("RGB").quantize(
            colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
        )
        out = io.BytesIO()
        small.save(out, format="PNG", optimize=True)
    return out.getvalue()


def render_figures(data: ReportInput) -> dict[str, tuple[str, bytes]]:
    """All figures as PNG: ``{name: (caption, png_bytes)}`` in report order."""
    out: dict[str, tuple[str, bytes]] = {}
    out["positions"] = ("Joint positions q", figure_png(fig_positions(data)))
    out["torques"] = ("Commanded torques u", figure_png(fig_torques(data)))
    out["velocities"] = (
        "Velocities estimated from positions",
        figure_png(fig_velocities(data)),
    )
    for o in data.outcomes:
        out[f"residuals-{o.scheme}"] = (
            f"Residuals, {o.scheme} scheme: thresholds (dashed), true faults (orange), "
            "detected intervals (hatched, bar at the bottom)",
            figure_png(fig_residuals(data, o)),
        )
        zf = fig_event_zooms(data, o)
        if zf is not None:
            out[f"closeups-{o.scheme}"] = (
                f"Close-ups of the first fault events, {o.scheme} scheme "
                "(bar at the bottom: detected interval)",
                figure_png(zf),
            )
        pf = fig_parameters(data, o)
        if pf is not None:
            out[f"parameters-{o.scheme}"] = (
                f"Parameter estimates relative to θ̂(0), {o.scheme} scheme",
                figure_png(pf),
            )
    return out
