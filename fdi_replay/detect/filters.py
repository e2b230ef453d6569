"""Causal residual filters (moving average, first-order low-pass), per segment."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "filter_signal",
    "lowpass",
    "lowpass_gains",
    "lowpass_with",
    "median_1d",
    "median_dt",
    "moving_average",
    "samples_for",
    "window_samples",
]

FloatArray = NDArray[np.float64]


def median_dt(t_s: FloatArray) -> float:
    """The median sampling interval of ``t_s`` [s] (0 with fewer than two samples)."""
    return float(np.median(np.diff(t_s))) if t_s.shape[0] > 1 else 0.0


def samples_for(window_s: float, dt: float) -> int:
    """Moving-average length for ``window_s`` at the sampling interval ``dt``."""
    if window_s <= 0 or not dt > 0:
        return 1
    return max(1, round(window_s / dt))


def window_samples(t_s: FloatArray, window_s: float) -> int:
    """Moving-average length in samples: ``max(1, round(window_s / median dt))``."""
    if window_s <= 0 or t_s.shape[0] < 2:
        return 1
    return samples_for(window_s, median_dt(t_s))


def moving_average(x: FloatArray, m: int) -> FloatArray:
    """Causal mean of the last ``m`` samples along axis 0 (fewer at the start).

    Over backward differences this telescopes: the mean of
    ``(q_k − q_{k−1})/dt`` over ``m`` samples is ``(q_k − q_{k−m})/(m·dt)``.
    Computed from the running sum S: ``S_k/(k+1)`` for k < m, else ``(S_k − S_{k−m})/m``.
    """
    if m <= 1 or x.shape[0] == 0:
        return np.array(x, dtype=np.float64, copy=True)
    x2 = np.ascontiguousarray(x, dtype=np.float64).reshape(x.shape[0], -1)
    out = np.empty_like(x2)
    _moving_average_columns(x2, m, out)
    return out.reshape(x.shape)


@njit(cache=True, nogil=True)
def _moving_average_columns(
    x: FloatArray, m: int, out: FloatArray
) -> None:  # pragma: no cover - compiled
    """:func:`moving_average` of each column of a 2-D ``x`` (the running sum in ``out``;
    ``out`` may be ``x`` itself)."""
    n, c = x.shape
    if n:  # the running sums, row after row (each column's sum in its order)
        for j in range(c):
            out[0, j] = 0.0 + x[0, j]
    for k in range(1, n):
        for j in range(c):
            out[k, j] = out[k - 1, j] + x[k, j]
    for k in range(n - 1, -1, -1):  # from the end: S_{k−m} is still the running sum
        for j in range(c):
            out[k, j] = out[k, j] / (k + 1) if k < m else (out[k, j] - out[k - m, j]) / m


def median_1d(x: FloatArray) -> float:
    """``float(np.median(x))`` for a non-empty finite 1-D ``x``, without its dispatch
    (which costs more than the partition on the short windows of events)."""
    n = x.shape[0]
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, [k - 1, k])
    return float((part[k - 1] + part[k]) / 2.0)


def lowpass(t_s: FloatArray, x: FloatArray, tau_s: float) -> FloatArray:
    """First-order low-pass ``τ ẏ + y = x``, exact for piecewise-constant input.

    ``y_0 = x_0``; ``y_k = y_{k−1} + (1 − e^{−Δt_k/τ})(x_k − y_{k−1})``, along axis 0.
    """
    if tau_s <= 0 or x.shape[0] < 2:
        return np.array(x, dtype=np.float64, copy=True)
    return lowpass_with(lowpass_gains(t_s, tau_s), x)


def lowpass_gains(t_s: FloatArray, tau_s: float) -> FloatArray:
    """The gains ``1 − e^{−Δt_k/τ}`` of :func:`lowpass` on the time stamps ``t_s``
    (computed once, for filtering many signals on the same samples)."""
    return np.asarray(1.0 - np.exp(-np.diff(t_s) / tau_s), dtype=np.float64)


def lowpass_with(a: FloatArray, x: FloatArray) -> FloatArray:
    """:func:`lowpass` of ``x`` along axis 0 with the gains ``a`` of :func:`lowpass_gains`."""
    y = np.array(x, dtype=np.float64, copy=True)
    if y.shape[0] < 2:
        return y
    if y.ndim == 2:
        y = np.ascontiguousarray(y)
        _lowpass_columns(a, y)
    else:
        _lowpass_loop(a, y)
    return y


@njit(cache=True, nogil=True)
def _lowpass_loop(a: FloatArray, y: FloatArray) -> None:  # pragma: no cover - compiled
    for k in range(1, y.shape[0]):
        y[k] = y[k - 1] + a[k - 1] * (y[k] - y[k - 1])


@njit(cache=True, nogil=True)
def _lowpass_columns(a: FloatArray, y: FloatArray) -> None:  # pragma: no cover - compiled
    """The loop of :func:`lowpass` over the columns of a 2-D ``y`` (row-major)."""
    for k in range(1, y.shape[0]):
        ak = a[k - 1]
        for j in range(y.shape[1]):
            y[k, j] = y[k - 1, j] + ak * (y[k, j] - y[k - 1, j])


def filter_signal(
    t_s: FloatArray,
    x: FloatArray,
    *,
    window_s: float,
    lowpass_tau_s: float,
    segments: Sequence[tuple[int, int]],
    dts: Sequence[float] | None = None,
    gains: Sequence[FloatArray] | None = None,
) -> FloatArray:
    """Moving average then low-pass, restarted at each segment (samples outside stay).

    ``dts``: each segment's :func:`median_dt`, when the caller has it (a detection
    filters several signals on the same segments); ``gains``: each segment's
    :func:`lowpass_gains` for ``lowpass_tau_s``, likewise (on an hour each is 29 MB)."""
    out = np.array(x, dtype=np.float64, copy=True)  # filtered in place, segment by segment
    for k, (start, stop) in enumerate(segments):
        if stop <= start:
            continue
        ts = t_s[start:stop]
        m = window_samples(ts, window_s) if dts is None else samples_for(window_s, dts[k])
        seg = out[start:stop]  # rows of a C-ordered array: a contiguous view
        if m > 1:  # each sample is read before its running sum overwrites it
            cols = seg.reshape(seg.shape[0], -1)
            _moving_average_columns(cols, m, cols)
        if lowpass_tau_s > 0 and seg.shape[0] >= 2:
            a = lowpass_gains(ts, lowpass_tau_s) if gains is None else gains[k]
            if seg.ndim == 2:
                _lowpass_columns(a, seg)
            else:
                _lowpass_loop(a, seg)
    return out
