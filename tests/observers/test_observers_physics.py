"""The paper's properties, on logs from the Pendubot simulator (``fdi_replay.sim``).

All runs use ideal sensors (``ideal=True``: exact positions, no torque noise) and
the simulator's true velocities ``qd_true``, so what is tested is the observer.
The simulator holds each torque over the log period (zero-order hold), as the
observers assume.
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from fdi_replay.observers import ObserverSettings, run_observer
from fdi_replay.results import ResidualResult, Scheme
from fdi_replay.sim import SimResult, load_scenario, simulate

K = 50.0  # the paper's K_i


@cache
def _sim(
    name: str, *, no_coulomb: bool = False, drop: str = "", duration: float = 0.0
) -> SimResult:
    sc = load_scenario(name).ideal()
    if no_coulomb:
        # The simulator smooths Coulomb friction (tanh(q̇/v_s), v_s = 1 mrad/s) while the
        # model has sign(q̇): near a velocity reversal they differ by up to F_c (5 mN·m
        # on joint 1, 10 % of the fault). For the exact-model test, exact means F_c = 0.
        sc = sc.with_(coefficients={**sc.coefficients, "Fc1": 0.0, "Fc2": 0.0})
    if drop:  # remove one joint's fault (and the command that carries it)
        faults = tuple(f for f in sc.faults if f.joint != drop)
        cmds = tuple(c for c in sc.commands if not (c.joint == drop and c.kind == "window"))
        sc = replace(sc, faults=faults, commands=cmds)
    if duration:
        sc = sc.with_(duration_s=duration)
    return simulate(sc)


def _observe(
    res: SimResult, scheme: Scheme, u: np.ndarray | None = None, **settings: object
) -> ResidualResult:
    return run_observer(
        res.model, res.t_s, res.q_true, res.qd_true, res.u_cmd if u is None else u,
        scheme=scheme, settings=ObserverSettings(**settings),  # type: ignore[arg-type]
    )  # fmt: skip


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


# --- (5): exact model, each residual a first-order lag of its own fault --------------


@pytest.mark.parametrize(
    ("scenario", "drop", "k", "b"),
    [("bias_joint1", "", 0, 0.05), ("experiment1", "joint1", 1, -0.05)],
    ids=["bias-joint1", "total-joint2"],
)
def test_nominal_residual_is_a_first_order_lag_of_its_own_fault(
    scenario: str, drop: str, k: int, b: float
) -> None:
    res = _sim(scenario, no_coulomb=True, drop=drop)
    (fault,) = res.faults
    assert res.model.joint_names.index(fault.joint) == k
    np.testing.assert_allclose(
        res.u_f[:, k][(res.t_s >= fault.start_s) & (res.t_s < fault.end_s)], b
    )
    t, r = res.t_s, _observe(res, "nominal").r
    t0, t1 = fault.start_s, fault.end_s
    # 63 % of b one time constant 1/K after the onset (1 − e⁻¹ = 0.632)
    at_tau = r[np.searchsorted(t, t0 + 1.0 / K), k] / b
    assert at_tau == pytest.approx(1.0 - math.exp(-1.0), abs=0.015)
    # settled at b (e⁻⁵ < 1 %) for the rest of the fault, back to 0 after it
    settled = (t >= t0 + 5.0 / K) & (t < t1)
    assert np.abs(r[settled, k] - b).max() < 0.02 * abs(b)
    after = t >= t1 + 5.0 / K
    assert np.abs(r[after, k]).max() < 0.02 * abs(b)
    # and the other residual stays below 2 % of b all the time
    assert np.abs(r[:, 1 - k]).max() < 0.02 * abs(b)


# --- adapt-and-detect on the paper's experiments, estimates at 90 % ------------------


@pytest.mark.parametrize("experiment", ["experiment1", "experiment2"])
def test_adapt_detect_residuals_rise_clearly_during_each_fault(experiment: str) -> None:
    faulty, free = _sim(experiment), _sim(f"{experiment}_nofault")
    r, r_free = _observe(faulty, "adapt-detect").r, _observe(free, "adapt-detect").r
    t = faulty.t_s
    assert len(faulty.faults) == 2
    for f in faulty.faults:
        k = faulty.model.joint_names.index(f.joint)
        w = (t >= f.start_s + 3.0 / K) & (t < f.end_s)
        # RMS over the fault window at least 3× the fault-free log's over the same window
        assert _rms(r[w, k]) > 3.0 * _rms(r_free[w, k]), f.joint
        # and of the size of the fault torque there (b = 0.05, c·u ≈ 0.1 N·m)
        assert _rms(r[w, k]) > 0.5 * _rms(faulty.u_f[w, k]), f.joint


@pytest.mark.parametrize("experiment", ["experiment1", "experiment2"])
def test_a_fault_on_joint_k_leaves_the_other_joints_estimates_and_residual_alone(
    experiment: str,
) -> None:
    """Same log, once as recorded and once with joint k's fault taken out of the
    commanded torque (u_k → u_k − u_f,k): only joint k's residual and copies move."""
    res = _sim(experiment)
    J = res.model.joint_names
    for f in res.faults:
        k = J.index(f.joint)
        i = 1 - k
        u_clean = res.u_cmd.copy()
        u_clean[:, k] -= res.u_f[:, k]
        a, c = _observe(res, "adapt-detect"), _observe(res, "adapt-detect", u_clean)
        np.testing.assert_array_equal(a.r[:, i], c.r[:, i])
        mine = [n for n in a.theta if n.startswith(f"{J[k]}.")]
        other = [n for n in a.theta if n.startswith(f"{J[i]}.")]
        assert mine and other
        for n in other:
            np.testing.assert_array_equal(a.theta[n], c.theta[n], err_msg=n)
        # … while joint k's own copies did adapt to the fault
        moved = max(np.abs(a.theta[n] - c.theta[n]).max() / abs(a.theta0[n]) for n in mine)
        assert moved > 1e-3


