"""All events of one joint classified in one compiled call.

:func:`fdi_replay.detect.classify.classify` types one event in NumPy around compiled
scans; on a log with thousands of events (a nominal scheme's warnings) its per-call
overhead — dozens of small NumPy calls and dicts per event — is most of the
detection time. :func:`classify_many` runs the same fit, step for step and with the
same kernels (:mod:`fdi_replay.detect.fits`), for every event of a joint inside one
compiled loop, and builds each event's fit dict with the same keys in the same order.
Means are summed in NumPy's pairwise order; dot products are plain loops where NumPy
calls BLAS, so fit values agree with :func:`~fdi_replay.detect.classify.classify` to
rounding (to about 1e-9 relative on a 10-minute log, 1e-7 for a near-cancelling
excess over an hour) and the kinds are the same
(``tests/detect/test_detect_classify_batched.py`` compares both on the sample logs).
"""

from __future__ import annotations

import functools
import math
import operator
from collections.abc import Callable, Sequence

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fdi_replay.detect.classify import (
    _LEVEL_LOW,
    _LEVEL_Q,
    _MAX_FIT_S,
    _MIN_SAMPLES,
    _ONSET_S,
    _ONSET_STEPS,
    _SIGNIFICANT,
    _SMOOTH_S,
    _TAIL_S,
    _TOTAL_BAND,
    MIN_R2,
)
from fdi_replay.detect.fits import (
    _beyond,
    _fit_one,
    _onset_scan,
    _saturation_scan,
    _smoothed,
    _smoothed_lag,
    _tail_scan,
)
from fdi_replay.detect.numeric import (
    argmin,
    decay,
    dot,
    gains,
    mean,
    median,
    quantiles,
    search_right,
)
from fdi_replay.results import FaultKind

