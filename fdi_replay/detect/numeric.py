"""Small compiled numeric helpers of the event classification, each the same
arithmetic as the NumPy call it stands for inside a compiled loop.

:func:`gradient` is ``numpy.gradient`` along the first axis; :func:`pairwise_sum` adds in
NumPy's pairwise order, so :func:`mean` is bit-identical to
:func:`numpy.mean`; :func:`median` and :func:`quantiles` (the linear method) pick the
same order statistics as NumPy; :func:`search_right` is ``searchsorted(side="right")``
and :func:`argmin` NumPy's first minimum; :func:`abs_argmax` is ``argmax(abs(·))`` over many
ranges at once; :func:`count_beyond` counts the samples beyond a scaled level.
:func:`gains` are the first-order lag's gains of
:func:`fdi_replay.detect.filters.lowpass_gains`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "abs_argmax",
    "argmin",
    "count_beyond",
    "decay",
    "dot",
    "gains",
    "gradient",
    "mean",
    "median",
    "median_large",
    "pairwise_sum",
    "quantiles",
    "search_right",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@njit(cache=True, nogil=True)
def gains(t: FloatArray, lead: bool, tau: float) -> FloatArray:  # pragma: no cover
    """``lowpass_gains`` 1 − e^{−Δt/τ} of ``t`` (with ``t[0]`` repeated in front when
    ``lead``: the lag of :class:`~fdi_replay.detect.fits.WindowFilter`)."""
    n = t.shape[0]
    if lead:
        a = np.empty(n)
        if n:
            a[0] = 1.0 - math.exp(-0.0 / tau)
        for i in range(1, n):
            a[i] = 1.0 - math.exp(-(t[i] - t[i - 1]) / tau)
        return a
    a = np.empty(max(n - 1, 0))
    for i in range(1, n):
        a[i - 1] = 1.0 - math.exp(-(t[i] - t[i - 1]) / tau)
    return a


@njit(cache=True, nogil=True)
def decay(t: FloatArray, K: float) -> FloatArray:  # pragma: no cover - compiled
    """e^{−K(t − t₀)}: the lag's free response from its state at ``t[0]``."""
    out = np.empty(t.shape[0])
    for i in range(t.shape[0]):
        out[i] = math.exp(-K * (t[i] - t[0]))
    return out


@njit(cache=True, nogil=True)
def search_right(a: FloatArray, lo: int, hi: int, x: float) -> int:  # pragma: no cover
    """``lo + np.searchsorted(a[lo:hi], x, side="right")`` for a sorted ``a``."""
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def argmin(x: FloatArray) -> int:  # pragma: no cover - compiled
    """``np.argmin``: the first minimum (the first NaN, if any)."""
    best = 0
    for i in range(x.shape[0]):
        if math.isnan(x[i]):
            return i
        if x[i] < x[best]:
            best = i
    return best


@njit(cache=True, nogil=True)
def abs_argmax(x: FloatArray, starts: IntArray, stops: IntArray) -> IntArray:  # pragma: no cover
    """Per non-empty range ``[starts[e], stops[e])`` of ``x``: ``np.argmax(np.abs(x[a:b]))``
    (the first largest |x|, or the first NaN), relative to the range's start."""
    out = np.empty(starts.shape[0], np.int64)
    for e in range(starts.shape[0]):
        a, b = starts[e], stops[e]
        best = a
        top = abs(x[a])
        if not math.isnan(top):
            for k in range(a + 1, b):
                v = abs(x[k])
                if math.isnan(v):
                    best = k
                    break
                if v > top:
                    top = v
                    best = k
        out[e] = best - a
    return out


@njit(cache=True, nogil=True)
def count_beyond(
    x: FloatArray, h: FloatArray, scale: float, live: NDArray[np.bool_]
) -> int:  # pragma: no cover - compiled
    """``np.count_nonzero((np.abs(x) > scale * h) & live)`` without its three temporaries
    (the arrays may be strided columns)."""
    n = 0
    for k in range(x.shape[0]):
        if live[k] and abs(x[k]) > scale * h[k]:
            n += 1
    return n


@njit(cache=True, nogil=True)
def dot(x: FloatArray, y: FloatArray) -> float:  # pragma: no cover - compiled
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] * y[i]
    return s


@njit(cache=True, nogil=True)
def _block(a: FloatArray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """NumPy's pairwise sum of at most 128 values: 8 running sums, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    acc = a[lo : lo + 8].copy()
    i = 8
    while i < n - (n % 8):
        for j in range(8):
            acc[j] += a[lo + i + j]
        i += 8
    res = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
    while i < n:
        res += a[lo + i]
        i += 1
    return float(res)


@njit(cache=True, nogil=True)
def pairwise_sum(a: FloatArray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """Sum of ``a[lo:lo + n]`` in NumPy's pairwise order (blocks of at most 128 values,
    halves above), so a mean here is bit-identical to :func:`numpy.mean`. The halving
    runs on an explicit stack: numba's cache cannot reload a recursive function."""
    los = np.empty(64, dtype=np.int64)
    ns = np.empty(64, dtype=np.int64)
    stage = np.zeros(64, dtype=np.int64)
    left = np.empty(64)
    los[0], ns[0], top, ret = lo, n, 1, 0.0
    while top > 0:
        f = top - 1
        if ns[f] <= 128:
            ret = _block(a, los[f], ns[f])
            top -= 1
            continue
        n2 = ns[f] // 2
        n2 -= n2 % 8
        if stage[f] == 0:  # the first half
            stage[f] = 1
            los[top], ns[top], stage[top] = los[f], n2, 0
            top += 1
        elif stage[f] == 1:  # its sum kept, then the second half
            stage[f] = 2
            left[f] = ret
            los[top], ns[top], stage[top] = los[f] + n2, ns[f] - n2, 0
            top += 1
        else:
            ret = left[f] + ret
            top -= 1
    return float(ret)


