"""The parameter updates (9)/(12)/(15) solved jointly with the residual (5).

On a held Pendubot with a bias b on joint 1, y = sin q1 is joint 1's only non-zero
regressor, so (5) with (9) is r̈ + K ṙ + K² Γ y² r = 0. An explicit Euler step of
(9) multiplies the error by about e^{−Kh} − (1 − e^{−Kh}) h K Γ y² per sample, below
−1 (growing, alternating) at 30 Hz with K = 50 and Γ = 10 — the Franka Panda log's
case. The coupled step stays stable at any rate and tends to the explicit one as h → 0.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_observers_rates import Q_HOLD, B, _held, _moving

from fdi_replay.observers import ObserverSettings, build_layout, run_observer
from fdi_replay.results import Scheme
from fdi_replay.robots import pendubot

K, GAMMA, T_F = 50.0, 10.0, 0.2
Y = math.sin(Q_HOLD[0])  # joint 1's gravity regressor of a4 at the held pose


def _a4_true() -> float:
    m = pendubot()
    return float(m.theta_alpha()[list(m.theta_alpha_names).index("a4")])


def _explicit(t: np.ndarray, u1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The explicit Euler step of (9) (the update before the coupled step), for the
    held case: p̂ = 0 (q̇ = 0), α̂ = y â4, (5) exact over each sample."""
    r = np.zeros(t.shape[0])
    a4 = np.full(t.shape[0], _a4_true())
    for k in range(1, t.shape[0]):
        h = t[k] - t[k - 1]
        r[k] = math.exp(-K * h) * r[k - 1] - math.expm1(-K * h) * (u1[k - 1] - Y * a4[k - 1])
        a4[k] = a4[k - 1] + h * GAMMA * Y * K * r[k]
    return r, a4


def _no_consecutive_sign_changes(r: np.ndarray, floor: float) -> bool:
    """No r_{k−1}, r_k, r_{k+1} of alternating sign among values above ``floor``."""
    s = np.where(np.abs(r) > floor, np.sign(r), 0.0)
    flip = s[1:] * s[:-1] < 0
    return not bool(np.any(flip[1:] & flip[:-1]))


@pytest.mark.parametrize("scheme", ["adaptive", "adapt-detect"])
def test_at_30_hz_a_gain_beyond_the_explicit_step_stays_stable(scheme: Scheme) -> None:
    """h K Γ y² = 8.3: the explicit step's loop factor is −6.6, so it grows and
    alternates; the coupled step's residual stays within [−b, b] without alternating,
    â4 stays strictly inside its bounds and settles where it explains the bias,
    a4 + b/y (then r = 0), in the compiled core and the reference alike."""
    rate = 30.0
    h = 1.0 / rate
    t, q, qd, u = _held(rate, T_F, duration=2.0)
    a = math.exp(-K * h)
    assert a - (1.0 - a) * h * K * GAMMA * Y * Y < -6.0  # the explicit step is unstable
    r_exp, _ = _explicit(t, u[:, 0])
    k_f = int(np.argmax(t >= T_F - 1e-12))
    assert np.abs(r_exp[k_f + 10]) > 1e6 * B  # … and does diverge (no projection here)

    s = ObserverSettings(K=K, gamma_alpha=GAMMA, gamma_p=0.0, init_fraction=1.0)
    res = run_observer(pendubot(), t, q, qd, u, scheme=scheme, settings=s)
    ref = run_observer(pendubot(), t, q, qd, u, scheme=scheme, settings=s, backend="reference")
    np.testing.assert_allclose(res.r, ref.r, rtol=0, atol=1e-9)
    r = res.r[:, 0]
    assert np.abs(r).max() <= B
    assert _no_consecutive_sign_changes(r, 1e-12 * B)
    assert np.abs(res.r[:, 1]).max() < 1e-12
    name = "a4" if scheme == "adaptive" else "joint1.a4"
    lay = build_layout(pendubot(), scheme, s)
    j = lay.names.index(name)
    a4 = res.theta[name]
    assert np.all(a4 > lay.lo[j]) and np.all(a4 < lay.hi[j])  # projection never hit
    assert a4[-1] == pytest.approx(_a4_true() + B / Y, rel=1e-9)
    assert abs(r[-1]) < 1e-12 * B


