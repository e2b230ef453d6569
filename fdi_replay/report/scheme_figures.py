"""The report's figures of one scheme, and all of them rendered.

Per scheme: residuals with their thresholds (:func:`fig_residuals`), close-ups of the
first fault events (:func:`fig_event_zooms`) and the parameter estimates
(:func:`fig_parameters`). :mod:`fdi_replay.report.render` draws them all.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")  # no display, no GUI event loop: files only

import numpy as np
from matplotlib.figure import Figure

from fdi_replay.report.figures import (
    DPI,
    LEFT_IN,
    PIXELS,
    TITLE_SIZE,
    WIDTH_IN,
    FloatArray,
    draw_band,
    finish_axes,
    plain,
    shade_detected,
    shade_truth,
    stacked_axes,
    trace,
)
from fdi_replay.report.model import ReportInput
from fdi_replay.report.style import (
    FAULT_COLOR,
    MAX_ZOOMS,
    SIGNAL_COLOR,
    WARN_COLOR,
    closeup_events,
    closeup_slice,
    focus_limit,
    same_series,
    segments_of,
    series_style,
)
from fdi_replay.results import SchemeOutcome

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["MAX_ZOOMS", "fig_event_zooms", "fig_parameters", "fig_residuals"]


def fig_residuals(data: ReportInput, outcome: SchemeOutcome) -> Figure:
    """Residuals per joint with thresholds, true and detected faults (Figs. 4, 7)."""
    names = data.joint_names
    fig, axes = stacked_axes(len(names), 1.9 if len(names) <= 3 else 1.3)
    fig.suptitle(
        f"Residuals, {plain(outcome.scheme)} scheme", x=LEFT_IN / WIDTH_IN, ha="left",
        fontsize=11, y=1 - 0.12 / fig.get_figheight(),
    )  # fmt: skip
    res = outcome.result
    t = res.t_s
    segs = segments_of(data) if t.shape[0] == data.signals.n_samples else [(0, t.shape[0])]
    det = outcome.detection
    mismatch = {m.joint: m for m in det.mismatch}
    for j, (ax, name) in enumerate(zip(axes, names, strict=True)):
        rj = res.r[:, j]
        rf = det.r_filtered[:, j] if det.r_filtered is not None else None
        filtered = rf is not None and not same_series(rf, rj)
        if filtered and rf is not None:
            draw_band(ax, t, rj, segs, color=SIGNAL_COLOR, label="raw r (min/max)", alpha=0.10)
            tt, yy = trace(t, rf, segs)
            ax.plot(tt, yy, color=SIGNAL_COLOR, lw=1.4, label="filtered r (thresholded)")
            _focus(ax, rj, rf, None if det.threshold_fault is None else det.threshold_fault[:, j])
        else:
            tt, yy = trace(t, rj, segs)
            ax.plot(tt, yy, color=SIGNAL_COLOR, lw=1.2, label=f"r{j + 1}")
        for h, color, ls, lab in (
            (det.threshold_fault, FAULT_COLOR, "--", "fault threshold"),
            (det.threshold_warning, WARN_COLOR, ":", "warning threshold"),
        ):
            if h is None:
                continue
            tt, hh = trace(t, h[:, j], segs)
            ax.plot(tt, hh, color=color, lw=1.0, ls=ls, label=lab)
            ax.plot(tt, -hh, color=color, lw=1.0, ls=ls)
        shade_truth(ax, data, name, label=True)
        shade_detected(ax, outcome, name, label=True)
        ax.set_ylabel(f"r{j + 1} [N·m]", fontsize=8)
        title = f"{plain(name)}  (r{j + 1})"
        if name in mismatch:
            title += f"  — model mismatch: typical |r| {abs(mismatch[name].size):.3g} N·m"
        ax.set_title(title, fontsize=TITLE_SIZE, loc="left")
        finish_axes(ax, data)
    axes[-1].set_xlabel("time [s]")
    return fig


def _focus(ax: Axes, raw: FloatArray, shown: FloatArray, h: FloatArray | None) -> None:
    """Scale the axes to the thresholded residual and its threshold ``h`` (the samples
    shown), noting clipped raw r (:func:`fdi_replay.report.style.focus_limit`)."""
    lim, note = focus_limit(shown, h, raw)
    if lim is None:
        return
    ax.set_ylim(-lim, lim)
    if note:
        ax.text(
            0.995, 0.97, note, transform=ax.transAxes, fontsize=7, va="top", ha="right",
            color="#444",
        )  # fmt: skip


def fig_event_zooms(data: ReportInput, outcome: SchemeOutcome) -> Figure | None:
    """Close-ups of the first fault events: residual, thresholds, true and detected spans.

    Each panel spans the event ±0.5 s (at least 1 s), so on hour-long logs the
    onset and the detection delay stay visible.
    """
    events = closeup_events(outcome)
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
        sl = closeup_slice(t, e)
        tt = t[sl]
        # a long event costs no more to draw than a short one: min/max per quarter
        # pixel column of the panel (a close-up of up to 8 samples a column is whole)
        px = 4 * max(int(ax.get_position().width * PIXELS), 8)
        whole = [(0, tt.shape[0])]
        # raw r as the residuals figure draws it: its min/max per column, a faint band
        draw_band(ax, tt, res.r[sl, j], whole, color=SIGNAL_COLOR, label="raw r (min/max)")
        if det.r_filtered is not None:
            ax.plot(
                *trace(tt, det.r_filtered[sl, j], whole, px), color=SIGNAL_COLOR, lw=1.4,
                label="filtered r",
            )  # fmt: skip
        if det.threshold_fault is not None:
            th, h = trace(tt, det.threshold_fault[sl, j], whole, px)
            ax.plot(th, h, color=FAULT_COLOR, lw=1.0, ls="--", label="fault threshold")
            ax.plot(th, -h, color=FAULT_COLOR, lw=1.0, ls="--")
        shade_truth(ax, data, e.joint, label=True)
        ax.axvspan(
            e.start_s, e.end_s, ymin=0, ymax=0.08, color=FAULT_COLOR, alpha=0.9, lw=0,
            label="detected: fault",
        )  # fmt: skip
        if det.r_filtered is not None:  # scaled to what the panel shows: its window's
            h_sl = None if det.threshold_fault is None else det.threshold_fault[sl, j]
            _focus(ax, res.r[sl, j], det.r_filtered[sl, j], h_sl)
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


def fig_parameters(data: ReportInput, outcome: SchemeOutcome) -> Figure | None:
    """Parameter estimates over time relative to θ̂(0): θ̂(t)/θ̂(0) per parameter."""
    res = outcome.result
    if not res.theta:
        return None
    groups = _theta_groups(outcome, data.joint_names)
    most = max(len(v) for v in groups.values())
    fig, axes = stacked_axes(len(groups), max(1.5 if len(groups) <= 3 else 1.2, 0.13 * most))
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
            tt, yy = trace(t, ratio, segs)
            short = name.partition(".")[2] if group != "shared" else name
            color, ls = series_style(k)
            ax.plot(tt, yy, color=color, ls=ls, lw=1.2, label=plain(short))
        shade_truth(ax, data, None if group == "shared" else group, label=False)
        ax.axhline(1.0, color="grey", lw=0.8)
        ax.set_ylabel("θ̂ / θ̂(0)", fontsize=8)
        title = "shared parameters" if group == "shared" else f"copies of {plain(group)}"
        ax.set_title(title, fontsize=TITLE_SIZE, loc="left")
        finish_axes(ax, data, legend=False)
        ax.legend(
            loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False,
            ncols=1 if len(names) <= 10 else 2, handlelength=1.6,
            columnspacing=0.8,
        )  # fmt: skip
    axes[-1].set_xlabel("time [s]")
    return fig
