"""A long log analysed piece by piece, in memory bounded by the piece, not the log.

A log whose analysis would take more than :data:`WHOLE_BYTES` (2 GB) of memory at once
(:func:`whole_bytes`: 3.8 hours of 2 joints at 1 kHz with one scheme, 2.5 with all
three; a little over an hour of a 7-joint arm) is cut, in log time, into pieces of
equal length. Each piece is read on its own (an MCAP file skips the other pieces'
chunks unread) with :data:`WARM_S` of the
log before it and after it, analysed as a whole log is (observers from θ̂(0), the
detection's filters, thresholds and start-up blanking), and keeps the events that
start inside it: the warm-up before a piece lets the observers and filters settle
past their start-up, the run-out after it lets an event that starts near its end
run to its end. What the pieces hold for the report goes down to a thinned copy
(:func:`thin_indices`: each series' minimum and maximum per bin, at full rate
around the first fault events the close-ups draw) before the next piece is read.

What changes against one analysis of the whole log: the observers restart at each
piece (θ̂ from θ̂(0), settled within the warm-up), the thresholds' noise scales are
each piece's own, an event still on :data:`WARM_S` after its piece ends ends there,
a model mismatch is the first piece's or that of a piece off most of its time (a later
piece starts inside the log, maybe inside a fault), and ``--start``/``--end`` count in
log time.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import SignalError, UsageError
from fdi_replay.heap import release_free_memory
from fdi_replay.results import (
    DetectionView,
    Event,
    JointMismatch,
    PackedFit,
    ResidualResult,
    SchemeOutcome,
)
from fdi_replay.signals import FindingKind, QualityFinding, Signals

if TYPE_CHECKING:
    from fdi_replay.config import Settings
    from fdi_replay.pipeline import AnalysisResult
    from fdi_replay.progress import Progress

__all__ = [
    "EXPORT_REFUSED",
    "PIECE_JOINT_SAMPLES",
    "THIN_BINS",
    "WARM_S",
    "WHOLE_BYTES",
    "Piece",
    "analyze_pieces",
    "pieces_for",
    "plan_pieces",
    "thin_indices",
    "whole_bytes",
]

#: joint-samples one piece holds (half an hour of 2 joints at 1 kHz: about 1 GB with
#: all three schemes)
PIECE_JOINT_SAMPLES = 3_600_000
#: the peak memory up to which a log is analysed whole unless ``--piece`` says otherwise
#: [bytes], estimated by :func:`whole_bytes`
WHOLE_BYTES = 2_000_000_000
#: the log read before and after each piece: the observers' and filters' start-up
#: before it, an event's end after it [s]
WARM_S = 60.0
#: bins of the thinned series the report draws, over the whole log (each keeps each
#: series' minimum and maximum): ten times a chart's 400 columns, more than a PNG's
#: pixel columns; at least :data:`MIN_BINS` per piece
THIN_BINS = 4000
MIN_BINS = 50
#: why an export of a pieced log is refused, and what to do instead
EXPORT_REFUSED = (
    "which keep a thinned copy of their series, not every sample; export with --piece 0 "
    "(memory grows with the log) or a --start/--end window"
)
#: a log smaller on disk than this is analysed whole without a look at its span
#: (an hour of 2 joints at 1 kHz takes 220 MB as zstd MCAP)
_SMALL_BYTES = 32 << 20
#: formats read in pieces (their readers can read a window of log time): MCAP, ROS 1
#: bags and ROS 2 bags of any storage ("ros2-mcap", "ros2-sqlite3")
_WINDOWED = ("mcap", "ros1", "ros2-")

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class Piece:
    """One piece: read ``[lo_ns, hi_ns)`` of log time, keep the events that start in
    ``[core_lo_ns, core_hi_ns)``."""

    lo_ns: int
    hi_ns: int
    core_lo_ns: int
    core_hi_ns: int


def plan_pieces(start_ns: int, end_ns: int, piece_ns: int, warm_ns: int) -> list[Piece]:
    """``[start_ns, end_ns]`` in pieces of equal length, at most ``piece_ns`` each, read
    with ``warm_ns`` before and after (within the log)."""
    if piece_ns <= 0:
        raise UsageError(f"--piece must be a positive number of seconds, got {piece_ns * 1e-9}")
    stop = end_ns + 1  # the last message is the piece's too
    n = max(1, math.ceil((end_ns - start_ns) / piece_ns))
    edges = [start_ns + (stop - start_ns) * k // n for k in range(n + 1)]
    return [
        Piece(max(start_ns, a - warm_ns), min(stop, b + warm_ns), a, b)
        for a, b in itertools.pairwise(edges)
    ]


def whole_bytes(joint_samples: float, schemes: int) -> float:
    """The peak memory of one analysis of a whole log [bytes]: measured on this
    project's logs (2-joint hours with one and three schemes, a 7-joint hour), about
    250 MB of interpreter and compiled code plus 48 bytes per joint-sample for the
    signals and 16 per scheme for its residuals and thresholds."""
    return 250e6 + joint_samples * (48.0 + 16.0 * schemes)


def pieces_for(path: Path, settings: Settings, n_joints: int) -> list[Piece]:
    """The pieces ``settings`` and the log's size call for; [] to analyse it whole
    (``--piece 0``, a short log, a table, a log whose span its reader cannot tell)."""
    from fdi_replay.io.open import open_log
    from fdi_replay.io.source import disk_size

    piece_s = settings.piece
    if piece_s == 0 or (piece_s is None and disk_size(path) < _SMALL_BYTES):
        return []
    try:
        with open_log(path, msg_dir=settings.msg_dir, strict=settings.strict) as reader:
            fmt, t0, t1 = reader.format, reader.start_ns, reader.end_ns
            rates = [t.rate_hz for t in reader.topics.values()]
    except (OSError, ValueError):  # the analysis itself names what is wrong
        return []
    if not fmt.startswith(_WINDOWED) or t0 is None or t1 is None or t1 <= t0:
        return []
    lo = t0 + (round(settings.start * 1e9) if settings.start is not None else 0)
    hi = min(t1, t0 + round(settings.end * 1e9)) if settings.end is not None else t1
    if hi <= lo:
        return []
    if piece_s is None:
        rate = max((r for r in rates if r is not None), default=0.0)
        per_s = rate * n_joints
        whole = whole_bytes((hi - lo) * 1e-9 * per_s, len(settings.scheme))
        if per_s <= 0 or whole <= WHOLE_BYTES:
            return []
        piece_s = PIECE_JOINT_SAMPLES / per_s
    if (hi - lo) * 1e-9 <= piece_s:
        return []
    return plan_pieces(lo, hi, round(piece_s * 1e9), round(WARM_S * 1e9))


def thin_indices(
    columns: Sequence[FloatArray], core: slice, bins: int, keep: Sequence[slice] = ()
) -> IntArray:
    """Sample indices (within ``core``) that draw every one of ``columns`` as its
    undecimated samples would be at ``bins`` pixel columns: per bin, each column's
    minimum and maximum, the core's first and last sample, and every sample of ``keep``."""
    from fdi_replay.report.decimate import minmax_indices

    a, b = int(core.start), int(core.stop)
    if b <= a:
        return np.empty(0, np.intp)
    parts = [np.array([a, b - 1], np.intp)]
    parts += [minmax_indices(np.ascontiguousarray(c[a:b]), bins) + a for c in columns]
    parts += [np.arange(max(s.start, a), min(s.stop, b), dtype=np.intp) for s in keep]
    return np.unique(np.concatenate(parts))


