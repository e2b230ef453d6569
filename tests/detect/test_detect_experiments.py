"""Issue 5 "Must show" (detection half) on simulated Experiments 1 and 2.

Realistic sensors (2^13-count encoder, torque noise and ripple), velocities from
backward differences of the quantized positions, as the tool sees a real log.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import pytest

from fdi_replay.detect import (
    DEFAULTS,
    NOMINAL_DEFAULTS,
    defaults_for,
    detect,
    recommended_observer_settings,
    score,
)
from fdi_replay.differentiate import differentiate
from fdi_replay.observers import ObserverSettings, run_observer
from fdi_replay.results import Metrics, Truth
from fdi_replay.robots.loader import load_robot
from fdi_replay.sim import simulate


@cache
def sim(name: str) -> Any:
    return simulate(name)


def pendubot_threshold_model() -> dict[str, dict[str, float]]:
    """The built-in Pendubot's threshold model: the tool's default thresholds for the
    simulated robot, as ``fdi-replay LOG --robot pendubot`` applies them."""
    profile = load_robot("pendubot").profile  # type: ignore[attr-defined]
    assert profile is not None and profile.threshold_model is not None
    return {j: dict(c) for j, c in profile.threshold_model.items()}


def run(name: str, scheme: str, obs: ObserverSettings, settings: Any) -> tuple[Any, dict[str, Any]]:
    res = sim(name)
    qd = differentiate(res.t_s, res.q_meas, "backward")
    rr = run_observer(res.model, res.t_s, res.q_meas, qd, res.u_cmd, scheme=scheme, settings=obs)
    if settings.threshold is None and settings.profile is None:
        settings = settings.with_changes(profile=pendubot_threshold_model())
    det = detect(rr, res.u_cmd, res.t_ns, settings, actuated=res.model.actuated, qd=qd)
    truth = Truth(faults=tuple(res.faults), raw={})
    return det, {
        "truth": truth,
        "duration": float(res.t_s[-1]),
        "joints": rr.joint_names,
    }


def scored(det: Any, ctx: dict[str, Any], after_s: float) -> Metrics:
    return score(
        det.events,
        ctx["truth"],
        joint_names=ctx["joints"],
        duration_s=ctx["duration"],
        after_s=after_s,
    )


TUNED = ObserverSettings(**recommended_observer_settings())


@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_nominal_exact_model_detects_isolates_and_types_within_50ms(name: str) -> None:
    det, ctx = run(name, "nominal", ObserverSettings(), defaults_for("nominal"))
    sc = scored(det, ctx, after_s=1.0)
    assert len(sc.faults) == 2
    for f in sc.faults:
        assert f.detected, f
        assert f.isolated, f
        assert 0.0 <= (f.confirm_delay_s or -1.0) <= 0.050, f
        assert f.type_correct, f
    assert sc.false_alarms.count == 0
    # the concurrent faults are two events on two joints overlapping in time
    ev = [e for e in det.events if e.level == "fault"]
    j1 = [e for e in ev if e.joint == "joint1"]
    j2 = [e for e in ev if e.joint == "joint2"]
    assert len(j1) == 1 and len(j2) == 1
    assert j2[0].start_s < j1[0].end_s


@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_adapt_detect_defaults_detect_and_isolate_within_100ms(name: str) -> None:
    det, ctx = run(name, "adapt-detect", TUNED, DEFAULTS)
    sc = scored(det, ctx, after_s=2.0)
    for f in sc.faults:
        assert f.detected, f
        assert 0.0 <= (f.confirm_delay_s or -1.0) <= 0.100, f
        assert f.isolated_at_detection, f


@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_adapt_detect_defaults_no_false_alarm_after_2s(name: str) -> None:
    det, ctx = run(name, "adapt-detect", TUNED, DEFAULTS)
    sc = scored(det, ctx, after_s=2.0)
    assert sc.false_alarms.count == 0
    assert all(f.isolated for f in sc.faults)
    assert all(f.type_correct for f in sc.faults)


def test_momentum_adaptation_on_noisy_velocities_raises_false_alarms() -> None:
    """Why the tool holds θ̂_p (Γ_p = 0): with the paper's Γ_p = 0.01 the update (15)
    on differenced quantized positions, and the adaptation during the 50 % loss,
    move θ̂_p, and K·Y_p·θ̃_p enters r_1 directly (14) — joint 1 alarms after its fault."""
    paper_gp = ObserverSettings(**{**recommended_observer_settings(), "gamma_p": 0.01})
    det, _ = run("experiment2", "adapt-detect", paper_gp, DEFAULTS)
    # the fault ends at 2.0 s; r decays to 5 % in 3/K = 60 ms plus the 40 ms filter, so
    # joint 1 in alarm past 2.2 s (a new event, or the fault's event held on) is the drift
    late_j1 = [
        e for e in det.events
        if e.level == "fault" and e.joint == "joint1" and e.end_s > 2.0 + 0.2
    ]  # fmt: skip
    assert late_j1, "expected the paper's Γ_p to keep joint 1 in alarm after its fault"


@pytest.mark.parametrize("name", ["experiment1_nofault", "experiment2_nofault"])
@pytest.mark.parametrize("scheme", ["nominal", "adaptive", "adapt-detect"])
def test_fault_free_logs_have_no_fault_events_after_2s(name: str, scheme: str) -> None:
    det, _ = run(name, scheme, TUNED, defaults_for(scheme))
    late = [e for e in det.events if e.level == "fault" and e.end_s >= 2.0]
    assert late == []


def test_nominal_defaults_differ_only_in_window_and_baseline() -> None:
    adaptive = defaults_for("adapt-detect")
    assert NOMINAL_DEFAULTS.window_s is not None and adaptive.window_s is not None
    assert NOMINAL_DEFAULTS.window_s < adaptive.window_s
    # the default leaves the window to the scheme; detect() resolves it the same way
    assert DEFAULTS.window_s is None
    assert DEFAULTS.for_scheme("nominal") == NOMINAL_DEFAULTS
    assert NOMINAL_DEFAULTS.baseline_tau_s == 0.0  # the exact model's residual has no level
    assert adaptive.baseline_tau_s is not None and adaptive.baseline_tau_s > 0
    assert (
        NOMINAL_DEFAULTS.with_changes(
            window_s=DEFAULTS.window_s, baseline_tau_s=DEFAULTS.baseline_tau_s
        )
        == DEFAULTS
    )
