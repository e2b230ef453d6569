"""The report's look and time axis, shared by the PNG, SVG and interactive charts
(and free of matplotlib, so an HTML report never imports it).

Colours are the Okabe–Ito palette (safe for colour-blind readers): residuals blue,
fault level vermillion, warning level orange, true faults grey.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fdi_replay.report.decimate import finite_range
from fdi_replay.report.model import ReportInput
from fdi_replay.results import Event, SchemeOutcome

__all__ = [
    "COLORS",
    "FAULT_COLOR",
    "MAX_ZOOMS",
    "SIGNAL_COLOR",
    "STYLES",
    "TRUE_COLOR",
    "WARN_COLOR",
    "closeup_events",
    "closeup_slice",
    "focus_limit",
    "segments_of",
    "series_style",
    "time_range",
]

#: Okabe–Ito colours (black instead of yellow, which is faint on white)
COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
STYLES = ("-", "--", ":", "-.")
SIGNAL_COLOR = "#0072B2"
TRUE_COLOR = "#7f7f7f"
FAULT_COLOR = "#D55E00"
WARN_COLOR = "#E69F00"


def time_range(data: ReportInput) -> tuple[float, float]:
    """The log's time range [s]: the x-range of every time-series figure."""
    if not data.signals.n_samples:
        return (0.0, 1.0)
    lo, hi = 0.0, data.signals.duration_s  # the ends of Signals.t_s, without making it
    return (lo, hi if hi > lo else lo + 1.0)


def segments_of(data: ReportInput) -> list[tuple[int, int]]:
    """The log's contiguous segments as sample ranges ``[a, b)`` (the whole log when
    it has none)."""
    n = data.signals.n_samples
    segs = [(max(0, a), min(n, b)) for a, b in data.signals.segments if b > a]
    return segs or [(0, n)]


def series_style(k: int) -> tuple[str, str]:
    """Colour and line style of the ``k``-th series of a panel: no two alike
    up to ``len(COLORS) * len(STYLES)`` series."""
    return COLORS[k % len(COLORS)], STYLES[(k // len(COLORS)) % len(STYLES)]


#: close-ups drawn per scheme (the first fault events in time)
MAX_ZOOMS = 6


def closeup_events(outcome: SchemeOutcome) -> list[Event]:
    """The events a scheme's close-ups show: its first :data:`MAX_ZOOMS` fault events."""
    return sorted(outcome.fault_events, key=lambda e: e.start_s)[:MAX_ZOOMS]


def closeup_slice(t: NDArray[np.float64], e: Event) -> slice:
    """The samples of a close-up of ``e``: the event ±0.5 s, at least 1 s in all, so
    on hour-long logs the onset and the detection delay stay visible."""
    pad = max(0.5, 0.5 * (1.0 - (e.end_s - e.start_s)))
    a = int(np.searchsorted(t, e.start_s - pad))
    b = int(np.searchsorted(t, e.end_s + pad, side="right"))
    return slice(a, max(b, a + 2))


def same_series(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    """``numpy.allclose(a, b, equal_nan=True)``, block by block: a filtered residual
    differs from the raw one within its first samples, so the whole log is rarely read."""
    if a.shape != b.shape:
        return False
    step = 1 << 16
    return all(
        np.allclose(a[k : k + step], b[k : k + step], equal_nan=True)
        for k in range(0, a.shape[0], step)
    )


def focus_limit(
    shown: NDArray[np.float64],
    h: NDArray[np.float64] | None,
    raw: NDArray[np.float64] | None = None,
) -> tuple[float | None, str]:
    """A close-up's y half-range: 1.25 × the larger of the thresholded residual
    ``shown`` and the fault threshold ``h`` over the samples shown (None: nothing to
    scale to), and a note when the raw residual ``raw`` goes beyond it."""
    span = finite_range(shown)
    top = max(abs(span[0]), abs(span[1])) if span is not None else 0.0
    if h is not None and (hspan := finite_range(h)) is not None:
        top = max(top, hspan[1])
    if top <= 0:
        return None, ""
    lim = 1.25 * top
    rspan = finite_range(raw) if raw is not None else None
    if rspan is not None and (rspan[0] < -lim or rspan[1] > lim):
        return lim, f"raw r beyond the axes: {rspan[0]:+.3g} … {rspan[1]:+.3g} N·m"
    return lim, ""
