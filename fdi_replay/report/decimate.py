"""Plot decimation: keep the minimum and maximum of each pixel column.

Analysis runs on every sample; only the figures see fewer points. For a trace of
``N`` samples drawn ``width`` pixels wide, samples are grouped into ``width``
consecutive bins and each bin contributes its minimum and its maximum, in time
order, so spikes and envelopes look exactly as they would undecimated.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "column_stats",
    "finite_range",
    "minmax_decimate",
    "minmax_indices",
    "minmax_indices_columns",
    "minmax_indices_numpy",
]


@njit(cache=True, nogil=True)
def _bin_extrema_columns(
    y: NDArray[np.float64], per_bin: int
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:  # pragma: no cover
    """Per column of the 2-D ``y`` and per bin of ``per_bin`` rows (the last may be
    shorter), the indices of the bin's first minimum and first maximum (a NaN counts as
    +∞ for the minimum and −∞ for the maximum, as ``numpy.argmin``/``argmax`` of
    :func:`minmax_indices_numpy` see it), in increasing order, each once; column j's are
    ``out[j, :count[j]]``. Bin after bin: a bin's rows of a C-ordered array (an hour's
    9 000 rows of 7 joints are 0.5 MB) are fetched from memory for its first column and
    read from the cache for the others, where each column on its own would fetch every
    other column's bytes as well. No copy of ``y``."""
    n, c = y.shape
    out = np.empty((c, 2 * (-(-n // per_bin))), np.intp)
    count = np.zeros(c, np.intp)
    for a in range(0, n, per_bin):
        b = min(a + per_bin, n)
        for j in range(c):
            lo = hi = a
            vlo = vhi = y[a, j]
            if math.isnan(vlo):
                vlo, vhi = math.inf, -math.inf
            for k in range(a + 1, b):
                v = y[k, j]  # a NaN compares false: never a new minimum or maximum
                if v < vlo:
                    vlo, lo = v, k
                if v > vhi:
                    vhi, hi = v, k
            first, second = min(lo, hi), max(lo, hi)
            m = count[j]
            out[j, m] = first
            m += 1
            if second != first:
                out[j, m] = second
                m += 1
            count[j] = m
    return out, count


@njit(cache=True, nogil=True)
def _finite_range(y: NDArray[np.float64]) -> tuple[float, float, int]:  # pragma: no cover
    lo, hi, m = math.inf, -math.inf, 0
    for v in y:
        if math.isfinite(v):
            m += 1
            lo = min(lo, v)
            hi = max(hi, v)
    return lo, hi, m


def finite_range(y: NDArray[np.float64]) -> tuple[float, float] | None:
    """(min, max) of the finite values of ``y`` (None if there are none): one compiled
    pass, no filtered copy."""
    lo, hi, m = _finite_range(np.asarray(y, dtype=np.float64))
    return (lo, hi) if m else None


def minmax_indices(y: NDArray[np.float64], width: int) -> NDArray[np.intp]:
    """Sample indices to draw for ``y`` (N,) at ``width`` pixel columns.

    Returns all indices when ``N <= 2·width``; otherwise, per bin, the indices of
    its minimum and maximum in increasing order. NaNs are kept where a bin holds
    only NaNs (so gaps stay gaps). Compiled; the same indices as
    :func:`minmax_indices_numpy`.
    """
    n = int(y.shape[0])
    return minmax_indices_columns(y.reshape(n, 1), width)[0]  # a view of y as one column


def minmax_indices_columns(y: NDArray[np.float64], width: int) -> list[NDArray[np.intp]]:
    """``[minmax_indices(y[:, j], width) for j in ...]`` of a 2-D ``y`` (each joint's
    column of an (N, n) signal), the same indices, made bin by bin for every column."""
    n, c = int(y.shape[0]), int(y.shape[1])
    width = max(int(width), 1)
    if n <= 2 * width:
        return [np.arange(n, dtype=np.intp) for _ in range(c)]
    out, count = _bin_extrema_columns(np.asarray(y, dtype=np.float64), -(-n // width))
    return [out[j, : count[j]] for j in range(c)]


def minmax_indices_numpy(y: NDArray[np.float64], width: int) -> NDArray[np.intp]:
    """:func:`minmax_indices` in NumPy (the reference the compiled one is held to)."""
    n = int(y.shape[0])
    width = max(int(width), 1)
    if n <= 2 * width:
        return np.arange(n, dtype=np.intp)
    per_bin = -(-n // width)  # ceil
    bins = -(-n // per_bin)
    full = n // per_bin  # whole bins: a view of y, no copy
    grid = y[: full * per_bin].reshape(full, per_bin)
    if np.isnan(y).any():
        nan = np.isnan(grid)
        lo = np.argmin(np.where(nan, np.inf, grid), axis=1)
        hi = np.argmax(np.where(nan, -np.inf, grid), axis=1)
    else:
        lo = np.argmin(grid, axis=1)
        hi = np.argmax(grid, axis=1)
    if bins > full:  # the last, shorter bin (as if padded with its last value)
        tail = y[full * per_bin :]
        finite = ~np.isnan(tail)
        lo = np.append(lo, np.argmin(np.where(finite, tail, np.inf)))
        hi = np.append(hi, np.argmax(np.where(finite, tail, -np.inf)))
    base = np.arange(bins, dtype=np.intp) * per_bin
    first = base + np.minimum(lo, hi)
    second = base + np.maximum(lo, hi)
    idx = np.stack([first, second], axis=1).reshape(-1)
    idx = np.minimum(idx, n - 1)
    return np.unique(idx)


def minmax_decimate(
    t: NDArray[np.float64], y: NDArray[np.float64], width: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(t, y)`` reduced to the min/max of each of ``width`` columns."""
    idx = minmax_indices(y, width)
    return t[idx], y[idx]


def column_stats(
    t: NDArray[np.float64], y: NDArray[np.float64], width: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per pixel column: time at its centre, min, max and mean of ``y`` (NaNs ignored).

    For noisy traces (velocities from quantized positions, raw residuals) drawn
    as a min/max band with the column mean on top. Short series come back whole
    (min = max = mean = y).
    """
    n = int(y.shape[0])
    width = max(int(width), 1)
    if n <= 2 * width:
        return t.copy(), y.copy(), y.copy(), y.copy()
    per_bin = -(-n // width)
    bins = -(-n // per_bin)
    pad = bins * per_bin - n
    grid = np.concatenate([y, np.full(pad, np.nan)]).reshape(bins, per_bin)
    tg = np.concatenate([t, np.full(pad, np.nan)]).reshape(bins, per_bin)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            lo = np.nanmin(grid, axis=1)
            hi = np.nanmax(grid, axis=1)
            mean = np.nanmean(grid, axis=1)
            tc = np.nanmean(tg, axis=1)
    return tc, lo, hi, mean
