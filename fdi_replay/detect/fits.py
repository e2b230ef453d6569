"""Compiled least squares for the event classification (:mod:`fdi_replay.detect.classify`).

An event window is short (tens to hundreds of samples) and its candidates are few
columns each, so LAPACK's set-up (about 15 µs per small SVD) and NumPy's per-call
overhead cost more than the arithmetic. Here each design is solved by Householder QR
with column pivoting in a compiled loop, and the two candidate scans of a window —
the fault onset t_on and the saturation level s — build their lagged, smoothed
columns in the same loop instead of as (n, G) arrays; so does the comparison of the
chosen model and saturation over the quiet after an event (:func:`tail_rms`).

The lag L of (5) ẋ = K(f − x), x(t₀) = 0, and the fit's smoothing (a moving average
of m samples, then optionally a first-order low-pass, the first ``skip`` samples
dropped) are one :class:`WindowFilter` per window: its array methods serve the
classification's NumPy code, and the scans run the same kernels of
:mod:`fdi_replay.detect.filters` on its gains, so both give the same values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fdi_replay.detect.filters import (
    _lowpass_columns,
    _lowpass_loop,
    _moving_average_columns,
    lowpass_gains,
    lowpass_with,
    moving_average,
)

__all__ = ["WindowFilter", "lstsq_many", "onset_rms", "saturation_rms", "tail_rms"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def lstsq_many(A: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Least squares of ``y`` on each of the G designs ``A`` (G, n, p) at once.

    ``y`` is one target (n,) for every design or one per design (G, n). Returns the
    coefficients (G, p) and the rms of each fit's residual (G,). Householder QR with
    column pivoting per design; columns whose pivot falls below ``eps·max(n, p)``
    times the largest column norm are dropped, as :func:`numpy.linalg.lstsq` drops
    small singular values: a rank-deficient design (a column of zeros, which pads a
    smaller design to p columns, or two collinear columns) gets the basic solution,
    those columns' coefficients 0 — its fitted values and rms are those of the
    minimum-norm solution.
    """
    A = np.ascontiguousarray(A, dtype=np.float64)
    Y = np.ascontiguousarray(np.broadcast_to(y, A.shape[:2]), dtype=np.float64)
    coef = np.zeros((A.shape[0], A.shape[2]))
    rms = np.zeros(A.shape[0])
    _lstsq_qr(A, Y, coef, rms)
    return coef, rms


@dataclass(frozen=True)
class WindowFilter:
    """The lag L of (5) and the fit's smoothing S on one event window's time stamps.

    L[f]: ẋ = K(f − x), x(t₀) = 0, exact for f held over each interval (a zero input
    prepended at t₀, Δt = 0). S: a moving average of ``m`` samples, then the low-pass
    of time constant ``lowpass_tau_s`` when it is > 0, the first ``skip`` samples
    dropped. The gains are computed once per window, for every candidate signal.
    """

    K: float
    m: int
    skip: int
    a_lag: FloatArray  # gains of L (n)
    a_lp: FloatArray  # gains of the low-pass (n − 1), empty when it is off
    use_lp: bool

    @classmethod
    def of(cls, t: FloatArray, K: float, m: int, skip: int, lowpass_tau_s: float) -> WindowFilter:
        """The filter on the time stamps ``t``."""
        use_lp = lowpass_tau_s > 0 and t.shape[0] >= 2
        return cls(
            K=K,
            m=m,
            skip=skip,
            a_lag=lowpass_gains(np.concatenate(([t[0]], t)), 1.0 / K),
            a_lp=lowpass_gains(t, lowpass_tau_s) if use_lp else np.zeros(0),
            use_lp=use_lp,
        )

    def lag(self, f: FloatArray) -> FloatArray:
        """L[f] along axis 0 (all samples)."""
        zero = np.zeros((1, *f.shape[1:]))
        return lowpass_with(self.a_lag, np.concatenate((zero, f)))[1:]

    def smooth(self, x: FloatArray) -> FloatArray:
        """S[x] along axis 0 (``len(x) − skip`` samples)."""
        y = moving_average(x, self.m)
        return (lowpass_with(self.a_lp, y) if self.use_lp else y)[self.skip :]


