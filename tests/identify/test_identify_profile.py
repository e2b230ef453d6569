"""Identification of a robot profile (dynamics, actuator, threshold model) from healthy logs.

Synthetic logs are made from the robot equation (1) itself: a smooth trajectory q(t),
its exact q̇ and q̈, and the torque M q̈ + c + g + F_v q̇ + F_c tanh(q̇/v_s) + o that
produces it; the logged command is that torque shifted by the actuator's dead time.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from clirun import run_cli

from fdi_replay.identify.profile import (
    LogData,
    ProfileSettings,
    identify_profile,
    profile_toml,
)
from fdi_replay.robots.loader import load_robot, parse_robot
from fdi_replay.robots.planar2r import PlanarTwoR

TRUTH = PlanarTwoR(
    a1=0.11, a2=0.032, a3=0.05, a4=2.25, a5=1.57, fv=(0.01, 0.005), fc=(0.15, 0.08),
    a6=0.0, actuation=(True, True), coulomb_velocity=0.05,
)  # fmt: skip
OFFSET = (0.03, -0.01)
RATE = 500.0
REPO = Path(__file__).resolve().parents[2]
DFKI = REPO.parent / "shared" / "realdata" / "dfki_pendubot"


def trajectory(seed: int, T: float = 8.0) -> tuple[np.ndarray, ...]:
    """q, q̇, q̈ of a sum of sines with random phases (both joints well excited)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, T, 1.0 / RATE)
    q = np.zeros((t.size, 2))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    for j in range(2):
        for w0, a in ((1.3, 1.2), (3.1, 0.5), (7.0, 0.15)):
            ph = rng.uniform(0, 2 * np.pi)
            w = w0 * (1.0 + 0.2 * j)
            q[:, j] += a * np.sin(w * t + ph)
            qd[:, j] += a * w * np.cos(w * t + ph)
            qdd[:, j] -= a * w * w * np.sin(w * t + ph)
    return t, q, qd, qdd


