"""analyze_log end to end on logs simulated into tmp_path."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.config import Settings, load_config, settings_from
from fdi_replay.errors import ConfigError, UsageError
from fdi_replay.observers.core import ProgressLike
from fdi_replay.pipeline import analyze_log, find_truth, residuals_in_turn

SCHEMES = ("nominal", "adaptive", "adapt-detect")


def _simulate(folder: Path, scenario: str, *, duration_s: float, ideal: bool) -> Path:
    from fdi_replay.sim import simulate
    from fdi_replay.sim.output import write_sim_log

    result = simulate(scenario, duration_s=duration_s, ideal=ideal, seed=3)
    log, _truth = write_sim_log(result, folder / f"{scenario}.mcap")
    return log


@pytest.fixture(scope="module")
def exp1_ideal(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _simulate(tmp_path_factory.mktemp("exp1"), "experiment1", duration_s=5.0, ideal=True)


@pytest.fixture(scope="module")
def nofault(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("nofault")
    return _simulate(folder, "experiment1_nofault", duration_s=4.0, ideal=True)


def test_nominal_scheme_on_exact_model_finds_both_faults(exp1_ideal: Path) -> None:
    res = analyze_log(exp1_ideal, Settings(scheme=("nominal",), quiet=True))
    assert res.truth is not None and res.truth_path == find_truth(exp1_ideal, None)
    (o,) = res.outcomes
    faults = o.fault_events
    # (5): each residual is a first-order lag of its own fault; one event per true fault,
    # on the right joint (isolation), starting within a few time constants 1/K = 20 ms.
    assert sorted(e.joint for e in faults) == ["joint1", "joint2"]
    for e in faults:
        true = next(f for f in res.truth.faults if f.joint == e.joint)
        assert 0.0 <= e.start_s - true.start_s < 0.05
        assert e.kind == true.kind
    bias = next(e for e in faults if e.joint == "joint1")
    assert bias.sign == 1 and bias.peak == pytest.approx(0.05, rel=0.3)
    total = next(e for e in faults if e.joint == "joint2")
    assert total.sign == -1  # r2 → u_f,2 = u2 = −0.05 N·m
    assert o.metrics is not None
    assert o.metrics.summary.detected == 2 and o.metrics.summary.isolated == 2


def test_all_schemes_and_effective_settings(exp1_ideal: Path) -> None:
    res = analyze_log(
        exp1_ideal, Settings(scheme=("nominal", "adaptive", "adapt-detect"), quiet=True)
    )
    assert [o.scheme for o in res.outcomes] == ["nominal", "adaptive", "adapt-detect"]
    n = res.signals.n_samples
    for o in res.outcomes:
        assert o.result.r.shape == (n, 2)
        assert o.detection.threshold_fault is not None
        assert o.detection.threshold_fault.shape == (n, 2)
        assert all(e.scheme == o.scheme for e in o.detection.events)
    # adaptive schemes start at θ̂(0) = 0.9 θ (paper) and record it
    ad = res.outcomes[2].result
    assert ad.theta and all(
        ad.theta0[k] == pytest.approx(float(v[0]), rel=1e-9) for k, v in ad.theta.items()
    )
    eff = res.effective
    assert eff["observer"]["K"] == 50.0 and eff["observer"]["init_fraction"] == 0.9
    assert "threshold" in eff["detect"] and eff["velocity"]["method"] == "backward"


def test_settings_toml_repeats_the_run(exp1_ideal: Path, tmp_path: Path) -> None:
    first = analyze_log(exp1_ideal, Settings(scheme=("nominal",), K=(40.0,), quiet=True))
    cfg = tmp_path / "again.toml"
    cfg.write_text(first.settings_toml(), encoding="utf-8")
    again = analyze_log(exp1_ideal, settings_from(load_config(cfg), {}))
    assert again.effective == first.effective
    a, b = first.outcomes[0], again.outcomes[0]
    np.testing.assert_array_equal(a.result.r, b.result.r)
    assert a.detection.events == b.detection.events


def test_gain_changes_the_residual_time_constant(exp1_ideal: Path) -> None:
    """(5) ṙ = −K r + K u_f: after a bias step, r reaches (1 − e^{−1})·b at t = 1/K."""
    for K in (20.0, 80.0):
        res = analyze_log(exp1_ideal, Settings(scheme=("nominal",), K=(K,), quiet=True))
        t = res.signals.t_s
        r1 = res.outcomes[0].result.r[:, 0]
        base = float(np.median(r1[(t > 2.5) & (t < 3.0)]))
        k = int(np.searchsorted(t, 3.0 + 1.0 / K))
        rise = (r1[k] - base) / 0.05
        assert rise == pytest.approx(1 - np.exp(-1), abs=0.12)


def test_fault_free_log_gives_no_fault_after_two_seconds(nofault: Path) -> None:
    res = analyze_log(nofault, Settings(scheme=("nominal", "adaptive", "adapt-detect"), quiet=True))
    for o in res.outcomes:
        late = [e for e in o.fault_events if e.start_s > 2.0]
        assert not late, (o.scheme, late)


def test_stage_tables_reach_the_stages(exp1_ideal: Path) -> None:
    s = Settings(
        scheme=("nominal",),
        quiet=True,
        stages={"detect": {"mode": "fixed", "threshold": 0.03}, "observer": {"T_fd": 0.002}},
    )
    res = analyze_log(exp1_ideal, s)
    h = res.outcomes[0].detection.threshold_fault
    assert h is not None and np.allclose(h, 0.03)
    assert res.effective["observer"]["T_fd"] == 0.002


def test_unknown_stage_key_is_named(exp1_ideal: Path) -> None:
    s = Settings(scheme=("nominal",), quiet=True, stages={"detect": {"windw_s": 0.1}})
    with pytest.raises(ConfigError, match=r"\[detect\]: unknown setting\(s\) windw_s"):
        analyze_log(exp1_ideal, s)


def test_per_joint_values_must_match_the_robot(exp1_ideal: Path) -> None:
    with pytest.raises(UsageError, match="3 values given but the robot has 2 joints"):
        analyze_log(exp1_ideal, Settings(K=(1.0, 2.0, 3.0), quiet=True))


def test_explicit_truth_must_exist(exp1_ideal: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="--truth"):
        analyze_log(exp1_ideal, Settings(truth=str(tmp_path / "missing.json"), quiet=True))


def test_start_and_end_select_a_window(exp1_ideal: Path) -> None:
    res = analyze_log(exp1_ideal, Settings(scheme=("nominal",), start=1.0, end=3.5, quiet=True))
    t = res.signals.t_s
    assert t[-1] - t[0] == pytest.approx(2.5, abs=0.002)
    assert res.effective["signals"]["start_s"] == 1.0
    # the residual restarts at r(0) = 0 at the window's first sample, as in (4)
    assert res.outcomes[0].result.r[0] == pytest.approx([0.0, 0.0])


def test_gamma_takes_one_value(exp1_ideal: Path) -> None:
    with pytest.raises(UsageError, match="--gamma takes one value"):
        analyze_log(exp1_ideal, Settings(gamma=(0.01, 0.02), quiet=True))
    res = analyze_log(exp1_ideal, Settings(scheme=("adaptive",), gamma=(0.0,), quiet=True))
    # Γ = 0: (9)/(12) leave the estimates at θ̂(0)
    for name, values in res.outcomes[0].result.theta.items():
        assert np.all(values == res.outcomes[0].result.theta0[name])


def test_schemes_run_together_give_what_each_gives_alone(exp1_ideal: Path) -> None:
    # with several schemes the observers run in a worker thread beside detection
    together = analyze_log(exp1_ideal, Settings(scheme=SCHEMES, quiet=True))
    for outcome in together.outcomes:
        (alone,) = analyze_log(exp1_ideal, Settings(scheme=(outcome.scheme,), quiet=True)).outcomes
        np.testing.assert_array_equal(outcome.result.r, alone.result.r)
        assert outcome.detection.events == alone.detection.events


class _Meter:
    def __init__(self) -> None:
        self.done = 0.0

    def update(self, advance: float = 1.0) -> None:
        self.done += advance


def _blocks(
    log: list[str], blocks: int = 50, first: int | None = None
) -> Callable[[str, ProgressLike], str]:
    def run(scheme: str, bar: ProgressLike) -> str:
        for _ in range(first if first is not None and scheme == SCHEMES[0] else blocks):
            time.sleep(0.002)
            bar.update(1.0)
        log.append(scheme)
        return scheme.upper()

    return run


def test_residuals_come_in_scheme_order_and_only_the_worker_advances_the_bar() -> None:
    log: list[str] = []
    bar = _Meter()
    got = list(residuals_in_turn(_blocks(log), SCHEMES, bar))  # type: ignore[arg-type]
    assert got == [s.upper() for s in SCHEMES]
    assert log == list(SCHEMES)
    assert bar.done == 50 * len(SCHEMES)


def test_a_caller_that_stops_stops_the_observers_at_their_next_block() -> None:
    log: list[str] = []
    bar = _Meter()
    run = _blocks(log, blocks=2000, first=5)  # the second scheme's run would take 4 s
    turns = residuals_in_turn(run, SCHEMES, bar)  # type: ignore[arg-type]
    assert next(turns) == SCHEMES[0].upper()
    turns.close()  # as an error or Ctrl-C in detection does
    assert log == [SCHEMES[0]]  # the second stopped within a block, the third never ran
    assert bar.done < 5 + 2000


def test_the_observers_run_one_scheme_ahead_of_the_caller_and_no_further() -> None:
    started: list[str] = []

    def run(scheme: str, bar: ProgressLike) -> str:
        started.append(scheme)
        return scheme

    turns = residuals_in_turn(run, SCHEMES, _Meter())  # type: ignore[arg-type]
    assert next(turns) == SCHEMES[0]
    time.sleep(0.2)  # the worker has long finished the second scheme by now
    assert started == list(SCHEMES[:2])  # the third waits for the caller to take the second
    assert next(turns) == SCHEMES[1]
    assert list(turns) == [SCHEMES[2]]
    assert started == list(SCHEMES)


def test_an_observer_error_is_raised_at_its_schemes_turn() -> None:
    def run(scheme: str, bar: ProgressLike) -> str:
        if scheme == SCHEMES[1]:
            raise UsageError(f"{scheme}: bad settings")
        return scheme

    turns = residuals_in_turn(run, SCHEMES, _Meter())  # type: ignore[arg-type]
    assert next(turns) == SCHEMES[0]  # the first scheme's result is still delivered
    with pytest.raises(UsageError, match=f"{SCHEMES[1]}: bad settings"):
        next(turns)


def test_an_error_in_detection_stops_the_observers_thread(
    exp1_ideal: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import threading

    import fdi_replay.detect as det

    def failing(*args: object, **kwargs: object) -> None:
        raise UsageError("detection failed")

    monkeypatch.setattr(det, "detect", failing)
    with pytest.raises(UsageError, match="detection failed") as info:
        analyze_log(exp1_ideal, Settings(scheme=SCHEMES, quiet=True))
    # the traceback (kept here) holds the pipeline's frame, yet its thread is gone
    assert info.traceback
    assert not [t for t in threading.enumerate() if t.name.startswith("observers")]


def test_without_series_the_same_answers_and_each_schemes_arrays_are_let_go(
    exp1_ideal: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``keep_series=False`` gives the events, mismatch, metrics and events.json of a full
    run, and when a scheme is detected no array of the schemes before it is still held
    (residuals, estimates, filtered residual, thresholds; the observers' thread keeps none
    either); what draws them says why it cannot."""
    import gc
    import weakref

    import fdi_replay.detect as det_mod
    from fdi_replay.report import export_timeseries, write_reports
    from fdi_replay.report.events_json import events_document

    detect = det_mod.detect
    done: list[weakref.ref[np.ndarray]] = []  # the arrays of the schemes detected so far
    alive: list[int] = []  # how many of them are held when the next scheme's detection starts

    def detected(result: object, *args: object, **kwargs: object) -> object:
        gc.collect()
        alive.append(sum(ref() is not None for ref in done))
        out = detect(result, *args, **kwargs)  # type: ignore[arg-type]
        res_arrays = [result.r, *result.theta.values()]  # type: ignore[attr-defined]
        own = [out.r_filtered, out.threshold_fault, out.threshold_warning]
        done.extend(weakref.ref(x) for x in res_arrays + own)
        return out

    monkeypatch.setattr(det_mod, "detect", detected)
    settings = Settings(scheme=SCHEMES, quiet=True)
    full = analyze_log(exp1_ideal, settings)
    assert alive[0] == 0 and alive[1] > 0 and alive[2] > alive[1]  # a full result holds them
    done.clear()
    alive.clear()
    lean = analyze_log(exp1_ideal, settings, keep_series=False)
    assert alive == [0, 0, 0]
    gc.collect()
    assert [ref for ref in done if ref() is not None] == []
    for a, b in zip(lean.outcomes, full.outcomes, strict=True):
        assert [e.to_dict() for e in a.detection.events] == [
            e.to_dict() for e in b.detection.events
        ]
        assert a.detection.mismatch == b.detection.mismatch
        assert a.metrics == b.metrics
        assert a.result.r.shape == (0, 2) and a.detection.threshold_fault is None
    assert events_document(lean.report_input()) == events_document(full.report_input())
    assert any(o.detection.events for o in lean.outcomes)
    write_reports(lean.report_input(), tmp_path, ("json",))
    assert (tmp_path / f"{exp1_ideal.stem}.events.json").is_file()
    for draw in (
        lambda: write_reports(lean.report_input(), tmp_path, ("html", "json")),
        lambda: export_timeseries(lean.report_input(), tmp_path / "x.csv"),
    ):
        with pytest.raises(UsageError, match="keep_series=False"):
            draw()
    assert not (tmp_path / f"{exp1_ideal.stem}.html").exists()


