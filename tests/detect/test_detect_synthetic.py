"""Detection on synthetic residuals built from (5): ṙ = −K r + K u_f (K = 50)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdi_replay.detect import DetectSettings, classify, detect, envelope, score
from fdi_replay.detect.events import confirm_indices, hysteresis, intervals
from fdi_replay.detect.filters import (
    filter_signal,
    lowpass,
    lowpass_gains,
    median_dt,
    moving_average,
)
from fdi_replay.errors import UsageError
from fdi_replay.results import ResidualResult, TrueFault, Truth

K = 50.0
DT = 1e-3
JOINTS = ("joint1", "joint2")


def lag(t: np.ndarray, f: np.ndarray, k: float = K) -> np.ndarray:
    """Exact first-order lag of (5) for f held over each sample interval."""
    r = np.zeros_like(f)
    a = 1.0 - math.exp(-k * DT)
    for i in range(1, len(f)):
        r[i] = r[i - 1] + a * (f[i - 1] - r[i - 1])
    return r


def make(
    u_f: np.ndarray, u: np.ndarray, *, noise: float = 0.002, seed: int = 0
) -> tuple[ResidualResult, np.ndarray, np.ndarray]:
    t = np.arange(u.shape[0]) * DT
    rng = np.random.default_rng(seed)
    r = np.column_stack([lag(t, u_f[:, j]) for j in range(u.shape[1])])
    r += noise * rng.standard_normal(r.shape)
    res = ResidualResult(
        scheme="nominal", t_s=t, r=r, joint_names=JOINTS[: u.shape[1]], settings={"K": K}
    )
    t_ns = (1_700_000_000_000_000_000 + np.round(t * 1e9)).astype(np.int64)
    return res, u, t_ns


FIXED = DetectSettings(mode="fixed", threshold=0.025, window_s=0.01, blank_s=0.1)


def window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a) & (t < b)


def test_bias_step_is_one_event_with_delay_from_the_lag() -> None:
    t = np.arange(3000) * DT
    u = np.column_stack([0.1 * np.sin(2 * np.pi * 0.5 * t), np.zeros_like(t)])
    u_f = np.zeros_like(u)
    u_f[window(t, 1.0, 2.0), 0] = 0.05
    res, u, t_ns = make(u_f, u)
    det = detect(res, u, t_ns, FIXED)
    ev = [e for e in det.events if e.level == "fault"]
    assert len(ev) == 1 and ev[0].joint == "joint1"
    # (5): r = b(1 − e^{−Kt}) reaches h_w = 0.0125 after ln(4/3)/K ≈ 5.8 ms, plus the
    # moving-average group delay of 5 ms; allow a few samples of noise either way
    expected = math.log(1 / (1 - 0.0125 / 0.05)) / K + 0.005
    assert ev[0].start_s - 1.0 == pytest.approx(expected, abs=0.006)
    assert ev[0].kind == "bias"
    assert ev[0].fit["b"] == pytest.approx(0.05, rel=0.05)
    assert ev[0].sign == 1 and ev[0].peak > 0.045
    # the event ends after the fault, once r decayed below the release level
    assert 2.0 < ev[0].end_s < 2.1
    assert ev[0].start_ns == t_ns[np.searchsorted(t, ev[0].start_s)]


def test_arrays_are_time_varying_shapes_even_when_fixed() -> None:
    t = np.arange(1000) * DT
    u = np.zeros((1000, 2))
    res, u, t_ns = make(np.zeros_like(u), u)
    det = detect(res, u, t_ns, FIXED)
    assert det.threshold_fault.shape == det.threshold_warning.shape == (1000, 2)
    assert np.allclose(det.threshold_warning, 0.5 * det.threshold_fault)
    assert det.r_filtered.shape == (1000, 2)
    assert det.events == []
    assert det.settings["thresholds"]["joint1"]["mode"] == "fixed"
    assert t.shape == (1000,)


def test_partial_loss_estimates_c() -> None:
    t = np.arange(2500) * DT
    u1 = 0.2 + 0.1 * np.sin(2 * np.pi * 1.0 * t)
    u = np.column_stack([u1, np.zeros_like(t)])
    u_f = np.zeros_like(u)
    on = window(t, 0.5, 2.0)
    u_f[on, 0] = 0.5 * u1[on]
    res, u, t_ns = make(u_f, u)
    ev = [e for e in detect(res, u, t_ns, FIXED).events if e.level == "fault"]
    assert len(ev) == 1
    assert ev[0].kind == "partial"
    assert ev[0].fit["c"] == pytest.approx(0.5, abs=0.03)
    assert ev[0].fit["r2"] > 0.95


def test_total_failure_on_actuated_and_passive_joints() -> None:
    t = np.arange(2500) * DT
    u1 = 0.1 * np.sin(2 * np.pi * 1.0 * t) + 0.05
    u2 = np.where(window(t, 1.0, 2.0), -0.05, 0.0)
    u = np.column_stack([u1, u2])
    u_f = np.zeros_like(u)
    on = window(t, 0.5, 2.2)
    u_f[on, 0] = u1[on]
    u_f[:, 1] = u2  # passive joint: the commanded torque is never delivered
    res, u, t_ns = make(u_f, u)
    det = detect(res, u, t_ns, FIXED, actuated=(True, False))
    by = {e.joint: e for e in det.events if e.level == "fault"}
    assert by["joint1"].kind == "total"
    assert by["joint1"].fit["c"] == pytest.approx(1.0, abs=0.05)
    assert by["joint2"].kind == "total"
    assert by["joint2"].sign == -1


def test_constant_command_makes_bias_and_loss_indistinguishable() -> None:
    t = np.arange(2000) * DT
    u = np.column_stack([np.full_like(t, 0.2)])
    u_f = np.zeros_like(u)
    u_f[window(t, 0.5, 1.5), 0] = 0.1  # 50 % of a constant command
    res, u, t_ns = make(u_f, u)
    ev = [e for e in detect(res, u, t_ns, FIXED).events if e.level == "fault"]
    assert len(ev) == 1
    assert ev[0].kind == "bias"  # parsimony
    assert ev[0].fit["ambiguous"] == 1.0
    assert ev[0].fit["c"] == pytest.approx(0.5, abs=0.03)  # c is still reported


def test_saturation_is_recognised() -> None:
    t = np.arange(3000) * DT
    u1 = 0.3 * np.sin(2 * np.pi * 1.0 * t)
    u = u1[:, None]
    u_f = np.zeros_like(u)
    on = window(t, 0.5, 2.5)
    u_f[on, 0] = u1[on] - np.clip(u1[on], -0.2, 0.2)
    res, u, _ = make(u_f, u, noise=0.001)
    kind, fit = classify(t, res.r[:, 0], u1, int(0.5 / DT), int(2.5 / DT), actuated=True, K=K)
    assert kind == "saturation"
    assert fit["saturation"] == pytest.approx(0.2, abs=0.03)


def test_window_starting_before_the_fault_finds_the_onset() -> None:
    t = np.arange(2500) * DT
    u1 = 0.2 + 0.1 * np.sin(2 * np.pi * 1.0 * t)
    u_f = np.where(window(t, 1.0, 2.0), 0.5 * u1, 0.0)[:, None]
    res, _, _ = make(u_f, u1[:, None])
    kind, fit = classify(t, res.r[:, 0], u1, int(0.7 / DT), int(2.0 / DT), actuated=True, K=K)
    assert kind == "partial"
    assert fit["onset_s"] == pytest.approx(1.0, abs=0.015)
    assert fit["c"] == pytest.approx(0.5, abs=0.03)


def test_spike_shorter_than_min_duration_is_not_an_event() -> None:
    t = np.arange(1000) * DT
    u = np.zeros((1000, 1))
    res, u, t_ns = make(np.zeros_like(u), u, noise=0.0)
    res.r[500:503, 0] = 0.2  # 3 ms spike, far above threshold
    s = FIXED.with_changes(window_s=0.0, min_duration_s=0.005)
    assert detect(res, u, t_ns, s).events == []
    # the same spike lasting 10 ms is an event
    res.r[500:510, 0] = 0.2
    assert len(detect(res, u, t_ns, s).events) == 1
    assert t.shape[0] == 1000


def test_hysteresis_is_the_last_crossing_rule() -> None:
    # the rule as array operations: on where the latest "up" sample comes after the
    # latest "down" one (a sample both up and down counts as down)
    rng = np.random.default_rng(8)
    n = 5000
    on = np.full(n, 1.0)
    on[::97] = np.nan
    off = rng.choice([0.5, 1.5, np.nan], size=n, p=[0.8, 0.1, 0.1])  # 1.5: both at once
    a = np.abs(rng.normal(0.0, 1.0, n)).cumsum() % 2.0
    a[::53] = np.nan
    blocked = rng.random(n) < 0.02
    idx = np.arange(n)
    up = (a > on) & ~blocked
    down = (a < off) | blocked
    last_up = np.maximum.accumulate(np.where(up, idx, -1))
    last_down = np.maximum.accumulate(np.where(down, idx, -1))
    got = hysteresis(a, on, off, blocked)
    np.testing.assert_array_equal(got, last_up > last_down)
    assert 0.1 < got.mean() < 0.9
    # column views of an (N, n) array, as detection passes them
    wide = np.stack([a, a[::-1]], axis=1)
    np.testing.assert_array_equal(hysteresis(wide[:, 0], on, off, blocked), got)


def test_hysteresis_release_as_a_fraction_is_the_release_level_made_as_an_array() -> None:
    """``off`` given as a number f is the level f·on made sample by sample: the same
    states as the array f·on, on a column view as detection passes it."""
    rng = np.random.default_rng(21)
    n = 8000
    on = np.abs(rng.normal(1.0, 0.3, (n, 2)))[:, 1]  # a strided column
    a = np.abs(rng.normal(0.0, 1.0, n)).cumsum() % 2.5
    blocked = rng.random(n) < 0.01
    for f in (0.3, 0.5, 0.9):
        got = hysteresis(a, on, f, blocked)
        np.testing.assert_array_equal(got, hysteresis(a, on, f * on, blocked))
        assert 0.05 < got.mean() < 0.95  # both states occur


def test_hysteresis_keeps_one_event_while_above_release() -> None:
    t = np.arange(2000) * DT
    u = np.zeros((2000, 1))
    res, u, t_ns = make(np.zeros_like(u), u, noise=0.0)
    on = window(t, 0.5, 1.5)
    # oscillates between 0.8·h_w and 1.6·h_w: crosses h_w many times, never < 0.5·h_w
    res.r[on, 0] = 0.0125 * (1.2 + 0.4 * np.sin(2 * np.pi * 20 * t[on]))
    s = FIXED.with_changes(window_s=0.0, merge_gap_s=0.0)
    ev = detect(res, u, t_ns, s).events
    assert len(ev) == 1 and ev[0].level == "warning"
    no_hyst = detect(res, u, t_ns, s.with_changes(release_fraction=1.0)).events
    assert len(no_hyst) > 5
    # merging excursions closer than merge_gap_s (gaps here are < 25 ms) also gives one
    merged = detect(res, u, t_ns, s.with_changes(release_fraction=1.0, merge_gap_s=0.03))
    assert len(merged.events) == 1
    assert merged.events[0].start_s == pytest.approx(ev[0].start_s, abs=0.002)


def test_concurrent_faults_are_separate_events() -> None:
    t = np.arange(3000) * DT
    u = np.column_stack([0.1 * np.sin(t), np.where(window(t, 1.5, 2.5), -0.05, 0.0)])
    u_f = np.zeros_like(u)
    u_f[window(t, 1.0, 2.0), 0] = 0.05
    u_f[:, 1] = u[:, 1]
    res, u, t_ns = make(u_f, u)
    det = detect(res, u, t_ns, FIXED, actuated={"joint1": True, "joint2": False})
    ev = [e for e in det.events if e.level == "fault"]
    assert [e.joint for e in ev] == ["joint1", "joint2"]  # sorted by start
    assert ev[0].start_s < ev[1].start_s
    truth = Truth(
        faults=(
            TrueFault("joint1", "bias", 1.0, 2.0, {"b": 0.05}),
            TrueFault("joint2", "total", 1.5, 2.5),
        ),
        raw={},
    )
    sc = score(det.events, truth, joint_names=JOINTS, duration_s=3.0)
    s = sc.summary
    assert (s.faults, s.detected, s.isolated, s.type_correct, s.false_alarms) == (2, 2, 2, 2, 0)
    for f in sc.faults:
        assert f.delay_s is not None and f.confirm_delay_s is not None
        assert 0.0 < f.delay_s < 0.03
        assert f.confirm_delay_s >= f.delay_s
    assert s.max_confirm_delay_s == max(f.confirm_delay_s or 0.0 for f in sc.faults)


def test_score_counts_false_alarms_and_wrong_joint() -> None:
    t = np.arange(3000) * DT
    u = np.zeros((3000, 2))
    u_f = np.zeros_like(u)
    u_f[window(t, 1.0, 1.5), 1] = 0.05  # a fault on joint2 that truth says is on joint1
    u_f[window(t, 2.5, 2.7), 0] = 0.05  # a fault truth does not know
    res, u, t_ns = make(u_f, u)
    det = detect(res, u, t_ns, FIXED)
    truth = Truth(faults=(TrueFault("joint1", "bias", 1.0, 1.5),), raw={})
    sc = score(det.events, truth, joint_names=JOINTS, duration_s=3.0)
    assert sc.faults[0].detected is False
    assert sc.faults[0].wrong_joint_events == 1  # the joint2 event overlaps the joint1 fault
    assert "delay_s" not in sc.faults[0].to_dict()  # undetected: no delay in the JSON
    assert sc.false_alarms.count == 2 == len(sc.false_alarms.events)
    assert 0.6 < sc.false_alarms.total_s < 0.9
    assert sc.false_alarms.per_minute == pytest.approx(60.0 * 2 / 3.0)
    late = score(det.events, truth, joint_names=JOINTS, duration_s=3.0, after_s=2.0)
    assert late.false_alarms.count == 1


def test_blanking_hides_the_start() -> None:
    t = np.arange(1000) * DT
    u = np.zeros((1000, 1))
    u_f = np.where(t < 0.05, 0.1, 0.0)[:, None]
    res, u, t_ns = make(u_f, u, noise=0.0)
    assert detect(res, u, t_ns, FIXED.with_changes(blank_s=0.2)).events == []
    # without blanking the excursion is seen, but it is on from the residual's first
    # samples and short: the observer's start-up, neither an event nor a mismatch
    unblanked = detect(res, u, t_ns, FIXED.with_changes(blank_s=0.0))
    assert unblanked.events == [] and unblanked.mismatch == []
    # an offset on from the start that lasts is model mismatch, not a fault event
    res, u, t_ns = make(np.full((1000, 1), 0.1), u, noise=0.0)
    offset = detect(res, u, t_ns, FIXED.with_changes(blank_s=0.0))
    assert offset.events == []
    assert [m.joint for m in offset.mismatch] == ["joint1"]
    assert offset.mismatch[0].size == pytest.approx(0.1, rel=0.01)
    # the same excursion after the start-up (r settles within 3/K) is an event
    late = np.where((t >= 0.3) & (t < 0.35), 0.1, 0.0)[:, None]
    res, u, t_ns = make(late, u, noise=0.0)
    det = detect(res, u, t_ns, FIXED.with_changes(blank_s=0.0))
    assert len(det.events) == 1 and det.mismatch == []


def test_calibrated_threshold_is_margin_over_envelope() -> None:
    t = np.arange(3000) * DT
    u = np.zeros((3000, 2))
    res, u, t_ns = make(np.zeros_like(u), u, noise=0.004, seed=3)
    s = DetectSettings(mode="calibrated", calibrate=(0.0, 2.0), margin=3.0, floor=0.0)
    det = detect(res, u, t_ns, s)
    env = envelope(res, s, window=(0.0, 2.0))
    for j, name in enumerate(JOINTS):
        assert det.threshold_fault[:, j] == pytest.approx(3.0 * env[name])
        assert env[name] == pytest.approx(np.abs(det.r_filtered[(t >= 0.1) & (t <= 2.0), j]).max())
    ext = detect(
        res, u, t_ns, DetectSettings(mode="calibrated", envelope=env, margin=3.0, floor=0.0)
    )
    assert np.allclose(ext.threshold_fault, det.threshold_fault)
    with pytest.raises(UsageError, match="joint1 uses calibrated thresholds"):
        detect(res, u, t_ns, DetectSettings(mode="calibrated"))
    with pytest.raises(UsageError, match="calibration window 5:6 s"):
        detect(res, u, t_ns, s.with_changes(calibrate=(5.0, 6.0)))


def test_adaptive_threshold_tightens_exponentially() -> None:
    u = np.zeros((3000, 1))
    res, u, t_ns = make(np.zeros_like(u), u)
    s = DetectSettings(
        mode="adaptive", threshold=0.02, adapt_gain=3.0, adapt_tau_s=0.5, uncertainty=0.0
    )
    h = detect(res, u, t_ns, s).threshold_fault[:, 0]
    tb = s.blank_s
    assert h[0] == pytest.approx(0.06)
    k = round((tb + 0.5) / DT)
    assert h[k] == pytest.approx(0.02 * (1 + 2 * math.exp(-1)), rel=1e-3)
    assert np.all(np.diff(h) <= 1e-15)
    assert h[-1] == pytest.approx(0.02, rel=0.01)


def test_uncertainty_term_scales_with_applied_torque_not_on_passive_joints() -> None:
    t = np.arange(2000) * DT
    u = np.column_stack([np.full_like(t, 0.2), np.full_like(t, -0.05)])
    res, u, t_ns = make(np.zeros_like(u), u, noise=0.0)
    s = DetectSettings(mode="adaptive", threshold=0.02, adapt_gain=1.0, uncertainty=0.1)
    h = detect(res, u, t_ns, s, actuated=(True, False)).threshold_fault
    # fault-free r ≈ ε·(applied torque) with estimates off by ε: h = h_∞ + ε |ū − r̄|
    assert h[-1, 0] == pytest.approx(0.02 + 0.1 * 0.2)
    assert h[-1, 1] == pytest.approx(0.02)  # a passive joint applies no torque
    decaying = detect(res, u, t_ns, s.with_changes(uncertainty_tau_s=0.2), actuated=(True, False))
    assert decaying.threshold_fault[-1, 0] == pytest.approx(0.02, abs=1e-4)


def test_moving_average_telescopes_backward_differences() -> None:
    rng = np.random.default_rng(1)
    step = 2 * np.pi / 8192
    q_true = np.cumsum(rng.normal(0.0, 1e-3, 500))
    q = np.round(q_true / step) * step
    qd = np.diff(q, prepend=q[0]) / DT
    m = 20
    got = moving_average(qd[:, None], m)[m:, 0]
    assert np.allclose(got, (q[m:] - q[:-m]) / (m * DT))
    # each end is off by at most half a count: the velocity error is ≤ step/(m·dt)
    err = got - (q_true[m:] - q_true[:-m]) / (m * DT)
    assert np.abs(err).max() <= step / (m * DT) + 1e-12
    assert np.abs(qd[1:] - np.diff(q_true) / DT).max() > 5 * step / (m * DT)


@pytest.mark.parametrize("shape", [(1,), (7,), (300,), (300, 1), (300, 3), (40, 31), (5, 0)])
@pytest.mark.parametrize("m", [1, 2, 20, 500])
def test_moving_average_is_the_mean_of_the_last_m_samples(shape: tuple[int, ...], m: int) -> None:
    x = np.random.default_rng(sum(shape) + m).normal(size=shape) * 1e3
    got = moving_average(x, m)
    assert got.shape == x.shape
    for k in range(shape[0]):  # fewer samples at the start: the mean of those there are
        want = x[max(0, k - m + 1) : k + 1].mean(axis=0)
        np.testing.assert_allclose(got[k], want, rtol=1e-9, atol=1e-9)
    assert moving_average(x.astype(np.float32), m).dtype == np.float64


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"threshold": -0.01}, "threshold must be > 0"),
        ({"threshold": {"joint1": 0.0}}, "threshold of joint joint1 must be > 0"),
        ({"mode": "magic"}, "threshold mode 'magic'"),
        ({"warning_fraction": 0.0}, "warning_fraction"),
        ({"release_fraction": 1.5}, "release_fraction"),
        ({"min_duration_s": -1.0}, "min_duration_s"),
        ({"calibrate": (2.0, 1.0)}, "calibration window 2.0:1.0"),
        ({"adapt_gain": 0.5}, "adapt_gain"),
        ({"envelope": {"joint1": -1.0}}, "envelope of joint joint1"),
        ({"nonsense": 1}, "unknown setting"),
    ],
)
def test_bad_settings_raise_usage_error(change: dict[str, object], match: str) -> None:
    with pytest.raises(UsageError, match=match):
        FIXED.with_changes(**change)


def test_shape_mismatch_is_a_clear_error() -> None:
    from fdi_replay.errors import SignalError

    u = np.zeros((100, 2))
    res, u, t_ns = make(np.zeros_like(u), u)
    with pytest.raises(SignalError, match="commanded torques have shape"):
        detect(res, u[:, :1], t_ns, FIXED)
    res.r[5, 0] = np.nan
    with pytest.raises(SignalError, match=r"residual of joint joint1 is NaN or inf at t = 0\.005"):
        detect(res, u, t_ns, FIXED)
    # outside every segment (a gap) the observers leave NaN: that is fine
    det = detect(res, u, t_ns, FIXED, segments=[(0, 5), (6, 100)])
    assert det.blanked[5]


def test_segments_restart_filters_and_blanking() -> None:
    t = np.arange(2000) * DT
    u = np.zeros((2000, 1))
    u_f = np.where((t >= 0.5) & (t < 1.0), 0.05, 0.0)[:, None]
    res, u, t_ns = make(u_f, u, noise=0.0)
    s = FIXED.with_changes(blank_s=0.05)
    whole = detect(res, u, t_ns, s).events
    assert len(whole) == 1 and whole[0].end_s > 1.01  # r decays with 1/K after 1.0 s
    # a gap at 1.0 s: the event stops at the segment end; the next segment is blanked
    split = detect(res, u, t_ns, s, segments=[(0, 1000), (1000, 2000)])
    assert len(split.events) == 1
    assert split.events[0].end_s == pytest.approx(0.999)
    assert split.blanked[1000:1050].all() and not split.blanked[1050]


def test_intervals_confirm_the_first_fault_run_that_lasts_inside_merged_warnings() -> None:
    t = np.arange(200) * DT
    a = np.zeros(200)
    a[10:30] = 0.6  # warning 20 ms, with a 3 ms excursion over the fault level …
    a[15:18] = 1.5
    a[33:60] = 0.6  # … 3 ms under the warning level, then warning again (merged),
    a[40:52] = 1.5  # with a 12 ms fault: the fault is confirmed 10 ms after 40 ms
    a[120:125] = 0.6  # a 5 ms warning alone: too short
    a[150:175] = 1.5  # a fault from the start
    h_w, h_f = np.full(200, 0.5), np.full(200, 1.0)
    got = intervals(t, a, h_w, h_f, np.zeros(200, bool), release_fraction=1.0,
                    min_duration_s=0.010, merge_gap_s=0.005)  # fmt: skip
    assert [(i.start, i.stop) for i in got] == [(10, 60), (150, 175)]
    assert got[0].confirm == 19 and got[0].fault_confirm == 49
    assert got[1].confirm == 159 and got[1].fault_confirm == 159


def _intervals_written_out(
    t: np.ndarray, a: np.ndarray, h_w: np.ndarray, h_f: np.ndarray, blocked: np.ndarray,
    *, release_fraction: float, min_duration_s: float, merge_gap_s: float,
) -> list[tuple[int, int, int, int]]:  # fmt: skip
    """The rule of ``intervals`` run by run: warning runs, each joined to the one before
    it when at most ``merge_gap_s`` separates them with no blocked sample between; kept
    when confirmed; the fault confirmation of the first lasting fault run inside."""
    warn = hysteresis(a, h_w, release_fraction * h_w, blocked)
    fault = hysteresis(a, h_f, release_fraction * h_f, blocked) & warn

    def runs(mask: np.ndarray) -> list[list[int]]:
        out: list[list[int]] = []
        for k in range(mask.shape[0]):
            if mask[k] and (k == 0 or not mask[k - 1]):
                out.append([k, k + 1])
            elif mask[k]:
                out[-1][1] = k + 1
        return out

    merged: list[list[int]] = []
    for s, e in runs(warn):
        end = merged[-1][1] if merged else -1  # the last run's stop
        close = end > 0 and merge_gap_s > 0 and t[s] - t[end - 1] <= merge_gap_s
        if close and not blocked[end:s].any():
            merged[-1][1] = e
        else:
            merged.append([s, e])
    lasting = [
        (fs, c) for fs, fe in runs(fault) if (c := _confirm_one(t, fs, fe, min_duration_s)) >= 0
    ]
    got = []
    for s, e in merged:
        c = _confirm_one(t, s, e, min_duration_s)
        if c >= 0:
            fc = next((c2 for fs, c2 in lasting if s <= fs < e), -1)
            got.append((s, e, c, fc))
    return got


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_intervals_follow_the_rule_run_by_run(seed: int) -> None:
    """Hundreds of random excursions, gaps, blocked samples and two levels: the
    vectorised merge and confirmation give exactly the run-by-run rule."""
    rng = np.random.default_rng(seed)
    n = 20_000
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, n)) + 100.0
    a = np.abs(rng.standard_normal(n)).cumsum()
    a = np.abs(np.sin(a / 40.0)) * rng.uniform(0.5, 2.0, n)  # runs of every length
    h_w, h_f = np.full(n, 0.6), np.full(n, 1.2)
    blocked = np.zeros(n, bool)
    for b0 in rng.choice(n - 50, 30, replace=False):
        blocked[b0 : b0 + int(rng.integers(1, 40))] = True
    kw = dict(release_fraction=0.8, min_duration_s=0.004, merge_gap_s=0.006)
    got = intervals(t, a, h_w, h_f, blocked, **kw)  # type: ignore[arg-type]
    want = _intervals_written_out(t, a, h_w, h_f, blocked, **kw)  # type: ignore[arg-type]
    assert len(want) > 100 and any(fc >= 0 for *_, fc in want)
    assert [(i.start, i.stop, i.confirm, i.fault_confirm) for i in got] == want


@pytest.mark.parametrize("seed", [3, 4])
def test_intervals_of_signed_columns_and_a_warning_fraction_are_those_of_the_arrays(
    seed: int,
) -> None:
    """As detection passes them: r̄ itself (signed, a column of an (N, 2) array) and the
    warning level as its fraction of h_f give the intervals of |r̄| against the array
    h_w = f·h_f; the on level scaled sample by sample is the array's, and the count of
    samples beyond it is NumPy's."""
    from fdi_replay.detect.numeric import count_beyond

    rng = np.random.default_rng(seed)
    n = 20_000
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, n))
    mag = np.abs(np.sin(np.abs(rng.standard_normal(n)).cumsum() / 40.0)) * 2.0
    signed = np.column_stack([mag * rng.choice([-1.0, 1.0], n), mag])  # r̄ of two joints
    signed[::997, 0] = np.nan
    h_f = np.column_stack([rng.uniform(1.0, 1.4, n), np.ones(n)])
    blocked = rng.random(n) < 0.01
    kw = dict(release_fraction=0.8, min_duration_s=0.004, merge_gap_s=0.006)
    for f in (0.5, 0.7):
        x, h = signed[:, 0], h_f[:, 0]  # strided views
        h_w = f * h
        got = intervals(t, x, f, h, blocked, **kw)
        want = intervals(t, np.abs(x), h_w, np.ascontiguousarray(h), blocked, **kw)
        assert len(want) > 50 and got == want
        np.testing.assert_array_equal(
            hysteresis(x, h, 0.8, blocked, on_scale=f), hysteresis(np.abs(x), h_w, 0.8, blocked)
        )
        live = ~blocked
        assert count_beyond(x, h, f, live) == np.count_nonzero((np.abs(x) > h_w) & live) > 0


