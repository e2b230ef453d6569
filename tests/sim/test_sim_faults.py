"""Each fault model changes the applied torque as defined; joint 2 stays passive."""

from __future__ import annotations

import numpy as np
import pytest

from fdi_replay.errors import ConfigError
from fdi_replay.sim import load_scenario, parse_scenario, simulate
from fdi_replay.sim.controllers import window_mask


def _win(t: np.ndarray, s: float, e: float) -> np.ndarray:
    return window_mask(t, s, e)


def test_experiment1_bias_is_in_the_command_not_the_applied_torque() -> None:
    r = simulate("experiment1", ideal=True)
    t = r.t_s
    w = _win(t, 3.0, 4.0)
    assert w.sum() == 1000
    # logged command = 0.1 sin t + 0.05 in the window; applied keeps 0.1 sin t
    np.testing.assert_allclose(r.u_cmd[w, 0], 0.1 * np.sin(t[w]) + 0.05, atol=1e-15)
    np.testing.assert_allclose(r.u_applied[:, 0], 0.1 * np.sin(t), atol=1e-15)
    np.testing.assert_allclose(r.u_f[w, 0], 0.05, atol=1e-15)
    assert np.all(r.u_f[~w, 0] == 0.0)
    # joint 2: commanded -0.05 in [3.5, 4.5), never delivered
    w2 = _win(t, 3.5, 4.5)
    assert np.all(r.u_cmd[w2, 1] == -0.05) and np.all(r.u_cmd[~w2, 1] == 0.0)
    assert np.all(r.u_applied[:, 1] == 0.0)
    assert [(f.joint, f.kind, f.start_s, f.end_s, f.params) for f in r.faults] == [
        ("joint1", "bias", 3.0, 4.0, {"b": 0.05}),
        ("joint2", "total", 3.5, 4.5, {}),
    ]


def test_experiment2_partial_loss_halves_the_applied_pid_torque() -> None:
    r = simulate("experiment2", ideal=True)
    w = _win(r.t_s, 1.7, 2.0)
    np.testing.assert_allclose(r.u_applied[w, 0], 0.5 * r.u_cmd[w, 0], rtol=1e-15)
    np.testing.assert_array_equal(r.u_applied[~w, 0], r.u_cmd[~w, 0])
    assert np.abs(r.u_cmd[w, 0]).min() > 0.05  # the PID is pushing: the loss is visible
    w2 = _win(r.t_s, 1.9, 2.4)
    assert np.all(r.u_cmd[w2, 1] == -0.05) and np.all(r.u_cmd[~w2, 1] == 0.0)
    assert np.all(r.u_applied[:, 1] == 0.0)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("bias_joint1", lambda u: u - 0.05),
        ("partial_joint1", lambda u: 0.5 * u),
        ("total_joint1", lambda u: 0.0 * u),
        ("saturation_joint1", lambda u: np.clip(u, -0.05, 0.05)),
        ("small_bias", lambda u: u - 0.01),
    ],
)
def test_each_fault_kind_changes_applied_torque_as_defined(name: str, expected: object) -> None:
    r = simulate(name, ideal=True)
    w = _win(r.t_s, 2.0, 3.5)
    u = r.u_cmd[:, 0]
    np.testing.assert_allclose(r.u_applied[w, 0], expected(u[w]), atol=1e-15)  # type: ignore[operator]
    np.testing.assert_array_equal(r.u_applied[~w, 0], u[~w])
    assert np.abs(r.u_f[w, 0]).max() > 0.009  # the fault does something
    assert np.all(r.u_cmd[:, 1] == 0.0) and np.all(r.u_applied[:, 1] == 0.0)


def test_saturation_only_bites_above_the_limit() -> None:
    r = simulate("saturation_joint1", ideal=True)
    w = _win(r.t_s, 2.0, 3.5)
    u = r.u_cmd[w, 0]
    assert np.any(np.abs(u) > 0.05) and np.any(np.abs(u) < 0.05)
    small = np.abs(u) <= 0.05
    assert np.all(r.u_f[w, 0][small] == 0.0)
    assert np.all(np.abs(r.u_applied[w, 0]) <= 0.05)


def test_intermittent_windows_each_become_a_true_fault() -> None:
    r = simulate("intermittent", ideal=True)
    j1 = [(f.start_s, f.end_s) for f in r.faults if f.joint == "joint1"]
    j2 = [(f.start_s, f.end_s) for f in r.faults if f.joint == "joint2"]
    assert j1 == [(1.5, 2.0), (3.5, 4.5), (6.0, 6.3)]
    assert j2 == [(2.5, 3.0), (5.0, 5.6)]
    active = np.zeros(r.t_s.shape, dtype=bool)
    for s, e in j1:
        active |= _win(r.t_s, s, e)
    np.testing.assert_allclose(r.u_f[active, 0], 0.05, atol=1e-15)
    assert np.all(r.u_f[~active, 0] == 0.0)
    # joint 2 is unactuated everywhere; commanded only inside its total windows
    cover = _win(r.t_s, 2.5, 3.0) | _win(r.t_s, 5.0, 5.6)
    assert np.all(r.u_applied[:, 1] == 0.0)
    assert np.all(r.u_cmd[~cover, 1] == 0.0) and np.all(r.u_cmd[cover, 1] != 0.0)


def test_concurrent_faults_on_one_joint_apply_in_order() -> None:
    data = dict(load_scenario("bias_joint1").data)
    data["fault"] = [
        {"joint": "joint1", "kind": "partial", "start_s": 0.1, "end_s": 0.3, "params": {"c": 0.5}},
        {"joint": "joint1", "kind": "bias", "start_s": 0.2, "end_s": 0.4, "params": {"b": 0.01}},
    ]
    data["duration_s"] = 0.5
    data["command"] = [{"joint": "joint1", "kind": "constant", "value": 0.1}]
    r = simulate(parse_scenario(data), ideal=True)
    ua = r.u_applied[:, 0]
    assert ua[150] == pytest.approx(0.05) and ua[250] == pytest.approx(0.04)
    assert ua[350] == pytest.approx(0.09) and ua[450] == pytest.approx(0.1)


def _with(base: str, **changes: object) -> dict[str, object]:
    data = dict(load_scenario(base).data)
    data.update(changes)
    return data


def test_passive_joint_rejects_other_fault_kinds() -> None:
    bias2 = {"joint": "joint2", "kind": "bias", "start_s": 1.0, "end_s": 2.0, "params": {"b": 0.05}}
    data = _with("experiment1", fault=[bias2])
    with pytest.raises(ConfigError, match=r"joint2.*passive"):
        simulate(parse_scenario(data))


def test_commanding_the_passive_joint_needs_a_declared_total_failure() -> None:
    data = _with("experiment1")
    data["fault"] = [f for f in data["fault"] if f["joint"] == "joint1"]  # type: ignore[attr-defined, index]
    with pytest.raises(ConfigError, match=r"joint2 is passive.*t = 3\.500 s"):
        simulate(parse_scenario(data), duration_s=5.0)


def test_truth_only_lists_faults_inside_a_shortened_run() -> None:
    r = simulate("experiment1", duration_s=3.7)
    assert [(f.joint, f.start_s, f.end_s) for f in r.faults] == [
        ("joint1", 3.0, 3.7),
        ("joint2", 3.5, 3.7),
    ]
    assert simulate("experiment1", duration_s=2.0).faults == []
