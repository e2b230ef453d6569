"""Alignment rules: zero-order-held commands, no invented positions, resampling, quality."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from logfixtures import JS, F64Array, write_mcap

from fdi_replay.io import SignalOptions, load_signals, open_log

T0 = 1_650_000_000_000_000_000
MS = 1_000_000


def write(tmp: Path, pos: list[JS], cmd: list[JS | F64Array]) -> Path:
    return write_mcap(tmp / "x.mcap", {"/joint_states": pos, "/joint_commands": cmd})  # type: ignore[dict-item]


def ramp_positions(n: int, step_ms: int = 1, skip: range | None = None) -> list[JS]:
    out = []
    for k in range(n):
        if skip is not None and k in skip:
            continue
        t = T0 + k * step_ms * MS
        out.append(
            JS(t, ("joint1", "joint2"), position=(2.0 * k * step_ms * 1e-3, -1.0), stamp_ns=t)
        )
    return out


def test_commands_are_zero_order_held(tmp_path: Path) -> None:
    pos = ramp_positions(100)
    # commands at 100 Hz, 0.3 ms after each 10 ms mark: value = index of the command
    cmd: list[JS | F64Array] = [
        JS(
            T0 + 10 * i * MS + 300_000,
            ("joint1", "joint2"),
            effort=(float(i), -float(i)),
            stamp_ns=T0 + 10 * i * MS + 300_000,
        )
        for i in range(10)
    ]
    sig = load_signals(write(tmp_path, pos, cmd))
    # sample k (at k ms) sees the last command at or before it: i = floor((k - 0.3) / 10)
    k = (sig.t_ns - T0) // MS
    expect = np.floor((k - 0.3) / 10.0)
    np.testing.assert_array_equal(sig.u[:, 0], expect)
    np.testing.assert_array_equal(sig.u[:, 1], -expect)
    assert k[0] == 1  # sample 0 (before the first command) dropped
    before = next(q for q in sig.quality if q.kind == "before_first_command")
    assert before.count == 1


def test_positions_never_invented_when_a_joint_is_missing(tmp_path: Path) -> None:
    pos = ramp_positions(50)
    pos[20] = JS(pos[20].log_ns, ("joint1",), position=(0.04,), stamp_ns=pos[20].stamp_ns)
    cmd: list[JS | F64Array] = [
        JS(p.log_ns, ("joint1", "joint2"), effort=(0.0, 0.0), stamp_ns=p.stamp_ns) for p in pos
    ]
    sig = load_signals(write(tmp_path, pos, cmd))
    assert T0 + 20 * MS not in set(sig.t_ns.tolist())
    miss = next(q for q in sig.quality if q.kind == "joint_missing")
    assert miss.count == 1 and "joint2" in miss.message


def test_uniform_grid_interpolates_only_between_close_samples(tmp_path: Path) -> None:
    pos = ramp_positions(200, step_ms=2, skip=range(50, 60))  # 500 Hz, 20 ms hole
    cmd: list[JS | F64Array] = [
        JS(T0 + i * MS, ("joint1", "joint2"), effort=(1.0, 2.0), stamp_ns=T0 + i * MS)
        for i in range(400)
    ]
    sig = load_signals(write(tmp_path, pos, cmd), SignalOptions(rate_hz=1000.0))
    t_ms = (sig.t_ns - T0) / MS
    np.testing.assert_allclose(np.diff(t_ms)[np.diff(t_ms) < 1.5], 1.0)
    # linear positions are reproduced exactly (to rounding) at grid points between samples
    np.testing.assert_allclose(sig.q[:, 0], 2.0 * t_ms * 1e-3, rtol=0, atol=1e-12)
    # nothing inside the hole (samples 98 ms .. 120 ms apart)
    assert not ((t_ms > 98) & (t_ms < 120)).any()
    assert any(q.kind == "resample" for q in sig.quality)


def test_rate_and_jitter_reported(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    times = T0 + np.cumsum(rng.integers(900_000, 1_100_001, 300))
    pos = [JS(int(t), ("joint1", "joint2"), position=(0.0, 0.0), stamp_ns=int(t)) for t in times]
    cmd: list[JS | F64Array] = [
        JS(int(times[0]) - MS, ("joint1", "joint2"), effort=(0.0, 0.0), stamp_ns=int(times[0]) - MS)
    ]
    sig = load_signals(write(tmp_path, pos, cmd), SignalOptions(max_gap_s=1.0))
    dt = np.diff(times)
    rate = next(q for q in sig.quality if q.kind == "rate")
    assert f"{1e9 / np.median(dt):.2f} Hz" in rate.message
    assert f"{np.std(dt) * 1e-6:.3f} ms" in rate.message
    assert sig.meta["jitter_s"] == pytest.approx(np.std(dt) * 1e-9)


def test_meta_has_the_keys_the_report_needs(tmp_path: Path) -> None:
    pos = ramp_positions(20)
    cmd: list[JS | F64Array] = [
        JS(p.log_ns, ("joint1", "joint2"), effort=(0.0, 0.0), stamp_ns=p.stamp_ns) for p in pos
    ]
    path = write(tmp_path, pos, cmd)
    sig = load_signals(path)
    for key in (
        "path",
        "format",
        "position_topic",
        "command_topic",
        "duration_s",
        "rate_hz",
        "start_ns",
        "end_ns",
        "topics",
    ):
        assert key in sig.meta
    assert sig.meta["duration_s"] == pytest.approx(0.019)
    assert {t["name"] for t in sig.meta["topics"]} == {"/joint_states", "/joint_commands"}  # type: ignore[attr-defined]


def test_layout_change_keeps_the_fast_path(tmp_path: Path) -> None:
    pos = ramp_positions(100)
    for k in range(60, 100):  # a third joint appears mid-log
        p = pos[k]
        pos[k] = JS(
            p.log_ns, (*p.names, "gripper"), position=(*p.position, 0.5), stamp_ns=p.stamp_ns
        )
    cmd: list[JS | F64Array] = [
        JS(p.log_ns, ("joint1", "joint2"), effort=(0.0, 0.0), stamp_ns=p.stamp_ns) for p in pos
    ]
    path = write(tmp_path, pos, cmd)
    with open_log(path) as r:
        a = r.load_joint_states(["/joint_states"])["/joint_states"]
    assert a.n_layouts == 2 and a.n_generic == 0 and a.n == 100
    assert np.isnan(a.values["position"][:60, 2]).all()
    np.testing.assert_array_equal(a.values["position"][60:, 2], 0.5)


def test_slow_command_stream_is_held_between_its_samples(tmp_path: Path) -> None:
    pos = ramp_positions(400)
    # commands at 10 Hz (100 ms apart) — slower than the 50 ms gap limit
    cmd: list[JS | F64Array] = [
        JS(
            T0 + 100 * i * MS,
            ("joint1", "joint2"),
            effort=(float(i), 0.0),
            stamp_ns=T0 + 100 * i * MS,
        )
        for i in range(4)
    ]
    sig = load_signals(write(tmp_path, pos, cmd))
    # held up to twice the command period after the last command (300 ms + 200 ms > 399 ms)
    assert sig.n_samples == 400
    np.testing.assert_array_equal(sig.u[:, 0], ((sig.t_ns - T0) // (100 * MS)).astype(float))


def test_quality_finding_as_dict(tmp_path: Path) -> None:
    pos = ramp_positions(20, skip=range(5, 8))
    cmd: list[JS | F64Array] = [
        JS(T0 + i * MS, ("joint1", "joint2"), effort=(0.0, 0.0), stamp_ns=T0 + i * MS)
        for i in range(20)
    ]
    sig = load_signals(write(tmp_path, pos, cmd))
    gap = next(q for q in sig.quality if q.kind == "gap").as_dict()
    assert gap["start_s"] == pytest.approx(0.004) and gap["end_s"] == pytest.approx(0.008)


def test_header_clock_differs_from_log_clock_of_commands(tmp_path: Path) -> None:
    # positions stamped with a simulation clock starting at 0; Float64MultiArray has no header
    pos = [
        JS(
            T0 + k * MS,
            ("joint1", "joint2"),
            position=(0.001 * k, 0.0),
            stamp_ns=5 * 10**9 + k * MS,
        )
        for k in range(100)
    ]
    cmd: list[JS | F64Array] = [F64Array(T0 + k * MS, (float(k), 0.0)) for k in range(100)]
    sig = load_signals(write(tmp_path, pos, cmd))
    assert sig.n_samples == 100
    np.testing.assert_array_equal(sig.u[:, 0], np.arange(100.0))
    assert any(q.kind == "time_base" and "log time for positions" in q.message for q in sig.quality)


def test_rows_all_is_numpys_all_along_each_row() -> None:
    from fdi_replay.io.align import _rows_all

    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 7):
        for p_true in (0.5, 0.95, 1.0):
            a = rng.random((1000, n)) < p_true
            got = _rows_all(a)
            assert got.dtype == bool and got.shape == (1000,)
            assert np.array_equal(got, a.all(axis=1))
    a = np.ones((5, 3), bool)
    _rows_all(a)[:] = False
    assert a.all()  # its own array: the input is not written through


def test_a_stream_stamped_with_the_positions_holds_each_sample_its_own() -> None:
    from fdi_replay.io.align import _hold

    t = T0 + np.cumsum(np.random.default_rng(4).integers(1, 5, 500)) * MS
    idx, before, stale = _hold(t.copy(), t, 10 * MS)  # equal times, another array
    assert idx is None and not before.any() and not stale.any()
    # what the general hold gives for them
    ref = np.searchsorted(t, t, side="right") - 1
    assert np.array_equal(ref, np.arange(t.shape[0]))
    # one stamp apart: the general hold, the sample before held
    shifted = t.copy()
    shifted[7] += 1
    idx, before, stale = _hold(shifted, t, 10 * MS)
    assert idx is not None and idx[7] == 6 and np.array_equal(np.delete(idx, 7), np.delete(ref, 7))


@pytest.mark.parametrize("with_idx", [False, True])
def test_columns_filled_by_blocks_equal_the_column_copies(with_idx: bool) -> None:
    from fdi_replay.io.align import _FILL_ROWS, _fill_columns

    rng = np.random.default_rng(int(with_idx))
    n = 2 * _FILL_ROWS + 123  # three blocks, the last a short one
    src = rng.normal(size=(n + 40, 5))
    idx = np.sort(rng.integers(0, n + 40, n)) if with_idx else None
    u = np.full((n, 6), np.nan)
    _fill_columns(u, 1, [src[:n, k] if idx is None else src[:, k] for k in range(5)], idx)
    want = src[:n] if idx is None else src[idx]
    assert np.isnan(u[:, 0]).all()  # the columns before j0 untouched
    np.testing.assert_array_equal(u[:, 1:], want)


def test_commands_of_joints_apart_in_time_are_held_on_their_own(tmp_path: Path) -> None:
    # joint2's command NaN now and then: its stream loses those samples (and so its
    # times), so the joints are held in two runs, each the last finite command
    pos = ramp_positions(60)
    cmd: list[JS | F64Array] = [
        JS(p.log_ns, ("joint1", "joint2"),
           effort=(float(k), float("nan") if k % 7 == 3 else -float(k)), stamp_ns=p.stamp_ns)
        for k, p in enumerate(pos)
    ]  # fmt: skip
    sig = load_signals(write(tmp_path, pos, cmd))
    k = (sig.t_ns - T0) // MS
    np.testing.assert_array_equal(sig.u[:, 0], k)
    np.testing.assert_array_equal(sig.u[:, 1], -np.where(k % 7 == 3, k - 1, k))
    nan = [q for q in sig.quality if q.kind == "nan"]
    assert nan and "joint2" in nan[0].message