def _confirm_one(t: np.ndarray, start: int, stop: int, min_duration_s: float) -> int:
    """One run's confirmation, written out as the docstring of confirm_indices says."""
    if min_duration_s <= 0:
        return start
    dt = float(t[start + 1] - t[start]) if start + 1 < t.shape[0] else 0.0
    if start + 1 < stop:
        dt = float(np.median(np.diff(t[start : min(stop, start + 64)])))
    need = t[start] + min_duration_s - dt - 1e-9 * max(1.0, abs(float(t[start])))
    k = int(np.searchsorted(t[start:stop], need, side="left")) + start
    return k if k < stop else -1


@pytest.mark.parametrize("min_duration_s", [0.0, 0.0005, 0.003, 0.02, 0.5])
def test_confirm_indices_of_all_runs_are_those_of_each_run(min_duration_s: float) -> None:
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 3000)) + 1e4  # jittered, far from 0
    cuts = np.sort(rng.choice(np.arange(1, 3000), 400, replace=False))
    bounds = np.concatenate(([0], cuts, [3000]))
    starts, stops = bounds[:-1], bounds[1:]  # runs of 1 to ~100 samples, the last at the end
    starts = np.concatenate((starts, [2999, 0]))  # a one-sample run at the very end, a
    stops = np.concatenate((stops, [3000, 3000]))  # run over the whole log
    got = confirm_indices(t, starts, stops, min_duration_s)
    pairs = zip(starts.tolist(), stops.tolist(), strict=True)
    want = [_confirm_one(t, a, b, min_duration_s) for a, b in pairs]
    assert got.tolist() == want


