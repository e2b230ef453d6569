"""The signals stage, last step: positions and commands on one time base, with findings.

Alignment rule (documented for users):

* The time base is the position samples (or a uniform grid at ``rate_hz``).
  Positions are never invented: a sample is kept only where every robot joint
  was measured with a finite value. On a uniform grid, positions are linearly
  interpolated between two neighbouring measurements, and only where those are
  not separated by a gap (dt > 2× the median period); grid points inside gaps are
  dropped.
* Commands are zero-order held: each sample gets, per joint, the last command
  at or before its time. Samples before the first command are dropped, and so
  are samples whose last command is older than ``max_gap_s`` (or twice the
  command stream's median period, if longer) — a command stream that stops or
  pauses; both are reported.
* ``start_s``/``end_s`` count from the log start (log time) or, with header
  stamps, from the first position stamp.
* Gaps (dt > 2× the median period) are reported one by one; where dt exceeds
  ``max_gap_s`` the signals are split into separate segments so that the
  observers restart instead of integrating across the hole.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fdi_replay import budgets
from fdi_replay.errors import SignalError
from fdi_replay.io.choice import SignalOptions
from fdi_replay.io.source import disk_size
from fdi_replay.io.streams import RawStreams, Stream
from fdi_replay.signals import FindingKind, QualityFinding, Signals

__all__ = ["align"]


@dataclass(frozen=True)
class _Finding:
    """A finding while aligning, at absolute times (ns) made relative at the end."""

    kind: FindingKind
    message: str
    first_ns: int | None
    last_ns: int | None
    count: int

    def relative_to(self, t0: int) -> QualityFinding:
        """The finding with its times in seconds from ``t0``."""
        return QualityFinding(
            self.kind,
            self.message,
            None if self.first_ns is None else _rel(self.first_ns, t0),
            None if self.last_ns is None else _rel(self.last_ns, t0),
            self.count,
        )


def _hold(
    stream_t: NDArray[np.int64], t: NDArray[np.int64], max_gap_ns: int
) -> tuple[NDArray[np.int64] | None, NDArray[np.bool_], NDArray[np.bool_]]:
    """Zero-order hold of a stream with times ``stream_t`` (non-empty, sorted) at ``t``
    (strictly increasing): (index of the held sample, before-first mask, stale mask).
    The index is None when the stream has exactly the times ``t`` (commands stamped
    with the positions: each sample holds its own)."""
    if stream_t.shape == t.shape and np.array_equal(stream_t, t):
        none = np.zeros(t.shape, bool)
        return None, none, none
    idx = np.searchsorted(stream_t, t, side="right") - 1
    before = idx < 0
    if stream_t.shape[0] > 2:  # a slow command stream is not stale between its own samples
        max_gap_ns = max(max_gap_ns, int(2 * np.median(np.diff(stream_t))))
    np.clip(idx, 0, stream_t.shape[0] - 1, out=idx)
    stale = ~before & ((t - stream_t[idx]) > max_gap_ns)
    return idx, before, stale


def _runs_of_shared_times(commands: list[Stream]) -> list[tuple[int, int]]:
    """(first, end) of each run of consecutive joints whose streams share one time array."""
    runs: list[tuple[int, int]] = []
    for j, s in enumerate(commands):
        if runs and s.t is commands[runs[-1][0]].t:
            runs[-1] = (runs[-1][0], j + 1)
        else:
            runs.append((j, j + 1))
    return runs


#: rows of ``u`` filled at a time, every column of them while they are in the cache
_FILL_ROWS = 1 << 15


def _fill_columns(
    u: NDArray[np.float64],
    j0: int,
    values: list[NDArray[np.float64]],
    idx: NDArray[np.int64] | None,
) -> None:
    """``u[:, j0 + k] = values[k][idx]`` (``values[k]`` itself for no ``idx``), by blocks of
    rows: column by column over all of ``u``, each column's pass would go through the
    whole array (on an hour of 7 joints 0.18 against 0.07 s)."""
    for a in range(0, u.shape[0], _FILL_ROWS):
        b = min(a + _FILL_ROWS, u.shape[0])
        at = None if idx is None else idx[a:b]
        for k, v in enumerate(values):
            u[a:b, j0 + k] = v[a:b] if at is None else v[at]


def _rows_all(a: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``a.all(axis=1)`` of an (N, n) array, made column by column (NumPy's reduction
    along a row of a few columns is about ten times slower: 12 against 1 ms on 600k
    rows of 2)."""
    out = a[:, 0].copy() if a.shape[1] else np.ones(a.shape[0], bool)
    for j in range(1, a.shape[1]):
        out &= a[:, j]
    return out


def _rel(t: int, t0: int) -> float:
    return (t - t0) * 1e-9


