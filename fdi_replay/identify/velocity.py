"""Velocities for identification.

A zero-phase local quadratic fit of q (:func:`smooth_velocity`) or backward
differences (:func:`backward_velocity`): the window equations need q̇ without the
analysis's causal lag.
"""

from __future__ import annotations

import numpy as np

from fdi_replay.errors import SignalError
from fdi_replay.robots.base import FloatArray

__all__ = ["backward_velocity", "smooth_velocity"]


def smooth_velocity(t_s: FloatArray, q: FloatArray, half_width_s: float) -> FloatArray:
    """Zero-phase velocity: slope of a local quadratic fit over ± ``half_width_s``.

    Uses the actual sample times (jitter-safe); near the ends the window is
    one-sided. The window holds at least ± 2 samples.
    """
    t = np.asarray(t_s, dtype=np.float64)
    x = np.asarray(q, dtype=np.float64)
    N = t.shape[0]
    if N < 3:
        raise SignalError(f"need at least 3 samples to estimate velocities, got {N}")
    dt = float(np.median(np.diff(t)))
    h = max(2, round(half_width_s / dt)) if dt > 0 else 2
    idx = np.arange(N)
    # moments Σ τ^k and Σ τ^k (q_j − q_i) over the neighbours j of each sample i
    S = np.zeros((5, N))
    R = np.zeros((3, N, *x.shape[1:]))
    for off in range(-h, h + 1):
        j = idx + off
        ok = (j >= 0) & (j < N)
        jj = np.clip(j, 0, N - 1)
        tau = np.where(ok, t[jj] - t, 0.0)
        w = ok.astype(np.float64)
        dq = (x[jj] - x) * (w if x.ndim == 1 else w[:, None])
        for k in range(5):
            S[k] += w * tau**k
        for k in range(3):
            R[k] += dq * (tau**k if x.ndim == 1 else (tau**k)[:, None])
    # least squares for q_j − q_i ≈ c0 + c1 τ + c2 τ²; the slope c1 is q̇(t_i)
    G = np.stack(
        [np.stack([S[0], S[1], S[2]], -1), np.stack([S[1], S[2], S[3]], -1),
         np.stack([S[2], S[3], S[4]], -1)], -2,
    )  # fmt: skip
    rhs = np.moveaxis(R, 0, 1)  # (N, 3, ...)
    if x.ndim == 1:
        sol = np.linalg.solve(G, rhs[..., None])[..., 0]
        out: FloatArray = sol[:, 1]
    else:
        sol = np.linalg.solve(G, rhs)
        out = sol[:, 1, :]
    return out


def backward_velocity(t: FloatArray, q: FloatArray) -> FloatArray:
    qd = np.zeros_like(q)
    dt = np.diff(t)
    qd[1:] = np.diff(q, axis=0) / dt[:, None]
    qd[0] = qd[1]
    return qd