@njit(cache=True, nogil=True)
def mean(x: FloatArray) -> float:  # pragma: no cover - compiled
    return float(pairwise_sum(x, 0, x.shape[0]) / x.shape[0])


@njit(cache=True, nogil=True)
def median(x: FloatArray) -> float:  # pragma: no cover - compiled
    s = np.sort(x)
    n = s.shape[0]
    k = n // 2
    return float(s[k]) if n % 2 else float((s[k - 1] + s[k]) / 2.0)


@njit(cache=True, nogil=True)
def quantiles(x: FloatArray, q: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """``np.quantile(x, q)`` (linear method, finite ``x``), as classify's ``_quantiles``."""
    s = np.sort(x)
    n = s.shape[0]
    out = np.empty(q.shape[0])
    for j in range(q.shape[0]):
        v = (n - 1) * q[j]
        lo = math.floor(v)
        gamma = v - lo
        i = int(lo)
        a = s[min(i, n - 1)]
        b = s[min(i + 1, n - 1)]
        d = b - a
        out[j] = b - d * (1 - gamma) if gamma >= 0.5 else a + d * gamma
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def gradient(f: FloatArray, x: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """``numpy.gradient(f, x, axis=0)`` of a 2-D ``f`` (at least 2 rows): central
    differences inside, one-sided at the ends (``edge_order=1``), with NumPy's
    formulas and order of operations, the uniform-spacing one when every step is the same."""
    n, m = f.shape
    out = np.empty((n, m))
    dx = np.empty(n - 1)
    for i in range(n - 1):
        dx[i] = x[i + 1] - x[i]
    uniform = True
    for i in range(1, n - 1):
        if dx[i] != dx[0]:
            uniform = False
            break
    if uniform:
        two_dx = 2.0 * dx[0]
        for i in range(1, n - 1):
            for j in range(m):
                out[i, j] = (f[i + 1, j] - f[i - 1, j]) / two_dx
    else:
        for i in range(1, n - 1):
            dx1 = dx[i - 1]
            dx2 = dx[i]
            a = -(dx2) / (dx1 * (dx1 + dx2))
            b = (dx2 - dx1) / (dx1 * dx2)
            c = dx1 / (dx2 * (dx1 + dx2))
            for j in range(m):
                out[i, j] = a * f[i - 1, j] + b * f[i, j] + c * f[i + 1, j]
    for j in range(m):
        out[0, j] = (f[1, j] - f[0, j]) / dx[0]
        out[n - 1, j] = (f[n - 1, j] - f[n - 2, j]) / dx[n - 2]
    return out


_ALL = np.uint64(0xFFFF_FFFF_FFFF_FFFF)
_SIGN = np.uint64(1 << 63)
_ABS = np.uint64((1 << 63) - 1)
_INF = np.uint64(0x7FF0_0000_0000_0000)  # |bits| above it: NaN
_TOP = np.uint64(48)  # the first 16 bits of a key
_NEXT = np.uint64(32)  # and the next 16
_LOW16 = np.uint64(0xFFFF)
#: from this length on, :func:`median_large` picks the middle by its bits (below it
#: NumPy's partition is as fast)
RADIX_MIN = 1 << 16


@njit(cache=True, inline="always")
def _key(b: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    # a float's bits as an unsigned key in the floats' order (−0 just below +0)
    return b ^ _ALL if b & _SIGN else b | _SIGN


@njit(cache=True, nogil=True)
def _middle_bins(x: FloatArray, lo: int, hi: int) -> tuple[int, FloatArray]:  # pragma: no cover
    """The values of ``x`` in the bins of ranks ``lo`` ≤ ``hi`` (0-based) of the first 16
    bits of their keys, and the rank of the first of them (−1: ``x`` holds a NaN)."""
    n = x.shape[0]
    bits = x.view(np.uint64)
    hist = np.zeros(1 << 16, dtype=np.int64)
    for i in range(n):
        b = bits[i]
        if b & _ABS > _INF:
            return -1, np.empty(0)
        hist[_key(b) >> _TOP] += 1
    before = 0
    first = 0
    b_lo = -1
    b_hi = -1
    for b in range(1 << 16):
        c = hist[b]
        if b_lo < 0 and before + c > lo:
            b_lo, first = b, before
        if before + c > hi:
            b_hi = b
            break
        before += c
    size = hist[b_lo] + (hist[b_hi] if b_hi != b_lo else 0)
    buf = np.empty(size)
    m = 0
    for i in range(n):
        t = np.int64(_key(bits[i]) >> _TOP)
        if t in (b_lo, b_hi):
            buf[m] = x[i]
            m += 1
    return first, buf


def median_large(x: FloatArray) -> float:
    """``float(np.median(x))`` of a 1-D float64 array. A long ``x`` has its middle order
    statistics picked from the few values that share their leading bits
    (:func:`_middle_bins`, two passes), not by partitioning all of it; where those are
    many (a signal of few distinct values), NumPy's own median."""
    n = x.shape[0]
    if n < RADIX_MIN:
        return float(np.median(x))
    lo, hi = (n - 1) // 2, n // 2
    first, buf = _middle_bins(np.ascontiguousarray(x, dtype=np.float64), lo, hi)
    if first < 0:
        return math.nan
    if buf.shape[0] > n // 8:
        return float(np.median(x))
    part = np.partition(buf, [lo - first, hi - first])
    a, b = part[lo - first], part[hi - first]
    if n % 2:
        return float(a)
    return float((a + b) / 2.0)
