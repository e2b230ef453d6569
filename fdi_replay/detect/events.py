"""Threshold crossings with hysteresis and minimum duration → sample intervals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fdi_replay.detect.filters import median_1d

__all__ = ["Interval", "hysteresis", "intervals"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Interval:
    """Samples ``[start, stop)`` of one event; ``confirm`` is the index where it
    had lasted ``min_duration``; ``fault_confirm`` the same for the fault level
    (-1 when it stayed a warning)."""

    start: int
    stop: int
    confirm: int
    fault_confirm: int


def hysteresis(a: FloatArray, on: FloatArray, off: FloatArray, blocked: BoolArray) -> BoolArray:
    """Active where the last of (a > on) / (a < off or blocked) was an "on".

    Vectorised: compare the index of the most recent "on" sample with that of the
    most recent "off" sample.
    """
    idx = np.arange(a.shape[0])
    up = (a > on) & ~blocked
    down = (a < off) | blocked
    last_up = np.maximum.accumulate(np.where(up, idx, -1))
    last_down = np.maximum.accumulate(np.where(down, idx, -1))
    out: BoolArray = last_up > last_down
    return out


def _runs(mask: BoolArray) -> list[tuple[int, int]]:
    """``[start, stop)`` of each run of True."""
    if mask.size == 0:
        return []
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1)
    return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def _confirm_index(t_s: FloatArray, start: int, stop: int, min_duration_s: float) -> int:
    """First index in [start, stop) where the run has lasted ``min_duration_s``, or -1.

    A run of m samples lasts ``t[last] − t[first] + dt`` (each sample stands for one
    sampling interval), so one sample counts as one period.
    """
    if min_duration_s <= 0:
        return start
    dt = float(t_s[start + 1] - t_s[start]) if start + 1 < t_s.shape[0] else 0.0
    if start + 1 < stop:
        dt = median_1d(np.diff(t_s[start : min(stop, start + 64)]))
    need = t_s[start] + min_duration_s - dt - 1e-9 * max(1.0, abs(float(t_s[start])))
    k = int(np.searchsorted(t_s[start:stop], need, side="left")) + start
    return k if k < stop else -1


def intervals(
    t_s: FloatArray,
    a: FloatArray,
    h_warning: FloatArray,
    h_fault: FloatArray,
    blocked: BoolArray,
    *,
    release_fraction: float,
    min_duration_s: float,
    merge_gap_s: float,
) -> list[Interval]:
    """Event intervals of one joint (one segment) from |r̄| = ``a`` and its thresholds.

    ``blocked`` marks blanked samples: no event starts or spans them.
    """
    warn_on = hysteresis(a, h_warning, release_fraction * h_warning, blocked)
    fault_on = hysteresis(a, h_fault, release_fraction * h_fault, blocked) & warn_on
    runs = _runs(warn_on)
    # merge runs separated by at most merge_gap_s
    if merge_gap_s > 0 and len(runs) > 1:
        merged = [runs[0]]
        for s, e in runs[1:]:
            ps, pe = merged[-1]
            if t_s[s] - t_s[pe - 1] <= merge_gap_s and not blocked[pe:s].any():
                merged[-1] = (ps, e)
            else:
                merged.append((s, e))
        runs = merged
    # fault_on ⊆ warn_on: each run of fault_on lies inside one (merged) warning run
    fault_runs = _runs(fault_on)
    fault_starts = np.array([fs for fs, _ in fault_runs], dtype=np.int64)
    out: list[Interval] = []
    for s, e in runs:
        c = _confirm_index(t_s, s, e, min_duration_s)
        if c < 0:
            continue
        fc = -1
        for i in range(int(np.searchsorted(fault_starts, s)), len(fault_runs)):
            fs, fe = fault_runs[i]
            if fs >= e:
                break
            k = _confirm_index(t_s, fs, fe, min_duration_s)
            if k >= 0:
                fc = k
                break
        out.append(Interval(start=s, stop=e, confirm=c, fault_confirm=fc))
    return out