@pytest.mark.parametrize("shape", [(900,), (900, 3)])
@pytest.mark.parametrize("tau", [0.0, 0.004])
def test_filter_signal_restarts_its_two_filters_at_each_segment(
    shape: tuple[int, ...], tau: float
) -> None:
    """The in-place segment filter is the moving average then the low-pass, each segment
    alone (samples outside every segment unchanged), with or without given intervals."""
    rng = np.random.default_rng(9)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, shape[0]))
    x = rng.normal(size=shape)
    segs = [(0, 300), (310, 311), (320, 700), (750, 900)]
    want = x.copy()
    for a, b in segs:
        m = max(1, round(0.02 / float(np.median(np.diff(t[a:b]))))) if b - a > 1 else 1
        want[a:b] = lowpass(t[a:b], moving_average(x[a:b], m), tau)
    gains = [lowpass_gains(t[a:b], tau) for a, b in segs] if tau > 0 else None
    for dts in (None, [median_dt(t[a:b]) for a, b in segs]):
        got = filter_signal(t, x, window_s=0.02, lowpass_tau_s=tau, segments=segs, dts=dts)
        assert np.array_equal(got, want)
        assert np.array_equal(got[300:310], x[300:310])  # between segments: untouched
        # each segment's low-pass gains given (made once for many signals): the same
        given = filter_signal(
            t, x, window_s=0.02, lowpass_tau_s=tau, segments=segs, dts=dts, gains=gains
        )
        assert np.array_equal(given, want)
    if tau > 0:  # the gains given are the ones used (here those of 3τ)
        slower = x.copy()
        for a, b in segs:
            m = max(1, round(0.02 / float(np.median(np.diff(t[a:b]))))) if b - a > 1 else 1
            slower[a:b] = lowpass(t[a:b], moving_average(x[a:b], m), 3 * tau)
        other = [lowpass_gains(t[a:b], 3 * tau) for a, b in segs]
        got3 = filter_signal(t, x, window_s=0.02, lowpass_tau_s=tau, segments=segs, gains=other)
        assert np.array_equal(got3, slower)
    if len(shape) == 2:  # detection filters one joint's column alone: the same numbers
        for j in range(shape[1]):
            col = filter_signal(t, x[:, j : j + 1], window_s=0.02, lowpass_tau_s=tau,
                                segments=segs)  # fmt: skip
            assert np.array_equal(col[:, 0], got[:, j])


