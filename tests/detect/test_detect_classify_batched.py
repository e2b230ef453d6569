"""The event classification's three implementations give the same events, types and
fits on the sample logs: the pipeline's compiled pass over all of a joint's events
(:mod:`fdi_replay.detect.classify_many`), the per-event NumPy fit with batched
candidates, and the one-candidate-at-a-time ``lstsq`` reference."""

from __future__ import annotations

import functools
import importlib
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.config import Settings, settings_from_mapping
from fdi_replay.detect import assemble, classify, numeric
from fdi_replay.detect.classify_many import classify_many
from fdi_replay.detect.filters import lowpass, median_1d, moving_average
from fdi_replay.detect.fits import (
    WindowFilter,
    lstsq_many,
    onset_rms,
    saturation_rms,
    tail_rms,
)
from fdi_replay.expectations import load_expectation
from fdi_replay.pipeline import analyze_log

#: the module (``fdi_replay.detect.classify`` the attribute is the function)
classify_module = importlib.import_module("fdi_replay.detect.classify")

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def test_lstsq_many_matches_numpy_lstsq_also_rank_deficient() -> None:
    rng = np.random.default_rng(7)
    A = rng.normal(size=(6, 200, 3))
    A[3, :, 2] = 2.0 * A[3, :, 0]  # collinear columns: another solution, the same fit
    A[4] = 0.0  # an all-zero design: coefficients 0, rms of y
    A[5, :, 1] *= 1e-9  # badly scaled but full rank: still solved
    y = rng.normal(size=200)
    coef, rms = lstsq_many(A, y)
    for g in range(A.shape[0]):
        ref = np.linalg.lstsq(A[g], y, rcond=None)[0]
        if g != 3:  # coefficients to about cond(A)·eps: 1e-7 for the badly scaled one
            np.testing.assert_allclose(coef[g], ref, rtol=1e-9 if g != 5 else 1e-6, atol=1e-12)
        else:  # the basic solution: the dependent column's coefficient 0
            assert np.count_nonzero(coef[g]) == 2
        fit_atol = 1e-12 if g != 5 else 1e-6  # both methods are stable to cond(A)·eps
        np.testing.assert_allclose(A[g] @ coef[g], A[g] @ ref, rtol=1e-9, atol=fit_atol)
        e = y - A[g] @ ref
        assert rms[g] == pytest.approx(math.sqrt(float(np.mean(e * e))), rel=1e-12)
    assert rms[4] == pytest.approx(math.sqrt(float(np.mean(y * y))), rel=1e-15)


def test_lstsq_many_on_fewer_samples_than_columns() -> None:
    rng = np.random.default_rng(5)
    A = rng.normal(size=(2, 2, 3))
    y = rng.normal(size=2)
    coef, rms = lstsq_many(A, y)
    for g in range(2):  # an exact fit through the two samples
        np.testing.assert_allclose(A[g] @ coef[g], y, rtol=1e-12, atol=1e-12)
        assert rms[g] == pytest.approx(0.0, abs=1e-12)