def applied_torque(model: PlanarTwoR, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """(1) without faults: the torque that moves the robot along q(t)."""
    M = model.mass_matrix(q)
    return (
        np.einsum("nij,nj->ni", M, qdd)
        + model.coriolis(q, qd)
        + model.gravity(q)
        + model.viscous * qd
        + model.coulomb * model.coulomb_shape(qd)
        + np.array(OFFSET)
    )


def make_log(seed: int, delay_s: tuple[float, float] = (0.0, 0.0), disturbance: float = 0.0,
             name: str = "") -> LogData:  # fmt: skip
    t, q, qd, qdd = trajectory(seed)
    ua = applied_torque(TRUTH, q, qd, qdd)
    if disturbance:
        # a slow torque no rigid-body term explains (e.g. a cable, an unmodelled spring)
        ua = ua + disturbance * np.sin(2 * np.pi * 0.37 * t + 0.3)[:, None] * ua.std(axis=0)
    # the logged command leads the torque the joint receives by the dead time
    u = np.column_stack([np.interp(t + d, t, ua[:, j]) for j, d in enumerate(delay_s)])
    keep = t <= t[-1] - 0.05
    return LogData(
        name or f"log{seed}", t[keep], q[keep], qd[keep], u[keep], [(0, int(keep.sum()))]
    )


PRIOR = dataclasses.replace(TRUTH, a1=0.09, a2=0.025, a3=0.04, a4=2.0, a5=1.3)
FAST = ProfileSettings(K=10.0, lags_s=(0.0, 0.01))


def test_delayed_actuator_is_recovered() -> None:
    p = identify_profile([make_log(1, delay_s=(0.01, 0.0))], PRIOR, FAST)
    # the latency is recovered within one step of the grid: as a dead time, or as a
    # first-order lag of the same low-frequency delay τ (the two differ only at
    # frequencies this trajectory barely has)
    a = p.actuator
    assert a.delay_s[0] + a.lag_s[0] == pytest.approx(0.01, abs=0.0026)
    assert a.delay_s[1] + a.lag_s[1] <= 0.0026
    truth = TRUTH.coefficients()
    for name in ("a1", "a2", "a3", "a4", "a5"):
        assert p.model.coefficients()[name] == pytest.approx(truth[name], rel=0.03), name
    assert p.actuator.offset[0] == pytest.approx(OFFSET[0], abs=0.01)
    assert min(p.r2.values()) > 0.99
    assert p.warnings == []


def test_several_logs_agree_and_give_one_profile() -> None:
    logs = [make_log(2), make_log(3)]
    both = identify_profile(logs, PRIOR, FAST)
    each = [identify_profile([log], PRIOR, FAST) for log in logs]
    for p in (both, *each):
        assert p.model.a4 == pytest.approx(TRUTH.a4, rel=0.02)
        assert p.model.a1 == pytest.approx(TRUTH.a1, rel=0.03)
    assert [r["log"] for r in both.per_log] == ["log2", "log3"]
    # the standard error is honest: the truth is within a few of them
    k = both.names.index("a4")
    assert abs(both.theta[k] - TRUTH.a4) < 5 * both.se[k] + 1e-3 * TRUTH.a4


def test_passive_joint_is_fixed_in_scale_by_the_driven_one() -> None:
    """A passive joint's rows read W θ = 0; the driven joint's torque fixes the scale."""
    from fdi_replay.differentiate import differentiate
    from fdi_replay.sim import simulate

    res = simulate("experiment2_nofault")
    qd = differentiate(res.t_s, res.q_meas, "savgol")
    log = LogData("exp2", res.t_s, res.q_meas, qd, res.u_cmd, [(0, res.t_s.size)])
    prior = res.model
    p = identify_profile([log], prior, ProfileSettings(K=10.0, lags_s=(0.0,)))
    assert p.model.actuated == (True, False)
    # gravity of the held pendulum dominates the excitation: a4 from the driven joint
    assert p.model.a4 == pytest.approx(prior.a4, rel=0.1)
    assert p.r2["joint1"] > 0.9


def test_a_weak_fit_warns() -> None:
    log = make_log(4, disturbance=3.0)  # a torque the model cannot explain
    p = identify_profile([log], PRIOR, FAST)
    assert any("explains only" in w for w in p.warnings)
    assert min(p.r2.values()) < 0.5


def test_profile_file_loads_and_carries_actuator_and_thresholds() -> None:
    p = identify_profile([make_log(5, delay_s=(0.005, 0.0))], PRIOR, FAST)
    text = profile_toml(p, name="synthetic")
    model = parse_robot(text, source="synthetic.toml")
    assert model.profile is not None and model.profile.actuator is not None
    assert model.profile.actuator.delay_s == p.actuator.delay_s
    assert model.coulomb_velocity == pytest.approx(0.05)
    assert model.profile.analysis["K"] == 10.0
    tm = model.profile.threshold_model
    assert tm is not None and set(tm) == {"joint1", "joint2"}
    assert all(c["c0"] > 0 for c in tm.values())


def test_threshold_model_clears_the_healthy_residual_with_its_margin() -> None:
    """The documented target: the healthy residual's 99.9th percentile sits at most at
    1/margin of the fault threshold, and no healthy sample above it."""
    from fdi_replay.detect.thresholds import profile_threshold, threshold_features
    from fdi_replay.identify.profile import healthy_residuals

    log = make_log(6, disturbance=0.2)
    p = identify_profile([log], PRIOR, FAST)
    rf, blanked, ua = healthy_residuals(log, p.model, p.actuator, p.settings)
    feats = threshold_features(log.t_s, log.qd, ua, p.settings.window_s, log.segments)
    for i, joint in enumerate(p.model.joint_names):
        h = profile_threshold(p.threshold_model[joint], feats[i])
        ratio = np.abs(rf[~blanked, i]) / h[~blanked]
        assert np.quantile(ratio, 0.999) <= 1 / p.settings.margin * 1.02
        assert ratio.max() <= 1.0 + 1e-9  # no healthy sample above the fault threshold


def test_identify_cli_writes_a_profile_that_the_analysis_uses(tmp_path: Path) -> None:
    out = tmp_path / "sim.toml"
    logs = [str(REPO / "sample_logs" / "experiment1_nofault.mcap")]
    proc = run_cli(["identify", *logs, "-o", str(out), "--K", "10"], timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    model = load_robot(out)
    assert model.profile is not None  # type: ignore[attr-defined]
    # the identified profile still detects and types both faults of Experiment 1
    from fdi_replay.config import Settings
    from fdi_replay.pipeline import analyze_log

    res = analyze_log(
        REPO / "sample_logs" / "experiment1.mcap",
        Settings(robot=str(out), scheme=("nominal",), quiet=True),
    )
    m = res.outcomes[0].metrics
    assert m is not None
    assert m.summary.detected == 2 and m.summary.type_correct == 2
    assert m.summary.false_alarms == 0


@pytest.mark.slow
@pytest.mark.skipif(not DFKI.is_dir(), reason="shared/realdata/dfki_pendubot not present")
def test_real_pendubot_profile_left_out_run_raises_no_fault(tmp_path: Path) -> None:
    """Leave one out on the real DFKI Pendubot: identified from five healthy runs (three
    controllers), the sixth is analysed with the profile and raises no fault event."""
    from fdi_replay.config import Settings
    from fdi_replay.differentiate import differentiate_signals
    from fdi_replay.io import SignalOptions, load_signals
    from fdi_replay.pipeline import analyze_log

    prior = load_robot("dfki_pendubot")
    runs = sorted(DFKI.glob("unperturbed_*.csv"))
    left = DFKI / "unperturbed_ilqr_experiment04.csv"
    logs = []
    for path in [r for r in runs if r != left]:
        sig = load_signals(path, SignalOptions(joints=prior.joint_names))
        differentiate_signals(sig, "savgol")
        logs.append(LogData(path.name, sig.t_s, sig.q, sig.qd, sig.u, sig.segments))
    p = identify_profile(logs, prior, ProfileSettings(K=5.0))  # type: ignore[arg-type]
    assert p.r2["joint1"] > 0.8  # the driven joint's torque is mostly explained
    robot = tmp_path / "dfki.toml"
    robot.write_text(profile_toml(p, name="dfki"), encoding="utf-8")
    res = analyze_log(left, Settings(robot=str(robot), scheme=("nominal",), quiet=True))
    assert [e for e in res.events if e.level == "fault"] == []
