"""The simulator obeys the model: momentum balance (2), forward dynamics, RK4 accuracy."""

from __future__ import annotations

import numpy as np
import pytest

from fdi_replay.robots import pendubot
from fdi_replay.sim import load_scenario, simulate
from fdi_replay.sim.dynamics import _accel, alpha_smooth, coefficient_vector, forward_dynamics


def _balance(name: str, use_applied: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """|ṗ − (τ̄ − α)| per sample, with ṗ by central differences of p = M(q)q̇.

    Each torque is held over one log period, so over [t_k−1, t_k+1] the mean
    torque is (τ_k−1 + τ_k)/2; α uses the simulator's tanh(q̇/v_s) Coulomb term.
    """
    r = simulate(name, ideal=True)
    T = 1.0 / r.rate_hz
    p = r.model.momentum(r.q_true, r.qd_true)
    alpha = alpha_smooth(r.model, r.q_true, r.qd_true, r.scenario.coulomb_vs)
    u = r.u_cmd - r.u_f if use_applied else r.u_cmd  # u − u_f
    tau = u + r.u_dist
    pdot = (p[2:] - p[:-2]) / (2 * T)
    rhs = 0.5 * (tau[:-2] + tau[1:-1]) - alpha[1:-1]  # (2) ṗ = u − u_f − α
    return np.abs(pdot - rhs), r.qd_true[1:-1], r.model.coulomb


@pytest.mark.parametrize("name", ["experiment1", "experiment2", "intermittent"])
def test_momentum_balance_holds_along_the_trajectory(name: str) -> None:
    err, qd, fc = _balance(name)
    # Away from velocity reversals (|q̇| > 50 v_s, tanh saturated) only the O(T²)
    # error of the central difference remains: ≪ the 0.05 N·m faults.
    far = np.abs(qd) > 0.05
    assert far.mean(axis=0).min() > 0.6  # most of the run is checked
    for j in range(2):
        assert err[far[:, j], j].max() < 2e-5
    # At reversals the smoothed friction sweeps through ±F_c within about one
    # sample; the difference quotient then errs by at most that swing.
    assert np.all(err.max(axis=0) <= 2 * fc)


def test_momentum_balance_sees_the_fault_torque() -> None:
    # Ignoring u_f breaks (2) by the fault size inside the fault windows.
    err, _, _ = _balance("experiment1", use_applied=False)
    t = np.arange(1, err.shape[0] + 1) / 1000.0
    inside = (t > 3.1) & (t < 3.9)
    assert np.median(err[inside, 0]) == pytest.approx(0.05, abs=1e-3)
    inside2 = (t > 3.6) & (t < 4.4)
    assert np.median(err[inside2, 1]) == pytest.approx(0.05, abs=1e-3)


def test_kernel_accel_matches_generic_forward_dynamics() -> None:
    model = pendubot()
    coef = coefficient_vector(model)
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, (50, 2))
    qd = rng.uniform(-5, 5, (50, 2))
    tau = rng.uniform(-0.2, 0.2, (50, 2))
    ref = forward_dynamics(model, q, qd, tau, 1e-3)
    got = np.array([_accel(coef, 1e-3, *q[i], *qd[i], *tau[i]) for i in range(50)])
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)


def test_rk4_converges_with_step() -> None:
    # Halving the step changes the state by far less than the encoder step:
    # 10 kHz is converged for the log.
    sc = load_scenario("experiment1").ideal().with_(duration_s=2.0)
    a = simulate(sc)
    b = simulate(sc.with_(integrator_hz=20000.0))
    assert np.abs(a.q_true - b.q_true).max() < 1e-7


def test_compiled_kernel_matches_python_reference() -> None:
    from fdi_replay.sim import dynamics

    r = simulate("experiment2", duration_s=0.2)
    sc = r.scenario
    # re-run the same inputs through the uncompiled kernel
    from fdi_replay.sim.controllers import feedforward, pid_table
    from fdi_replay.sim.faults import fault_arrays
    from fdi_replay.sim.sensors import draw_sensors

    joints = r.model.joint_names
    ff = feedforward(r.t_s, sc.commands, joints)
    draws = draw_sensors(sc.sensors, r.t_s, r.model.actuated, sc.seed)
    fa = fault_arrays(sc.faults, joints, r.model.actuated, sc.rate_hz)
    outs = [np.zeros_like(r.q_true) for _ in range(5)]
    dynamics.run_kernel.py_func(
        coefficient_vector(r.model), sc.coulomb_vs, np.zeros(4), 10, 1e-3, ff,
        pid_table(sc.pids, joints), draws.step, draws.q_noise, draws.dist,
        np.array(r.model.actuated), fa.kind, fa.joint, fa.k0, fa.k1, fa.param, *outs,
    )  # fmt: skip
    for got, ref in zip(outs, [r.q_true, r.qd_true, r.q_meas, r.u_cmd, r.u_applied], strict=True):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def test_pid_of_experiment2_settles_at_30_degrees() -> None:
    # Integral action removes the steady error against gravity a4 sin q1.
    r = simulate("experiment2_nofault", ideal=True, duration_s=15.0)
    q1_end = np.degrees(r.q_true[-1000:, 0])
    assert np.abs(q1_end - 30.0).max() < 0.5
    # link 2 hangs down: q1 + q2 → 0
    assert np.abs(np.degrees(r.q_true[-1000:].sum(axis=1))).max() < 1.0
    # the held torque balances gravity: u1 ≈ a4 sin 30°
    assert r.u_cmd[-1000:, 0].mean() == pytest.approx(r.model.a4 * 0.5, rel=0.02)
