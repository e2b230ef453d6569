"""A long log analysed in pieces (fdi_replay/pieces.py): window reads, the plan, the
events against the whole-log analysis and the truth, the thinned series, the CLI."""

from __future__ import annotations

import dataclasses
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fdi_replay import pieces
from fdi_replay.config import Settings
from fdi_replay.io import SignalOptions, load_signals
from fdi_replay.io.mcap_format import McapReader
from fdi_replay.io.open import open_log
from fdi_replay.io.ros1 import Ros1Reader
from fdi_replay.pieces import Piece, pieces_for, plan_pieces, thin_indices
from fdi_replay.pipeline import AnalysisResult, analyze_log

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
SCHEMES = ("nominal", "adaptive", "adapt-detect")
#: the log analysed whole, and in pieces
Pair = tuple[AnalysisResult, AnalysisResult]


@pytest.fixture(scope="module")
def long_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bundled ``long`` scenario's first 200 s: a bias on joint1 at 60–62 s and a
    partial loss at 150–152 s."""
    from fdi_replay.sim import simulate
    from fdi_replay.sim.output import write_sim_log

    folder = tmp_path_factory.mktemp("long")
    log, _ = write_sim_log(simulate("long", duration_s=200.0, seed=5), folder / "long.mcap")
    return log


# -- the plan ------------------------------------------------------------------------


def test_plan_covers_the_log_in_equal_pieces_read_with_their_warm_up() -> None:
    start, end, piece, warm = 1_000, 1_000 + 10_000, 3_000, 500
    plan = plan_pieces(start, end, piece, warm)
    assert len(plan) == 4  # ceil(10 000 / 3 000)
    assert plan[0].core_lo_ns == start and plan[-1].core_hi_ns == end + 1
    for a, b in itertools.pairwise(plan):
        assert a.core_hi_ns == b.core_lo_ns  # no gap, no overlap of the cores
    for p in plan:
        assert 0 < p.core_hi_ns - p.core_lo_ns <= piece
        assert p.lo_ns == max(start, p.core_lo_ns - warm)
        assert p.hi_ns == min(end + 1, p.core_hi_ns + warm)


def test_short_logs_tables_and_piece_zero_are_analysed_whole(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    log = SAMPLES / "experiment1.mcap"  # 6 s
    assert pieces_for(log, Settings(), 2) == []  # auto: far below a piece
    assert pieces_for(log, Settings(piece=0.0), 2) == []
    assert len(pieces_for(log, Settings(piece=2.0), 2)) == 3  # 6.001 s in 2-s pieces
    # auto: more than WHOLE_BYTES by the estimate → pieces of PIECE_JOINT_SAMPLES each
    monkeypatch.setattr(pieces, "_SMALL_BYTES", 0)
    need = pieces.whole_bytes(12_000, 1)  # 6 s of 2 joints at 1 kHz, one scheme
    monkeypatch.setattr(pieces, "WHOLE_BYTES", need)
    monkeypatch.setattr(pieces, "PIECE_JOINT_SAMPLES", 2_000)  # 1 s of 2 joints at 1 kHz
    assert pieces_for(log, Settings(), 2) == []
    assert len(pieces_for(log, Settings(scheme=("nominal", "adaptive")), 2)) == 6
    monkeypatch.setattr(pieces, "WHOLE_BYTES", need - 1)
    auto = pieces_for(log, Settings(), 2)
    assert len(auto) == 6
    assert all(p.core_hi_ns - p.core_lo_ns <= 1_000_000_001 for p in auto)
    csv = next(SAMPLES.glob("*.csv"), None)
    if csv is not None:
        assert pieces_for(csv, Settings(piece=1.0), 2) == []


# -- window reads --------------------------------------------------------------------


@pytest.mark.parametrize(
    "name", ["experiment1.mcap", "experiment1_ros1.bag", "experiment1_ros2", "experiment1_ros2mcap"]
)
def test_windows_of_a_log_put_together_are_the_whole_log(name: str) -> None:
    log = SAMPLES / name
    opts = SignalOptions(time_base="log")
    whole = load_signals(log, opts)
    with open_log(log) as reader:
        t0, t1 = reader.start_ns, reader.end_ns
    assert t0 is not None and t1 is not None
    cuts = [t0, t0 + (t1 - t0) // 3, t0 + 2 * (t1 - t0) // 3, t1 + 1]
    parts = [load_signals(log, opts, window_ns=w) for w in itertools.pairwise(cuts)]
    assert np.array_equal(np.concatenate([p.t_ns for p in parts]), whole.t_ns)
    assert np.array_equal(np.concatenate([p.q for p in parts]), whole.q)
    assert np.array_equal(np.concatenate([p.u for p in parts]), whole.u)


@pytest.mark.parametrize(
    ("name", "reader"), [("experiment1.mcap", McapReader), ("experiment1_ros1.bag", Ros1Reader)]
)
def test_a_window_leaves_the_other_chunks_unread(
    name: str, reader: type[McapReader | Ros1Reader], monkeypatch: pytest.MonkeyPatch
) -> None:
    log = SAMPLES / name  # chunks over 6 s
    calls: list[int] = []
    real: Any = reader._decompress

    def counted(self: object, *args: object) -> object:
        calls.append(1)
        return real(self, *args)

    monkeypatch.setattr(reader, "_decompress", counted)
    load_signals(log)
    whole = len(calls)
    calls.clear()
    with open_log(log) as opened:
        t0 = opened.start_ns
    assert t0 is not None
    part = load_signals(log, window_ns=(t0, t0 + 1_000_000_000))
    assert part.n_samples == 1000
    assert whole >= 2 and len(calls) < whole


# -- the thinned series --------------------------------------------------------------


def test_thinned_indices_keep_every_bins_extremes_and_the_kept_samples() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=10_000)
    x[1234], x[8765] = 50.0, -50.0  # spikes a decimation must not lose
    y = np.cumsum(rng.normal(size=10_000))
    core = slice(1_000, 9_000)
    idx = thin_indices([x, y], core, 100, keep=[slice(5_000, 5_100)])
    assert idx[0] == 1_000 and idx[-1] == 8_999
    assert np.all(np.diff(idx) > 0)
    assert 8_765 in idx and 1_234 in idx
    assert set(range(5_000, 5_100)) <= set(idx.tolist())
    per_bin = -(-8_000 // 100)
    for a in range(1_000, 9_000, per_bin):
        b = min(a + per_bin, 9_000)
        inside = idx[(idx >= a) & (idx < b)]
        for col in (x, y):
            assert col[inside].max() == col[a:b].max()
            assert col[inside].min() == col[a:b].min()


# -- the analysis --------------------------------------------------------------------


@pytest.fixture(scope="module")
def whole_and_pieced(long_log: Path) -> Pair:
    """The 200-s log whole, and in 13 pieces of 15.4 s, read with 20 s of warm-up:
    the fourth cut, at 61.5 s, falls inside the 60–62 s bias."""
    mp = pytest.MonkeyPatch()
    mp.setattr(pieces, "WARM_S", 20.0)
    try:
        whole = analyze_log(long_log, Settings(scheme=SCHEMES, piece=0.0))
        cut = analyze_log(long_log, Settings(scheme=SCHEMES, piece=15.5))
    finally:
        mp.undo()
    return whole, cut


def test_pieces_find_the_true_faults_as_the_whole_log_does(whole_and_pieced: Pair) -> None:
    whole, cut = whole_and_pieced
    assert cut.signals.meta["pieces"] == 13
    for ow, oc in zip(whole.outcomes, cut.outcomes, strict=True):
        assert oc.scheme == ow.scheme
        assert ow.metrics is not None and oc.metrics is not None
        sw, sc = ow.metrics.summary, oc.metrics.summary
        assert (sc.faults, sc.detected, sc.isolated, sc.type_correct) == (
            sw.faults, sw.detected, sw.isolated, sw.type_correct,
        )  # fmt: skip
        if ow.scheme != "nominal":  # the paper's schemes: both faults, no false alarm
            assert sc.detected == sc.faults == 2 and sc.false_alarms == 0


def test_an_event_across_the_cut_is_reported_once_with_its_end(whole_and_pieced: Pair) -> None:
    whole, cut = whole_and_pieced
    for ow, oc in zip(whole.outcomes, cut.outcomes, strict=True):
        fw = [e for e in ow.fault_events if 59.5 < e.start_s < 62.5]
        fc = [e for e in oc.fault_events if 59.5 < e.start_s < 62.5]
        assert len(fc) == len(fw) >= 1
        for ew, ec in zip(fw, fc, strict=True):
            assert (ec.joint, ec.kind) == (ew.joint, ew.kind)
            # the piece starts its observers 20 s before the fault, as the whole log's
            # have long settled: the onset and the end agree to a few samples
            assert abs(ec.start_s - ew.start_s) < 0.02
            assert abs(ec.end_s - ew.end_s) < 0.05
            assert ec.start_ns - cut.signals.t_ns[0] == pytest.approx(ec.start_s * 1e9, abs=1)
        starts = [e.start_s for e in oc.detection.events]
        assert starts == sorted(starts)


def test_the_pieced_result_holds_thinned_series_the_report_draws(
    whole_and_pieced: Pair, tmp_path: Path
) -> None:
    from fdi_replay.report import write_reports

    whole, cut = whole_and_pieced
    s = cut.signals
    assert s.meta["n_samples"] == whole.signals.n_samples
    # 308 bins a piece (4 000 over 13) of 15 400 samples, each bin two samples of each
    # of 24 series at most: thinned, if not by much on so short a log
    assert s.n_samples < whole.signals.n_samples // 2
    assert np.all(np.diff(s.t_ns) > 0)
    for oc in cut.outcomes:
        assert oc.result.r.shape == (s.n_samples, 2)
        assert oc.detection.r_filtered is not None and oc.detection.threshold_fault is not None
        assert oc.detection.warning_of(0) is not None
    # the nominal residual forgets its start within a few 1/K: a piece started 20 s
    # before gives the whole log's r̄, and its thinned copy keeps the largest |r̄|
    ow, oc = whole.outcomes[0], cut.outcomes[0]
    assert ow.scheme == "nominal"
    assert ow.detection.r_filtered is not None and oc.detection.r_filtered is not None
    big = np.nanmax(np.abs(ow.detection.r_filtered), axis=0)
    assert np.allclose(np.nanmax(np.abs(oc.detection.r_filtered), axis=0), big, rtol=1e-9)
    written = write_reports(cut.report_input(), tmp_path, ["html", "json"])
    page = next(p for p in written if p.suffix == ".html").read_text(encoding="utf-8")
    assert f"{whole.signals.n_samples} samples · in 13 pieces" in page
    doc = json.loads(next(p for p in written if p.suffix == ".json").read_text(encoding="utf-8"))
    assert doc["settings"]["pieces"]["count"] == 13
    assert doc["settings"]["pieces"]["warm_up_s"] == 20.0


def test_export_of_a_pieced_log_is_refused_before_the_analysis(
    long_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from fdi_replay.cli import main

    target = tmp_path / "series.csv"
    n = len(pieces_for(long_log, Settings(piece=50.0), 2))
    code = main([str(long_log), "--piece", "50", "--export", str(target), "--quiet"])
    err = capsys.readouterr().err
    assert code != 0 and n == 4
    assert "--piece 0" in err and f"{n} pieces" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not target.exists()


def test_piece_must_be_zero_or_positive(long_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from fdi_replay.cli import main

    assert main([str(long_log), "--piece", "-5", "--quiet"]) != 0
    err = capsys.readouterr().err
    assert "--piece" in err and "Traceback" not in err


def test_plan_piece_type_is_frozen() -> None:
    p = Piece(0, 10, 2, 8)
    with pytest.raises(AttributeError):
        p.lo_ns = 3  # type: ignore[misc]


def test_a_split_bag_in_pieces_across_its_files_finds_each_files_fault(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The benchmark's day (a rosbag2 folder of MCAP files, each the same simulated
    stretch a second after the one before) at 66 s a file: a bias at 60–62 s of each."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "bench_end_to_end", Path(__file__).resolve().parents[1] / "benchmarks/bench_end_to_end.py"
    )
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "bench_end_to_end", bench)  # its dataclasses look there
    spec.loader.exec_module(bench)
    day = tmp_path / "day"
    bench.make_day(day, hours=2, hour_s=66.0)
    assert sorted(p.name for p in day.iterdir()) == ["day_0.mcap", "day_1.mcap", "metadata.yaml"]
    monkeypatch.setattr(pieces, "WARM_S", 20.0)
    result = analyze_log(day, Settings(piece=30.0))
    assert result.signals.meta["pieces"] == 5  # 133 s in 30-s pieces
    assert result.signals.meta["n_samples"] == 2 * 66_001
    (outcome,) = result.outcomes
    assert outcome.metrics is not None
    summary = outcome.metrics.summary
    assert summary.faults == summary.detected == summary.type_correct == 2
    assert summary.false_alarms == 0
    starts = sorted(e.start_s for e in outcome.fault_events)
    assert starts == pytest.approx([60.0, 60.0 + 67.0], abs=0.1)  # the second file 67 s on
    # the findings of the whole log, once each: the 1-s gap between the files (seen by
    # the piece it falls in and by its neighbours' warm-ups), the two segments it makes,
    # one sample rate; the note on the cut
    kinds = [str(f.kind) for f in result.signals.quality]
    assert kinds.count("gap") == 1 and kinds.count("rate") == 1
    (segs,) = [f for f in result.signals.quality if f.kind == "segments"]
    assert segs.count == 2 and len(result.signals.segments) == 2
    assert sum(f.message.startswith("analysed in 5 pieces") for f in result.signals.quality) == 1


def test_a_piece_read_from_inside_a_fault_reports_no_model_mismatch(
    long_log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With 16 s of warm-up, the sixth of 13 pieces is read from 60.9 s, inside the
    60–62 s bias: on its own it says joint1 is off from its start (a mismatch); in the
    log that is the bias the piece before found, not the model."""
    monkeypatch.setattr(pieces, "WARM_S", 16.0)
    settings = Settings(scheme=SCHEMES, piece=15.5)
    plan = pieces_for(long_log, settings, 2)
    sixth = plan[5]
    assert 60.0 < (sixth.lo_ns - plan[0].core_lo_ns) * 1e-9 < 62.0
    alone = analyze_log(long_log, settings, window_ns=(sixth.lo_ns, sixth.hi_ns))
    assert any(m.joint == "joint1" for o in alone.outcomes for m in o.detection.mismatch)
    cut = analyze_log(long_log, settings)
    assert all(o.detection.mismatch == [] for o in cut.outcomes)
    for o in cut.outcomes:  # the bias itself is found once, by the piece it starts in
        assert len([e for e in o.fault_events if 59.5 < e.start_s < 62.5]) >= 1