def onset_rms(
    wf: WindowFilter, u: FloatArray, y: FloatArray, free: FloatArray, ks: IntArray
) -> FloatArray:
    """rms of the fit of ``y`` on [S·L[H_k], S·L[H_k·u], free] for each onset k in ``ks``.

    H_k is the step at sample k, L and S those of ``wf``; ``y`` and ``free`` are
    already smoothed (``n − skip`` samples).
    """
    out = np.empty(ks.shape[0])
    _onset_scan(wf.a_lag, wf.a_lp, wf.use_lp, np.ascontiguousarray(u, dtype=np.float64), y,
                free, ks, wf.m, wf.skip, out)  # fmt: skip
    return out


def saturation_rms(  # noqa: PLR0917 - the window's signals, then the candidates
    wf: WindowFilter,
    u: FloatArray,
    h_on: FloatArray,
    y: FloatArray,
    free: FloatArray,
    levels: FloatArray,
) -> FloatArray:
    """rms of ``y − S·L[(u − clip(u, ±s))·h_on]`` after its best multiple of ``free``,
    for each level s in ``levels`` (the saturation candidates of a window)."""
    out = np.empty(levels.shape[0])
    _saturation_scan(wf.a_lag, wf.a_lp, wf.use_lp, np.ascontiguousarray(u, dtype=np.float64),
                     np.ascontiguousarray(h_on, dtype=np.float64), y, free, levels, wf.m,
                     wf.skip, out)  # fmt: skip
    return out


def tail_rms(
    wf: WindowFilter,
    t: FloatArray,
    r: FloatArray,
    u: FloatArray,
    *,
    first: int,
    onset: int,
    level: float,
    bias: bool,
    coef: float,
    r0_c: float,
    r0_s: float,
) -> tuple[float, float, int]:
    """rms, over the samples from ``first`` on (after the event), of the smoothed r
    against the chosen model — ``coef``·S·L[H] (bias) or ``coef``·S·L[u·H] — and
    against saturation at ``level``, S·L[(u − clip(u, ±level))·H], both continued with
    their window's r₀·free; H the step at ``onset``; L and S those of ``wf``, which
    is on the time stamps ``t`` (the window and its tail). Also the number of samples."""
    out = np.empty(2)
    e_free = np.exp(-wf.K * (t - t[0]))  # the lag's free response, before smoothing
    n_tail = _tail_scan(wf.a_lag, wf.a_lp, wf.use_lp, np.ascontiguousarray(r, dtype=np.float64),
                        np.ascontiguousarray(u, dtype=np.float64), e_free, first, onset, wf.m,
                        wf.skip, level, bias, coef, r0_c, r0_s, out)  # fmt: skip
    return float(out[0]), float(out[1]), int(n_tail)


@njit(cache=True, nogil=True)
def _beyond(x: float, s: float) -> float:  # pragma: no cover - compiled
    """``x − clip(x, ±s)``: the part of a command beyond the saturation level ``s``."""
    return x - min(max(x, -s), s)


@njit(cache=True, nogil=True)
def _smoothed(  # noqa: PLR0917 - a compiled loop takes its arrays positionally
    x: FloatArray, a_lp: FloatArray, use_lp: bool, m: int, skip: int, col: FloatArray
) -> None:  # pragma: no cover - compiled
    """``col`` ← S·x (``len(x) − skip`` samples), ``x`` overwritten, by the kernels of
    :mod:`fdi_replay.detect.filters` (the moving average, then the low-pass)."""
    n = x.shape[0]
    if m > 1:
        out = np.empty((n, 1))
        _moving_average_columns(x.reshape((n, 1)), m, out)
        x[:] = out[:, 0]
    if use_lp:
        _lowpass_loop(a_lp, x)
    col[:] = x[skip:]