class _EventStore:
    """The events of the pieces so far, held as columns (a day of the nominal scheme's
    warnings is 0.76 M events: as objects, each with its fit dict, about 1.2 kB apiece,
    and small objects that outlive a piece scatter its heap); made into events again,
    their times in seconds from the log's first sample, by :meth:`unpack`, each fit a
    :class:`~fdi_replay.results.PackedFit` read from the columns (0.4 kB an event). An
    event any of whose fit values is not a float is held as it is."""

    _TEXT = ("joint", "level", "kind", "scheme", "candidate")

    def __init__(self) -> None:
        self.codes: dict[Any, int] = {}  # a text or a fit's key tuple → its code
        self.values: list[Any] = []  # code → the text or key tuple
        self.parts: list[tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int32],
                               NDArray[np.float64], NDArray[np.int64]]] = []  # fmt: skip
        self.whole: list[tuple[Event, float]] = []  # (event, its piece's offset)

    def _code(self, value: Any) -> int:
        code = self.codes.get(value)
        if code is None:
            code = self.codes[value] = len(self.values)
            self.values.append(value)
        return code

    def add(self, events: Sequence[Event], offset_s: float) -> None:
        """One piece's events; their fit's ``confirm_s`` counts from the piece's first
        sample, ``offset_s`` after the log's."""
        packed: list[Event] = []
        for e in events:
            if all(type(v) is float for v in e.fit.values()):
                packed.append(e)
            else:
                self.whole.append((e, offset_s))
        if not packed:
            return
        ns = np.array([(e.start_ns, e.end_ns, e.sign) for e in packed], np.int64)
        nums = np.array([(e.peak, e.mean) for e in packed], np.float64)
        text = np.array(
            [[self._code(getattr(e, a)) for a in self._TEXT] + [self._code(tuple(e.fit))]
             for e in packed], np.int32,
        )  # fmt: skip
        sizes = np.array([len(e.fit) for e in packed], np.int64)
        flat = np.empty(int(sizes.sum()))
        at = 0
        for e in packed:
            fit = e.fit
            flat[at : at + len(fit)] = list(fit.values())
            if "confirm_s" in fit:  # the confirmation in the log's seconds
                flat[at + list(fit).index("confirm_s")] += offset_s
            at += len(fit)
        self.parts.append((ns, nums, text, flat, sizes))

    def unpack(self, t0_ns: int) -> list[Event]:
        """The events, their times in seconds from ``t0_ns``."""
        out: list[Event] = []
        for ns, nums, text, flat, sizes in self.parts:
            starts = (np.cumsum(sizes) - sizes).tolist()
            for at, (a, b, sign), (peak, mean), codes in zip(
                starts, ns.tolist(), nums.tolist(), text.tolist(), strict=True
            ):
                joint, level, kind, scheme, candidate, keys = (self.values[c] for c in codes)
                out.append(
                    Event(
                        joint=joint, start_s=(a - t0_ns) * 1e-9, end_s=(b - t0_ns) * 1e-9,
                        start_ns=a, end_ns=b, peak=peak, mean=mean, sign=sign, level=level,
                        kind=kind, fit=PackedFit(keys, flat, at), scheme=scheme,
                        candidate=candidate,
                    )
                )  # fmt: skip
        out += [_shifted(e, t0_ns, offset_s) for e, offset_s in self.whole]
        return out