__all__ = ["Span", "classify_many"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: an event to classify: (start, stop, moving-average samples m, end of its quiet tail
#: or −1 when it has none)
Span = tuple[int, int, int, int]

_KINDS: tuple[FaultKind, ...] = ("unknown", "bias", "partial", "total", "saturation")
_UNKNOWN, _BIAS, _PARTIAL, _TOTAL, _SATURATION = range(5)
#: every value a fit may hold, by index in the kernel's output row
_FIELDS = (
    "b", "c", "rms_bias", "rms_partial", "rms_total", "rms_general", "f_bias", "f_cu",
    "u_variation", "u_corr", "onset_s", "ambiguous", "n", "mixed", "rms_saturation",
    "saturation", "tail_s", "rms_tail", "rms_tail_saturation", "rms", "r2",
)  # fmt: skip
_F = {name: k for k, name in enumerate(_FIELDS)}
# the same slots by name, for the kernel (in _FIELDS' order)
(
    _V_B, _V_C, _V_RMS_B, _V_RMS_P, _V_RMS_T, _V_RMS_G, _V_F_B, _V_F_CU, _V_U_VAR, _V_CORR,
    _V_ONSET, _V_AMBIG, _V_N, _V_MIXED, _V_RMS_SAT, _V_SAT, _V_TAIL_S, _V_RMS_TAIL,
    _V_RMS_TAIL_SAT, _V_RMS, _V_R2,
) = range(len(_FIELDS))  # fmt: skip
_BASE = _FIELDS[:13]  # b … n: every fit of a window of at least _MIN_SAMPLES
_TAIL = ("tail_s", "rms_tail", "rms_tail_saturation")
# flags of a row: the window was too short (only n), saturation was scanned, where the
# saturation level was recorded (0 not, 1 won inside the window, 2 won on the tail),
# the tail was compared
_SHORT, _SCANNED, _SAT_AT, _TAILED = range(4)


def classify_many(
    t_s: FloatArray,
    r: FloatArray,
    u: FloatArray,
    spans: Sequence[Span],
    *,
    actuated: bool,
    K: float,
    lowpass_tau_s: float,
) -> list[tuple[FaultKind, dict[str, float]]]:
    """Kind and fit of each event ``spans[k]`` of one joint, as
    :func:`~fdi_replay.detect.classify.classify` gives them (``r`` its unfiltered
    residual, ``u`` its commanded torque, ``K`` the observer gain of (4))."""
    n_ev = len(spans)
    if n_ev == 0:
        return []
    sp = np.asarray(spans, dtype=np.int64).reshape(n_ev, 4)
    vals = np.zeros((n_ev, len(_FIELDS)))
    flags = np.zeros((n_ev, 4), dtype=np.int64)
    kinds = np.zeros(n_ev, dtype=np.int64)
    _classify_events(
        np.ascontiguousarray(t_s, dtype=np.float64),
        np.ascontiguousarray(r, dtype=np.float64),
        np.ascontiguousarray(u, dtype=np.float64),
        np.ascontiguousarray(sp),
        bool(actuated), float(K), float(lowpass_tau_s), vals, flags, kinds,
    )  # fmt: skip
    # the rows as Python numbers at once (``tolist`` is exact), not one NumPy scalar each
    rows, flag_rows = vals.tolist(), flags.tolist()
    out: list[tuple[FaultKind, dict[str, float]]] = []
    for kind, v, flag in zip(kinds.tolist(), rows, flag_rows, strict=True):
        names, pick = _fit_keys(actuated, *flag)
        out.append((_KINDS[kind], dict(zip(names, pick(v), strict=True))))
    return out


@functools.cache
def _fit_keys(
    actuated: bool, short: int, scanned: int, sat_at: int, tailed: int
) -> tuple[tuple[str, ...], Callable[[list[float]], tuple[float, ...]]]:
    """The names of the values a fit holds, in the order classify adds them, and what
    picks them from the kernel's row, for one combination of a row's flags."""
    if short:
        return ("n",), lambda v: (v[_F["n"]],)
    keys: list[str] = list(_BASE)
    if not actuated:
        keys += ["rms", "r2"]
    else:
        keys.append("mixed")
        if scanned:
            keys.append("rms_saturation")
        if sat_at == 1:
            keys.append("saturation")
        if tailed:
            keys += _TAIL
        if sat_at == 2:
            keys.append("saturation")
        keys += ["rms", "r2"]
    return tuple(keys), operator.itemgetter(*(_F[k] for k in keys))


@njit(cache=True, nogil=True)
def _classify_events(  # noqa: PLR0917 - a compiled loop takes its arrays positionally
    t_all: FloatArray,
    r: FloatArray,
    u: FloatArray,
    spans: IntArray,
    actuated: bool,
    K: float,
    tau_lp: float,
    vals: FloatArray,
    flags: IntArray,
    kinds: IntArray,
) -> None:  # pragma: no cover - compiled
    for e in range(spans.shape[0]):
        kinds[e] = _classify_one(
            t_all, r, u, spans[e, 0], spans[e, 1], spans[e, 2], spans[e, 3], actuated, K,
            tau_lp, vals[e], flags[e],
        )  # fmt: skip


@njit(cache=True, nogil=True)
def _classify_one(  # noqa: PLR0917 - classify, step for step
    t_all: FloatArray,
    r: FloatArray,
    u: FloatArray,
    start: int,
    stop: int,
    window_samples: int,
    tail_stop: int,
    actuated: bool,
    K: float,
    tau_lp: float,
    v: FloatArray,
    flag: IntArray,
) -> int:  # pragma: no cover - compiled
    """The kind code of one event, its fit values in ``v`` and row flags in ``flag``."""
    if not (math.isfinite(K) and K > 0):
        K = 50.0
    start = max(0, start)
    stop = min(stop, t_all.shape[0])
    event_stop = stop
    dt = 0.0
    if stop - start > 1:
        hi = min(stop, start + 1001)
        d = np.empty(hi - start - 1)
        for i in range(d.shape[0]):
            d[i] = t_all[start + i + 1] - t_all[start + i]
        dt = median(d)
    trim_s = 2.0 / K + window_samples * dt
    if stop - start > 1:
        end_t = t_all[stop - 1] - trim_s
        fit_stop = search_right(t_all, start, stop, end_t)
        if fit_stop - start >= max(_MIN_SAMPLES, (stop - start) // 2):
            stop = fit_stop
    if dt > 0 and t_all[stop - 1] - t_all[start] > _MAX_FIT_S:  # long events: first minute
        stop = search_right(t_all, 0, t_all.shape[0], t_all[start] + _MAX_FIT_S)
    n = stop - start
    if n < _MIN_SAMPLES or not dt > 0:
        v[_V_N] = n
        flag[_SHORT] = 1
        return _UNKNOWN
    m = max(window_samples, min(round(_SMOOTH_S / dt), n // 4), 1)
    skip = min(m - 1 + math.ceil(3.0 * tau_lp / dt), n - _MIN_SAMPLES)
    ny = n - skip
    t = t_all[start:stop]
    uu = u[start:stop]  # read only (r's window is copied: the smoothing overwrites it)
    a_lag = gains(t, True, 1.0 / K)
    use_lp = tau_lp > 0 and n >= 2
    a_lp = gains(t, False, tau_lp) if use_lp else np.zeros(0)
    y = np.empty(ny)
    _smoothed(r[start:stop].copy(), a_lp, use_lp, m, skip, y)
    free = np.empty(ny)
    _smoothed(decay(t, K), a_lp, use_lp, m, skip, free)
    ff = dot(free, free)
    # fault onset inside the window: the steps on a grid over its first part
    k_max = min(n // 3, round(_ONSET_S / dt))
    n_eff = max(1.0, (n - skip) / m)
    if k_max > 0:
        step = k_max / (_ONSET_STEPS - 1)
        grid = np.empty(_ONSET_STEPS, dtype=np.int64)
        for j in range(_ONSET_STEPS - 1):
            grid[j] = int(j * step)
        grid[_ONSET_STEPS - 1] = k_max
        n_ks = 1  # the distinct steps (the grid is sorted)
        for j in range(1, _ONSET_STEPS):
            if grid[j] != grid[n_ks - 1]:
                grid[n_ks] = grid[j]
                n_ks += 1
        ks = grid[:n_ks]
    else:
        ks = np.zeros(1, dtype=np.int64)
    rms_at = np.empty(ks.shape[0])
    _onset_scan(a_lag, a_lp, use_lp, uu, y, free, ks, m, skip, rms_at)
    j_best = argmin(rms_at)
    gain = (rms_at[0] ** 2 - rms_at[j_best] ** 2) / max(rms_at[j_best] ** 2 / n_eff, 1e-30)
    best_k = int(ks[j_best]) if gain >= _SIGNIFICANT else 0
    h_on = np.zeros(n)
    h_on[best_k:] = 1.0
    work = np.empty(n + 1)
    L1 = np.empty(ny)
    _smoothed_lag(h_on, a_lag, a_lp, use_lp, m, skip, work, L1)
    f = np.empty(n)
    for i in range(n):
        f[i] = uu[i] * h_on[i]
    Lu = np.empty(ny)
    _smoothed_lag(f, a_lag, a_lp, use_lp, m, skip, work, Lu)
    tmp = np.empty(ny)
    for i in range(ny):
        tmp[i] = y[i] * y[i]
    energy = math.sqrt(mean(tmp))

    # bias, partial, total (r₀ only) and the general b + c·u, each with the free response
    A = np.zeros((ny, 3))
    M = np.empty((ny, 3))
    bw = np.empty(ny)
    perm = np.empty(3, dtype=np.int64)
    cw = np.empty(3)
    coef = np.empty(3)
    A[:, 0], A[:, 1] = L1, free
    rms_b = _fit_one(A, y, M, bw, perm, cw, coef)
    b, r0_b = coef[0], coef[1]
    A[:, 0] = Lu
    rms_p = _fit_one(A, y, M, bw, perm, cw, coef)
    c, r0_p = coef[0], coef[1]
    A[:, 0], A[:, 1] = free, 0.0
    for i in range(ny):
        tmp[i] = y[i] - Lu[i]
    rms_t = _fit_one(A, tmp, M, bw, perm, cw, coef)
    r0_t = coef[0]
    A[:, 0], A[:, 1], A[:, 2] = L1, Lu, free
    rms_g = _fit_one(A, y, M, bw, perm, cw, coef)
    # how much u varies: correlation of L[1] and L[u] after removing the free response
    p1, pu = dot(free, L1) / ff, dot(free, Lu) / ff
    res1, resu = np.empty(ny), np.empty(ny)
    for i in range(ny):
        res1[i] = L1[i] - free[i] * p1
        resu[i] = Lu[i] - free[i] * pu
    denom = math.sqrt(dot(res1, res1)) * math.sqrt(dot(resu, resu))
    corr = abs(dot(res1, resu) / denom) if denom > 0 else 1.0
    for i in range(n):
        f[i] = uu[i] * uu[i]
    u_rms = math.sqrt(mean(f))
    u_mean = mean(uu)
    for i in range(n):
        f[i] = (uu[i] - u_mean) * (uu[i] - u_mean)
    u_var = math.sqrt(mean(f)) / u_rms if u_rms > 0 else 0.0
    noise = max(rms_g**2, 1e-12 * max(energy**2, 1e-30)) / n_eff

    if _TOTAL_BAND[0] <= c <= _TOTAL_BAND[1]:
        cu_kind, rms_cu = _TOTAL, min(rms_p, rms_t)
    elif 0.0 < c < _TOTAL_BAND[0]:
        cu_kind, rms_cu = _PARTIAL, rms_p
    else:
        cu_kind, rms_cu = _UNKNOWN, rms_p
    f_b = max(0.0, rms_b**2 - rms_g**2) / noise
    f_cu = max(0.0, rms_cu**2 - rms_g**2) / noise
    v[_V_B], v[_V_C], v[_V_RMS_B], v[_V_RMS_P], v[_V_RMS_T] = b, c, rms_b, rms_p, rms_t
    v[_V_RMS_G], v[_V_F_B], v[_V_F_CU], v[_V_U_VAR], v[_V_CORR] = rms_g, f_b, f_cu, u_var, corr
    v[_V_ONSET], v[_V_AMBIG], v[_V_N] = t[best_k], 0.0, n

    if not actuated:  # passive joint: u is never delivered, u_f = u
        v[_V_RMS] = rms_t
        v[_V_R2] = 1.0 - (rms_t / energy) ** 2 if energy > 0 else 0.0
        return _TOTAL if v[_V_R2] >= MIN_R2 else _UNKNOWN

    if cu_kind == _UNKNOWN or (f_b < _SIGNIFICANT and f_cu < _SIGNIFICANT) or f_b <= f_cu:
        kind, rms = _BIAS, rms_b
        v[_V_AMBIG] = 1.0 if (cu_kind != _UNKNOWN and f_cu < _SIGNIFICANT) else 0.0
    else:
        kind, rms = cu_kind, rms_cu
    v[_V_MIXED] = 1.0 if min(f_b, f_cu) > _SIGNIFICANT else 0.0

    # saturation: the levels of |u| in the window and below them
    levels = _levels(uu)
    if levels.shape[0]:
        rms_l = np.empty(levels.shape[0])
        _saturation_scan(a_lag, a_lp, use_lp, uu, h_on, y, free, levels, m, skip, rms_l)
        j = argmin(rms_l)
        s_best, rms_s_best = levels[j], rms_l[j]
        flag[_SCANNED] = 1
        v[_V_RMS_SAT] = rms_s_best
        gain = (rms**2 - rms_s_best**2) / max(min(rms_g, rms_s_best) ** 2 / n_eff, 1e-30)
        if gain > _SIGNIFICANT:
            v[_V_SAT] = s_best
            flag[_SAT_AT] = 1
            kind, rms = _SATURATION, rms_s_best
        elif tail_stop >= 0 and -gain < _SIGNIFICANT:
            unit = kind == _TOTAL and rms_t <= rms_p
            r0_c = r0_b if kind == _BIAS else (r0_t if unit else r0_p)
            tail_end = min(tail_stop, event_stop + round(_TAIL_S / dt))
            if tail_end - event_stop >= max(_MIN_SAMPLES, m):
                out = np.empty(2)
                n_tail = _tail_fit(
                    t_all, r, u, start, tail_end, event_stop, K, tau_lp, m, skip, best_k,
                    uu, h_on, y, free, ff, a_lag, a_lp, use_lp, s_best, kind == _BIAS,
                    1.0 if unit else (b if kind == _BIAS else c), r0_c, out,
                )  # fmt: skip
                rms_tc, rms_ts = out[0], out[1]
                flag[_TAILED] = 1
                v[_V_TAIL_S], v[_V_RMS_TAIL], v[_V_RMS_TAIL_SAT] = n_tail * dt, rms_tc, rms_ts
                tail_gain = (rms_tc**2 - rms_ts**2) / max(rms_g**2 / max(1.0, n_tail / m), 1e-30)
                explains = rms_tc > 0 and 1.0 - (rms_ts / rms_tc) ** 2 >= MIN_R2
                if tail_gain > _SIGNIFICANT and explains:
                    v[_V_SAT] = s_best
                    flag[_SAT_AT] = 2
                    kind, rms = _SATURATION, rms_s_best
    v[_V_RMS] = rms
    v[_V_R2] = 1.0 - (rms / energy) ** 2 if energy > 0 else 0.0
    if v[_V_R2] < MIN_R2:
        kind = _UNKNOWN
    return kind


@njit(cache=True, nogil=True)
def _levels(uu: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """The saturation levels tried: quantiles of |u| in the window and fractions of its
    smallest value, those above 0."""
    n = uu.shape[0]
    au = np.empty(n)
    for i in range(n):
        au[i] = abs(uu[i])
    qs = quantiles(au, _LEVEL_Q)
    low = au.min()
    levels = np.empty(qs.shape[0] + _LEVEL_LOW.shape[0])
    k = 0
    for j in range(levels.shape[0]):
        x = qs[j] if j < qs.shape[0] else low * _LEVEL_LOW[j - qs.shape[0]]
        if x > 0:
            levels[k] = x
            k += 1
    return levels[:k]


@njit(cache=True, nogil=True)
def _tail_fit(  # noqa: PLR0917
    t_all: FloatArray,
    r: FloatArray,
    u: FloatArray,
    start: int,
    tail_end: int,
    event_stop: int,
    K: float,
    tau_lp: float,
    m: int,
    skip: int,
    onset: int,
    uu: FloatArray,
    h_on: FloatArray,
    y: FloatArray,
    free: FloatArray,
    ff: float,
    a_lag: FloatArray,
    a_lp: FloatArray,
    use_lp: bool,
    level: float,
    bias: bool,
    coef: float,
    r0_c: float,
    out: FloatArray,
) -> int:  # pragma: no cover - compiled
    """The chosen model and saturation at ``level`` continued over the quiet after the
    event (saturation's r₀ fitted on the window): ``out`` ← both rms; the tail's samples."""
    n, ny = uu.shape[0], y.shape[0]
    sat_f = np.empty(n)
    for i in range(n):
        sat_f[i] = _beyond(uu[i], level) * h_on[i]
    z = np.empty(ny)
    _smoothed_lag(sat_f, a_lag, a_lp, use_lp, m, skip, np.empty(n + 1), z)
    for i in range(ny):
        z[i] = y[i] - z[i]
    r0_s = dot(free, z) / ff if ff > 0 else 0.0  # one regressor: closed form
    t_tail = t_all[start:tail_end]
    use_lp_t = tau_lp > 0 and t_tail.shape[0] >= 2
    n_tail = _tail_scan(
        gains(t_tail, True, 1.0 / K),
        gains(t_tail, False, tau_lp) if use_lp_t else np.zeros(0),
        use_lp_t, r[start:tail_end], u[start:tail_end], decay(t_tail, K),
        event_stop - start, onset, m, skip, level, bias, coef, r0_c, r0_s, out,
    )  # fmt: skip
    return int(n_tail)