@njit(cache=True, nogil=True)
def _smoothed_lag(  # noqa: PLR0917
    f: FloatArray,
    a_lag: FloatArray,
    a_lp: FloatArray,
    use_lp: bool,
    m: int,
    skip: int,
    work: FloatArray,
    col: FloatArray,
) -> None:  # pragma: no cover - compiled
    """``col`` ← S·L[f] (``len(f) − skip`` samples); ``work`` (``len(f) + 1``) holds
    [0, f] for the lag."""
    work[0] = 0.0
    work[1:] = f
    _lowpass_loop(a_lag, work)  # the lag: lowpass_with(a_lag, [0, f])[1:]
    _smoothed(work[1:], a_lp, use_lp, m, skip, col)


#: filter chains run side by side in the scans: each sample of the lag and the moving
#: average depends on the one before, so one chain at a time waits on every step;
#: columns of this many interleaved keep the arithmetic units busy (and vectorise)
_LANES = 16


@njit(cache=True, nogil=True)
def _smoothed_lag_lanes(
    F: FloatArray, a_lag: FloatArray, a_lp: FloatArray, use_lp: bool, m: int
) -> None:  # pragma: no cover - compiled
    """Each column of ``F`` (n + 1, c), holding [0; f], ← [0; S·L[f]] in place: the lag,
    the moving average and the low-pass of :func:`_smoothed_lag`, by the row-major
    column kernels of :mod:`fdi_replay.detect.filters` (each column the same operations
    in the same order as one chain: the same numbers), the columns interleaved."""
    _lowpass_columns(a_lag, F)  # the lag
    x = F[1:]
    if m > 1:
        _moving_average_columns(x, m, x)
    if use_lp:
        _lowpass_columns(a_lp, x)


@njit(cache=True, nogil=True)
def _onset_scan(  # noqa: PLR0917
    a_lag: FloatArray,
    a_lp: FloatArray,
    use_lp: bool,
    u: FloatArray,
    y: FloatArray,
    free: FloatArray,
    ks: IntArray,
    m: int,
    skip: int,
    out: FloatArray,
) -> None:  # pragma: no cover - compiled
    """``out[g]`` ← the rms of the fit of ``y`` on S·L[1{i ≥ k}], S·L[u·1{i ≥ k}] and the
    free response, for each onset ``k = ks[g]``; the onsets' filters in lanes."""
    n = u.shape[0]
    ny = n - skip
    G = ks.shape[0]
    per = _LANES // 2  # onsets per pass: two columns each
    F = np.empty((n + 1, 2 * per))
    A = np.empty((ny, 3))
    M = np.empty((ny, 3))
    b = np.empty(ny)
    perm = np.empty(3, dtype=np.int64)
    c = np.empty(3)
    coef = np.empty(3)
    for g0 in range(0, G, per):
        g1 = min(g0 + per, G)
        for j in range(per):
            k = ks[min(g0 + j, G - 1)]  # a last, short pass repeats its last onset
            F[0, 2 * j] = 0.0
            F[0, 2 * j + 1] = 0.0
            for i in range(n):
                F[i + 1, 2 * j] = 1.0 if i >= k else 0.0
                F[i + 1, 2 * j + 1] = (1.0 if i >= k else 0.0) * u[i]
        _smoothed_lag_lanes(F, a_lag, a_lp, use_lp, m)
        for g in range(g0, g1):
            j = g - g0
            for i in range(ny):
                A[i, 0] = F[1 + skip + i, 2 * j]
                A[i, 1] = F[1 + skip + i, 2 * j + 1]
                A[i, 2] = free[i]
            out[g] = _fit_one(A, y, M, b, perm, c, coef)


