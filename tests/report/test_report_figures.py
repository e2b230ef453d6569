"""Figures: min/max decimation keeps the envelope; long logs stay light; odd names draw."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from fdi_replay.report.decimate import (
    finite_range,
    minmax_decimate,
    minmax_indices,
    minmax_indices_columns,
    minmax_indices_numpy,
)
from fdi_replay.report.figures import PIXELS, fig_positions, figure_png
from fdi_replay.report.render import render_figures
from fdi_replay.report.scheme_figures import fig_event_zooms, fig_parameters, fig_residuals
from fdi_replay.report.synthetic import synthetic_input


def test_short_series_is_kept_whole() -> None:
    y = np.arange(10.0)
    assert np.array_equal(minmax_indices(y, 5), np.arange(10))


def test_single_spike_survives_decimation() -> None:
    y = np.zeros(1_000_000)
    y[123_457] = 5.0
    y[777_777] = -3.0
    t, yy = minmax_decimate(np.arange(y.size) * 1e-3, y, 1000)
    assert yy.size <= 2000
    assert yy.max() == 5.0 and yy.min() == -3.0
    assert t[np.argmax(yy)] == pytest.approx(123.457)
    assert np.all(np.diff(t) > 0)


@functools.cache
def _minmax_cases() -> list[tuple[np.ndarray, int]]:
    """Series and widths around every edge of the binning (1 sample, 1 bin, sizes at and
    either side of 2 × width, bins that do not divide the size), with ties (few distinct
    values), constant runs, ±1e6 extremes and random values."""
    rng = np.random.default_rng(20261217)
    cases: list[tuple[np.ndarray, int]] = []
    for width in (1, 2, 7, 400):
        for n in sorted({1, 2, 3, 2 * width - 1, 2 * width, 2 * width + 1, 3 * width + 2, 3000}):
            cases.append((rng.uniform(-1e6, 1e6, n), width))
            cases.append((rng.integers(-2, 3, n).astype(np.float64), width))  # ties
    cases.append((np.zeros(1000), 13))
    cases.append((np.r_[np.full(500, 1e6), np.full(500, -1e6)], 3))
    for _ in range(30):
        n, width = int(rng.integers(1, 3001)), int(rng.integers(1, 401))
        cases.append((rng.standard_normal(n) * 10.0 ** rng.integers(-3, 7), width))
    return cases


@pytest.mark.parametrize("k", range(len(_minmax_cases())))
def test_each_bin_keeps_its_min_and_max(k: int) -> None:
    y, width = _minmax_cases()[k]
    idx = minmax_indices(y, width)
    assert np.all(np.diff(idx) > 0)
    assert idx.size <= max(2 * width, y.size)
    assert y[idx].max() == y.max() and y[idx].min() == y.min()
    if y.size > 2 * width:
        per_bin = -(-y.size // width)
        for start in range(0, y.size, per_bin):
            chunk = y[start : start + per_bin]
            inside = y[idx[(idx >= start) & (idx < start + per_bin)]]
            assert inside.max() == chunk.max() and inside.min() == chunk.min()


@pytest.mark.parametrize("k", range(len(_minmax_cases())))
def test_compiled_decimation_picks_numpys_indices(k: int) -> None:
    y, width = _minmax_cases()[k]
    assert np.array_equal(minmax_indices(y, width), minmax_indices_numpy(y, width))


def test_compiled_decimation_with_nan_inf_and_strided_columns() -> None:
    """NaN counts as +∞ for a bin's minimum and −∞ for its maximum (all-NaN bins keep one
    index, so gaps stay gaps); ±∞ and ties take the first; a column of a 2-D array (a
    strided view) gives what its contiguous copy gives."""
    rng = np.random.default_rng(7)
    special = np.array([np.nan, np.inf, -np.inf, 0.0, 1.0, -1.0])
    for trial in range(200):
        n, width = int(rng.integers(3, 400)), int(rng.integers(1, 60))
        y = rng.choice(special, n) if trial % 2 else rng.standard_normal(n)
        y[rng.random(n) < 0.3] = np.nan
        if trial % 5 == 0:
            y[: n // 2] = np.nan  # whole bins of NaN
        table = np.column_stack([rng.standard_normal(n), y, rng.standard_normal(n)])
        expect = minmax_indices_numpy(y.copy(), width)
        assert np.array_equal(minmax_indices(y, width), expect), (trial, n, width)
        assert np.array_equal(minmax_indices(table[:, 1], width), expect), (trial, n, width)


def test_every_columns_decimation_at_once_is_each_columns_own() -> None:
    """The bin-by-bin pass over all columns of a C-ordered (N, n) array gives each
    column the indices of the NumPy reference, with NaN, ±∞, ties, whole NaN bins and
    short last bins; other layouts and short series too."""
    rng = np.random.default_rng(8)
    special = np.array([np.nan, np.inf, -np.inf, 0.0, 1.0, -1.0])
    for trial in range(120):
        n, width, c = int(rng.integers(1, 900)), int(rng.integers(1, 80)), int(rng.integers(1, 8))
        table = rng.standard_normal((n, c)) * 10.0 ** rng.integers(-3, 7)
        if trial % 2:
            mask = rng.random((n, c)) < 0.4
            table[mask] = rng.choice(special, int(mask.sum()))
        if trial % 3 == 0:
            table[: n // 2, c // 2] = np.nan  # whole bins of NaN in one column
        if trial % 4 == 0:
            table = np.round(table)  # ties
        for y in (table, np.asfortranarray(table), table[:, ::-1]):
            got = minmax_indices_columns(y, width)
            assert len(got) == c
            for j in range(c):
                expect = minmax_indices_numpy(np.ascontiguousarray(y[:, j]), width)
                assert np.array_equal(got[j], expect), (trial, n, width, j)


def test_finite_range_ignores_nan_and_inf() -> None:
    rng = np.random.default_rng(11)
    for _ in range(100):
        y = rng.standard_normal(int(rng.integers(1, 50)))
        y[rng.random(y.size) < 0.4] = rng.choice([np.nan, np.inf, -np.inf])
        fin = y[np.isfinite(y)]
        expect = (fin.min(), fin.max()) if fin.size else None
        assert finite_range(y) == expect
        assert finite_range(np.column_stack([y, y])[:, 1]) == expect  # a strided column
    assert finite_range(np.empty(0)) is None


def _points(fig) -> int:  # type: ignore[no-untyped-def]
    return max(len(line.get_xdata()) for ax in fig.axes for line in ax.get_lines())


def test_long_log_figures_are_decimated() -> None:
    data = synthetic_input(duration_s=200.0, rate_hz=1000.0)  # 200 001 samples
    o = data.outcomes[0]
    for fig in (fig_positions(data), fig_residuals(data, o), fig_parameters(data, o)):
        assert fig is not None
        # min and max per pixel column, one NaN separator per segment at most
        assert _points(fig) <= 2 * PIXELS + 2


def test_residual_figure_has_one_axes_per_joint_and_thresholds() -> None:
    data = synthetic_input()
    fig = fig_residuals(data, data.outcomes[0])
    assert len(fig.axes) == 2
    labels = {line.get_label() for line in fig.axes[0].get_lines()}
    assert {"r1", "fault threshold", "warning threshold"} <= labels
    # the shaded true-fault interval of joint1 is [3, 4] s
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "true fault" in legend and "detected: fault" in legend


def test_mathtext_and_control_characters_in_names_do_not_break_rendering() -> None:
    data = synthetic_input(joints=("j$\\alpha_{$", "j\x00\n2"))
    figs = render_figures(data)
    assert set(figs) >= {"positions", "torques", "velocities", "residuals-adapt-detect"}
    for _caption, png in figs.values():
        assert png[:4] == b"\x89PNG"


def test_png_size_matches_width() -> None:
    import struct

    png = figure_png(fig_positions(synthetic_input(duration_s=1.0)))
    width, _height = struct.unpack(">II", png[16:24])
    assert abs(width - PIXELS) <= 2


def test_gaps_between_segments_are_not_bridged() -> None:
    from fdi_replay.report.figures import trace as _trace

    t = np.arange(100, dtype=np.float64)
    y = np.sin(t)
    tt, yy = _trace(t, y, [(0, 40), (60, 100)])
    gap = np.flatnonzero(np.isnan(yy))
    assert gap.size == 1 and np.isnan(tt[gap[0]])
    assert tt[gap[0] - 1] == 39 and tt[gap[0] + 1] == 60


def test_every_time_figure_has_the_logs_range_and_the_same_plot_area() -> None:
    from fdi_replay.report.figures import (
        fig_timeline,
        fig_torques,
        fig_velocities,
    )

    data = synthetic_input()
    o = data.outcomes[0]
    figs = [
        fig_timeline(data),
        fig_residuals(data, o),
        fig_positions(data),
        fig_torques(data),
        fig_velocities(data),
        fig_parameters(data, o),
    ]
    lefts, rights = set(), set()
    for fig in figs:
        assert fig is not None
        fig.canvas.draw()
        for ax in fig.axes:
            assert ax.get_xlim() == pytest.approx((0.0, 6.0))
            box = ax.get_window_extent()
            lefts.add(round(box.x0))
            rights.add(round(box.x1))
    # the time axes line up down the page: the same pixels on every figure
    assert len(lefts) == 1 and len(rights) == 1


@pytest.mark.slow
def test_many_joints_get_small_multiples_untruncated_legends_and_no_layout_warning() -> None:
    import warnings

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from fdi_replay.report.render import figure_plan
    from fdi_replay.report.synthetic import many_joint_input

    data = many_joint_input(7, name="panda_joint_with_a_long_name_", n_params=12)
    scheme = data.outcomes[0].scheme
    drawn = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. "constrained_layout not applied"
        for name, _caption, build in figure_plan(data):  # every figure, drawn once
            f = build()
            if f is not None:
                FigureCanvasAgg(f).draw()
                drawn[name] = f
    assert len(drawn) >= 7
    fig, res = drawn["positions"], drawn["residuals-" + scheme]
    par = drawn["parameters-" + scheme]
    assert len(fig.axes) == 7 and len(res.axes) == 7
    for f in (fig, res, par):
        renderer = f.canvas.get_renderer()  # type: ignore[attr-defined]
        width = f.get_figwidth() * f.dpi
        for ax in f.axes:
            legend = ax.get_legend()
            if legend is not None:
                assert legend.get_window_extent(renderer).x1 <= width + 1
                for text in legend.get_texts():
                    assert "…" not in text.get_text() and "..." not in text.get_text()
        titles = [ax.get_title(loc="left") for ax in f.axes]
        assert any("panda_joint_with_a_long_name_7" in t for t in titles) or f is par
    # each panel's title sits below the panel above it (no overlap with its axes)
    renderer = res.canvas.get_renderer()  # type: ignore[attr-defined]
    for upper, lower in zip(res.axes[:-1], res.axes[1:], strict=True):
        title = lower._left_title
        assert title.get_window_extent(renderer).y1 < upper.get_window_extent(renderer).y0


def test_colours_are_distinct_where_they_must_not_be_confused() -> None:
    from fdi_replay.report.style import (
        COLORS,
        FAULT_COLOR,
        STYLES,
        TRUE_COLOR,
        WARN_COLOR,
        series_style,
    )

    assert len({FAULT_COLOR, WARN_COLOR, TRUE_COLOR}) == 3

    # warning (orange) and true fault (grey): different hue families entirely
    def rgb(c: str) -> tuple[int, int, int]:
        return int(c[1:3], 16), int(c[3:5], 16), int(c[5:7], 16)

    r, g, b = rgb(TRUE_COLOR)
    assert max(r, g, b) - min(r, g, b) < 10  # grey
    styles = [series_style(k) for k in range(len(COLORS) * len(STYLES))]
    assert len(set(styles)) == len(styles)  # no two parameter series alike


def test_raw_band_is_faint_and_the_filtered_residual_prominent() -> None:
    data = synthetic_input()
    det = data.outcomes[0].detection
    det.r_filtered = data.outcomes[0].result.r * 0.9
    fig = fig_residuals(data, data.outcomes[0])
    ax = fig.axes[0]
    band = [c for c in ax.collections if c.get_label() == "raw r (min/max)"]
    line = [ln for ln in ax.get_lines() if ln.get_label() == "filtered r (thresholded)"]
    assert band and line
    assert band[0].get_alpha() is not None and band[0].get_alpha() <= 0.15
    assert line[0].get_linewidth() >= 1.3


def test_close_ups_scale_to_their_window_and_draw_raw_r_as_a_band() -> None:
    """A close-up's y range is set by what it shows: the filtered residual and the fault
    threshold in its window, not a threshold elsewhere in the log (wide at the start
    while adaptive estimates settle); raw r is the faint min/max band there too."""
    data = synthetic_input()
    o = data.outcomes[0]
    det = o.detection
    det.r_filtered = o.result.r * 0.9
    assert det.threshold_fault is not None
    det.threshold_fault = det.threshold_fault.copy()
    det.threshold_fault[:500] = 5.0  # the first half second, far from the 3–4 s fault
    fig = fig_event_zooms(data, o)
    assert fig is not None
    ax = fig.axes[0]
    event = o.fault_events[0]
    t = o.result.t_s
    shown = (t >= event.start_s - 1.0) & (t <= event.end_s + 1.0)
    j = list(o.result.joint_names).index(event.joint)
    top = max(
        float(np.max(np.abs(det.r_filtered[shown, j]))),
        float(np.max(det.threshold_fault[shown, j])),
    )
    assert ax.get_ylim()[1] <= 1.25 * top + 1e-12
    assert ax.get_ylim()[1] < 1.0  # not scaled to the 5 N·m at the start
    band = [c for c in ax.collections if c.get_label() == "raw r (min/max)"]
    assert band and band[0].get_alpha() is not None and band[0].get_alpha() <= 0.15


def test_figures_drawn_side_by_side_are_the_ones_drawn_in_turn() -> None:
    """Forked workers draw the same bytes, in report order, as one process does."""
    data = synthetic_input(duration_s=2.0)
    alone = render_figures(data, workers=1)
    side = render_figures(data, workers=2)
    assert list(side) == list(alone)
    assert next(iter(alone)) == "timeline"
    for name, (caption, png) in alone.items():
        assert side[name] == (caption, png), name


def test_no_fork_from_a_process_with_threads() -> None:
    """A fork copies only the calling thread: with another thread alive, draw in turn."""
    import threading

    from fdi_replay.parallel import default_workers

    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert default_workers(7) == 1
    finally:
        stop.set()
        other.join()
    assert default_workers(1) == 1  # one figure: nothing to share


def test_same_series_is_allclose_over_the_whole_log() -> None:
    from fdi_replay.report.style import same_series

    rng = np.random.default_rng(11)
    a = rng.normal(size=200_000)
    a[::1000] = np.nan
    late = a.copy()
    late[-1] += 1.0  # differs only in the last block
    near = a * (1.0 + 1e-12)
    for b in (a.copy(), late, near, a[:-1], np.where(np.isnan(a), 0.0, a)):
        want = a.shape == b.shape and np.allclose(a, b, equal_nan=True)
        assert same_series(a, b) == want


def test_path_points_are_each_coordinate_at_one_decimal_without_a_trailing_zero() -> None:
    """The figures' path data made in one ``str.format`` is, byte for byte, each point's
    command letter and its coordinates at one decimal with ``.0`` dropped (``_n``), for
    halves and near-halves (round half to even on the double's exact value), signed
    zeros, negatives and large values."""
    from fdi_replay.report.svg import _n, _points

    rng = np.random.default_rng(5)
    special = [0.0, -0.0, 0.05, -0.05, 0.04, -0.04, 0.25, 0.35, 9.95, -9.95, 1e6, 123456.05]
    for trial in range(400):
        n = int(rng.integers(1, 40))
        pick = trial % 3
        if pick == 0:
            v = rng.uniform(-1000, 1000, 2 * n)
        elif pick == 1:
            v = np.round(rng.uniform(-100, 100, 2 * n), 2)  # many x.x5
        else:
            v = rng.choice(special, 2 * n)
        xs, ys = v[:n].tolist(), v[n:].tolist()
        cmd = ["M" if k == 0 or rng.random() < 0.1 else "L" for k in range(n)]
        want = "".join(f"{c}{_n(x)} {_n(y)}" for c, x, y in zip(cmd, xs, ys, strict=True))
        assert _points(cmd, xs, ys) == want
    assert _points(["M", "L"], [1.0, -0.04], [2.25, 3.0]) == "M1 2.2L-0 3"
