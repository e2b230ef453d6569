"""Sensor realism: quantization, noise, drive disturbance, seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdi_replay.sim import SensorSpec, load_scenario, simulate


def test_quantized_positions_are_multiples_of_the_encoder_step() -> None:
    r = simulate("experiment1", duration_s=2.0)
    step = 2 * math.pi / 8192
    assert r.scenario.sensors.encoder_counts == 8192
    n = r.q_meas / step
    np.testing.assert_allclose(n, np.round(n), atol=1e-6)
    assert len(np.unique(np.round(n[:, 0]))) > 50  # it moves across many counts


def test_quantization_error_is_within_half_a_step_without_noise() -> None:
    sc = load_scenario("experiment1")
    sc = sc.with_(sensors=SensorSpec(encoder_counts=4096), duration_s=2.0)
    r = simulate(sc)
    step = 2 * math.pi / 4096
    assert np.abs(r.q_meas - r.q_true).max() <= step / 2 + 1e-12
    assert np.abs(r.q_meas - r.q_true).max() > step / 4  # quantization is really on


def test_ideal_sensors_report_the_true_state_and_no_disturbance() -> None:
    r = simulate("experiment2", ideal=True)
    np.testing.assert_array_equal(r.q_meas, r.q_true)
    assert np.all(r.u_dist == 0.0)
    assert r.scenario.sensors.is_ideal


def test_drive_disturbance_is_on_the_driven_joint_only_and_of_the_stated_size() -> None:
    r = simulate("experiment1_nofault")
    s = r.scenario.sensors
    assert np.all(r.u_dist[:, 1] == 0.0)
    expected = math.sqrt(s.torque_noise_std**2 + s.ripple_amplitude**2 / 2)
    assert r.u_dist[:, 0].std() == pytest.approx(expected, rel=0.1)
    # realistic but small next to the paper's 0.05 N·m faults
    assert expected < 0.1 * 0.05


def test_same_seed_reproduces_bit_for_bit_and_another_seed_differs() -> None:
    a = simulate("experiment2", duration_s=1.0)
    b = simulate("experiment2", duration_s=1.0)
    c = simulate("experiment2", duration_s=1.0, seed=12345)
    for name in ("q_true", "q_meas", "u_cmd", "u_applied", "u_dist"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.u_dist, c.u_dist)
    assert not np.array_equal(a.q_meas, c.q_meas)


def test_position_noise_makes_the_encoder_flicker() -> None:
    quiet = load_scenario("experiment1").with_(
        sensors=SensorSpec(encoder_counts=8192), duration_s=1.0
    )
    noisy = quiet.with_(sensors=SensorSpec(encoder_counts=8192, position_noise_std=2e-4))
    a, b = simulate(quiet), simulate(noisy)
    np.testing.assert_array_equal(a.q_true, b.q_true)  # open loop: noise does not feed back
    assert not np.array_equal(a.q_meas, b.q_meas)