@njit(cache=True, nogil=True)
def _saturation_scan(  # noqa: PLR0917
    a_lag: FloatArray,
    a_lp: FloatArray,
    use_lp: bool,
    u: FloatArray,
    h_on: FloatArray,
    y: FloatArray,
    free: FloatArray,
    levels: FloatArray,
    m: int,
    skip: int,
    out: FloatArray,
) -> None:  # pragma: no cover - compiled
    """``out[g]`` ← the rms of ``y − S·L[(u − clip(u, ±s))·h_on]`` less its free-response
    share, for each level ``s = levels[g]``; the levels' filters in lanes."""
    n = u.shape[0]
    ny = n - skip
    G = levels.shape[0]
    F = np.empty((n + 1, _LANES))
    col = np.empty(ny)
    ff = 0.0
    for i in range(ny):
        ff += free[i] * free[i]
    for g0 in range(0, G, _LANES):
        g1 = min(g0 + _LANES, G)
        for j in range(_LANES):
            s = levels[min(g0 + j, G - 1)]
            F[0, j] = 0.0
            for i in range(n):
                F[i + 1, j] = _beyond(u[i], s) * h_on[i]
        _smoothed_lag_lanes(F, a_lag, a_lp, use_lp, m)
        for g in range(g0, g1):
            j = g - g0
            for i in range(ny):
                col[i] = y[i] - F[1 + skip + i, j]
            if ff > 0.0:  # the free response's share removed (r₀ in closed form)
                fe = 0.0
                for i in range(ny):
                    fe += free[i] * col[i]
                r0 = fe / ff
                for i in range(ny):
                    col[i] -= free[i] * r0
            ss = 0.0
            for i in range(ny):
                ss += col[i] * col[i]
            out[g] = math.sqrt(ss / ny)


@njit(cache=True, nogil=True)
def _tail_scan(  # noqa: PLR0917
    a_lag: FloatArray,
    a_lp: FloatArray,
    use_lp: bool,
    r: FloatArray,
    u: FloatArray,
    e_free: FloatArray,
    first: int,
    onset: int,
    m: int,
    skip: int,
    level: float,
    bias: bool,
    coef: float,
    r0_c: float,
    r0_s: float,
    out: FloatArray,
) -> int:  # pragma: no cover - compiled
    n = u.shape[0]
    ny = n - skip
    f = np.empty(n)
    work = np.empty(n + 1)
    free = np.empty(ny)
    y = np.empty(ny)
    pred_c = np.empty(ny)
    pred_s = np.empty(ny)
    f[:] = e_free
    _smoothed(f, a_lp, use_lp, m, skip, free)
    f[:] = r
    _smoothed(f, a_lp, use_lp, m, skip, y)
    for i in range(n):
        h = 1.0 if i >= onset else 0.0
        f[i] = h if bias else u[i] * h
    _smoothed_lag(f, a_lag, a_lp, use_lp, m, skip, work, pred_c)
    for i in range(n):
        h = 1.0 if i >= onset else 0.0
        f[i] = _beyond(u[i], level) * h
    _smoothed_lag(f, a_lag, a_lp, use_lp, m, skip, work, pred_s)
    k = max(first - skip, 0)
    ss_c = 0.0
    ss_s = 0.0
    for i in range(k, ny):
        e_c = y[i] - (coef * pred_c[i] + r0_c * free[i])
        e_s = y[i] - (pred_s[i] + r0_s * free[i])
        ss_c += e_c * e_c
        ss_s += e_s * e_s
    count = ny - k
    out[0] = math.sqrt(ss_c / count) if count > 0 else math.nan
    out[1] = math.sqrt(ss_s / count) if count > 0 else math.nan
    return int(count)


@njit(cache=True, nogil=True)
def _lstsq_qr(
    A: FloatArray, Y: FloatArray, coef: FloatArray, rms: FloatArray
) -> None:  # pragma: no cover - compiled
    """The loop of :func:`lstsq_many`: ``coef`` and ``rms`` filled per design."""
    G, n, p = A.shape
    M = np.empty((n, p))
    b = np.empty(n)
    perm = np.empty(p, dtype=np.int64)
    c = np.empty(p)
    for g in range(G):
        rms[g] = _fit_one(A[g], Y[g], M, b, perm, c, coef[g])


