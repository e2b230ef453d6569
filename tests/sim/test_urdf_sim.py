"""URDF simulation and adapt-and-detect on the 7-joint sample log (paper Sec. V)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from fdi_replay.results import load_truth
from fdi_replay.robots.urdf import panda_arm
from fdi_replay.sim.scenario import FaultSpec
from fdi_replay.sim.urdf import UrdfScenario, panda_faults_scenario, simulate_urdf

SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "panda_faults.mcap"


@pytest.fixture(scope="module")
def arm():  # type: ignore[no-untyped-def]
    return panda_arm()


def _backward(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    qd = np.zeros_like(q)
    qd[1:] = np.diff(q, axis=0) / np.diff(t)[:, None]
    return qd


def test_simulation_obeys_the_momentum_balance(arm) -> None:  # type: ignore[no-untyped-def]
    """ṗ = τ − α along the true trajectory (the identity the residual (4) is built on)."""
    sc = UrdfScenario(
        name="short", duration_s=0.4, q0=(0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8),
        amplitude=(0.3,) * 7, omega=(2.0,) * 7, kp=(100.0,) * 7, kd=(10.0,) * 7,
        faults=(FaultSpec("panda_joint3", "total", 0.2, 0.3, {}),),
    )  # fmt: skip
    run = simulate_urdf(arm, sc)
    t, q, qd = run.t_s, run.q_true, run.qd_true
    p = arm.momentum(q, qd)
    tau = run.u_applied + run.u_dist
    alpha = arm.alpha(q, qd)
    # p(t_{k+1}) − p(t_k) = ∫ (τ − α) dt with τ held over the step; trapezoid on α
    h = np.diff(t)[:, None]
    integral = h * tau[:-1] - h * (alpha[1:] + alpha[:-1]) / 2
    scale = np.abs(p).max()
    assert np.abs(p[1:] - p[:-1] - integral).max() < 1e-4 * scale
    # the total failure removes joint 3's command inside its window and nowhere else
    inside = (t >= 0.2) & (t < 0.3)
    np.testing.assert_array_equal(run.u_applied[inside, 2], 0.0)
    np.testing.assert_allclose(run.u_f[~inside], 0.0)


def test_sample_log_is_the_bundled_scenario(arm) -> None:  # type: ignore[no-untyped-def]
    from fdi_replay.io.load import load_signals

    s = load_signals(SAMPLE)
    truth = load_truth(SAMPLE.with_name("panda_faults.truth.json"))
    assert s.joint_names == arm.joint_names
    assert s.q.shape == (8001, 7)
    assert {(f.joint, f.kind) for f in truth.faults} == {
        ("panda_joint2", "bias"),
        ("panda_joint4", "partial"),
    }
    # the first second (before any fault) re-simulates to the same commands
    run = simulate_urdf(arm, panda_faults_scenario(duration_s=1.0))
    np.testing.assert_allclose(s.u[:1001], run.u_cmd, rtol=0, atol=1e-6)


@pytest.mark.parametrize("scheme", ["nominal", "adapt-detect"])
def test_every_fault_found_and_isolated(arm, scheme: str) -> None:  # type: ignore[no-untyped-def]
    """Each residual rises only on its own joint's fault, to about the fault torque (5)."""
    observers = pytest.importorskip("fdi_replay.observers")
    from fdi_replay.io.load import load_signals

    s = load_signals(SAMPLE)
    truth = load_truth(SAMPLE.with_name("panda_faults.truth.json"))
    t, q, u = s.t_s, s.q, s.u
    # the Panda's regressor entries are ~100× the Pendubot's: Γ scaled down to match
    settings = observers.ObserverSettings(gamma_alpha=1e-5, gamma_p=1e-5)
    res = observers.run_observer(arm, t, q, _backward(t, q), u, scheme=scheme, settings=settings)
    r = res.r
    thr = np.array([5.0, 5.0, 5.0, 5.0, 1.0, 1.0, 1.0])  # N·m, about 10 % of each joint's range
    settle = 5.0 / 50.0  # five time constants 1/K
    fault_of = {f.joint: f for f in truth.faults}
    for j, name in enumerate(arm.joint_names):
        if name in fault_of:
            f = fault_of[name]
            inside = (t >= f.start_s + settle) & (t < f.end_s)
            # the residual sits beyond the threshold for most of the window
            assert np.mean(np.abs(r[inside, j]) > thr[j]) > 0.9, name
            outside = (t < f.start_s) | (t >= f.end_s + 2 * settle)
        else:
            outside = np.ones_like(t, dtype=bool)
        outside &= t > settle
        assert np.abs(r[outside, j]).max() < thr[j], name
    if scheme == "nominal":  # exact model: r → u_f (bias b = 10 N·m)
        inside = (t >= 3.0 + settle) & (t < 4.0)
        assert abs(np.mean(r[inside, 1]) - 10.0) < 0.5


def test_fault_arithmetic_is_the_pendubot_simulators() -> None:
    """Both simulators apply the fault models of one kernel: the same applied torque."""
    from fdi_replay.sim.dynamics import applied_torque
    from fdi_replay.sim.faults import fault_arrays
    from fdi_replay.sim.urdf import apply_faults

    joints = ("a", "b", "c")
    specs = (
        FaultSpec("a", "bias", 0.0, 1.0, {"b": 0.3}),
        FaultSpec("a", "partial", 0.5, 1.0, {"c": 0.25}),
        FaultSpec("b", "saturation", 0.0, 1.0, {"limit": 0.4}),
        FaultSpec("c", "total", 0.2, 0.6, {}),
    )
    fa = fault_arrays(specs, joints, (True, True, True), 10.0)
    rng = np.random.default_rng(0)
    for k in range(12):
        u = rng.uniform(-1.0, 1.0, 3)
        ours = apply_faults(k, u, fa)
        theirs = [
            applied_torque(k, j, float(u[j]), fa.kind, fa.joint, fa.k0, fa.k1, fa.param)
            for j in range(3)
        ]
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-15)
