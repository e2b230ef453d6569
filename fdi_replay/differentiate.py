"""Joint velocities from sampled positions ("numerical differentiation as in the paper").

All methods accept non-uniform sample times ``t_s`` (strictly increasing) and
positions ``q`` of shape (N,) or (N, n); they return ``q̇`` of the same shape.
With sample period T:

``backward`` (default, causal, what a real-time controller computes)
    q̇_k = (q_k − q_{k−1}) / (t_k − t_{k−1}); q̇_0 = q̇_1.
    Lag: T/2 (it is the exact slope at the midpoint of the last step).
    Error for a smooth signal: ≤ (T/2)·max|q̈|; a position quantum Δ adds ≤ Δ/T.
``central`` (non-causal, one sample ahead)
    Three-point derivative that is exact for parabolas on non-uniform grids;
    one-sided at the ends. Lag: none. Error ≤ (T²/6)·max|q⃛|, quantization ≤ Δ/(2T).
``savgol`` (non-causal, ``window`` samples, polynomial ``order``)
    Savitzky–Golay: least-squares polynomial of degree ``order`` over the
    ``window`` samples centred on each sample (shifted inward at the ends),
    differentiated at the sample time. Exact for polynomials up to ``order``.
    Lag: none (centred); it looks (window−1)/2 samples ahead.
``lowpass`` (causal)
    Backward difference followed by a first-order low-pass with cutoff
    ``cutoff_hz`` (fc), discretised exactly for each step:
    y_k = y_{k−1} + (1 − e^{−2π fc Δt_k}) (x_k − y_{k−1}).
    Gain 1/√(1 + (f/fc)²); lag atan(f/fc)/(2π f) ≈ 1/(2π fc) at low frequency.
    (Each backward slope is held over its own step, which the exact step-wise
    discretisation integrates, so the backward difference's T/2 does not add.)
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import SignalError, UsageError
from fdi_replay.signals import Signals

__all__ = ["METHODS", "differentiate", "differentiate_signals"]

METHODS = ("backward", "central", "savgol", "lowpass")
_BLOCK = 1 << 16


def differentiate(
    t_s: NDArray[np.float64],
    q: NDArray[np.float64],
    method: str = "backward",
    *,
    window: int = 11,
    order: int = 2,
    cutoff_hz: float = 50.0,
    out: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Velocity q̇ from positions ``q`` sampled at ``t_s`` (see the module docstring).

    ``out``: an array of q's shape the backward difference is written into (it is
    returned); the other methods fill it from their own result."""
    t = np.asarray(t_s, dtype=np.float64)
    x = np.asarray(q, dtype=np.float64)
    one_d = x.ndim == 1
    if one_d:
        x = x[:, None]
    if t.ndim != 1 or x.shape[0] != t.shape[0]:
        raise SignalError(f"times ({t.shape}) and positions ({np.shape(q)}) do not match")
    n = t.shape[0]
    if n < 2:
        raise SignalError(f"need at least 2 samples to differentiate, got {n}")
    dt = np.diff(t)
    if not (dt > 0).all():
        raise SignalError("sample times must increase strictly to differentiate")
    given = out
    if given is not None and given.shape != np.shape(q):
        raise UsageError(f"differentiate: out has shape {given.shape}, q {np.shape(q)}")
    if method == "backward":
        # straight into the caller's array when it gives one (as 2-D rows, like x)
        out = _backward(x, dt, None if given is None or one_d else given)
    elif method == "central":
        out = _central(t, x)
    elif method == "savgol":
        if window < 3 or window % 2 == 0:
            raise UsageError(f"Savitzky–Golay window must be odd and >= 3, got {window}")
        if not 1 <= order < window:
            raise UsageError(f"Savitzky–Golay order must be in 1..window-1, got {order}")
        if n < window:
            raise SignalError(f"Savitzky–Golay window {window} is longer than the {n} samples")
        out = _savgol(t, x, window, order)
    elif method == "lowpass":
        if not (cutoff_hz > 0 and math.isfinite(cutoff_hz)):
            raise UsageError(f"low-pass cutoff must be a positive frequency, got {cutoff_hz} Hz")
        out = np.empty_like(x)
        _lowpass(dt, _backward(x, dt), 2.0 * math.pi * cutoff_hz, out)
    else:
        raise UsageError(f"unknown differentiation method {method!r}; use one of {METHODS}")
    result = out[:, 0] if one_d else out
    if given is None:
        return result
    if result is not given:
        given[...] = result
    return given