@njit(cache=True, nogil=True)
def _fit_one(  # noqa: PLR0917
    A: FloatArray,
    y: FloatArray,
    M: FloatArray,
    b: FloatArray,
    perm: IntArray,
    c: FloatArray,
    coef: FloatArray,
) -> float:  # pragma: no cover - compiled
    """Least squares of ``y`` (n,) on ``A`` (n, p): ``coef`` filled, the rms returned.

    ``M``, ``b``, ``perm``, ``c`` are work arrays of A's, y's, p's and p's shape.
    """
    if A.shape[1] == 3:
        return _fit_three(A, y, M, b, perm, c, coef)
    return _fit_general(A, y, M, b, perm, c, coef)


@njit(cache=True, nogil=True)
def _fit_general(  # noqa: PLR0917
    A: FloatArray,
    y: FloatArray,
    M: FloatArray,
    b: FloatArray,
    perm: IntArray,
    c: FloatArray,
    coef: FloatArray,
) -> float:  # pragma: no cover - compiled
    """:func:`_fit_one` of any ``A`` (n, p): Householder QR with column pivoting."""
    n, p = A.shape
    tol = np.finfo(np.float64).eps * max(n, p)
    M[:, :] = A
    b[:] = y
    for j in range(p):
        perm[j] = j
    rank = 0
    norm0 = 0.0
    for k in range(p):
        best, jb = -1.0, k  # pivot: the remaining column of largest norm
        for j in range(k, p):
            s = 0.0
            for i in range(k, n):
                s += M[i, j] * M[i, j]
            if s > best:
                best, jb = s, j
        if jb != k:
            _swap_columns(M, perm, k, jb)
        norm = math.sqrt(best)
        if k == 0:
            norm0 = norm
        if norm == 0.0 or norm <= tol * norm0 or k >= n:
            break
        # Householder reflection of M[k:, k] onto ±norm·e_k, applied to the rest and b
        alpha = -norm if M[k, k] >= 0.0 else norm
        v0 = M[k, k] - alpha
        vv = v0 * v0 + best - M[k, k] * M[k, k]
        if vv > 0.0:
            for j in range(k + 1, p):
                s = v0 * M[k, j]
                for i in range(k + 1, n):
                    s += M[i, k] * M[i, j]
                f = 2.0 * s / vv
                M[k, j] -= f * v0
                for i in range(k + 1, n):
                    M[i, j] -= f * M[i, k]
            s = v0 * b[k]
            for i in range(k + 1, n):
                s += M[i, k] * b[i]
            f = 2.0 * s / vv
            b[k] -= f * v0
            for i in range(k + 1, n):
                b[i] -= f * M[i, k]
        M[k, k] = alpha
        rank += 1
    return _solution(A, y, M, b, perm, c, coef, rank)