@dataclass
class _Scheme:
    """One scheme's thinned series and events over the pieces so far."""

    r: list[FloatArray] = dataclasses.field(default_factory=list)
    rf: list[FloatArray] = dataclasses.field(default_factory=list)
    h_f: list[FloatArray] = dataclasses.field(default_factory=list)
    theta_t: list[FloatArray] = dataclasses.field(default_factory=list)
    theta: dict[str, list[FloatArray]] = dataclasses.field(default_factory=dict)
    events: _EventStore = dataclasses.field(default_factory=_EventStore)
    mismatch: list[JointMismatch] = dataclasses.field(default_factory=list)
    first: SchemeOutcome | None = None


def _shifted(e: Event, t0_ns: int, offset_s: float) -> Event:
    """``e`` with its times in seconds from ``t0_ns`` (its piece counted from its own)."""
    fit = dict(e.fit)
    if "confirm_s" in fit:
        fit["confirm_s"] = float(fit["confirm_s"]) + offset_s
    return dataclasses.replace(
        e, start_s=(e.start_ns - t0_ns) * 1e-9, end_s=(e.end_ns - t0_ns) * 1e-9, fit=fit
    )


def _closeup_keep(t_s: FloatArray, outcomes: Sequence[SchemeOutcome]) -> list[slice]:
    """The samples each scheme's close-ups draw, at full rate."""
    from fdi_replay.report.style import closeup_events, closeup_slice

    return [closeup_slice(t_s, e) for o in outcomes for e in closeup_events(o)]


