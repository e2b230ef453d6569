"""Threshold crossings with hysteresis and minimum duration → sample intervals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fdi_replay.runs import true_runs

__all__ = ["Interval", "confirm_indices", "hysteresis", "intervals"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Interval:
    """Samples ``[start, stop)`` of one event; ``confirm`` is the index where it
    had lasted ``min_duration``; ``fault_confirm`` the same for the fault level
    (-1 when it stayed a warning)."""

    start: int
    stop: int
    confirm: int
    fault_confirm: int


def hysteresis(
    a: FloatArray,
    on: FloatArray,
    off: FloatArray | float,
    blocked: BoolArray,
    *,
    on_scale: float = 1.0,
) -> BoolArray:
    """Active where the last of (|a| > on) / (|a| < off or blocked) was an "on" (an
    "off" wins a sample where both hold). ``on_scale``: the level is ``on_scale``·on
    (made sample by sample, not as an array); ``off``: the release level per sample, or
    a number f for the level f·(on level). ``a`` may be signed (r̄) or its magnitude.
    One compiled pass; the arrays may be strided (a column of an (N, n) array)."""
    out = np.empty(a.shape[0], np.bool_)
    if isinstance(off, float | int):
        _hysteresis(a, on, float(on_scale), _NO_LEVEL, float(off), blocked, out)
    else:
        _hysteresis(a, on, float(on_scale), off, 0.0, blocked, out)
    return out


_NO_LEVEL = np.zeros(0)


@njit(cache=True, nogil=True)
def _hysteresis(  # noqa: PLR0917 - a compiled loop takes its arrays positionally
    a: FloatArray,
    on: FloatArray,
    on_scale: float,
    off: FloatArray,
    fraction: float,
    blocked: BoolArray,
    out: BoolArray,
) -> None:  # pragma: no cover - compiled
    """On at ``on_scale``·``on``; ``off`` per sample, or (when it is empty)
    ``fraction`` times the on level."""
    state = False
    scaled = off.shape[0] == 0
    for k in range(a.shape[0]):
        x = abs(a[k])
        h = on_scale * on[k]  # exact for a scale of 1
        level = fraction * h if scaled else off[k]
        if x < level or blocked[k]:
            state = False
        elif x > h:
            state = True
        out[k] = state


#: the median sampling interval at a run's start is taken over its first 64 samples
_DT_SAMPLES = 64


def confirm_indices(
    t_s: FloatArray, starts: IntArray, stops: IntArray, min_duration_s: float
) -> IntArray:
    """Per run ``[start, stop)``: the first index where it has lasted ``min_duration_s``,
    or -1. All runs at once; ``t_s`` non-decreasing.

    A run of m samples lasts ``t[last] − t[first] + dt`` (each sample stands for one
    sampling interval, dt the median over its first samples), so one sample counts as
    one period.
    """
    starts = np.asarray(starts, dtype=np.int64)
    stops = np.asarray(stops, dtype=np.int64)
    if min_duration_s <= 0 or starts.size == 0:
        return starts.copy()
    n = t_s.shape[0]
    # dt: the median of the run's first (up to 63) intervals; a one-sample run takes
    # the interval after it (0 at the end of the log)
    count = np.minimum(stops, starts + _DT_SAMPLES) - starts - 1  # intervals, 0…63
    j = np.arange(_DT_SAMPLES - 1)
    valid = j[None, :] < count[:, None]
    at = np.minimum(starts[:, None] + j[None, :], n - 2)
    d = np.where(valid, t_s[at + 1] - t_s[at], np.inf)
    d.sort(axis=1)
    rows = np.arange(starts.size)
    half = np.maximum(count // 2, 1)
    odd = d[rows, np.maximum(count // 2, 0)]
    even = (d[rows, half - 1] + d[rows, np.minimum(half, _DT_SAMPLES - 2)]) / 2.0
    one = np.where(starts + 1 < n, t_s[np.minimum(starts + 1, n - 1)] - t_s[starts], 0.0)
    dt = np.where(count == 0, one, np.where(count % 2 == 1, odd, even))
    t0 = t_s[starts]
    need = t0 + min_duration_s - dt - 1e-9 * np.maximum(1.0, np.abs(t0))
    k = np.clip(np.searchsorted(t_s, need, side="left"), starts, stops)
    out: IntArray = np.where(k < stops, k, -1).astype(np.int64)
    return out


def intervals(
    t_s: FloatArray,
    a: FloatArray,
    h_warning: FloatArray | float,
    h_fault: FloatArray,
    blocked: BoolArray,
    *,
    release_fraction: float,
    min_duration_s: float,
    merge_gap_s: float,
) -> list[Interval]:
    """Event intervals of one joint (one segment) from r̄ or |r̄| = ``a`` and its
    thresholds: ``h_warning`` per sample, or a number f for the warning level f·h_fault
    (made sample by sample). The arrays may be columns of (N, n) ones.

    ``blocked`` marks blanked samples: no event starts or spans them.
    """
    if isinstance(h_warning, float | int):
        warn_on = hysteresis(a, h_fault, release_fraction, blocked, on_scale=float(h_warning))
    else:
        warn_on = hysteresis(a, h_warning, release_fraction, blocked)
    fault_on = hysteresis(a, h_fault, release_fraction, blocked)
    fault_on &= warn_on
    starts, stops = true_runs(warn_on)
    # merge runs separated by at most merge_gap_s with no blocked sample between them:
    # run k joins run k + 1 when the gap from k's last sample to k + 1's first is short
    if merge_gap_s > 0 and starts.size > 1:
        gap = t_s[starts[1:]] - t_s[stops[:-1] - 1]
        # no blocked sample in [stop_k, start_(k+1)): counted among the blocked ones only
        at = np.flatnonzero(blocked)
        clear = np.searchsorted(at, starts[1:]) == np.searchsorted(at, stops[:-1])
        join = (gap <= merge_gap_s) & clear
        starts = starts[np.concatenate(([True], ~join))]
        stops = stops[np.concatenate((~join, [True]))]
    # fault_on ⊆ warn_on: each run of fault_on lies inside one (merged) warning run
    f_starts, f_stops = true_runs(fault_on)
    fault_ok = confirm_indices(t_s, f_starts, f_stops, min_duration_s)
    lasting = np.flatnonzero(fault_ok >= 0)  # the fault runs that are confirmed
    confirm = confirm_indices(t_s, starts, stops, min_duration_s)
    # the first confirmed fault run starting inside each warning run, if any
    first_start = f_starts[lasting]
    i = np.searchsorted(first_start, starts)
    inside = i < lasting.size
    i = np.minimum(i, max(lasting.size - 1, 0))
    if lasting.size:
        inside &= first_start[i] < stops
        fault_confirm = np.where(inside, fault_ok[lasting[i]], -1)
    else:
        fault_confirm = np.full(starts.shape, -1, np.int64)
    kept = confirm >= 0
    return [
        Interval(start=s, stop=e, confirm=c, fault_confirm=fc)
        for s, e, c, fc in zip(
            starts[kept].tolist(),
            stops[kept].tolist(),
            confirm[kept].tolist(),
            fault_confirm[kept].tolist(),
            strict=True,
        )
    ]