@njit(cache=True, nogil=True)
def _fit_three(  # noqa: PLR0917
    A: FloatArray,
    y: FloatArray,
    M: FloatArray,
    b: FloatArray,
    perm: IntArray,
    c: FloatArray,
    coef: FloatArray,
) -> float:  # pragma: no cover - compiled
    """:func:`_fit_one` of a three-column ``A``, the same numbers: each pass over the
    rows makes every sum that step needs side by side (the column norms; the
    reflection's dot products with the other columns and ``b``), each sum still taken
    row after row, where the general loop makes them one after the other and waits on
    each add of each."""
    n = A.shape[0]
    tol = np.finfo(np.float64).eps * max(n, 3)
    for i in range(n):
        M[i, 0], M[i, 1], M[i, 2] = A[i, 0], A[i, 1], A[i, 2]
        b[i] = y[i]
    perm[0], perm[1], perm[2] = 0, 1, 2
    rank = 0
    norm0 = 0.0
    for k in range(3):
        s0 = s1 = s2 = 0.0  # the norms of the columns k.. over rows k..
        for i in range(k, n):
            x0, x1, x2 = M[i, 0], M[i, 1], M[i, 2]
            s0 += x0 * x0
            s1 += x1 * x1
            s2 += x2 * x2
        best, jb = -1.0, k  # pivot: the remaining column of largest norm
        for j in range(k, 3):
            sj = s0 if j == 0 else (s1 if j == 1 else s2)
            if sj > best:
                best, jb = sj, j
        if jb != k:
            _swap_columns(M, perm, k, jb)
        norm = math.sqrt(best)
        if k == 0:
            norm0 = norm
        if norm == 0.0 or norm <= tol * norm0 or k >= n:
            break
        # Householder reflection of M[k:, k] onto ±norm·e_k, applied to the rest and b
        alpha = -norm if M[k, k] >= 0.0 else norm
        v0 = M[k, k] - alpha
        vv = v0 * v0 + best - M[k, k] * M[k, k]
        if vv > 0.0:
            j1, j2 = k + 1, k + 2  # the columns after k (j2 = 3: none)
            d1 = v0 * M[k, j1] if j1 < 3 else 0.0
            d2 = v0 * M[k, j2] if j2 < 3 else 0.0
            db = v0 * b[k]
            if j2 < 3:
                for i in range(k + 1, n):
                    mk = M[i, k]
                    d1 += mk * M[i, j1]
                    d2 += mk * M[i, j2]
                    db += mk * b[i]
            elif j1 < 3:
                for i in range(k + 1, n):
                    mk = M[i, k]
                    d1 += mk * M[i, j1]
                    db += mk * b[i]
            else:
                for i in range(k + 1, n):
                    db += M[i, k] * b[i]
            f1 = 2.0 * d1 / vv
            f2 = 2.0 * d2 / vv
            fb = 2.0 * db / vv
            if j1 < 3:
                M[k, j1] -= f1 * v0
            if j2 < 3:
                M[k, j2] -= f2 * v0
            b[k] -= fb * v0
            for i in range(k + 1, n):
                mk = M[i, k]
                if j1 < 3:
                    M[i, j1] -= f1 * mk
                if j2 < 3:
                    M[i, j2] -= f2 * mk
                b[i] -= fb * mk
        M[k, k] = alpha
        rank += 1
    return _solution(A, y, M, b, perm, c, coef, rank)


@njit(cache=True, nogil=True, inline="always")
def _swap_columns(M: FloatArray, perm: IntArray, k: int, jb: int) -> None:  # pragma: no cover
    """The pivot of :func:`_fit_one`'s step k: columns k and jb of M swapped, and perm."""
    for i in range(M.shape[0]):
        M[i, k], M[i, jb] = M[i, jb], M[i, k]
    perm[k], perm[jb] = perm[jb], perm[k]


@njit(cache=True, nogil=True)
def _solution(  # noqa: PLR0917
    A: FloatArray,
    y: FloatArray,
    M: FloatArray,
    b: FloatArray,
    perm: IntArray,
    c: FloatArray,
    coef: FloatArray,
    rank: int,
) -> float:  # pragma: no cover - compiled
    """The end of :func:`_fit_one`, from the reflected ``M`` (R above its diagonal) and
    ``b`` (Qᵀ y) of ``rank`` steps: ``coef`` in A's column order, the rms returned."""
    n, p = A.shape
    for k in range(rank - 1, -1, -1):  # R c = (Qᵀ b), back substitution
        s = b[k]
        for j in range(k + 1, rank):
            s -= M[k, j] * c[j]
        c[k] = s / M[k, k]
    for j in range(p):
        coef[j] = 0.0
    for k in range(rank):
        coef[perm[k]] = c[k]
    ss = 0.0  # the residual y − A·coef on the original design
    for i in range(n):
        e = y[i]
        for j in range(p):
            e -= A[i, j] * coef[j]
        ss += e * e
    return math.sqrt(ss / n)
