"""Velocity differentiation on analytic signals: error bounds from step size and quantization."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdi_replay.differentiate import differentiate, differentiate_signals
from fdi_replay.errors import SignalError, UsageError
from fdi_replay.signals import Signals

A, W = 0.8, 2 * math.pi * 1.5  # q = A sin(W t): |q''| <= A W², |q'''| <= A W³
T = 1e-3


def grid(n: int = 3000, jitter: float = 0.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    steps = T * (1 + jitter * rng.uniform(-1, 1, n - 1))
    return np.concatenate([[0.0], np.cumsum(steps)])


def quantize(q: np.ndarray, delta: float) -> np.ndarray:
    return delta * np.round(q / delta)


@pytest.mark.parametrize("jitter", [0.0, 0.4])
def test_backward_error_and_half_step_lag(jitter: float) -> None:
    t = grid(jitter=jitter)
    q = A * np.sin(W * t)
    qd = differentiate(t, q)  # default: backward
    h = np.diff(t)
    err = np.abs(qd[1:] - A * W * np.cos(W * t[1:]))
    assert (err <= h / 2 * A * W**2 * (1 + 1e-9) + 1e-12).all()
    # it is the slope at the middle of the last step: error only (h²/24)|q'''|
    mid = t[1:] - h / 2
    err_mid = np.abs(qd[1:] - A * W * np.cos(W * mid))
    assert (err_mid <= h**2 / 24 * A * W**3 * 1.001 + 1e-12).all()
    assert err_mid.max() < err.max() / 10  # the lag T/2 dominates the error


@pytest.mark.parametrize("delta", [1e-6, 2 * math.pi / 4096])
def test_quantized_backward_and_central(delta: float) -> None:
    t = grid()
    qq = quantize(A * np.sin(W * t), delta)
    truth = A * W * np.cos(W * t)
    e_b = np.abs(differentiate(t, qq, "backward") - truth)[1:]
    assert e_b.max() <= delta / T + T / 2 * A * W**2 + 1e-9
    e_c = np.abs(differentiate(t, qq, "central") - truth)[1:-1]
    assert e_c.max() <= delta / (2 * T) + T**2 / 6 * A * W**3 + 1e-9


@pytest.mark.parametrize("jitter", [0.0, 0.4])
def test_central_error_non_uniform(jitter: float) -> None:
    t = grid(jitter=jitter, seed=3)
    qd = differentiate(t, A * np.sin(W * t), "central")
    h1, h2 = np.diff(t)[:-1], np.diff(t)[1:]
    err = np.abs(qd[1:-1] - A * W * np.cos(W * t[1:-1]))
    # three-point formula: error = (h1 h2 / 6) q''' (+ higher order)
    assert (err <= h1 * h2 / 6 * A * W**3 * 1.01 + 1e-12).all()
    # one-sided parabola at the ends: error = h1 (h1 + h2) / 6 * |q3|
    e0 = abs(qd[0] - A * W)
    assert e0 <= (t[1] - t[0]) * (t[2] - t[0]) / 6 * A * W**3 * 1.01
    e_end = abs(qd[-1] - A * W * math.cos(W * t[-1]))
    assert e_end <= (t[-1] - t[-2]) * (t[-1] - t[-3]) / 6 * A * W**3 * 1.01


@pytest.mark.parametrize("jitter", [0.0, 0.3])  # uniform steps use the correlation path
@pytest.mark.parametrize(("window", "order"), [(7, 2), (11, 3), (5, 1)])
def test_savgol_exact_on_polynomials(window: int, order: int, jitter: float) -> None:
    t = grid(400, jitter=jitter, seed=1)
    coef = np.array([0.3, -1.2, 2.0, 0.7])[: order + 1]
    q = np.polyval(coef[::-1], t)  # sum c_p t^p
    dq = sum(p * coef[p] * t ** (p - 1) for p in range(1, order + 1))
    qd = differentiate(t, np.stack([q, -q], axis=1), "savgol", window=window, order=order)
    np.testing.assert_allclose(qd[:, 0], dq, rtol=0, atol=1e-7)  # edges included
    np.testing.assert_allclose(qd[:, 1], -dq, rtol=0, atol=1e-7)


def test_savgol_quantization_bound_and_gain_over_backward() -> None:
    t = grid()
    delta = 2 * math.pi / 4096  # a 12-bit encoder
    qq = quantize(A * np.sin(W * t), delta)
    truth = A * W * np.cos(W * t)
    h = 5  # window 11, order 2: slope weights i / (T Σ i²)
    i = np.arange(-h, h + 1)
    noise_gain = np.abs(i).sum() / (T * (i**2).sum())
    bias = A * W**3 / 6 * T**2 * (i**4).sum() / (i**2).sum()
    err = np.abs(differentiate(t, qq, "savgol", window=11, order=2) - truth)[h:-h]
    assert err.max() <= delta / 2 * noise_gain + bias * 1.01
    e_back = np.abs(differentiate(t, qq) - truth)[1:]
    assert err.max() < e_back.max() / 2


def test_lowpass_gain_lag_and_ramp() -> None:
    fc = 1.5
    t = grid(20000)
    qd = differentiate(t, A * np.sin(W * t), "lowpass", cutoff_hz=fc)
    late = t > 5.0  # after ~45 time constants
    amp = np.abs(qd[late]).max() / (A * W)
    assert amp == pytest.approx(1 / math.sqrt(2), rel=2e-3)  # f = fc: -3 dB
    # phase: output ≈ A W |H| cos(W (t - tau)), tau = atan(f/fc)/W; the filter's exact
    # step-wise discretisation holds each backward slope over its own step, so the
    # backward difference's T/2 does not add to the lag
    tau = math.atan(1.0) / W
    model = A * W / math.sqrt(2) * np.cos(W * (t - tau))
    assert np.abs(qd[late] - model[late]).max() < 1e-4 * A * W
    # a ramp of slope 0.3 is followed without error once the filter settled
    qd_r = differentiate(t, 0.3 * t, "lowpass", cutoff_hz=10.0)
    np.testing.assert_allclose(qd_r, 0.3, rtol=1e-9)


def test_bad_arguments() -> None:
    t = grid(20)
    q = np.sin(t)
    with pytest.raises(UsageError):
        differentiate(t, q, "spline")
    with pytest.raises(UsageError):
        differentiate(t, q, "savgol", window=6)
    with pytest.raises(UsageError):
        differentiate(t, q, "lowpass", cutoff_hz=-1.0)
    with pytest.raises(SignalError):
        differentiate(t[::-1], q)
    with pytest.raises(SignalError):
        differentiate(t[:1], q[:1])


def test_segments_are_differentiated_separately() -> None:
    t_ns = np.concatenate([np.arange(100), np.arange(200, 300)]).astype(np.int64) * 1_000_000
    q = np.where(t_ns < 150_000_000, 0.0, 5.0)[:, None] + 1e-9 * t_ns[:, None]  # slope 1 rad/s
    sig = Signals(
        t_ns=t_ns, q=q, u=np.zeros_like(q), joint_names=("j",), segments=[(0, 100), (100, 200)]
    )
    differentiate_signals(sig, "central")
    assert sig.qd is not None
    np.testing.assert_allclose(sig.qd, 1.0, rtol=1e-6)  # no spike across the 100 ms gap


@pytest.mark.parametrize("method", ["backward", "central", "savgol", "lowpass"])
def test_velocities_written_into_a_given_array_are_those_returned(method: str) -> None:
    """``differentiate(out=)`` fills the caller's array (the signals' q̇, segment by
    segment, without a copy of each) with the velocities it returns without one, for
    two joints and for one; ``differentiate_signals`` leaves zeros only where no segment
    is differentiated (a gap, a one-sample segment)."""
    rng = np.random.default_rng(5)
    t = grid(2000, jitter=0.3)
    q = np.column_stack([A * np.sin(W * t), np.cos(0.5 * W * t)])
    q += 1e-4 * rng.standard_normal(q.shape)
    for x in (q, q[:, 1]):
        out = np.full_like(x, np.nan)
        assert differentiate(t, x, method, out=out) is out
        np.testing.assert_array_equal(out, differentiate(t, x, method))
    with pytest.raises(UsageError, match="out has shape"):
        differentiate(t, q, method, out=np.empty((2000, 3)))
    segments = [(0, 700), (700, 701), (750, 2000)]  # 701–750: no segment
    sig = Signals(
        t_ns=np.round(t * 1e9).astype(np.int64), q=q, u=np.zeros_like(q),
        joint_names=("j1", "j2"), segments=segments,
    )  # fmt: skip
    differentiate_signals(sig, method)
    assert sig.qd is not None
    ts = sig.t_s
    for a, b in ((0, 700), (750, 2000)):
        np.testing.assert_array_equal(sig.qd[a:b], differentiate(ts[a:b], q[a:b], method))
    assert np.all(sig.qd[700:750] == 0.0)
    whole = Signals(t_ns=sig.t_ns, q=q, u=sig.u, joint_names=sig.joint_names)
    differentiate_signals(whole, method)
    assert whole.qd is not None
    np.testing.assert_array_equal(whole.qd, differentiate(ts, q, method))