def test_the_html_drawn_during_the_analysis_is_the_page_of_a_full_run(
    exp1_ideal: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``draw_html=True`` (what the CLI and the batch pass for an HTML report): each
    scheme's arrays go once its part of the page is drawn (its estimates θ̂ before its
    detection starts, which does not read them), and the page is the same, byte for
    byte, as the one drawn from a full result; the PNG figures and the exports, which
    need the arrays themselves, say why they cannot be made."""
    import gc
    import weakref

    import fdi_replay.detect as det_mod
    import fdi_replay.observers as obs_mod
    from fdi_replay.report import export_timeseries, write_reports

    detect, run_observer = det_mod.detect, obs_mod.run_observer
    done: list[weakref.ref[np.ndarray]] = []
    alive: list[int] = []
    estimates: dict[str, list[weakref.ref[np.ndarray]]] = {}
    estimates_alive: list[int] = []

    def observed(*args: object, **kwargs: object) -> object:
        result = run_observer(*args, **kwargs)  # type: ignore[arg-type]
        estimates[result.scheme] = [weakref.ref(x) for x in result.theta.values()]
        return result

    def detected(result: object, *args: object, **kwargs: object) -> object:
        gc.collect()
        alive.append(sum(ref() is not None for ref in done))
        own = estimates[result.scheme]  # type: ignore[attr-defined]
        estimates_alive.append(sum(ref() is not None for ref in own) if own else -1)
        out = detect(result, *args, **kwargs)  # type: ignore[arg-type]
        arrays = [result.r, *result.theta.values(), out.r_filtered, out.threshold_fault]  # type: ignore[attr-defined]
        done.extend(weakref.ref(x) for x in arrays)
        return out

    settings = Settings(scheme=SCHEMES, quiet=True)
    full = analyze_log(exp1_ideal, settings)
    monkeypatch.setattr(det_mod, "detect", detected)
    monkeypatch.setattr(obs_mod, "run_observer", observed)
    drawn = analyze_log(exp1_ideal, settings, keep_series=False, draw_html=True)
    assert alive == [0, 0, 0]
    # nominal has no estimates; the others' are drawn and gone when detection starts
    assert estimates_alive == [-1, 0, 0]
    gc.collect()
    assert [ref for ref in done if ref() is not None] == []
    assert sorted(drawn.drawn) == sorted(SCHEMES)
    assert all(o.result.r.shape == (0, 2) for o in drawn.outcomes)
    pages = []
    for result, folder in ((full, tmp_path / "full"), (drawn, tmp_path / "drawn")):
        write_reports(result.report_input(), folder, ("html", "json"), command="x")
        pages.append(
            [(folder / f"{exp1_ideal.stem}{ext}").read_bytes() for ext in (".html", ".events.json")]
        )
    assert pages[0] == pages[1]
    assert b"fig-closeups-adapt-detect" in pages[1][0]  # the drawings are on the page
    for draw in (
        lambda: write_reports(drawn.report_input(), tmp_path / "png", ("html", "png")),
        lambda: export_timeseries(drawn.report_input(), tmp_path / "x.csv"),
    ):
        with pytest.raises(UsageError, match="keep_series=False"):
            draw()
    assert not (tmp_path / "png").exists()


@pytest.mark.parametrize(
    ("formats", "export", "expected"),
    [
        (("json",), False, (False, False)),
        (("html",), False, (False, True)),
        (("html", "json"), False, (False, True)),
        (("html", "png"), False, (True, False)),
        (("png",), False, (True, False)),
        (("json",), True, (True, False)),
        ((), False, (False, False)),
    ],
)
def test_series_are_kept_only_for_what_draws_them_whole(
    formats: tuple[str, ...], export: bool, expected: tuple[bool, bool]
) -> None:
    from fdi_replay.report import series_options

    assert series_options(formats, export=export) == expected
