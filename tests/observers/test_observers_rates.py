"""The residual's discretisation at log rates from 30 Hz to 10 kHz.

(5) ṙ = −K r + K u_f: a step fault b from t_f gives r(t) = b (1 − e^{−K (t − t_f)}),
no overshoot, no sign alternation, 1 − e⁻¹ = 63.2 % at t_f + 1/K — at any sample
period, since the observers solve (5) exactly over each sample. Expected values
come from that formula (and, with adaptation, from (5) with (9)), never from a run.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.observers import KH_MAX, ObserverSettings, rate_check, run_observer
from fdi_replay.results import SCHEMES, Scheme
from fdi_replay.robots import pendubot
from fdi_replay.sim import SimResult, load_scenario, simulate

RATES = [30.0, 100.0, 1000.0, 10000.0]
B = 0.05  # N·m, the bias of the bundled bias_joint1 scenario
Q_HOLD = (math.pi / 4, -math.pi / 4)  # joint 1 at 45°, link 2 hanging straight down


def _held(rate: float, t_f: float = 0.2, duration: float = 0.6) -> tuple[np.ndarray, ...]:
    """The Pendubot held still at Q_HOLD (exact model, ideal sensors): u_1 = g_1(q)
    exactly, g_2 = a5 sin(q1 + q2) = 0; from t_f (a sample time) the command is
    b higher while the applied torque stays g_1 — a bias u_f = +b (Sec. 2)."""
    m = pendubot()
    N = round(duration * rate) + 1
    t = np.arange(N) / rate
    q = np.tile(Q_HOLD, (N, 1))
    qd = np.zeros((N, 2))
    u = m.gravity(q).copy()
    assert abs(u[0, 1]) < 1e-15  # joint 2 passive and needing no torque
    u[t >= t_f - 1e-12, 0] += B
    return t, q, qd, u


def _lag(t: np.ndarray, t_f: float, K: float) -> np.ndarray:
    """(5) for a step b at t_f from r = 0."""
    return B * -np.expm1(-K * np.clip(t - t_f, 0.0, None))


def _assert_step_shape(t: np.ndarray, r: np.ndarray, t_f: float, tol: float) -> None:
    """No overshoot, strictly rising until within ``tol`` of b, then settled there."""
    after = t >= t_f
    assert np.abs(r[~after]).max(initial=0.0) <= tol
    ra = r[after]
    assert ra.max() <= B + tol  # no overshoot
    rising = ra < B - tol
    n_rise = int(np.argmin(rising)) if not rising.all() else ra.size
    assert rising[:n_rise].all() and not rising[n_rise:].any()  # one crossing
    assert np.all(np.diff(ra[: n_rise + 1]) > 0)  # no sign alternation on the way
    assert np.abs(ra[n_rise:] - B).max() <= tol


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("rate", RATES)
@pytest.mark.parametrize("K", [50.0, 150.0])
def test_step_fault_on_a_held_robot_is_exactly_the_first_order_lag(
    scheme: Scheme, rate: float, K: float
) -> None:
    """Still robot, estimates exact and frozen (Γ = 0): every scheme's residual is
    (5) sampled, to rounding — also at 30 Hz with K = 150 (K·h = 5), where the
    trapezoid rule would have given 1.43·b at the first sample and then alternated."""
    t_f = 0.2
    t, q, qd, u = _held(rate, t_f)
    s = ObserverSettings(K=K, gamma_alpha=0.0, gamma_p=0.0, init_fraction=1.0)
    r = run_observer(pendubot(), t, q, qd, u, scheme=scheme, settings=s).r
    np.testing.assert_allclose(r[:, 0], _lag(t, t_f, K), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r[:, 1], 0.0, rtol=0, atol=1e-12)
    _assert_step_shape(t, r[:, 0], t_f, tol=1e-12 + B * math.exp(-K * (t[-1] - t_f)))
    k_tau = np.flatnonzero(np.isclose(t, t_f + 1.0 / K, rtol=0, atol=1e-9))
    if K == 50.0 and rate != 30.0:  # 1/K = 20 ms is a whole number of samples
        assert k_tau.size == 1
    if k_tau.size:  # a sample one time constant after the onset
        assert r[k_tau[0], 0] / B == pytest.approx(1.0 - math.exp(-1.0), abs=1e-9)


@pytest.mark.parametrize("scheme", ["adaptive", "adapt-detect"])
@pytest.mark.parametrize("rate", RATES)
def test_step_fault_with_adaptation_follows_5_and_9(scheme: Scheme, rate: float) -> None:
    """Adapting (Γ_α = 0.01), the estimate of a4 absorbs the bias: with y = sin q1
    the only non-zero regressor of joint 1, (5) and (9) give
    r̈ + K ṙ + K² Γ y² r = 0, r(0) = 0, ṙ(0) = K b: a fast rise with 1/K and a slow
    decay, never above b and never alternating."""
    K, G, t_f = 50.0, 0.01, 0.2
    t, q, qd, u = _held(rate, t_f, duration=2.0)
    s = ObserverSettings(K=K, gamma_alpha=G, gamma_p=0.0, init_fraction=1.0)
    r = run_observer(pendubot(), t, q, qd, u, scheme=scheme, settings=s).r[:, 0]
    y2 = math.sin(Q_HOLD[0]) ** 2
    disc = math.sqrt(K * K - 4.0 * K * K * G * y2)
    s_slow, s_fast = (-K + disc) / 2.0, (-K - disc) / 2.0
    tau = np.clip(t - t_f, 0.0, None)
    expected = K * B / (s_slow - s_fast) * (np.exp(s_slow * tau) - np.exp(s_fast * tau))
    # the update (9) is an implicit Euler step on the slow mode (rate K Γ y² = 0.25 /s): its
    # error over 1.8 s is a fraction K h of that mode's 0.45·b change, < 1 % of b
    np.testing.assert_allclose(r, expected, rtol=0, atol=0.01 * B)
    after = t >= t_f
    assert r[after].max() <= B
    peak = int(np.argmax(r))
    assert np.all(np.diff(r[after & (t <= t[peak])]) > 0)  # rise, then …
    assert np.all(np.diff(r[peak:]) <= 0)  # … a monotone slow decay: no alternation
    assert np.all(r[after][1:] > 0)


@cache
def _moving(rate: float) -> SimResult:
    """bias_joint1 (u_1 = 0.1 sin t, b = 0.05 in [2, 3.5] s) simulated at ``rate``,
    ideal sensors, Coulomb friction off (the simulator smooths sign(q̇))."""
    sc = load_scenario("bias_joint1").ideal()
    sc = sc.with_(
        coefficients={**sc.coefficients, "Fc1": 0.0, "Fc2": 0.0},
        rate_hz=rate,
        integrator_hz=rate * max(1, round(10000.0 / rate)),
        duration_s=4.0,
    )
    return simulate(sc)


@pytest.mark.parametrize("rate", RATES)
def test_step_fault_on_the_moving_simulator_at_every_rate(rate: float) -> None:
    """The swinging Pendubot from the simulator, true states: the nominal residual is
    (5) within 1 % of b at every rate (α̂ at its trapezoid mean and p̂ linear over a
    sample are the only approximations left), settles at b with no overshoot and
    no sign alternation, and joint 2's residual stays below 1 % of b."""
    K = 50.0
    res = _moving(rate)
    (fault,) = res.faults
    t = res.t_s
    assert fault.start_s == pytest.approx(2.0) and t[1] == pytest.approx(1.0 / rate)
    r = run_observer(
        res.model, t, res.q_true, res.qd_true, res.u_cmd, scheme="nominal",
        settings=ObserverSettings(K=K),
    ).r  # fmt: skip
    w = t < fault.end_s
    tol = 0.01 * B
    np.testing.assert_allclose(r[w, 0], _lag(t[w], fault.start_s, K), rtol=0, atol=tol)
    assert np.abs(r[:, 1]).max() < tol
    on = w & (t >= fault.start_s - 1e-9)
    _assert_step_shape(t[on], r[on, 0], fault.start_s, tol)
    k_tau = np.flatnonzero(np.isclose(t, fault.start_s + 1.0 / K, rtol=0, atol=1e-9))
    assert k_tau.size == (0 if rate == 30.0 else 1)
    if k_tau.size:
        assert r[k_tau[0], 0] / B == pytest.approx(1.0 - math.exp(-1.0), abs=0.01)


