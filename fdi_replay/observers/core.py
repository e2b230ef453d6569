"""``run_observer``: input checks, blocked regressor evaluation, the compiled loop."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import ModelError, SignalError, UsageError
from fdi_replay.observers._kernel import observer_kernel
from fdi_replay.observers.layout import IntArray, Layout, build_layout
from fdi_replay.observers.settings import ObserverSettings
from fdi_replay.parallel import core_cap
from fdi_replay.results import SCHEMES, ResidualResult, Scheme
from fdi_replay.robots.base import FloatArray, RobotModel, packed_regressors

__all__ = [
    "BLOCK_BYTES",
    "DEFAULT_BLOCK",
    "KH_MAX",
    "MIN_BLOCK",
    "Backend",
    "ProgressLike",
    "auto_block",
    "check_inputs",
    "finite_difference",
    "lag_index",
    "rate_check",
    "run_observer",
    "sample_period",
]

Backend = Literal["numba", "reference"]
#: most samples per block (``block_size=None``): the Pendubot's regressors of a block
#: are then about 2 MB
DEFAULT_BLOCK = 1 << 13
#: fewest samples per automatic block (below it the per-block Python work shows)
MIN_BLOCK = 1 << 10
#: a block's regressors (the entries of Y_p, Y_α and D of (12) the kernel reads) made at
#: most this large by the automatic size: freed blocks of this size stay with the
#: allocator and are reused, where glibc hands larger ones back to the system after each
#: block (unmapped, or trimmed off the heap) and the next block faults them in again,
#: zeroed page by page by the kernel (a 7-joint arm's whole regressors, 7.4 kB a sample,
#: in 8192-sample blocks took a sixth of the observers' time so), and the blocks made
#: ahead stay nearer the cache
BLOCK_BYTES = 8 << 20
#: blocks whose regressors may be made ahead of the one the observer loop is on (4, not
#: 2: the Panda's hour 4.4 s, not 4.9, in six alternated runs of each; a block there is
#: 2048 samples, 5 MB)
_AHEAD = 4
#: with ``theta_stride=None``, θ̂ is stored every k-th sample so that the stored
#: estimates hold at most this many values (64 MB, about what the residuals of an hour
#: of the Pendubot take): every sample for the Pendubot up to 10 minutes at 1 kHz, every
#: 6th over an hour; every 143rd for a 7-joint arm over an hour (7 Hz, more points than
#: a figure of the hour draws)
THETA_BUDGET = 8_000_000


#: largest K·h (h = median sample period) a log's rate supports: beyond it the
#: residual's time constant 1/K is shorter than two samples, so r follows the
#: per-sample noise of differenced velocities in dp̂/dt (the discretisation stays
#: exact and stable; the residual stops being a filtered fault estimate)
KH_MAX = 0.5

#: the discretisation, as recorded in every result (see :mod:`fdi_replay.observers`)
INTEGRATION = (
    "exact for the sample period: u held, α̂ trapezoid mean, p̂ linear, "
    "r_k = e^(−K h) r_(k−1) + (1 − e^(−K h)) d_k; parameter update solved jointly with "
    "r_k, implicit in θ_α (explicit in θ_p), then projected"
)


class ProgressLike(Protocol):
    """Anything with ``update(advance)``, e.g. :class:`fdi_replay.progress.Progress`."""

    def update(self, advance: float = 1.0) -> None:
        """Advance by ``advance`` samples."""


def run_observer(
    model: RobotModel,
    t_s: NDArray[np.float64],
    q: NDArray[np.float64],
    qd: NDArray[np.float64],
    u: NDArray[np.float64],
    *,
    scheme: Scheme,
    settings: ObserverSettings | None = None,
    segments: Sequence[tuple[int, int]] | None = None,
    block_size: int | None = None,
    backend: Backend = "numba",
    progress: ProgressLike | None = None,
    theta_stride: int | None = None,
) -> ResidualResult:
    """Run one residual generator over a log; see :mod:`fdi_replay.observers`.

    ``q``, ``qd``, ``u``: (N, n) in the model's joint order; ``t_s``: (N,) seconds,
    non-decreasing within each segment. ``segments``: ``(start, stop)`` sample
    ranges; the observer restarts at each start (r = 0, integral at p̂(start)),
    parameter estimates carry over. Samples outside every segment get r = NaN
    and the estimates held. θ̂ is kept at every ``theta_stride``-th sample
    (``result.theta_t_s``); ``None`` picks the smallest stride whose history fits
    :data:`THETA_BUDGET` values. The residuals are always kept at every sample.
    ``block_size``: samples whose regressors are made at once (any size gives the same
    results bit for bit); ``None``: :func:`auto_block`.
    """
    settings = settings if settings is not None else ObserverSettings()
    if scheme not in SCHEMES:
        raise UsageError(f"unknown scheme {scheme!r}; use one of {', '.join(SCHEMES)}")
    if backend not in ("numba", "reference"):
        raise UsageError(f"unknown backend {backend!r}; use numba or reference")
    if block_size is not None and (
        isinstance(block_size, bool) or not isinstance(block_size, int) or block_size < 1
    ):
        raise UsageError(f"block_size must be a positive integer, not {block_size!r}")
    t, q, qd, u = check_inputs(model, t_s, q, qd, u)
    segs = check_segments(segments, t.shape[0])
    _check_monotonic(t, segs)
    layout = build_layout(model, scheme, settings)
    if block_size is None:
        block_size = auto_block(layout)
    stride = _theta_stride(theta_stride, t.shape[0], layout.theta0.shape[0])
    K = settings.K_vector(model.joint_names)
    h = sample_period(t)  # once: the default T and the rate check both take it
    T = settings.T_fd if settings.T_fd is not None else h

    if backend == "reference":
        from fdi_replay.observers.reference import reference_run

        r, th = reference_run(model, t=t, q=q, qd=qd, u=u, layout=layout, K=K, T=T,
                              segments=segs)  # fmt: skip
        th = np.ascontiguousarray(th[:, ::stride])
        if progress is not None:
            progress.update(float(t.shape[0]))
    else:
        r, th = _compiled_run(model, t=t, q=q, qd=qd, u=u, layout=layout, K=K, T=T,
                              segs=segs, block_size=block_size, progress=progress,
                              stride=stride)  # fmt: skip

    record = settings.to_dict()
    record.update(
        scheme=scheme,
        backend=backend,
        block_size=block_size,
        K_per_joint=[float(k) for k in K],
        K_rate=rate_check(K, model.joint_names, t, period=h),
        T_fd_s=float(T),
        integration=INTEGRATION,
        parameters=layout.describe(),
        segments=[list(s) for s in segs],
        theta_stride=stride,
    )
    theta = {} if scheme == "nominal" else {name: th[j] for j, name in enumerate(layout.names)}
    theta0 = (
        {}
        if scheme == "nominal"
        else dict(zip(layout.names, map(float, layout.theta0), strict=True))
    )
    return ResidualResult(
        scheme=scheme,
        t_s=t,
        r=r,
        joint_names=tuple(model.joint_names),
        theta=theta,
        theta0=theta0,
        settings=record,
        theta_t_s=None if stride == 1 or scheme == "nominal" else t[::stride].copy(),
        K=tuple(float(k) for k in K),
    )


def auto_block(layout: Layout) -> int:
    """Samples per block: the largest power of two from :data:`MIN_BLOCK` to
    :data:`DEFAULT_BLOCK` whose regressors as the kernel reads them (the entries of Y_p,
    Y_α and D its rows use, 8 bytes a value) take at most :data:`BLOCK_BYTES` (8192 for
    the Pendubot, 2048 for a 7-joint arm)."""
    per_sample = 8 * (2 * layout.p_col.size + layout.a_col.size)
    block = DEFAULT_BLOCK
    while block > MIN_BLOCK and block * per_sample > BLOCK_BYTES:
        block //= 2
    return block


def _theta_stride(given: int | None, N: int, P: int) -> int:
    if given is None:
        return max(1, -(-N * P // THETA_BUDGET))
    if isinstance(given, bool) or not isinstance(given, int) or given < 1:
        raise UsageError(f"theta_stride must be a positive integer, not {given!r}")
    return given


def _separate(layout: Layout) -> bool:
    """Whether the kernel may take each joint's sample on its own (its ``separate``
    loop): nothing adapts, or no θ̂ entry is shared and θ̂(0) lies within its bounds
    (so projecting only the entries a sample updates keeps every entry projected)."""
    th = layout.theta0
    inside = bool(np.all((layout.lo <= th) & (th <= layout.hi)))
    return not layout.adapt or (layout.separate and inside)


def _compiled_run(
    model: RobotModel,
    *,
    t: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    u: FloatArray,
    layout: Layout,
    K: FloatArray,
    T: float,
    segs: list[tuple[int, int]],
    block_size: int,
    progress: ProgressLike | None,
    stride: int = 1,
) -> tuple[FloatArray, FloatArray]:
    N, n = q.shape
    P = layout.theta0.shape[0]
    store = layout.adapt
    r_out = np.full((N, n), np.nan)
    M = -(-N // stride)  # stored θ̂ samples: global indices 0, stride, 2·stride, ...
    th_out = np.empty((P, M)) if store else np.empty((P, 0))
    theta = layout.theta0.copy()
    integ = np.zeros(n)
    r = np.zeros(n)
    g = np.zeros(n)
    tprev = np.zeros(1)
    held = 0  # samples before `held` have their θ̂ written
    adapt_p = layout.adapt and bool(np.any(layout.gamma[layout.p_par] != 0.0))
    coupled = layout.coupled
    separate = _separate(layout)

    p_entries, a_entries = layout.p_entries, layout.a_entries  # what the kernel reads
    a_ptr, a_par, p_ptr, p_par = layout.kernel_index

    def inputs(s0: int, a: int, b: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Y_p, Y_α and D of samples a..b−1 (of the segment starting at s0), packed."""
        if adapt_p:
            j = lag_index(t, T, s0, a, b)
            j0 = int(j.min())
            Yp_ext, Ya_ext = packed_regressors(model, q[j0:b], qd[j0:b], p_entries, a_entries)
            Yp, Ya = Yp_ext[a - j0 :], Ya_ext[a - j0 :]
            return Yp, Ya, finite_difference(t, Yp, Yp_ext[j - j0], a, j)
        # D only feeds θ̂_p (12)/(15), which stays put when Γ_p = 0
        Yp, Ya = packed_regressors(model, q[a:b], qd[a:b], p_entries, a_entries)
        return Yp, Ya, Yp

    blocks = [(s0, a, min(a + block_size, s1)) for s0, s1 in segs
              for a in range(s0, s1, block_size)]  # fmt: skip
    with _Ahead(inputs, blocks) as ahead:  # later blocks' inputs made beside this one's loop
        for s0, a, b in blocks:
            if a == s0 and store and held < s0:  # θ̂ held over the gap before a segment
                th_out[:, -(-held // stride) : -(-s0 // stride)] = theta[:, None]
            Yp, Ya, D = ahead.next()
            observer_kernel(
                t[a:b], u[a:b], Ya, Yp, D, K, layout.gamma, layout.lo, layout.hi,
                a_ptr, a_par, p_ptr, p_par,
                layout.adapt, adapt_p, coupled, a == s0, integ, r, g, theta, tprev,
                r_out[a:b], th_out, store, a, stride, separate,
            )  # fmt: skip
            if progress is not None:
                progress.update(float(b - a))
            held = b
    if store and held < N:
        th_out[:, -(-held // stride) :] = theta[:, None]
    return r_out, th_out


class _Ahead:
    """``fn(*blocks[k])`` for k = 0, 1, …, handed to the caller in order, made by a
    helper thread and the caller side by side (the regressors of later blocks beside the
    observer loop of this one: both release the GIL for most of their time).

    The helper takes the blocks in order, at most :data:`_AHEAD` past the one the caller
    is on; a caller whose next block is still being made takes the next free block
    itself instead of waiting, so neither thread idles when one kind of work is slower.
    A block's error reaches the caller when it gets to that block. One block, or one
    core (:func:`fdi_replay.parallel.core_cap`): no thread. Leaving the ``with`` waits
    for the helper's current block."""

    def __init__(self, fn: Callable[..., Any], blocks: Sequence[tuple[int, ...]]) -> None:
        self.fn, self.blocks, self.k = fn, blocks, 0
        self.thread: threading.Thread | None = None
        self.cond = threading.Condition()
        self.done: dict[int, tuple[bool, Any]] = {}  # block → (ok, result or error)
        self.taken = 0  # blocks before it have been claimed by one of the two
        self.stop = False

    def __enter__(self) -> _Ahead:
        if len(self.blocks) > 1 and core_cap() > 1:
            self.thread = threading.Thread(target=self._helper, name="regressors", daemon=True)
            self.thread.start()
        return self

    def _make(self, j: int, catch: type[BaseException] = Exception) -> None:
        """Make block ``j`` (claimed by the calling thread) and file its outcome. The
        caller lets Ctrl-C through at once; the helper files anything (else the caller
        would wait for block ``j`` for ever)."""
        try:
            out: tuple[bool, Any] = (True, self.fn(*self.blocks[j]))
        except catch as err:  # handed to the caller when it reaches block j
            out = (False, err)
        with self.cond:
            self.done[j] = out
            self.cond.notify_all()

    def _claim(self, limit: int) -> int:
        """The next free block below ``limit`` claimed (the lock held), or −1."""
        j = self.taken
        if j >= min(limit, len(self.blocks)):
            return -1
        self.taken = j + 1
        return j

    def _helper(self) -> None:
        while True:
            with self.cond:
                j = -1 if self.stop else self._claim(self.k + _AHEAD)
                while j < 0 and not self.stop and self.taken < len(self.blocks):
                    self.cond.wait()
                    j = -1 if self.stop else self._claim(self.k + _AHEAD)
                if j < 0:
                    return
            self._make(j, BaseException)

    def next(self) -> Any:
        """The next block's result (raises what ``fn`` raised for it)."""
        k = self.k
        if self.thread is None:
            self.k += 1
            return self.fn(*self.blocks[k])
        while True:
            with self.cond:
                if k in self.done:
                    ok, value = self.done.pop(k)
                    if ok:
                        self.k = k + 1  # the helper may go one block further
                    else:
                        self.stop = True  # nothing after a failed block is made
                    self.cond.notify_all()
                    break
                j = self._claim(k + _AHEAD)
                if j < 0:  # k is being made and nothing else is free: wait for it
                    self.cond.wait()
                    continue
            self._make(j)  # k itself, or a later block while k is being made
        if not ok:
            raise value
        return value

    def __exit__(self, *exc: object) -> None:
        if self.thread is not None:
            with self.cond:
                self.stop = True
                self.cond.notify_all()
            self.thread.join()
            self.done.clear()


def lag_index(t: FloatArray, T: float, s0: int, a: int, b: int) -> IntArray:
    """For samples k ∈ [a, b) of the segment starting at s0: the sample j nearest
    to t_k − T with s0 ≤ j < k (j = k at the segment's first sample)."""
    k = np.arange(a, b, dtype=np.int64)
    target = t[a:b] - T
    idx = np.searchsorted(t[s0:b], target, side="left").astype(np.int64) + s0
    c1 = np.maximum(np.minimum(idx, k - 1), s0)
    c0 = np.maximum(c1 - 1, s0)
    pick0 = np.abs(target - t[c0]) < np.abs(t[c1] - target)
    j: IntArray = np.where(pick0, c0, c1)
    return np.where(k == s0, k, j)


def finite_difference(
    t: FloatArray, Yp: FloatArray, Yp_lag: FloatArray, a: int, j: IntArray
) -> FloatArray:
    """(12) (Y_p(t_k) − Y_p(t_j)) / (t_k − t_j) of packed Y_p rows (N, M); zero where
    t_j = t_k."""
    dt = t[a : a + Yp.shape[0]] - t[j]
    inv = np.divide(1.0, dt, out=np.zeros_like(dt), where=dt > 0)
    out: FloatArray = (Yp - Yp_lag) * inv[:, None]
    return out


def rate_check(
    K: FloatArray, joint_names: Sequence[str], t: FloatArray, *, period: float | None = None
) -> dict[str, Any]:
    """Whether the log's rate supports the gains K (per joint): K·h ≤ :data:`KH_MAX`.

    h is the median sample period (``period``, where the caller has it: it is
    :func:`sample_period` of ``t``). Returns a JSON-ready record: ``period_s``,
    ``rate_hz``, ``K_h`` per joint, ``bound_K_h``, ``K_max`` (the largest K the rate
    supports, KH_MAX / h), ``supported``, ``joints_over`` (joints with K_i·h over
    the bound), ``why`` (the K used and why) and ``message`` (a data-quality
    finding's text when not supported, else ``""``).
    """
    if period is None:
        period = sample_period(t)
    h = period if t.shape[0] > 1 else 0.0
    names = tuple(joint_names)
    Kh = [float(k) * h for k in K]
    over = [j for j, x in zip(names, Kh, strict=True) if x > KH_MAX]
    K_max = KH_MAX / h if h > 0 else math.inf
    why = (
        f"{_gains(K)} as set (--K, the [observer] table or the robot file; default: the "
        "paper's K = 50 /s); the residual is discretised exactly for each sample period, "
        "so any K·h is stable"
    )
    message = ""
    if over:
        k_over = np.array([K[names.index(j)] for j in over])
        message = (
            f"{_gains(k_over)} at {1.0 / h:.4g} Hz (median sample period {1e3 * h:.3g} ms) "
            f"on {', '.join(over)}: K·h = {max(Kh):.3g} exceeds {KH_MAX:g}; the residual's "
            f"time constant 1/K ({1e3 / float(k_over.max()):.3g} ms) is shorter than two "
            "samples, so it follows the per-sample velocity noise; this rate supports "
            f"K ≤ {K_max:.3g} /s (--K {math.floor(K_max * 10) / 10:g})"
        )
        why += f"; K·h = {max(Kh):.3g} > {KH_MAX:g} at this rate: K ≤ {K_max:.3g} /s advised"
    return {
        "period_s": h,
        "rate_hz": 1.0 / h if h > 0 else None,
        "K_h": Kh,
        "bound_K_h": KH_MAX,
        "K_max": K_max if h > 0 else None,
        "supported": not over,
        "joints_over": over,
        "why": why,
        "message": message,
    }


def _gains(K: FloatArray) -> str:
    """``K = 50 /s`` or, for several distinct gains, ``K = 20/50 /s``."""
    return "K = " + "/".join(f"{k:g}" for k in sorted({float(k) for k in K})) + " /s"


def sample_period(t: FloatArray) -> float:
    """Median sample interval (the default T of (12)); 1 s for a single sample."""
    if t.shape[0] < 2:
        return 1.0
    dt = np.diff(t)
    pos = dt[dt > 0]
    del dt  # pos is a copy, which the median may sort in place
    return float(np.median(pos, overwrite_input=True)) if pos.size else 1.0


def check_inputs(
    model: RobotModel,
    t_s: NDArray[np.float64],
    q: NDArray[np.float64],
    qd: NDArray[np.float64],
    u: NDArray[np.float64],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Shapes against the model, finite values; C-contiguous float64 copies only if needed."""
    joints = tuple(model.joint_names)
    n = len(joints)
    t = np.ascontiguousarray(t_s, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 1:
        raise SignalError(f"t_s must be a non-empty 1-D array of seconds, got shape {t.shape}")
    N = t.shape[0]
    out = []
    for label, x in (("q", q), ("qd", qd), ("u", u)):
        arr = np.ascontiguousarray(x, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[0] != N:
            raise SignalError(f"{label} must have shape ({N}, {n}), got {arr.shape}")
        if arr.shape[1] != n:
            raise ModelError(
                f"{label} has {arr.shape[1]} joints but robot {model.name!r} has {n} "
                f"({', '.join(joints)})"
            )
        out.append(arr)
    if not np.isfinite(t).all():
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        raise SignalError(f"t_s is not finite at sample {k}")
    for label, arr in zip(("q", "qd", "u"), out, strict=True):
        bad = ~np.isfinite(arr)
        if bad.any():
            k, i = (int(v) for v in np.argwhere(bad)[0])
            raise SignalError(
                f"{label} of joint {joints[i]} is not finite at t = {t[k]:.6f} s "
                f"(sample {k}); drop or fill such samples, or split the log into segments"
            )
    return t, out[0], out[1], out[2]


def check_segments(segments: Sequence[tuple[int, int]] | None, N: int) -> list[tuple[int, int]]:
    """Sorted, non-overlapping, non-empty ranges within [0, N]."""
    if segments is None or len(segments) == 0:
        return [(0, N)]
    segs: list[tuple[int, int]] = []
    last = 0
    for s in segments:
        try:
            s0, s1 = (int(v) for v in s)
        except (TypeError, ValueError) as err:
            raise UsageError(f"segment {s!r} is not a (start, stop) pair of indices") from err
        if not (last <= s0 < s1 <= N):
            raise UsageError(
                f"segment ({s0}, {s1}) must be sorted, non-overlapping and within 0..{N}"
            )
        segs.append((s0, s1))
        last = s1
    return segs


def _check_monotonic(t: FloatArray, segs: list[tuple[int, int]]) -> None:
    for s0, s1 in segs:
        back = np.flatnonzero(np.diff(t[s0:s1]) < 0)
        if back.size:
            k = s0 + int(back[0]) + 1
            raise SignalError(
                f"t_s goes backwards at sample {k} ({t[k - 1]:.6f} s → {t[k]:.6f} s); "
                "sort the samples or split the log into segments"
            )