@pytest.mark.parametrize("experiment", ["experiment1", "experiment2"])
def test_the_global_adaptive_scheme_couples_the_joints(experiment: str) -> None:
    """With one shared θ̂ (7), (9), (12), a fault on joint k adapts parameters that
    joint i uses too, so r_i moves — what the overparametrization (13)–(15) avoids."""
    res = _sim(experiment)
    J = res.model.joint_names
    for f in res.faults:
        k = J.index(f.joint)
        i = 1 - k
        u_clean = res.u_cmd.copy()
        u_clean[:, k] -= res.u_f[:, k]
        a, c = _observe(res, "adaptive"), _observe(res, "adaptive", u_clean)
        # r_i changes by more than 5 % of the 0.05 N·m faults
        assert np.abs(a.r[:, i] - c.r[:, i]).max() > 0.05 * 0.05, f.joint


# --- fault-free: adaptation reduces the residual --------------------------------------


@pytest.mark.parametrize(
    ("scenario", "duration"), [("experiment1_nofault", 20.0), ("experiment2_nofault", 0.0)]
)
def test_adaptation_reduces_the_fault_free_residual(scenario: str, duration: float) -> None:
    """Open loop at 1 rad/s excites slowly: Experiment 1 needs ~20 s at Γ = 0.01."""
    res = _sim(scenario, duration=duration)
    assert not res.faults
    t = res.t_s
    first, last = t < 1.0, t > t[-1] - 1.0
    adapted = _observe(res, "adapt-detect").r
    frozen = _observe(res, "adapt-detect", gamma_alpha=0.0, gamma_p=0.0).r  # θ̂ = 0.9 θ
    assert _rms(adapted[last]) < _rms(adapted[first])
    # the cause is the adaptation: the same 90 % estimates, frozen, do worse
    assert _rms(adapted[last]) < 0.9 * _rms(frozen[last])


def test_nominal_residual_on_non_uniform_sample_times() -> None:
    """A third of the samples dropped at random (jittery log, gaps of 1–5 ms): the
    discretisation follows the given times and (5) still holds."""
    res = _sim("bias_joint1", no_coulomb=True)
    (fault,) = res.faults
    rng = np.random.default_rng(11)
    keep = np.flatnonzero(rng.uniform(size=res.t_s.size) > 1 / 3)
    keep = np.union1d(keep, np.searchsorted(res.t_s, [0.0, fault.start_s]))  # onset sampled
    t = res.t_s[keep]
    assert np.diff(t).max() >= 4e-3
    r = run_observer(
        res.model, t, res.q_true[keep], res.qd_true[keep], res.u_cmd[keep], scheme="nominal"
    ).r
    b = 0.05
    i_tau = np.argmin(np.abs(t - (fault.start_s + 1.0 / K)))
    expected = 1.0 - math.exp(-K * (t[i_tau] - fault.start_s))
    assert r[i_tau, 0] / b == pytest.approx(expected, abs=0.02)
    settled = (t >= fault.start_s + 5.0 / K) & (t < fault.end_s)
    assert np.abs(r[settled, 0] - b).max() < 0.02 * b
    assert np.abs(r[:, 1]).max() < 0.02 * b