def test_repeated_time_stamp_changes_nothing_but_the_momentum_jump() -> None:
    """h = 0 is the limit of the exact step: no time passes, so a held robot's
    residual repeats its value, for the compiled core and the reference alike."""
    t, q, qd, u = _held(1000.0)
    t = np.insert(t, 300, t[300])
    q, qd, u = (np.insert(x, 300, x[300], axis=0) for x in (q, qd, u))
    for backend in ("numba", "reference"):
        r = run_observer(pendubot(), t, q, qd, u, scheme="nominal", backend=backend).r  # type: ignore[arg-type]
        assert r[301, 0] == pytest.approx(r[300, 0], abs=1e-15)
        np.testing.assert_allclose(r[:, 0], _lag(t, 0.2, 50.0), rtol=0, atol=1e-12)


# --- a rate that cannot support K ------------------------------------------------------


def test_rate_check_bound_and_largest_supported_gain() -> None:
    names = ("joint1", "joint2")
    t30 = np.arange(100) / 30.0
    c = rate_check(np.array([50.0, 10.0]), names, t30)
    assert not c["supported"] and c["joints_over"] == ["joint1"]
    assert c["K_max"] == pytest.approx(KH_MAX * 30.0)  # 15 /s at 30 Hz
    assert c["K_h"] == pytest.approx([50.0 / 30.0, 10.0 / 30.0])
    assert "30 Hz" in c["message"] and "K ≤ 15 /s" in c["message"] and "joint1" in c["message"]
    assert "K = 50 /s" in c["message"] and "K = 10/50 /s" in c["why"]
    ok = rate_check(np.array([50.0, 50.0]), names, np.arange(100) / 1000.0)
    assert ok["supported"] and ok["message"] == "" and ok["K_max"] == pytest.approx(500.0)
    # the bound is K·h itself: just under and just over it at 100 Hz
    assert rate_check(np.array([49.0, 49.0]), names, np.arange(10) / 100.0)["supported"]
    assert not rate_check(np.array([51.0, 51.0]), names, np.arange(10) / 100.0)["supported"]