@pytest.mark.parametrize(
    ("settings", "needs"),
    [
        # the log's noise sets h_∞; the start error's margin scales with the applied torque
        (DetectSettings(mode="adaptive", uncertainty=0.2), {"r", "applied"}),
        (DetectSettings(mode="adaptive", calibrate=(0.2, 1.0), uncertainty=0.0), {"r"}),
        # a threshold model, no margin: neither is made
        (
            DetectSettings(
                mode="adaptive",
                uncertainty=0.0,
                profile={j: {"c0": 0.01, "c_u": 0.1} for j in JOINTS},
            ),
            set(),
        ),
        (DetectSettings(mode="fixed", threshold=0.03), set()),
    ],
)
def test_thresholds_from_functions_are_those_from_arrays(
    settings: DetectSettings, needs: set[str]
) -> None:
    """``fault_thresholds`` given functions that make joint i's r̄ and applied torque (as
    detection passes them, to make no (N, n) array it does not use) gives the thresholds
    it gives from the arrays, and calls them only for what a joint needs: each at most
    once per joint."""
    from fdi_replay.detect.thresholds import blank_mask, fault_thresholds

    rng = np.random.default_rng(4)
    n = 3000
    t = np.arange(n) * DT
    rf = 0.01 * rng.standard_normal((n, 2))
    applied = rng.normal(0.3, 0.1, (n, 2))
    u = rng.normal(0.3, 0.1, (n, 2))
    segs = [(0, n)]
    blanked = blank_mask(t, segs, settings.blank_s)
    levels = [0.01 + 0.1 * np.abs(u[:, j]) for j in range(2)] if settings.profile else None
    kw = dict(settings=settings, segments=segs, blanked=blanked, u=u, levels=levels,
              init_fraction=0.9, scheme="adaptive", window_samples=10)  # fmt: skip
    want, want_info = fault_thresholds(t, rf, applied, JOINTS, **kw)  # type: ignore[arg-type]
    calls: list[str] = []

    def rf_fn(i: int) -> np.ndarray:
        calls.append("r")
        return np.ascontiguousarray(rf[:, i])

    def applied_fn(i: int) -> np.ndarray:
        calls.append("applied")
        return np.ascontiguousarray(applied[:, i])

    got, info = fault_thresholds(t, rf_fn, applied_fn, JOINTS, **kw)  # type: ignore[arg-type]
    assert np.array_equal(got, want)
    assert info == want_info
    # (N, n), each joint's column contiguous: made and read a joint at a time
    assert got.shape == (n, 2) and all(got[:, j].flags.c_contiguous for j in range(2))
    assert set(calls) == needs
    assert calls.count("r") in (0, 2) and calls.count("applied") in (0, 2)
    if levels is not None:  # a caller that keeps no other use for them lets them go
        kept = list(levels)
        dropped, _ = fault_thresholds(t, rf, applied, JOINTS, drop_levels=True, **kw)  # type: ignore[arg-type]
        assert np.array_equal(dropped, want)
        assert levels == [None, None] and kept[0] is not None


