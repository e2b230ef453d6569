"""Honest answers on any robot before identification (issue 14): model mismatch is not a
fault, types only with evidence, one fault one event, a robot that does not fit the
log is said so, and thresholds that keep the sensitivity where the model is right."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from clirun import run_cli

from fdi_replay.config import Settings
from fdi_replay.detect import DetectSettings, detect
from fdi_replay.pipeline import analyze_log
from fdi_replay.results import ResidualResult

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_logs"
REAL = REPO.parent / "shared" / "realdata"
PANDA = REAL / "ros1" / "panda_joint_states.bag"
PR2 = REAL / "ros1" / "pr2_joint_states_indexed_bz2.bag"


@pytest.fixture(scope="module")
def pid45(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A PID holding q1 at 45° (0.21 N·m against gravity), bias −0.04 N·m in [3, 4] s."""
    log = tmp_path_factory.mktemp("pid45") / "pid45.mcap"
    scenario = Path(__file__).parents[1] / "data" / "pid45_bias.toml"
    proc = run_cli(["simulate", str(scenario), "-o", str(log), "-q"], timeout=300)
    assert proc.returncode == 0, proc.stderr
    return log


@pytest.mark.parametrize(
    ("scheme", "delay", "after"), [("nominal", 0.05, 1.0), ("adapt-detect", 0.10, 2.0)]
)
def test_small_bias_under_a_pid_hold_is_found(
    pid45: Path, scheme: str, delay: float, after: float
) -> None:
    """The margin must not swallow a bias smaller than the held torque's 20 %: r settles
    at b = −0.04 N·m by (5) and is confirmed within the scheme's delay."""
    res = analyze_log(pid45, Settings(scheme=(scheme,), quiet=True))
    m = res.outcomes[0].metrics
    assert m is not None
    (fault,) = m.faults
    assert fault.detected and fault.isolated and fault.type_correct, fault
    assert fault.confirm_delay_s is not None and 0.0 <= fault.confirm_delay_s <= delay
    late = [e for e in m.false_alarms.events if e.start_s >= after]
    assert late == []


def test_one_fault_gives_one_event() -> None:
    """A total failure follows u, which crosses zero inside the window: still one event."""
    res = analyze_log(SAMPLES / "total_joint1.mcap", Settings(scheme=("nominal", "adapt-detect"),
                                                              quiet=True))  # fmt: skip
    for o in res.outcomes:
        faults = [e for e in o.fault_events if e.joint == "joint1"]
        assert len(faults) == 1, (o.scheme, faults)
        assert faults[0].kind == "total"
        assert faults[0].fit["r2"] >= 0.5


def test_a_weak_fit_yields_unknown_with_its_best_candidate() -> None:
    """A residual excursion that no fault model explains (an oscillation under a constant
    command) is typed unknown, its best candidate named, never a confident type."""
    K, dt = 50.0, 1e-3
    t = np.arange(3000) * dt
    u = np.full((t.size, 1), 0.2)
    r = np.zeros((t.size, 1))
    on = (t >= 1.0) & (t < 1.6)
    r[on, 0] = 0.08 * np.sin(2 * math.pi * 6.0 * (t[on] - 1.0))
    res = ResidualResult(scheme="nominal", t_s=t, r=r, joint_names=("joint1",),
                         settings={"K": K})  # fmt: skip
    t_ns = (np.round(t * 1e9)).astype(np.int64)
    det = detect(res, u, t_ns, DetectSettings(mode="fixed", threshold=0.02, window_s=0.01))
    faults = [e for e in det.events if e.level == "fault"]
    assert faults
    for e in faults:
        assert e.fit["r2"] < 0.5
        assert e.kind == "unknown"
        assert e.candidate in ("bias", "partial", "total", "saturation")


@pytest.mark.skipif(not PANDA.is_file(), reason="shared/realdata not present")
def test_panda_standing_still_is_model_mismatch_not_faults() -> None:
    res = analyze_log(PANDA, Settings(robot="panda", command_topic="/joint_states",
                                      scheme=("nominal", "adaptive", "adapt-detect"),
                                      quiet=True))  # fmt: skip
    assert not res.fault_detected
    for o in res.outcomes:
        mism = {m.joint: m for m in o.detection.mismatch}
        # the constant ≈0.15 N·m offsets on joints 1 and 7, present from the first sample
        for joint in ("panda_joint1", "panda_joint7"):
            assert joint in mism, (o.scheme, sorted(mism))
            assert 0.05 < abs(mism[joint].size) < 0.5
            assert "identify" in mism[joint].advice
    # 30 Hz cannot support K = 50: said as a data-quality finding
    assert any(f.kind == "observer_rate" for f in res.signals.quality)
    # and the residual does not alternate from sample to sample (exact discretisation,
    # coupled adaptation update)
    for o in res.outcomes:
        r = o.result.r
        d = np.diff(r, axis=0)
        for i in range(r.shape[1]):
            x = d[:, i] - d[:, i].mean()
            rho = float(np.corrcoef(x[:-1], x[1:])[0, 1]) if x.std() > 0 else 0.0
            assert rho > -0.9, (o.scheme, i, rho)


@pytest.mark.skipif(not PR2.is_file(), reason="shared/realdata not present")
def test_a_robot_that_does_not_fit_the_log_is_said_so(tmp_path: Path) -> None:
    argv = [str(PR2), "--command-topic", "joint_states",
            "--joint-map", "joint1=r_shoulder_pan_joint,joint2=r_shoulder_lift_joint",
            "--out", str(tmp_path)]  # fmt: skip
    proc = run_cli(argv, timeout=300)  # its own process: stdout and stderr as a user sees them
    assert proc.returncode == 0, proc.stderr
    warnings = [ln for ln in proc.stderr.splitlines() if ln.startswith("fdi-replay: warning:")]
    assert any("not its own" in w for w in warnings)
    assert any("zero throughout" in w for w in warnings)
    assert "see the warnings" in proc.stdout
    assert "Traceback" not in proc.stderr