def test_the_result_records_the_K_used_and_why() -> None:
    t, q, qd, u = _held(30.0)
    res = run_observer(pendubot(), t, q, qd, u, scheme="nominal")
    rec = res.settings["K_rate"]
    assert res.settings["K_per_joint"] == [50.0, 50.0]
    assert rec["supported"] is False and rec["K_max"] == pytest.approx(15.0)
    assert "K = 50 /s" in rec["why"] and "exactly" in rec["why"]
    assert res.settings["integration"].startswith("exact for the sample period")


def _log_at(folder: Path, rate: float) -> Path:
    from fdi_replay.sim.output import write_sim_log

    sc = load_scenario("experiment1").with_(rate_hz=rate, duration_s=5.0)
    log, _truth = write_sim_log(simulate(sc), folder / f"experiment1_{rate:g}hz.mcap")
    return log


def test_a_rate_too_slow_for_K_is_a_data_quality_finding(tmp_path: Path) -> None:
    """Experiment 1 logged at 50 Hz: K = 50 gives K·h = 1 > 0.5, so the log gets a
    finding naming K, the rate and the largest K it supports (0.5/h = 25 /s); at
    1 kHz (K·h = 0.05) there is none. It is listed with the data-quality problems
    (the report's headline and the summary name it), not as a mere note."""
    from fdi_replay.config import Settings
    from fdi_replay.pipeline import analyze_log
    from fdi_replay.signals import INFO_KINDS

    slow = analyze_log(_log_at(tmp_path, 50.0), Settings(scheme=("nominal",), quiet=True))
    (f,) = [q for q in slow.signals.quality if q.kind == "observer_rate"]
    assert f.kind not in INFO_KINDS
    assert "K = 50 /s at 50 Hz" in f.message and "K ≤ 25 /s" in f.message
    assert f.count == 2  # both joints run with K = 50
    rec = slow.outcomes[0].result.settings["K_rate"]
    assert rec["K_max"] == pytest.approx(25.0) and rec["supported"] is False
    fast = analyze_log(_log_at(tmp_path, 1000.0), Settings(scheme=("nominal",), quiet=True))
    assert not [q for q in fast.signals.quality if q.kind == "observer_rate"]
    assert fast.outcomes[0].result.settings["K_rate"]["supported"] is True
    # with a K the rate supports, the finding goes away
    ok = analyze_log(_log_at(tmp_path, 50.0), Settings(scheme=("nominal",), K=(20.0,), quiet=True))
    assert not [q for q in ok.signals.quality if q.kind == "observer_rate"]


PANDA = Path(__file__).parents[2] / ".." / "shared" / "realdata" / "ros1" / "panda_joint_states.bag"


@pytest.mark.skipif(not PANDA.is_file(), reason="../shared/realdata is not present")
def test_the_panda_log_at_30_hz_gets_the_finding() -> None:
    from fdi_replay.config import Settings
    from fdi_replay.pipeline import analyze_log

    s = Settings(robot="panda", command_topic="/joint_states", scheme=("nominal",), quiet=True)
    res = analyze_log(PANDA, s)
    (f,) = [q for q in res.signals.quality if q.kind == "observer_rate"]
    assert "at 30 Hz" in f.message and "K ≤ 15 /s" in f.message and f.count == 7