def test_at_1_khz_the_coupled_step_agrees_with_the_explicit_one_to_first_order() -> None:
    """The coupled and explicit steps differ by O(h): at 1 kHz the largest residual
    difference is below K h · b = 5 % of b, that of â4 below 2 K h times â4's largest
    change, and both shrink tenfold (±50 %) at 10 kHz."""
    s = ObserverSettings(K=K, gamma_alpha=GAMMA, gamma_p=0.0, init_fraction=1.0)
    diff, d_a4 = {}, {}
    for rate in (1000.0, 10000.0):
        t, q, qd, u = _held(rate, T_F, duration=1.0)
        res = run_observer(pendubot(), t, q, qd, u, scheme="adaptive", settings=s)
        r_exp, a4_exp = _explicit(t, u[:, 0])
        diff[rate] = float(np.abs(res.r[:, 0] - r_exp).max())
        assert diff[rate] <= K / rate * B
        d_a4[rate] = float(np.abs(res.theta["a4"] - a4_exp).max())
        assert d_a4[rate] <= 2.0 * K / rate * float(np.abs(a4_exp - _a4_true()).max())
    assert diff[1000.0] > 0.0 and d_a4[1000.0] > 0.0
    assert 5.0 <= diff[1000.0] / diff[10000.0] <= 15.0
    assert 5.0 <= d_a4[1000.0] / d_a4[10000.0] <= 15.0


@pytest.mark.parametrize("scheme", ["adaptive", "adapt-detect"])
def test_coupled_step_on_the_swinging_robot_at_30_hz(scheme: Scheme) -> None:
    """a4 and a5 (both in joint 1's and joint 2's gravity rows, so the adaptive step
    couples the joints) at Γ = 10 on the simulated swinging Pendubot at 30 Hz: the
    core matches the reference to 1e-9, blocked and segmented runs are bit-identical
    to whole ones, and no residual alternates in sign above 1 % of b. (Γ_p = 0: the
    update (12) of θ̂_p stays explicit, see :mod:`fdi_replay.observers`.)"""
    sim = _moving(30.0)
    s = ObserverSettings(
        K=K, gamma_alpha={"a4": GAMMA, "a5": GAMMA}, gamma_p=0.0, init_fraction=1.0
    )
    args = (sim.model, sim.t_s, sim.q_true, sim.qd_true, sim.u_cmd)
    segs = [(0, 50), (50, sim.t_s.shape[0])]
    whole = run_observer(*args, scheme=scheme, settings=s, segments=segs)
    ref = run_observer(*args, scheme=scheme, settings=s, segments=segs, backend="reference")
    blocked = run_observer(*args, scheme=scheme, settings=s, segments=segs, block_size=7)
    np.testing.assert_allclose(whole.r, ref.r, rtol=0, atol=1e-9)
    for name in whole.theta:
        np.testing.assert_allclose(whole.theta[name], ref.theta[name], rtol=0, atol=1e-9)
        assert np.array_equal(whole.theta[name], blocked.theta[name])
    assert np.array_equal(whole.r, blocked.r)
    for i in range(2):
        assert _no_consecutive_sign_changes(whole.r[:, i], 0.01 * B)


PANDA = Path(__file__).parents[2] / ".." / "shared" / "realdata" / "ros1" / "panda_joint_states.bag"


def _longest_flip_run(x: np.ndarray) -> int:
    flip = x[1:] * x[:-1] < 0
    best = run = 0
    for f in flip:
        run = run + 1 if f else 0
        best = max(best, run)
    return best


@pytest.mark.skipif(not PANDA.is_file(), reason="../shared/realdata is not present")
def test_the_panda_log_at_30_hz_has_no_alternating_adapt_detect_residual() -> None:
    """The Panda log (30 Hz, K = 50): with explicit updates joints 2 and 4 alternated
    every sample (lag-1 autocorrelation −0.999, ±7 N·m). Now no joint's residual has
    a negative lag-1 autocorrelation beyond −0.5 or a run of sign changes as long as
    1 s (30 samples), and adapting spreads it no wider than the nominal residual."""
    from fdi_replay.config import Settings
    from fdi_replay.pipeline import analyze_log

    s = Settings(
        robot="panda",
        command_topic="/joint_states",
        scheme=("nominal", "adapt-detect"),
        quiet=True,
    )
    out = {o.result.scheme: o.result for o in analyze_log(PANDA, s).outcomes}
    nom, ad = out["nominal"], out["adapt-detect"]
    for i, joint in enumerate(ad.joint_names):
        x = ad.r[:, i][np.isfinite(ad.r[:, i])]
        y = x - x.mean()
        rho1 = float(y[1:] @ y[:-1] / (y @ y))
        assert rho1 > -0.5, joint
        assert _longest_flip_run(x) < 30, joint
        xn = nom.r[:, i][np.isfinite(nom.r[:, i])]
        assert np.ptp(x) <= 1.05 * np.ptp(xn), joint