def test_a_piece_that_cannot_be_analysed_is_named_and_the_others_go_on(
    long_log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fdi_replay.errors import SignalError
    from fdi_replay.pieces import analyze_pieces

    monkeypatch.setattr(pieces, "WARM_S", 10.0)
    settings = Settings(piece=50.0)
    plan = pieces_for(long_log, settings, 2)
    assert len(plan) == 4

    def second_fails(*args: object, window_ns: tuple[int, int], **kw: object) -> AnalysisResult:
        if window_ns == (plan[1].lo_ns, plan[1].hi_ns):
            raise SignalError("only 0 usable position samples")
        return analyze_log(*args, window_ns=window_ns, **kw)  # type: ignore[arg-type]

    result = analyze_pieces(long_log, settings, plan, second_fails)
    (lost,) = [f for f in result.signals.quality if f.kind == "unanalysed"]
    assert "piece 2 (50–100 s)" in lost.message and "only 0 usable" in lost.message
    assert result.effective["pieces"]["not_analysed"] == [
        lost.message.removeprefix("not analysed: ")
    ]
    # the bias at 60–62 s was the lost piece's; the partial loss at 150–152 s is found
    (outcome,) = result.outcomes
    starts = [e.start_s for e in outcome.fault_events]
    assert not any(59 < t < 63 for t in starts) and any(149.9 < t < 152 for t in starts)
    assert outcome.metrics is not None
    assert (outcome.metrics.summary.faults, outcome.metrics.summary.detected) == (2, 1)

    def all_fail(*args: object, **kw: object) -> AnalysisResult:
        raise SignalError("only 0 usable position samples")

    with pytest.raises(SignalError):
        analyze_pieces(long_log, settings, plan, all_fail)


def test_events_held_as_columns_come_back_the_same(whole_and_pieced: Pair) -> None:
    from fdi_replay.pieces import _EventStore

    whole, _ = whole_and_pieced
    t0 = int(whole.signals.t_ns[0])
    store = _EventStore()
    events = [e for o in whole.outcomes for e in o.detection.events]
    odd = dataclasses.replace(events[0], fit={**events[0].fit, "n": 3})  # an int: held whole
    store.add([*events[:10], odd], 0.0)
    store.add(events[10:], 0.0)
    back = store.unpack(t0)
    assert len(back) == len(events) + 1
    assert back[: len(events)] == events  # every field, the fit's values bit for bit
    assert back[-1] == odd and type(back[-1].fit["n"]) is int
    # a later piece's confirmation counts from its own first sample: moved by the offset
    later = _EventStore()
    later.add(events[:1], 2.5)
    assert later.unpack(t0)[0].fit["confirm_s"] == events[0].fit["confirm_s"] + 2.5