def analyze_pieces(
    path: Path,
    settings: Settings,
    pieces: Sequence[Piece],
    analyze: Callable[..., AnalysisResult],
    *,
    on_note: Callable[[str], None] | None = None,
    progress: Callable[[float, str], Progress] | None = None,
    progress_label: str = "replay",
    keep_series: bool = True,
) -> AnalysisResult:
    """``analyze(path, settings, window_ns=…)`` of each piece, put together as one
    result: the events of all pieces in time order, each scheme's metrics scored on
    them, and the thinned series of every piece for the report."""
    from fdi_replay.detect import score
    from fdi_replay.progress import Progress

    meter = progress if progress is not None else (lambda n, s: Progress(n, s, quiet=True))
    schemes: dict[str, _Scheme] = {s: _Scheme() for s in settings.scheme}
    t_parts: list[NDArray[np.int64]] = []
    q_parts: list[FloatArray] = []
    u_parts: list[FloatArray] = []
    qd_parts: list[FloatArray] = []
    segments: list[tuple[int, int]] = []
    quality: list[QualityFinding] = []
    seen: set[tuple[str, str]] = set()
    first: AnalysisResult | None = None
    failed: list[str] = []
    n_total, at = 0, 0
    t0_ns = 0
    bins = max(MIN_BINS, -(-THIN_BINS // len(pieces)))
    with meter(float(len(pieces)), f"{progress_label} ({len(pieces)} pieces)") as bar:
        for k, piece in enumerate(pieces):
            try:
                part = analyze(
                    path, settings, on_note=on_note if k == 0 else None, keep_series=True,
                    window_ns=(piece.lo_ns, piece.hi_ns),
                )  # fmt: skip
            except SignalError as err:
                if first is None and k == len(pieces) - 1:
                    raise
                failed.append(f"piece {k + 1} ({_where(piece, pieces[0])}): {err}")
                bar.update(1.0)
                continue
            sig = part.signals
            opening = first is None  # the piece the log starts with
            if first is None:  # its settings, truth and warnings; not its arrays
                first, t0_ns = _light(part), int(sig.t_ns[0])
            offset_s = (int(sig.t_ns[0]) - t0_ns) * 1e-9
            lo = int(np.searchsorted(sig.t_ns, piece.core_lo_ns))
            hi = int(np.searchsorted(sig.t_ns, piece.core_hi_ns))
            core = slice(lo, hi)
            n_total += hi - lo
            columns: list[FloatArray] = [sig.q[:, j] for j in range(sig.q.shape[1])]
            columns += [sig.u[:, j] for j in range(sig.u.shape[1])]
            if sig.qd is not None:
                columns += [sig.qd[:, j] for j in range(sig.qd.shape[1])]
            for o in part.outcomes:
                d = o.detection
                for arr in (o.result.r, d.r_filtered, d.threshold_fault):
                    if arr is not None:
                        columns += [arr[:, j] for j in range(arr.shape[1])]
            idx = thin_indices(columns, core, bins, _closeup_keep(sig.t_s, part.outcomes))
            del columns
            t_parts.append(sig.t_ns[idx])
            q_parts.append(sig.q[idx])
            u_parts.append(sig.u[idx])
            if sig.qd is not None:
                qd_parts.append(sig.qd[idx])
            for s0, s1 in sig.segments:
                a, b = np.searchsorted(idx, [max(s0, lo), min(s1, hi)])
                if b > a:
                    if segments and segments[-1][1] == at + a and s0 <= lo:
                        segments[-1] = (segments[-1][0], at + int(b))  # on over the cut
                    else:
                        segments.append((at + int(a), at + int(b)))
            core_s = ((piece.core_lo_ns - t0_ns) * 1e-9, (piece.core_hi_ns - t0_ns) * 1e-9)
            for f in sig.quality:
                kind = FindingKind(f.kind)
                if kind is FindingKind.SEGMENTS:  # counted over the whole log below
                    continue
                if kind.is_info or f.start_s is None:
                    # once: the reader's findings (the same in every piece) by their text,
                    # the sample rate (each piece's own numbers) by its kind: the first's
                    key = (str(kind), "" if kind is FindingKind.RATE else f.message)
                    if key not in seen:
                        seen.add(key)
                        quality.append(f)
                    continue
                moved = _moved(f, offset_s)
                if core_s[0] <= (moved.start_s or 0.0) < core_s[1]:  # not the warm-up's
                    quality.append(moved)
            t_s = sig.t_s
            for o in part.outcomes:
                acc = schemes[o.scheme]
                d, res = o.detection, o.result
                if acc.first is None:  # its settings, θ̂(0) and K; not its arrays
                    acc.first = SchemeOutcome(
                        dataclasses.replace(res, r=res.r[:0].copy(), theta={}, theta_t_s=None),
                        DetectionView([], warning_fraction=d.warning_fraction),
                    )
                acc.r.append(res.r[idx])
                if d.r_filtered is not None:
                    acc.rf.append(d.r_filtered[idx])
                if d.threshold_fault is not None:
                    acc.h_f.append(d.threshold_fault[idx])
                if res.theta and hi > lo:
                    tt = res.theta_times  # θ̂'s own times (every k-th sample)
                    a = int(np.searchsorted(tt, t_s[lo]))
                    b = int(np.searchsorted(tt, t_s[hi - 1], side="right"))
                    names = list(res.theta)
                    cols = [np.asarray(res.theta[n_], np.float64) for n_ in names]
                    ti = thin_indices(cols, slice(a, b), bins)
                    acc.theta_t.append(tt[ti] + offset_s)
                    for name, col in zip(names, cols, strict=True):
                        acc.theta.setdefault(name, []).append(col[ti])
                acc.events.add(
                    [e for e in d.events if piece.core_lo_ns <= e.start_ns < piece.core_hi_ns],
                    offset_s,
                )
                # a later piece starts in its warm-up, not at the log's start: an
                # excursion on from there is not the model's; off most of the piece is
                known = {x.joint for x in acc.mismatch}
                acc.mismatch += [
                    m for m in d.mismatch
                    if (opening or m.fraction > 0.5) and m.joint not in known
                ]  # fmt: skip
            at += int(idx.shape[0])
            del part, sig, t_s, idx
            bar.update(1.0)
    if first is None:  # pragma: no cover - the last piece's error is raised above
        raise SignalError(f"{path}: no piece of the log could be analysed")
    release_free_memory()  # the last piece's heap pages, before the whole log's events
    t_ns = np.concatenate(t_parts)
    cut = (
        f"analysed in {len(pieces)} pieces of "
        f"{(pieces[0].core_hi_ns - pieces[0].core_lo_ns) * 1e-9 / 60:.1f} min, each read "
        f"with {WARM_S:g} s of the log before and after it (observers restart at each "
        "piece); --piece 0 analyses the log whole"
    )
    quality.append(QualityFinding(FindingKind.INFO, cut, count=len(pieces)))
    if on_note is not None and not settings.quiet:
        on_note(f"{path}: {cut}")
    quality += [QualityFinding(FindingKind.UNANALYSED, f"not analysed: {why}") for why in failed]
    if len(segments) > 1:
        quality.append(
            QualityFinding(
                FindingKind.SEGMENTS,
                f"{len(segments)} segments: observers restart after each gap longer than "
                f"{first.effective['signals']['max_gap_s']:g} s",
                count=len(segments),
            )
        )
    meta = dict(first.signals.meta)
    meta.update(
        {
            "start_ns": int(t_ns[0]),
            "end_ns": int(t_ns[-1]),
            "duration_s": (int(t_ns[-1]) - int(t_ns[0])) * 1e-9,
            "n_samples": n_total,
            "pieces": len(pieces),
            "piece_s": (pieces[0].core_hi_ns - pieces[0].core_lo_ns) * 1e-9,
            "thinned_samples": int(t_ns.shape[0]),
        }
    )
    signals = Signals(
        t_ns=t_ns,
        q=np.concatenate(q_parts),
        u=np.concatenate(u_parts),
        joint_names=first.signals.joint_names,
        qd=np.concatenate(qd_parts) if len(qd_parts) == len(t_parts) else None,
        segments=segments,
        quality=quality,
        meta=meta,
    )
    t_s = signals.t_s
    joints = tuple(signals.joint_names)
    duration = float(t_s[-1])
    outcomes: list[SchemeOutcome] = []
    for acc in schemes.values():
        if acc.first is None:
            continue
        res0 = acc.first.result
        events = sorted(acc.events.unpack(t0_ns), key=lambda e: (e.start_s, joints.index(e.joint)))
        result = ResidualResult(
            scheme=res0.scheme,
            t_s=t_s,
            r=np.concatenate(acc.r),
            joint_names=res0.joint_names,
            theta={k: np.concatenate(v) for k, v in acc.theta.items()},
            theta0=dict(res0.theta0),
            settings=dict(res0.settings),
            theta_t_s=np.concatenate(acc.theta_t) if acc.theta_t else None,
            K=res0.K,
        )
        d0 = acc.first.detection
        view = DetectionView(
            events=events,
            threshold_fault=np.concatenate(acc.h_f) if acc.h_f else None,
            r_filtered=np.concatenate(acc.rf) if acc.rf else None,
            mismatch=acc.mismatch,
            warning_fraction=d0.warning_fraction,
        )
        metrics = (
            score(events, first.truth, joint_names=joints, duration_s=duration)
            if first.truth is not None
            else None
        )
        if not keep_series:
            result = dataclasses.replace(result, r=result.r[:0].copy(), theta={}, theta_t_s=None)
            view = DetectionView(events=events, mismatch=view.mismatch)
        outcomes.append(SchemeOutcome(result=result, detection=view, metrics=metrics))
    effective = dict(first.effective)
    effective["pieces"] = {
        "count": len(pieces),
        "piece_s": meta["piece_s"],
        "warm_up_s": WARM_S,
        "not_analysed": failed,
    }
    # the first piece's settings, truth, robot and warnings, with the whole log's results
    return dataclasses.replace(first, signals=signals, outcomes=outcomes, effective=effective)


def _light(part: AnalysisResult) -> AnalysisResult:
    """``part`` without its per-sample arrays: what the whole result takes from the
    first piece (settings, truth, metadata, warnings)."""
    sig = part.signals
    empty = Signals(sig.t_ns[:0], sig.q[:0], sig.u[:0], sig.joint_names, meta=dict(sig.meta))
    return dataclasses.replace(part, signals=empty, outcomes=[], detections={}, drawn={})


def _moved(f: QualityFinding, offset_s: float) -> QualityFinding:
    """A piece's finding with its times counted from the log's first sample."""
    return dataclasses.replace(
        f,
        start_s=None if f.start_s is None else f.start_s + offset_s,
        end_s=None if f.end_s is None else f.end_s + offset_s,
    )


def _where(piece: Piece, first: Piece) -> str:
    """Where a piece is, from the first piece's start, as ``a–b s``."""
    a = (piece.core_lo_ns - first.core_lo_ns) * 1e-9
    b = (piece.core_hi_ns - first.core_lo_ns) * 1e-9
    return f"{a:.0f}–{b:.0f} s"