def test_a_threshold_model_reads_only_the_features_of_its_nonzero_coefficients() -> None:
    """``threshold_features(names=)`` makes only the features asked for, each the same
    array as when all are made; a model's h(t) from those alone is its h(t) from all of
    them, and a constant model (c0 only) is a read-only view of c0, not N copies."""
    from fdi_replay.detect.thresholds import (
        FEATURES,
        features_used,
        profile_threshold,
        threshold_features,
    )

    rng = np.random.default_rng(9)
    n = 4000
    t = np.cumsum(rng.uniform(0.9e-3, 1.1e-3, n))
    qd = np.cumsum(rng.normal(0.0, 0.01, (n, 2)), axis=0)
    u = rng.normal(0.3, 0.1, (n, 2))
    segs = [(0, 1500), (1500, n)]
    full = threshold_features(t, qd, u, 0.02, segs)
    assert all(tuple(f) == FEATURES for f in full)
    models = [
        {"c0": 0.025, "c_u": 0.05},
        {"c0": 0.01, "c_qdd": 0.002, "c_qddh": 3.0},
        {"c0": 0.01, "c_qd": 0.1, "c_du": 0.4, "c_qdd": 0.0},
    ]
    for coeffs in models:
        names = features_used(coeffs)
        assert names == {k for k in FEATURES if coeffs.get({"qdd_h": "c_qddh"}.get(k, "c_" + k))}
        part = threshold_features(t, qd, u, 0.02, segs, names=names)
        for i in range(2):
            assert set(part[i]) == names
            for k in names:
                np.testing.assert_array_equal(part[i][k], full[i][k])
            np.testing.assert_array_equal(
                profile_threshold(coeffs, part[i], n), profile_threshold(coeffs, full[i])
            )
    const = profile_threshold({"c0": 0.025}, {}, n)
    assert const.shape == (n,) and np.all(const == 0.025)
    assert const.strides == (0,) and not const.flags.writeable  # one number, viewed n times