def differentiate_signals(signals: Signals, method: str = "backward", **kw: float) -> Signals:
    """Fill ``signals.qd`` segment by segment (no differences across gaps)."""
    t, q = signals.t_s, signals.q
    done = [(a, b) for a, b in signals.segments if b - a >= 2]
    # zeros only where no segment writes (outside them, or a one-sample segment)
    whole = sum(b - a for a, b in done) == q.shape[0]
    qd = np.empty_like(q) if whole else np.zeros_like(q)
    for a, b in done:  # each segment's velocities written into its rows of q̇
        differentiate(t[a:b], q[a:b], method, out=qd[a:b], **kw)  # type: ignore[arg-type]
    signals.qd = qd
    return signals


def _backward(
    x: NDArray[np.float64], dt: NDArray[np.float64], out: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """(x_k − x_{k−1})/(t_k − t_{k−1}) (``dt`` = diff(t)), the first row copied from the
    second; in place in ``out`` when given (no temporaries)."""
    if out is None:
        out = np.empty_like(x)
    np.subtract(x[1:], x[:-1], out=out[1:])
    np.divide(out[1:], dt[:, None], out=out[1:])
    out[0] = out[1]
    return out


def _central(t: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.empty_like(x)
    if t.shape[0] == 2:
        return _backward(x, np.diff(t))
    h1 = (t[1:-1] - t[:-2])[:, None]
    h2 = (t[2:] - t[1:-1])[:, None]
    # derivative of the parabola through (t_{k-1}, t_k, t_{k+1}) at t_k
    out[1:-1] = (h1**2 * x[2:] - h2**2 * x[:-2] + (h2**2 - h1**2) * x[1:-1]) / (h1 * h2 * (h1 + h2))
    out[0] = _parabola_end(t[:3], x[:3], 0)
    out[-1] = _parabola_end(t[-3:], x[-3:], 2)
    return out


def _parabola_end(t: NDArray[np.float64], x: NDArray[np.float64], at: int) -> NDArray[np.float64]:
    """Derivative at ``t[at]`` of the parabola through three samples."""
    tau = t - t[at]
    V = np.stack([np.ones(3), tau, tau**2], axis=1)
    coef = np.linalg.solve(V, x)
    res: NDArray[np.float64] = coef[1]
    return res


def _savgol(
    t: NDArray[np.float64], x: NDArray[np.float64], window: int, order: int
) -> NDArray[np.float64]:
    n = t.shape[0]
    half = window // 2
    out = np.empty_like(x)
    dt = np.diff(t)
    med = float(np.median(dt))
    scale = med * half
    powers = np.arange(order + 1)
    offs = np.arange(window)
    todo = np.arange(n)
    if np.abs(dt - med).max() <= 1e-6 * med:
        # uniform steps: one set of weights for every interior sample (a correlation)
        tau = (offs - half) / half
        V = tau[:, None] ** powers[None, :]
        weights = np.linalg.pinv(V)[1] / scale
        windows = np.lib.stride_tricks.sliding_window_view(x, window, axis=0)  # (N-W+1, n, W)
        out[half : n - half] = windows @ weights
        todo = np.concatenate([np.arange(half), np.arange(n - half, n)])
    for a in range(0, todo.shape[0], _BLOCK):
        k = todo[a : a + _BLOCK]
        start = np.clip(k - half, 0, n - window)
        idx = start[:, None] + offs[None, :]  # (B, W)
        tau = (t[idx] - t[k][:, None]) / scale  # centred on the sample, scaled
        V = tau[:, :, None] ** powers[None, None, :]  # (B, W, P)
        # least squares: coefficient of tau^1 of the fit is the slope at the sample
        A = np.einsum("bwp,bwr->bpr", V, V)
        rhs = np.einsum("bwp,bwj->bpj", V, x[idx])
        coef = np.linalg.solve(A, rhs)
        out[k] = coef[:, 1, :] / scale
    return out


@numba.njit(cache=True, nogil=True)
def _lowpass(
    dt: NDArray[np.float64], x: NDArray[np.float64], wc: float, out: NDArray[np.float64]
) -> None:  # pragma: no cover - compiled
    out[0] = x[0]
    for k in range(1, x.shape[0]):
        a = 1.0 - math.exp(-wc * dt[k - 1])
        for j in range(x.shape[1]):
            out[k, j] = out[k - 1, j] + a * (x[k, j] - out[k - 1, j])