def test_lstsq_many_with_one_target_per_design_and_zero_padding() -> None:
    rng = np.random.default_rng(11)
    a, b = rng.normal(size=(2, 150))
    Y = rng.normal(size=(2, 150))
    zero = np.zeros(150)
    A = np.stack([np.column_stack([a, zero, zero]), np.column_stack([a, b, zero])])
    coef, rms = lstsq_many(A, Y)
    # a zero column pads a smaller design: its coefficient is 0, the rest is that fit
    one = np.linalg.lstsq(a[:, None], Y[0], rcond=None)[0]
    two = np.linalg.lstsq(np.column_stack([a, b]), Y[1], rcond=None)[0]
    np.testing.assert_allclose(coef[0], [one[0], 0.0, 0.0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(coef[1], [*two, 0.0], rtol=1e-12, atol=1e-14)
    e = Y[1] - np.column_stack([a, b]) @ two
    assert rms[1] == pytest.approx(math.sqrt(float(np.mean(e * e))), rel=1e-12)


def test_quantiles_and_median_are_numpys_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    q = np.linspace(0.05, 0.95, 19)
    for n in [*range(1, 60), 999, 1000]:
        for x in (
            np.abs(rng.normal(size=n)) * 10.0 ** rng.uniform(-6, 3),
            np.round(rng.uniform(0, 2, size=n), 1),  # ties
            np.full(n, 0.37),
        ):
            assert np.array_equal(classify_module._quantiles(x, q), np.quantile(x, q)), n
            assert median_1d(x) == float(np.median(x)), n


def test_compiled_gradient_is_numpys_to_the_bit() -> None:
    rng = np.random.default_rng(6)
    for n in (2, 3, 4, 17, 1000):
        f = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-3, 3)
        uniform = 0.001 * np.arange(n)  # every step the same: NumPy's scalar-step formula
        jitter = np.cumsum(rng.uniform(0.0005, 0.0015, size=n))  # a clock with jitter
        steps = np.concatenate([uniform[: n // 2], uniform[n // 2 - 1 :] + 0.05])[:n]
        for x in (uniform, jitter, steps):
            assert np.array_equal(numeric.gradient(f, x), np.gradient(f, x, axis=0)), n
    x = np.array([0.0, 0.001, 0.001, 0.003])  # a repeated time: inf and NaN, as in NumPy
    f = rng.normal(size=(4, 2))
    with np.errstate(divide="ignore", invalid="ignore"):
        assert np.array_equal(numeric.gradient(f, x), np.gradient(f, x, axis=0), equal_nan=True)


def test_abs_argmax_of_many_ranges_is_numpys_argmax_of_abs() -> None:
    """The first largest |x| (ties: the first; a NaN: the first NaN), as np.argmax."""
    rng = np.random.default_rng(9)
    x = np.round(rng.normal(size=(5000, 2)), 1)  # many ties, ± of the same size too
    x[rng.choice(5000, 40, replace=False), 1] = np.nan
    col = x[:, 1]  # a strided column, as detection passes r̄[:, i]
    starts = rng.integers(0, 4990, 800)
    stops = starts + rng.integers(1, 300, 800).clip(max=5000 - starts)
    got = numeric.abs_argmax(col, starts, stops)
    want = [int(np.argmax(np.abs(col[a:b]))) for a, b in zip(starts, stops, strict=True)]
    assert got.tolist() == want
    assert any(np.isnan(col[a + k]) for a, k in zip(starts, want, strict=True))


def test_compiled_numeric_helpers_are_numpys_to_the_bit() -> None:
    rng = np.random.default_rng(4)
    q = np.linspace(0.05, 0.95, 19)
    for n in [*range(1, 140), 255, 256, 257, 1000, 4097]:
        for x in (
            rng.normal(size=n) * 10.0 ** rng.uniform(-6, 3),
            np.round(rng.uniform(0, 2, size=n), 1),  # ties
            np.full(n, 0.37),  # a constant: its mean exactly, its std 0
        ):
            assert numeric.mean(x) == float(np.mean(x)), n
            assert numeric.median(x) == float(np.median(x)), n
            assert np.array_equal(numeric.quantiles(np.abs(x), q), np.quantile(np.abs(x), q))
            assert numeric.argmin(x) == int(np.argmin(x)), n
            s = np.sort(x)
            for v in (s[0] - 1.0, s[n // 2], s[-1], s[-1] + 1.0):
                lo, hi = n // 3, n
                want = lo + int(np.searchsorted(s[lo:hi], v, side="right"))
                assert numeric.search_right(s, lo, hi, float(v)) == want
    x = np.array([3.0, np.nan, 1.0])
    assert numeric.argmin(x) == int(np.argmin(x)) == 1  # NumPy's first NaN


def _per_event(method: str):  # type: ignore[no-untyped-def]
    """``JointFit.classify_all`` as one NumPy :func:`classify` call per event."""

    def classify_all(self: assemble.JointFit, found: list[assemble.Found]) -> list[tuple]:
        out = []
        for f in found:
            tail = f.tail if f.tail > f.stop else None
            fit = classify(
                self.t_s, self.r, self.u, f.start, f.stop, actuated=self.actuated, K=self.K,
                window_samples=f.m, lowpass_tau_s=self.settings.lowpass_tau_s,
                tail_stop=tail, method=method,
            )  # fmt: skip
            out.append(fit)
        return out

    return classify_all


@functools.cache
def _events(expected: Path, method: str) -> list[tuple]:
    """Every event of all three schemes on the log of ``expected`` (with its settings):
    ``compiled`` as the pipeline classifies, else per event with ``method``."""
    exp = load_expectation(expected)
    settings = settings_from_mapping(
        {**exp.settings, "scheme": ["nominal", "adaptive", "adapt-detect"], "quiet": True},
        source=str(expected),
        base=expected.parent,
    )
    with pytest.MonkeyPatch.context() as m:
        if method != "compiled":
            m.setattr(assemble.JointFit, "classify_all", _per_event(method))
        result = analyze_log(exp.log, settings)
    return [
        (e.scheme, e.joint, e.start_s, e.end_s, e.level, e.kind, dict(e.fit))
        for o in result.outcomes
        for e in o.detection.events
    ]


def _assert_same(got: list[tuple], want: list[tuple], rel: float) -> None:
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert a[:6] == b[:6]
        assert list(a[6]) == list(b[6])  # the same keys, in the same order (the JSON's)
        for key, value in b[6].items():
            assert a[6][key] == pytest.approx(value, rel=rel, abs=1e-12), key


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["saturation_joint1", "experiment1", "intermittent", "partial_joint1"]
)
def test_batched_classification_equals_reference(name: str) -> None:
    batched = _events(SAMPLES / f"{name}.expected.json", "batched")
    reference = _events(SAMPLES / f"{name}.expected.json", "reference")
    assert len(reference) > 0
    _assert_same(batched, reference, rel=1e-7)


@pytest.mark.slow
@pytest.mark.parametrize(
    "expected", sorted(SAMPLES.glob("*.expected.json")), ids=lambda p: p.name.split(".")[0]
)
def test_compiled_classification_equals_per_event_numpy(expected: Path) -> None:
    """The pipeline's compiled classification of all of a joint's events at once gives
    the same events, kinds and fits as the per-event NumPy fit, on every sample log."""
    exp = load_expectation(expected)
    missing = [m for m in exp.requires if importlib.util.find_spec(m) is None]
    if missing:  # the Panda's model needs the urdf extra, which CI installs
        pytest.skip(f"needs {', '.join(missing)}")
    compiled = _events(expected, "compiled")
    per_event = _events(expected, "batched")
    _assert_same(compiled, per_event, rel=1e-8)


def _window(seed: int) -> tuple[np.ndarray, ...]:
    """A jittered window with a step in r, and the fit's smoothing of classify."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(12, 300))
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, n))
    u = rng.normal(size=n) * rng.uniform(0.01, 5.0) + rng.normal()
    if seed % 5 == 0:
        u[:] = 0.7  # constant command: L[1] and L[u] collinear
    r = rng.normal(size=n) * 0.01 + 0.1 * (np.arange(n) > n // 5)
    return t, u, r


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("tau", [0.0, 0.005])
def test_compiled_scans_give_the_array_formulation(seed: int, tau: float) -> None:
    t, u, r = _window(seed)
    n, K = t.shape[0], 50.0
    m = max(1, n // 8)
    skip = min(m - 1 + math.ceil(3 * tau / 1e-3), n - 10)

    def smooth(x: np.ndarray) -> np.ndarray:
        return lowpass(t, moving_average(x, m), tau)[skip:]

    def lag(f: np.ndarray) -> np.ndarray:  # (5) from rest at t[0], f held per interval
        y = np.zeros((f.shape[0] + 1, *f.shape[1:]))
        for k in range(f.shape[0]):
            a = 1.0 - math.exp(-K * (t[k] - t[k - 1])) if k else 0.0
            y[k + 1] = y[k] + a * (f[k] - y[k])
        return y[1:]

    y, free = smooth(r), smooth(np.exp(-K * (t - t[0])))
    ks = np.unique(np.linspace(0, n // 3, 31).astype(np.int64))
    H = (np.arange(n)[:, None] >= ks[None, :]).astype(np.float64)
    cols = smooth(lag(H)), smooth(lag(H * u[:, None]))
    wf = WindowFilter.of(t, K, m, skip, tau)
    # the window filter's array methods are the lag and smoothing written out here
    np.testing.assert_allclose(wf.lag(u), lag(u), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(wf.smooth(u), smooth(u), rtol=1e-12, atol=1e-15)
    for g, rms in enumerate(onset_rms(wf, u, y, free, ks)):
        A = np.column_stack([cols[0][:, g], cols[1][:, g], free])
        e = y - A @ np.linalg.lstsq(A, y, rcond=None)[0]
        assert rms == pytest.approx(math.sqrt(float(np.mean(e * e))), rel=1e-9, abs=1e-15)
    h_on = (np.arange(n) >= ks[len(ks) // 2]).astype(np.float64)
    levels = np.quantile(np.abs(u), [0.1, 0.5, 0.9])
    got = saturation_rms(wf, u, h_on, y, free, levels)
    for s, rms in zip(levels, got, strict=True):
        z = y - smooth(lag((u - np.clip(u, -s, s)) * h_on))
        e = z - free * np.linalg.lstsq(free[:, None], z, rcond=None)[0][0]
        assert rms == pytest.approx(math.sqrt(float(np.mean(e * e))), rel=1e-9, abs=1e-15)
    # the quiet after an event: both models continued with their window's coefficients
    onset, first, level = int(ks[len(ks) // 2]), n - 8, float(levels[1])
    for bias in (True, False):
        rms_c, rms_s, count = tail_rms(wf, t, r, u, first=first, onset=onset, level=level,
                                       bias=bias, coef=0.3, r0_c=0.02, r0_s=-0.01)  # fmt: skip
        h = (np.arange(n) >= onset).astype(np.float64)
        k = max(first - skip, 0)
        pred_c = 0.3 * smooth(lag(h if bias else u * h)) + 0.02 * free
        pred_s = smooth(lag((u - np.clip(u, -level, level)) * h)) - 0.01 * free
        assert count == y.shape[0] - k
        for got_rms, pred in ((rms_c, pred_c), (rms_s, pred_s)):
            e = (y - pred)[k:]
            assert got_rms == pytest.approx(math.sqrt(float(np.mean(e * e))), rel=1e-9)


@pytest.mark.parametrize("seed", range(16))
def test_compiled_classification_of_random_windows_is_the_numpy_one(seed: int) -> None:
    """Jittered stamps, smoothing with and without the low-pass, actuated and passive,
    with and without a quiet tail, windows of 5 to 3 000 samples, in one call."""
    rng = np.random.default_rng(100 + seed)
    n = 4000
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, n))
    u = rng.normal(size=n) * rng.uniform(0.01, 3.0) + rng.normal()
    if seed % 4 == 0:
        u[:] = 0.4  # constant command: bias and c·u collinear
    kind = seed % 3  # a bias, a c·u loss or a saturation in r, lagged as (5)
    f = np.where(
        np.arange(n) >= 1000,
        [0.05, 0.5 * u, u - np.clip(u, -0.6, 0.6)][kind],
        0.0,
    )
    K = float(rng.choice([20.0, 50.0, 150.0]))
    r = np.zeros(n)
    for k in range(1, n):
        r[k] = r[k - 1] + (1.0 - math.exp(-K * (t[k] - t[k - 1]))) * (f[k - 1] - r[k - 1])
    r += rng.normal(size=n) * 0.003
    tau = 0.0 if seed % 2 else 0.005
    spans = []
    for _ in range(6):
        start = int(rng.integers(0, 2500))
        stop = start + int(rng.choice([5, 12, 80, 400, 1500]))
        tail = int(min(n, stop + rng.integers(0, 800))) if rng.random() < 0.7 else -1
        spans.append((start, stop, int(rng.integers(1, 40)), tail if tail > stop else -1))
    actuated = seed % 5 != 1
    got = classify_many(t, r, u, spans, actuated=actuated, K=K, lowpass_tau_s=tau)
    for (start, stop, m, tail), (kind_c, fit_c) in zip(spans, got, strict=True):
        kind_n, fit_n = classify(
            t, r, u, start, stop, actuated=actuated, K=K, window_samples=m,
            lowpass_tau_s=tau, tail_stop=tail if tail >= 0 else None,
        )  # fmt: skip
        assert kind_c == kind_n
        assert list(fit_c) == list(fit_n)
        for key, value in fit_n.items():
            assert fit_c[key] == pytest.approx(value, rel=1e-8, abs=1e-12), key


def _count_calls(monkeypatch: pytest.MonkeyPatch, module: object, name: str) -> list[int]:
    """``module.name`` replaced by a wrapper that calls it and appends 1 to the list
    returned, once per call."""
    calls: list[int] = []
    original = getattr(module, name)

    def counted(*args: object, **kwargs: object) -> object:
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(module, name, counted)
    return calls


def test_schemes_of_one_log_share_the_threshold_models_signals(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The threshold model's smoothed q̇, q̈, u of a log are computed once for the schemes
    that use the same window (adaptive and adapt-and-detect), and each scheme's events are
    the ones it finds when analysed alone."""
    from fdi_replay.detect import core

    log = SAMPLES / "experiment1.mcap"
    alone = {
        s: [
            e.to_dict()
            for e in analyze_log(log, Settings(scheme=(s,))).outcomes[0].detection.events
        ]
        for s in ("adaptive", "adapt-detect")
    }
    calls = _count_calls(monkeypatch, core, "threshold_features")
    analyze_log(log, Settings(scheme=("adaptive",)))
    per_log = len(calls)  # one call per joint with a model, made one joint at a time
    assert per_log == 2
    calls.clear()
    both = analyze_log(log, Settings(scheme=("adaptive", "adapt-detect")))
    assert len(calls) == per_log  # not once more for the second scheme
    for o in both.outcomes:
        assert [e.to_dict() for e in o.detection.events] == alone[o.scheme]
        assert alone[o.scheme]  # there are events to compare


def test_one_windows_threshold_levels_are_kept_at_a_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The nominal scheme's filter window differs from the adaptive schemes': its
    threshold-model levels are let go when the next window's are made, so the kept
    levels are always those of the scheme just detected, one set of them."""
    import fdi_replay.detect as det_mod
    from fdi_replay.detect.settings import ADAPTIVE_WINDOW_S, NOMINAL_WINDOW_S

    detect = det_mod.detect
    kept: list[list[float]] = []

    def watched(result: object, *args: object, **kwargs: object) -> object:
        out = detect(result, *args, **kwargs)  # type: ignore[arg-type]
        shared = kwargs["shared"]
        assert isinstance(shared, dict)
        kept.append([k[1] for k in shared if k[0] == "levels"])
        return out

    monkeypatch.setattr(det_mod, "detect", watched)
    schemes = ("nominal", "adaptive", "adapt-detect")
    analyze_log(SAMPLES / "experiment1.mcap", Settings(scheme=schemes))
    assert NOMINAL_WINDOW_S != ADAPTIVE_WINDOW_S
    assert kept == [[NOMINAL_WINDOW_S], [ADAPTIVE_WINDOW_S], [ADAPTIVE_WINDOW_S]]


def test_schemes_of_one_log_share_the_torque_floor_and_the_models_median_level(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The torque floor (1 % of the commands' RMS) and a threshold model's median level
    h_∞ depend on the log alone: computed for the first scheme, reused by the next, and
    each scheme's thresholds (h_f and their records) are those it gets analysed alone."""
    from fdi_replay.detect import thresholds

    log = SAMPLES / "experiment1.mcap"
    schemes = ("nominal", "adaptive", "adapt-detect")
    alone = {s: analyze_log(log, Settings(scheme=(s,))).detections[s] for s in schemes}
    floors = _count_calls(monkeypatch, thresholds, "_torque_floor")
    together = analyze_log(log, Settings(scheme=schemes))
    assert len(floors) == 1
    for s in schemes:
        got, ref = together.detections[s], alone[s]
        np.testing.assert_array_equal(got.threshold_fault, ref.threshold_fault)
        assert got.settings["thresholds"] == ref.settings["thresholds"]
        assert {r["source"] for r in ref.settings["thresholds"].values()} == {"profile"}


def test_one_joints_columns_are_held_at_a_time_while_its_events_are_classified(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Each joint's contiguous r − b and u (what its fits read) are made when its events
    are classified and let go before the next joint's are made; every faulty joint of the
    Panda sample log still has its fault events."""
    import gc
    import weakref

    from fdi_replay.detect import core

    made: list[weakref.ref[np.ndarray]] = []
    alive_when_made: list[int] = []
    original = core.JointFit

    def counted(t_s: np.ndarray, r: np.ndarray, u: np.ndarray, *args: object) -> object:
        if r.flags.owndata:  # a joint with events: its own contiguous copies
            gc.collect()
            alive_when_made.append(sum(ref() is not None for ref in made))
            made.extend((weakref.ref(r), weakref.ref(u)))
        return original(t_s, r, u, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(core, "JointFit", counted)
    log = SAMPLES / "panda_faults.mcap"
    result = analyze_log(log, Settings(robot="panda", scheme=("adapt-detect",)))
    assert len(alive_when_made) >= 2  # events on several joints
    assert alive_when_made == [0] * len(alive_when_made)
    from fdi_replay.results import load_truth

    truth = load_truth(log.with_suffix(".truth.json"))
    assert {e.joint for e in result.events if e.level == "fault"} >= {f.joint for f in truth.faults}


@pytest.mark.parametrize("n", [1, 2, 3, 5, 40, 700])
def test_the_three_column_fit_is_the_general_one_to_the_bit(n: int) -> None:
    """The least squares the scans make (three columns: its sums side by side) gives the
    coefficients and rms of the general pivoted QR bit for bit, also rank-deficient."""
    from fdi_replay.detect.fits import _fit_general, _fit_three

    rng = np.random.default_rng(n)
    designs = [rng.normal(size=(n, 3)) for _ in range(4)]
    designs[1][:, 1] = 0.0  # a zero column (the total-failure fit's padding)
    designs[2][:, 2] = -3.0 * designs[2][:, 0]  # collinear
    designs[3][:, 0] = 1.0  # a constant next to two others
    designs.append(np.zeros((n, 3)))
    designs.append(np.column_stack([rng.normal(size=n), np.zeros(n), np.zeros(n)]))
    for A in designs:
        y = rng.normal(size=n) + A @ np.array([0.5, -2.0, 1.0])
        out = []
        for fit in (_fit_three, _fit_general):
            coef = np.full(3, np.nan)
            rms = fit(A, y, np.empty((n, 3)), np.empty(n), np.empty(3, np.int64),
                      np.empty(3), coef)  # fmt: skip
            out.append((rms, coef))
        assert out[0][0] == out[1][0] or (math.isnan(out[0][0]) and math.isnan(out[1][0]))
        np.testing.assert_array_equal(out[0][1], out[1][1])


@pytest.mark.parametrize(("m", "tau", "n"), [(1, 0.0, 50), (9, 0.0, 300), (9, 0.004, 301)])
def test_the_scans_filters_in_lanes_are_the_one_chain_filters_to_the_bit(
    m: int, tau: float, n: int
) -> None:
    """The onset and saturation scans run their candidates' lag, moving average and
    low-pass as interleaved columns; each candidate's rms is what one filter chain and
    the general fit give, bit for bit (31 onsets and 36 levels: short last passes)."""
    from fdi_replay.detect.fits import (
        _beyond,
        _fit_general,
        _onset_scan,
        _saturation_scan,
        _smoothed,
        _smoothed_lag,
    )
    from fdi_replay.detect.numeric import decay, gains

    rng = np.random.default_rng(n)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, n))
    u = 2.0 * rng.normal(size=n) + 0.5
    r = rng.normal(size=n) * 0.01 + 0.1 * (np.arange(n) > n // 5)
    K = 50.0
    skip = min(m - 1 + math.ceil(3 * tau / 1e-3), n - 10)
    ny = n - skip
    a_lag = gains(t, True, 1.0 / K)
    use_lp = tau > 0
    a_lp = gains(t, False, tau) if use_lp else np.zeros(0)
    y, free = np.empty(ny), np.empty(ny)
    _smoothed(r.copy(), a_lp, use_lp, m, skip, y)
    _smoothed(decay(t, K), a_lp, use_lp, m, skip, free)

    def chain(f: np.ndarray) -> np.ndarray:
        col = np.empty(ny)
        _smoothed_lag(f, a_lag, a_lp, use_lp, m, skip, np.empty(n + 1), col)
        return col

    ks = np.unique(np.linspace(0, n // 3, 31).astype(np.int64))
    got = np.empty(ks.shape[0])
    _onset_scan(a_lag, a_lp, use_lp, u, y, free, ks, m, skip, got)
    for g, k in enumerate(ks):
        h = (np.arange(n) >= k).astype(np.float64)
        A = np.column_stack([chain(h), chain(h * u), free])
        want = _fit_general(A, y, np.empty((ny, 3)), np.empty(ny), np.empty(3, np.int64),
                            np.empty(3), np.empty(3))  # fmt: skip
        assert got[g] == want, g
    h_on = (np.arange(n) >= ks[len(ks) // 2]).astype(np.float64)
    levels = np.quantile(np.abs(u), np.linspace(0.02, 0.98, 36))
    got = np.empty(levels.shape[0])
    _saturation_scan(a_lag, a_lp, use_lp, u, h_on, y, free, levels, m, skip, got)
    for g, s in enumerate(levels):
        z = y - chain(np.array([_beyond(x, s) for x in u]) * h_on)
        ff = float(sum(x * x for x in free))  # row after row, as the scan sums
        z = z - free * (sum(a * b for a, b in zip(free, z, strict=True)) / ff)
        assert got[g] == math.sqrt(sum(x * x for x in z) / ny), g


def test_a_long_logs_median_by_its_values_bits_is_numpys() -> None:
    """The noise scales' medians of a whole log pick the middle order statistics from the
    values that share their leading bits; the result is NumPy's median, also with ties,
    signed zeros, infinities, a NaN, values over many binades and few distinct values."""
    from fdi_replay.detect.numeric import RADIX_MIN, median_large

    rng = np.random.default_rng(5)
    big = RADIX_MIN * 3
    cases = [
        rng.normal(size=big) * 1e-3,
        rng.normal(size=big + 1),
        np.abs(rng.normal(size=big)),
        np.round(rng.normal(size=big) * 3) / 3,  # few distinct values: NumPy's own
        np.full(big, 0.25),
        np.concatenate([np.zeros(big // 2), -np.zeros(big // 2 + 1), rng.normal(size=9)]),
        np.concatenate([rng.normal(size=big), np.full(big // 2, np.inf), [-np.inf]]),
        np.concatenate([rng.normal(size=big), [np.nan]]),
        np.exp(rng.normal(size=big) * 30),  # values over many binades
        rng.normal(size=RADIX_MIN - 1),
        np.concatenate([-np.ones(big), np.ones(big)]),  # two values: NumPy's own
        np.concatenate([-1 - rng.random(big), 1 + rng.random(big)]),  # the middle in two bins
    ]
    for x in cases:
        want = float(np.median(x))
        got = median_large(x)
        assert got == want or (math.isnan(got) and math.isnan(want)), (got, want)
        assert median_large(x[::-1].copy()) == got or math.isnan(got)