def test_baseline_follower_holds_during_an_offset_and_takes_the_warning_level_as_a_fraction() -> (
    None
):
    """The slow baseline b follows a slow level, holds while |r̄ − b| is beyond the warning
    level (a step of 0.1 N·m against h_w = 0.5·0.04), and given h_f with the fraction
    it is the same as given h_w = fraction·h_f."""
    from fdi_replay.detect.thresholds import track_baseline

    t = np.arange(20_000) * DT
    level = 0.005 * np.sin(2 * np.pi * 0.05 * t)  # slow, well inside the warning level
    step = np.where((t >= 10.0) & (t < 12.0), 0.1, 0.0)
    rf = np.column_stack([level + step, level])
    h_f = np.full_like(rf, 0.04)
    blocked = np.zeros(t.shape[0], dtype=bool)
    blocked[:100] = True
    kw = {"tau_s": 0.5, "release": 0.5}
    given_h_w = track_baseline(t, rf, 0.5 * h_f, blocked, **kw)
    given_h_f = track_baseline(t, rf, h_f, blocked, fraction=0.5, **kw)
    np.testing.assert_array_equal(given_h_f, given_h_w)
    during = (t > 10.1) & (t < 11.9)
    # held through the step: its level stays what it was before it (no fault absorbed)
    assert np.max(np.abs(given_h_w[during, 0] - given_h_w[np.searchsorted(t, 10.0) - 1, 0])) < 1e-3
    assert np.max(np.abs(given_h_w[5000:, 1] - level[5000:])) < 0.002  # follows the slow level
    assert np.all(given_h_w[:100] == 0.0)  # 0 while blanked


