"""Window least squares on the momentum form recovers the simulator's coefficients."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fdi_replay.errors import SignalError, UsageError
from fdi_replay.identify import IdentifySettings, build_equations, identify_arrays
from fdi_replay.identify.core import smooth_velocity
from fdi_replay.robots import PlanarTwoR, pendubot
from fdi_replay.sim.scenario import parse_scenario
from fdi_replay.sim.simulate import SimResult, simulate

#: the sensors of the bundled Experiment 1 (13-bit encoder, noise, PWM drive)
REALISTIC = {
    "encoder_counts": 8192,
    "position_noise_std": 1e-4,
    "torque_noise_std": 0.003,
    "ripple_amplitude": 0.002,
    "ripple_hz": 40.0,
}


def _chirp(duration_s: float = 6.0, coefficients: dict[str, float] | None = None) -> SimResult:
    data: dict[str, object] = {
        "name": "excitation",
        "description": "chirp on joint 1",
        "duration_s": duration_s,
        "seed": 5,
        "sensors": REALISTIC,
        "command": [{"joint": "joint1", "kind": "chirp", "amplitude": 0.08, "f0_hz": 0.3,
                     "f1_hz": 3.0}],
    }  # fmt: skip
    if coefficients:
        data["robot"] = {"name": "pendubot", "coefficients": coefficients}
    return simulate(parse_scenario(data))


@pytest.fixture(scope="module")
def chirp() -> SimResult:
    return _chirp()


def _scaled(model: PlanarTwoR, f: float) -> PlanarTwoR:
    return dataclasses.replace(
        model, a1=f * model.a1, a2=f * model.a2, a3=f * model.a3, a4=f * model.a4,
        a5=f * model.a5, fv=(f * model.fv[0], f * model.fv[1]),
        fc=(f * model.fc[0], f * model.fc[1]),
    )  # fmt: skip


def test_chirp_recovers_the_excited_coefficients_within_5_percent(chirp: SimResult) -> None:
    truth = chirp.model
    prior = _scaled(truth, 1.3)  # a prior 30 % off
    res = identify_arrays(prior, chirp.t_s, chirp.q_meas, chirp.u_cmd)
    true = dict(truth.coefficients())
    for name in ("a1", "a2", "a3", "a4", "a5"):
        assert res.identified[res.names.index(name)], res.status[name]
        assert res.value(name) == pytest.approx(true[name], rel=0.05), name
    # the standard errors are honest: every kept coefficient is within 4 s.e. of the truth
    for k, name in enumerate(res.names):
        if res.identified[k]:
            assert abs(res.theta[k] - true[name]) < 4 * res.se[k], name
    # joint 2's friction is 1e-4 N·m or less: far below the torque noise, kept at the prior
    for name in ("Fv2", "Fc2"):
        k = res.names.index(name)
        assert not res.identified[k]
        assert res.theta[k] == res.prior[k]
        assert np.isnan(res.se[k])
        assert "prior kept" in res.status[name]
    # fit quality: the torque-equivalent error is near the drive noise, far below the prior's
    assert res.rms[0] < 0.1 * res.rms_prior[0]
    assert res.rms[0] < 0.01  # N·m, against a 0.08 N·m command


def test_the_passive_joint_alone_fixes_the_coefficients_only_up_to_scale(
    chirp: SimResult,
) -> None:
    truth = chirp.model
    eqs, _ = build_equations(truth, chirp.t_s, chirp.q_true, chirp.u_cmd)
    theta = np.array([truth.coefficients()[n] for n in eqs.names])
    rows2 = eqs.joint == 1
    assert np.all(eqs.b[rows2] == 0.0)  # u2 = 0 on the passive joint
    # the true θ satisfies W_2 θ ≈ 0 (so does any multiple: only the direction is fixed)
    scale = np.abs(eqs.A[rows2]) @ np.abs(theta)
    assert np.max(np.abs(eqs.A[rows2] @ theta) / scale) < 0.02
    # the driven joint's torque fixes the scale: doubling u doubles every kept estimate
    prior = _scaled(truth, 1.1)
    r1 = identify_arrays(prior, chirp.t_s, chirp.q_meas, chirp.u_cmd)
    r2 = identify_arrays(_scaled(prior, 2.0), chirp.t_s, chirp.q_meas, 2.0 * chirp.u_cmd)
    assert np.array_equal(r1.identified, r2.identified)
    np.testing.assert_allclose(r2.theta, 2.0 * r1.theta, rtol=1e-8)


def test_a_slow_sinusoid_leaves_weakly_excited_coefficients_at_the_prior() -> None:
    res_sim = simulate("experiment1_nofault", duration_s=6.0)
    prior = _scaled(res_sim.model, 1.2)
    res = identify_arrays(prior, res_sim.t_s, res_sim.q_meas, res_sim.u_cmd)
    k4 = res.names.index("a4")
    assert res.identified[k4]  # gravity dominates a slow swing
    assert res.theta[k4] == pytest.approx(res_sim.model.a4, rel=0.05)
    kept = [k for k in range(len(res.names)) if not res.identified[k]]
    assert kept, "some coefficient of a 0.16 Hz swing must be weakly excited"
    for k in kept:
        assert res.theta[k] in (res.prior[k], 0.0)


def test_bounds_hold_friction_non_negative() -> None:
    # an unphysical truth (Coulomb friction pushing): the estimate is clearly negative
    sim = _chirp(4.0, {"Fc1": -0.005})
    free = identify_arrays(
        pendubot(), sim.t_s, sim.q_meas, sim.u_cmd, settings=IdentifySettings(bounds=False)
    )
    assert free.value("Fc1") == pytest.approx(-0.005, rel=0.2)
    held = identify_arrays(pendubot(), sim.t_s, sim.q_meas, sim.u_cmd)
    k = held.names.index("Fc1")
    assert held.theta[k] == 0.0 and not held.identified[k]
    assert "physical range" in held.status["Fc1"]


def test_velocity_fit_is_exact_for_quadratics_on_jittered_times() -> None:
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, 400))
    q = np.stack([1.0 + 2.0 * t - 3.0 * t**2, -0.5 * t**2], axis=1)
    qd = smooth_velocity(t, q, 0.01)
    np.testing.assert_allclose(qd[:, 0], 2.0 - 6.0 * t, atol=1e-9)
    np.testing.assert_allclose(qd[:, 1], -t, atol=1e-9)


def test_velocity_fit_suppresses_quantization_noise() -> None:
    step = 2 * np.pi / 8192
    t = np.arange(2000) * 1e-3
    q = (np.round(0.7 * np.sin(2.0 * t) / step) * step)[:, None]
    true = 1.4 * np.cos(2.0 * t)
    backward = np.diff(q[:, 0]) / 1e-3
    fit = smooth_velocity(t, q, 0.01)[:, 0]
    err_b = np.sqrt(np.mean((backward - true[1:]) ** 2))
    err_f = np.sqrt(np.mean((fit[20:-20] - true[20:-20]) ** 2))
    # quantization noise of a ±10-sample quadratic fit is ~Δ/√12/√(Στ²) ≈ 0.013 rad/s
    assert err_f < 0.03 < err_b


def test_bad_input_is_one_clear_error() -> None:
    m = pendubot()
    t = np.arange(50) * 1e-3
    q = np.zeros((50, 2))
    u = np.ones((50, 2))
    with pytest.raises(SignalError, match="shorter than one"):
        identify_arrays(m, t, q, u)
    t2 = np.arange(2000) * 1e-3
    q2 = np.zeros((2000, 2))
    q2[5, 0] = np.nan
    with pytest.raises(SignalError, match="NaN"):
        identify_arrays(m, t2, q2, np.ones((2000, 2)))
    with pytest.raises(SignalError, match="increase"):
        identify_arrays(m, t2[::-1], np.zeros((2000, 2)), np.ones((2000, 2)))
    with pytest.raises(SignalError, match="torques are zero"):
        identify_arrays(m, t2, np.zeros((2000, 2)), np.zeros((2000, 2)))
    with pytest.raises(SignalError, match=r"\(N, 2\)"):
        identify_arrays(m, t2, np.zeros((2000, 3)), np.zeros((2000, 3)))
    with pytest.raises(UsageError, match="--window"):
        identify_arrays(m, t2, q2, u, settings=IdentifySettings(window_s=-1.0))
    with pytest.raises(UsageError, match="--velocity"):
        IdentifySettings(velocity="magic").check()


def test_latency_setting_undoes_a_known_command_delay(chirp: SimResult) -> None:
    # a log whose command stamps run 4 ms ahead of the torque: applied(t) = u_log(t − 4 ms)
    lag = 4
    u_log = np.zeros_like(chirp.u_cmd)
    u_log[:-lag] = chirp.u_cmd[lag:]
    t, q = chirp.t_s[:-lag], chirp.q_meas[:-lag]
    plain = identify_arrays(chirp.model, t, q, u_log[:-lag])
    fixed = identify_arrays(
        chirp.model, t, q, u_log[:-lag], settings=IdentifySettings(latency_s=lag * 1e-3)
    )
    assert fixed.rms[0] < 0.5 * plain.rms[0]
    for name in ("a1", "a2", "a3", "a4", "a5"):
        assert fixed.value(name) == pytest.approx(chirp.model.coefficients()[name], rel=0.05)