def align(
    raw: RawStreams,
    options: SignalOptions,
    quality: list[QualityFinding],
    meta: dict[str, object],
    origin: int | None,
) -> Signals:
    """``raw`` on one time base (see the module docstring); findings appended to ``quality``.

    ``origin`` is the log time that ``start_s``/``end_s`` count from (None: the first
    position sample).
    """
    joints, t_raw, q_raw, has_q = raw.joints, raw.t, raw.q, raw.has_q
    commands = list(raw.commands)
    if t_raw.shape[0] == 0:
        raise SignalError("the position topic holds no samples")
    t0_raw = int(t_raw.min())
    base0 = origin if origin is not None else t0_raw
    findings: list[_Finding] = []
    # order and duplicates
    d = np.diff(t_raw)
    n_back = int((d < 0).sum())
    # in time order already (the usual case): the arrays as they are, not sorted copies
    order: NDArray[np.int64] | slice = np.argsort(t_raw, kind="stable") if n_back else slice(None)
    if n_back:
        steps = np.flatnonzero(d < 0)
        largest = int(-d[steps].min())
        findings.append(
            _Finding(
                FindingKind.NON_MONOTONIC,
                f"time stamps go backwards {n_back} times (clock steps back by up to "
                f"{largest * 1e-9:.4f} s, first at {_rel(int(t_raw[steps[0]]), base0):.3f} s "
                "from the start); samples sorted by time",
                int(t_raw[steps[0] + 1]),
                int(t_raw[steps[-1] + 1]),
                n_back,
            )
        )
    t = t_raw[order]
    q = q_raw[order]
    hq = has_q[order]
    dup = np.zeros(t.shape, bool)
    dup[1:] = t[1:] == t[:-1]
    if dup.any():
        findings.append(
            _Finding(
                FindingKind.DUPLICATE,
                f"{int(dup.sum())} samples repeat the previous time stamp; dropped",
                int(t[dup][0]),
                int(t[dup][-1]),
                int(dup.sum()),
            )
        )
    complete = _rows_all(hq)
    missing = ~complete
    if missing.any():
        which = [joints[j] for j in range(len(joints)) if (~hq[:, j]).any()]
        findings.append(
            _Finding(
                FindingKind.JOINT_MISSING,
                f"{int(missing.sum())} position messages lack joint(s) "
                f"{', '.join(which)}; those samples dropped",
                int(t[missing][0]),
                int(t[missing][-1]),
                int(missing.sum()),
            )
        )
    bad = complete & ~_rows_all(np.isfinite(q))
    if bad.any():
        findings.append(
            _Finding(
                FindingKind.NAN,
                f"{int(bad.sum())} position samples hold NaN/Inf; dropped",
                int(t[bad][0]),
                int(t[bad][-1]),
                int(bad.sum()),
            )
        )
    keep = ~dup & ~missing & ~bad
    checked_t: NDArray[np.int64] | None = None  # the command times last checked for order
    backwards = False
    for j, s in enumerate(commands):
        nonfinite = ~np.isfinite(s.v)
        if nonfinite.any():
            findings.append(
                _Finding(
                    FindingKind.NAN,
                    f"{int(nonfinite.sum())} commands of joint {joints[j]} hold NaN/Inf; "
                    "ignored (previous command held)",
                    int(s.t[nonfinite][0]),
                    int(s.t[nonfinite][-1]),
                    int(nonfinite.sum()),
                )
            )
            commands[j] = Stream(s.t[~nonfinite], s.v[~nonfinite])
        ct = commands[j].t
        if ct is not checked_t:  # joints of one command message share their times
            checked_t, backwards = ct, bool((np.diff(ct) < 0).any())
        if backwards:
            o = np.argsort(ct, kind="stable")
            commands[j] = Stream(ct[o], commands[j].v[o])
    # time window (seconds from the log start)
    if options.start_s is not None:
        keep &= t >= base0 + round(options.start_s * 1e9)
    if options.end_s is not None:
        keep &= t <= base0 + round(options.end_s * 1e9)
    n_usable = int((~dup & ~missing & ~bad).sum())
    if not keep.all():
        t, q = t[keep], q[keep]
    if t.shape[0] < 2:
        span = f"positions span 0 to {_rel(int(t_raw.max()), base0):.3f} s"
        windowed = options.start_s is not None or options.end_s is not None
        if windowed and n_usable >= 2:
            lo = "start" if options.start_s is None else f"{options.start_s:g}"
            hi = "end" if options.end_s is None else f"{options.end_s:g}"
            raise SignalError(
                f"only {t.shape[0]} position samples in the window {lo}..{hi} s, but the "
                f"{span}; choose --start/--end inside that"
            )
        rest = (
            " (the rest have NaN/Inf, missing joints or repeated stamps)"
            if n_usable < t_raw.shape[0]
            else ""
        )
        raise SignalError(
            f"only {n_usable} usable position samples of {t_raw.shape[0]}{rest}; need at "
            f"least 2; {span}"
        )
    # gaps in the measured positions
    dt = np.diff(t)
    med = float(np.median(dt)) if dt.size else 0.0
    gap_limit = 2.0 * med
    max_gap_ns = round(options.max_gap_s * 1e9)
    # resample to a uniform grid if asked
    if options.rate_hz is not None:
        step = 1e9 / options.rate_hz
        n_grid = int((t[-1] - t[0]) / step) + 1
        log_path = Path(str(meta.get("path", "")))
        budgets.check(  # before the grid is allocated: one late sample makes a huge span
            "samples",
            n_grid,
            disk_size(log_path),
            f"{log_path}: --rate {options.rate_hz:g} Hz over {(t[-1] - t[0]) * 1e-9:.6g} s",
        )
        grid = t[0] + np.round(np.arange(0, (t[-1] - t[0]) / step + 1e-9) * step).astype(np.int64)
        hi = np.clip(np.searchsorted(t, grid, side="right"), 1, t.shape[0] - 1)
        lo = hi - 1
        exact = t[lo] == grid
        span = (t[hi] - t[lo]).astype(np.float64)
        inside = (span <= gap_limit) | exact
        w = np.where(span > 0, (grid - t[lo]) / np.where(span > 0, span, 1.0), 0.0)
        qg = q[lo] + w[:, None] * (q[hi] - q[lo])
        n_out = int((~inside).sum())
        if n_out:
            findings.append(
                _Finding(
                    FindingKind.RESAMPLE,
                    f"{n_out} grid points at {options.rate_hz:g} Hz fall in gaps of the "
                    "position samples; not filled",
                    None,
                    None,
                    n_out,
                )
            )
        t, q = grid[inside], qg[inside]
    # commands: zero-order hold per joint
    u = np.empty((t.shape[0], len(joints)))
    drop_before = np.zeros(t.shape, bool)
    drop_stale = np.zeros(t.shape, bool)
    for j, s in enumerate(commands):
        if s.t.shape[0] == 0:
            raise SignalError(f"no finite commands for joint {joints[j]!r}")
    # joints of one command message share their times: held once for each run of them
    for j0, j1 in _runs_of_shared_times(commands):
        idx, before, stale = _hold(commands[j0].t, t, max_gap_ns)
        drop_before |= before
        drop_stale |= stale
        _fill_columns(u, j0, [s.v for s in commands[j0:j1]], idx)
        del idx
    if drop_before.any():
        findings.append(
            _Finding(
                FindingKind.BEFORE_FIRST_COMMAND,
                f"{int(drop_before.sum())} samples before the first command "
                f"({_rel(int(t[drop_before][-1]), int(t[0])):.3f} s) dropped",
                int(t[drop_before][0]),
                int(t[drop_before][-1]),
                int(drop_before.sum()),
            )
        )
    stale_only = drop_stale & ~drop_before
    if stale_only.any():
        findings.append(
            _Finding(
                FindingKind.STALE_COMMAND,
                f"{int(stale_only.sum())} samples whose last command is older "
                f"than {options.max_gap_s:g} s (command stream paused or ended) dropped",
                int(t[stale_only][0]),
                int(t[stale_only][-1]),
                int(stale_only.sum()),
            )
        )
    ok = ~drop_before & ~drop_stale
    if not ok.all():
        t, q, u = t[ok], q[ok], u[ok]
    if t.shape[0] < 2:
        raise SignalError(
            "fewer than 2 samples have both positions and a current command; check that the "
            "command topic overlaps the positions in time"
        )
    # gaps and segments on the final time base
    dt = np.diff(t)
    med = float(np.median(dt))
    gaps = np.flatnonzero(dt > 2.0 * med)
    for g in gaps.tolist():
        findings.append(
            _Finding(
                FindingKind.GAP,
                f"gap of {dt[g] * 1e-9:.4f} s ({dt[g] / med:.1f}× the median period)",
                int(t[g]),
                int(t[g + 1]),
                1,
            )
        )
    cuts = np.flatnonzero(dt > max_gap_ns) + 1
    bounds = [0, *cuts.tolist(), int(t.shape[0])]
    segments = [(a, b) for a, b in itertools.pairwise(bounds) if b > a]
    if len(segments) > 1:
        findings.append(
            _Finding(
                FindingKind.SEGMENTS,
                f"{len(segments)} segments: observers restart after each gap longer "
                f"than {options.max_gap_s:g} s",
                None,
                None,
                len(segments),
            )
        )
    rate = 1e9 / med if med > 0 else float("nan")
    jitter = float(np.std(dt)) * 1e-9
    findings.append(
        _Finding(
            FindingKind.RATE,
            f"median rate {rate:.2f} Hz, jitter (std of dt) {jitter * 1e3:.3f} ms, "
            f"longest dt {float(dt.max()) * 1e-9 * 1e3:.3f} ms",
            None,
            None,
            int(t.shape[0]),
        )
    )
    t_first = int(t[0])
    quality.extend(f.relative_to(t_first) for f in findings)
    meta.update(
        {
            "duration_s": _rel(int(t[-1]), t_first),
            "rate_hz": rate,
            "jitter_s": jitter,
            "start_ns": t_first,
            "end_ns": int(t[-1]),
            "n_samples": int(t.shape[0]),
        }
    )
    return Signals(
        t_ns=np.ascontiguousarray(t, dtype=np.int64),
        q=np.ascontiguousarray(q, dtype=np.float64),
        u=np.ascontiguousarray(u, dtype=np.float64),
        joint_names=tuple(joints),
        segments=segments,
        quality=quality,
        meta=meta,
    )