def test_the_threshold_decay_is_exp_of_the_time_after_blanking_to_the_last_bit() -> None:
    from fdi_replay.detect.thresholds import _decay

    # two segments of a 1 kHz log, long past where exp(−t/τ) underflows to 0
    t = np.arange(2_000_000) * 1e-3
    segments = [(0, 1_200_000), (1_200_000, 2_000_000)]
    for tau in (1.0, 0.3, 50.0):
        w = _decay(t, segments, 0.5, tau)
        for a, b in segments:
            want = np.exp(-np.clip(t[a:b] - (t[a] + 0.5), 0.0, None) / tau)
            assert np.array_equal(w[a:b], want)
        assert w[0] == 1.0 and w[1_200_000] == 1.0  # 1 up to each segment's t_b
        assert (w[1_199_999] == 0.0) == (1199.5 / tau > 746.0)  # 1 199.5 s after t_b
    assert np.array_equal(_decay(t, segments, 0.5, math.inf), np.ones(t.shape[0]))


def test_the_torque_floor_is_a_hundredth_of_each_joints_rms_command_off_blanking() -> None:
    from fdi_replay.detect.thresholds import _torque_floor

    rng = np.random.default_rng(7)
    u = rng.normal(size=(200_000, 3)) * np.array([2.0, 0.05, 0.0])  # the last joint idle
    u[:1000] = 100.0  # blanked samples do not count
    sel = np.ones(u.shape[0], dtype=bool)
    sel[:1000] = False
    rms = np.sqrt(np.mean(u[sel] ** 2, axis=0))
    assert _torque_floor(u, sel) == [0.01 * rms[0], 0.01 * rms[1], 0.01 * rms[0]]
    assert abs(rms[0] - 2.0) < 0.02 and abs(rms[1] - 0.05) < 5e-4
    everything = np.sqrt(np.mean(u**2, axis=0))  # nothing left: the whole log
    assert _torque_floor(u, np.zeros(u.shape[0], dtype=bool))[:2] == list(0.01 * everything[:2])
