"""``detect``: residuals → filtered residuals, thresholds and classified events."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fdi_replay.detect.assemble import Found, JointFit, candidate, merge_fragments, mismatch_of
from fdi_replay.detect.events import intervals
from fdi_replay.detect.filters import filter_signal, lowpass_gains, median_dt, samples_for
from fdi_replay.detect.numeric import abs_argmax, count_beyond
from fdi_replay.detect.settings import ADAPTIVE_WINDOW_S, DEFAULTS, DetectSettings
from fdi_replay.detect.thresholds import (
    blank_mask,
    envelope_of,
    fault_thresholds,
    features_used,
    profile_threshold,
    threshold_features,
    track_baseline,
)
from fdi_replay.errors import SignalError, UsageError
from fdi_replay.parallel import thread_map
from fdi_replay.results import Event, FaultKind, JointMismatch, ResidualResult, gains_per_joint

#: events from which classifying them in several threads pays (the compiled fit releases
#: the GIL), and the events per compiled call (a thread's share)
_PARALLEL_EVENTS = 1024
_CHUNK_EVENTS = 256

__all__ = ["STARTUP_S", "Detection", "detect", "envelope", "observer_gains"]

#: an excursion on from the first analysed sample that ends within this time (or a
#: fifth of the log) is start-up, not model mismatch; a longer one is mismatch [s]
STARTUP_S = 1.0

FloatArray = NDArray[np.float64]


@dataclass
class Detection:
    """What :func:`detect` found on one residual result.

    ``r_filtered``, ``threshold_fault``: (N, n), always time-varying arrays (constant
    columns for fixed thresholds); ``threshold_warning`` is ``warning_fraction`` times
    ``threshold_fault``, made when asked for (not held beside it); ``blanked``: (N,)
    True where no event may start (start-up blanking, outside segments).
    ``settings``: the effective settings (JSON-ready), with per-joint threshold
    records under ``"thresholds"`` and the filter lag under ``"filter"``.
    """

    events: list[Event]
    r_filtered: FloatArray
    threshold_fault: FloatArray
    warning_fraction: float
    settings: dict[str, Any]
    joint_names: tuple[str, ...] = ()
    scheme: str = ""
    blanked: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: joints whose residual is off from the first sample (model mismatch, not a fault)
    mismatch: list[JointMismatch] = field(default_factory=list)

    @property
    def threshold_warning(self) -> FloatArray:
        """h_w = warning_fraction · h_f, (N, n)."""
        return self.warning_fraction * self.threshold_fault

    def events_of(self, joint: str) -> list[Event]:
        """Events of one joint, by name."""
        return [e for e in self.events if e.joint == joint]


def observer_gains(result: ResidualResult) -> list[float]:
    """The observer gain K_i of each joint (50 where the result has none usable)."""
    return list(gains_per_joint(result.K, tuple(result.joint_names)))


def _actuated(
    result: ResidualResult, actuated: Sequence[bool] | Mapping[str, bool] | None
) -> list[bool]:
    joints = result.joint_names
    src: Any = actuated if actuated is not None else result.settings.get("actuated")
    if src is None:
        return [True] * len(joints)
    if isinstance(src, Mapping):
        return [bool(src.get(j, True)) for j in joints]
    vals = [bool(x) for x in src]
    if len(vals) != len(joints):
        raise UsageError(
            f"detection: {len(vals)} actuated flags given for {len(joints)} joints "
            f"({', '.join(joints)})"
        )
    return vals


def _segments(segments: Sequence[tuple[int, int]] | None, N: int) -> list[tuple[int, int]]:
    if not segments:
        return [(0, N)]
    out = []
    for seg in segments:
        a, b = int(seg[0]), int(seg[1])
        if not (0 <= a <= b <= N):
            raise SignalError(f"detection: segment ({a}, {b}) is outside the {N} samples")
        out.append((a, b))
    return out


def _check(result: ResidualResult, u: FloatArray, t_ns: NDArray[np.int64]) -> None:
    N, n = result.r.shape if result.r.ndim == 2 else (result.r.shape[0], -1)
    if result.r.ndim != 2 or n != len(result.joint_names):
        raise SignalError(
            f"detection: residuals have shape {result.r.shape}, expected (N, "
            f"{len(result.joint_names)}) for joints {', '.join(result.joint_names)}"
        )
    if u.shape != (N, n):
        raise SignalError(f"detection: commanded torques have shape {u.shape}, expected {(N, n)}")
    if t_ns.shape != (N,) or result.t_s.shape != (N,):
        raise SignalError(
            f"detection: {t_ns.shape[0]} time stamps and {result.t_s.shape[0]} residual "
            f"times for {N} residual samples"
        )


def _check_finite(
    t_s: FloatArray,
    r: FloatArray,
    u: FloatArray,
    joints: Sequence[str],
    segs: Sequence[tuple[int, int]],
) -> None:
    """Residuals and torques must be finite inside the segments (outside they may be NaN)."""
    for a, b in segs:
        for what, x in (("residual", r), ("commanded torque", u)):
            bad = ~np.isfinite(x[a:b])
            if bad.any():
                k, j = np.argwhere(bad)[0]
                raise SignalError(
                    f"detection: {what} of joint {joints[j]} is NaN or inf at "
                    f"t = {t_s[a + k]:.6f} s; check the log's positions and torques there"
                )


def _win(s: DetectSettings) -> float:
    """The moving-average window (``for_scheme`` has resolved a ``None``)."""
    return s.window_s if s.window_s is not None else ADAPTIVE_WINDOW_S


def _filter_info(s: DetectSettings, dt: float) -> dict[str, Any]:
    """The detection filter as recorded, at the log's median sampling interval ``dt``."""
    m = samples_for(_win(s), dt)
    return {
        "window_samples": m,
        "window_s": m * dt if _win(s) > 0 else 0.0,
        "lowpass_tau_s": s.lowpass_tau_s,
        # group delay of the causal moving average, (m − 1)/2 samples, plus τ of the low-pass
        "lag_s": 0.5 * (m - 1) * dt + s.lowpass_tau_s,
    }


def envelope(
    result: ResidualResult,
    settings: DetectSettings = DEFAULTS,
    *,
    window: tuple[float, float] | None = None,
    segments: Sequence[tuple[int, int]] | None = None,
) -> dict[str, float]:
    """Fault-free envelope max |r̄| per joint of a (separate, fault-free) log.

    Pass the result as ``DetectSettings(envelope=...)`` to calibrate another log's
    thresholds. ``window`` limits it to part of the log; the blanking is excluded.
    """
    settings = settings.for_scheme(result.scheme)
    t_s = np.asarray(result.t_s, dtype=np.float64)
    segs = _segments(segments, t_s.shape[0])
    rf = filter_signal(
        t_s,
        np.asarray(result.r, dtype=np.float64),
        window_s=_win(settings),
        lowpass_tau_s=settings.lowpass_tau_s,
        segments=segs,
    )
    blanked = blank_mask(t_s, segs, settings.blank_s)
    return envelope_of(t_s, rf, result.joint_names, window, blanked)


def detect(
    result: ResidualResult,
    u: FloatArray,
    t_ns: NDArray[np.int64],
    settings: DetectSettings = DEFAULTS,
    *,
    segments: Sequence[tuple[int, int]] | None = None,
    actuated: Sequence[bool] | Mapping[str, bool] | None = None,
    qd: FloatArray | None = None,
    shared: dict[tuple[Any, ...], Any] | None = None,
) -> Detection:
    """Threshold, isolate (per joint) and classify events in ``result``.

    ``u``: (N, n) commanded torques in ``result.joint_names`` order; ``t_ns``: (N,)
    absolute stamps. ``segments``: sample ranges run separately (filters restart and
    blanking applies at each). ``actuated``: per joint (sequence in joint order or
    mapping by name); default ``result.settings["actuated"]`` or all actuated.
    ``qd``: (N, n) velocities, needed by a threshold model (``settings.profile``).
    ``shared``: a dict the caller keeps across the schemes of one log (the same ``u``,
    ``qd`` and stamps): what depends on the log alone, the threshold model's smoothed
    signals, is computed for the first scheme and reused.

    A joint whose residual is beyond its warning threshold from its first analysed
    sample on (no onset) is reported in ``Detection.mismatch`` (the model does not fit
    that joint), not as a fault event; when it is beyond that level for more than half
    of the analysed time too, its later events are set aside with it.
    """
    settings = settings.for_scheme(result.scheme)
    u = np.asarray(u, dtype=np.float64)
    t_ns = np.asarray(t_ns, dtype=np.int64)
    _check(result, u, t_ns)
    joints = tuple(result.joint_names)
    t_s = np.asarray(result.t_s, dtype=np.float64)
    r = np.asarray(result.r, dtype=np.float64)
    N = r.shape[0]
    segs = _segments(segments, N)
    _check_finite(t_s, r, u, joints, segs)
    act = _actuated(result, actuated)
    gains = observer_gains(result)

    # each segment's median sampling interval, once for every filter and window below
    dts = [median_dt(t_s[s0:s1]) for s0, s1 in segs]
    whole_dt = dts[0] if segs == [(0, N)] else median_dt(t_s)

    def detection_filter(x: FloatArray) -> FloatArray:
        """The detection filter (moving average, low-pass) of ``x`` by columns, per segment."""
        return filter_signal(
            t_s, x, window_s=_win(settings), lowpass_tau_s=settings.lowpass_tau_s,
            segments=segs, dts=dts,
        )  # fmt: skip

    rf = detection_filter(r)

    def applied(i: int) -> FloatArray:
        """Joint i's applied torque estimate ū − r̄ (r estimates u_f by (5)); a passive
        joint applies none. Made only for a threshold that needs it, one joint at a time
        (each column is filtered on its own): on long logs (N, n) arrays are the peak."""
        if not act[i]:
            return np.zeros(N)
        uf = detection_filter(u[:, i : i + 1])[:, 0]
        return np.subtract(uf, rf[:, i], out=uf)

    blanked = blank_mask(t_s, segs, settings.blank_s)
    levels: list[FloatArray | None] | None = None
    if settings.profile is not None:
        if qd is None:
            raise UsageError("detection: a threshold model (profile) needs the velocities q̇")
        models = [settings.profile.get(j) for j in joints]
        key = ("levels", _win(settings), tuple(segs), repr(models))
        if shared is not None and key in shared:
            levels = shared[key]
        else:
            if shared is not None:
                # one set of levels at a time, let go before this one is made: another
                # filter window's (the nominal scheme's) serves no later scheme of this
                # window. Their medians go too (``fault_thresholds`` keys them by id)
                for stale in [k for k in shared if k[0] in ("levels", "h_inf")]:
                    del shared[stale]
            # the model's h(t), one joint at a time: the smoothed signals it reads are
            # let go before the next joint's are made (each column is filtered on its own)
            qd64 = np.asarray(qd, dtype=np.float64)
            levels = []
            for i, coeffs in enumerate(models):
                if coeffs is None:
                    levels.append(None)
                    continue
                col = slice(i, i + 1)
                # only the signals the model reads (a joint's model may be a constant)
                (features,) = threshold_features(
                    t_s, qd64[:, col], u[:, col], _win(settings), segs, dts=dts,
                    names=features_used(coeffs),
                )  # fmt: skip
                levels.append(profile_threshold(dict(coeffs), features, N))
                del features
            if shared is not None:
                shared[key] = levels
    tau_b = float(settings.baseline_tau_s or 0.0)
    tracked = tau_b > 0

    # the slow level's low-pass gains, once for every joint's column (the noise-scale
    # threads share them)
    slow_gains = [lowpass_gains(t_s[s0:s1], tau_b) for s0, s1 in segs] if tracked else None

    def rf_scales(i: int) -> FloatArray:
        """Joint i's r̄ less its slow level when that is followed, whose noise scales a
        threshold (per segment: the slow level restarts where the observers do); made
        only if a threshold needs it, one column at a time (each is filtered on its own)."""
        if not tracked:
            return rf[:, i]
        col = rf[:, i : i + 1]
        slow = filter_signal(
            t_s, col, window_s=0.0, lowpass_tau_s=tau_b, segments=segs, gains=slow_gains
        )
        return np.subtract(col, slow, out=slow)[:, 0]

    h_f, info = fault_thresholds(
        t_s,
        rf_scales,
        applied,
        joints,
        settings=settings,
        segments=segs,
        blanked=blanked,
        u=u,
        levels=levels,
        init_fraction=_init_fraction(result),
        scheme=result.scheme,
        window_samples=samples_for(_win(settings), whole_dt),
        tracked=tracked,
        memo=shared,
        drop_levels=shared is None,  # kept for the next scheme only when there is one
    )
    del levels
    slow_gains = None  # (the thresholds are made: rf_scales is not called again)
    # the warning level h_w = warning_fraction · h_f is made where it is used (per joint
    # below, per sample in the baseline follower), not held beside h_f
    wf = settings.warning_fraction
    base: FloatArray | None = None
    if tracked:
        base = track_baseline(
            t_s, rf, h_f, blanked, tau_s=tau_b, release=settings.release_fraction, fraction=wf
        )
        rf -= base  # r̄ − b, in place (its column of r̄ is filtered again if ever needed)

    def raw_filtered(i: int) -> FloatArray:
        """Joint i's r̄ before the baseline was taken off (for a mismatch's size)."""
        if not tracked:
            return rf[:, i]
        return detection_filter(r[:, i : i + 1])[:, 0]

    live_all = ~blanked

    events: list[Event] = []
    mismatch: list[JointMismatch] = []
    # the events of every joint first, then joint by joint: its events classified (in
    # chunks side by side where there are enough: each fit reads only its joint's r and
    # u), merged, screened and recorded
    per_joint: list[tuple[list[Found], dict[int, int]]] = []
    #: per joint, the fraction of the analysed time |r̄| is beyond the warning level
    beyond: list[float] = []
    n_live = int(np.count_nonzero(live_all))
    # one joint at a time: side by side, each joint's |r̄| and interval temporaries would
    # be held at once (+80 MB at the peak of an hour's 2-joint run) for no time gained
    for i in range(len(joints)):
        # joint i's r̄ and h_f as the columns they are: |r̄| and h_w = wf·h_f are made
        # sample by sample by the compiled passes (on an hour each would be 29 MB)
        x_i, h_i = rf[:, i], h_f[:, i]
        # np.mean of the live samples' comparison, as a count
        over = count_beyond(x_i, h_i, wf, live_all)
        beyond.append(over / n_live if n_live else 0.0)
        found: list[Found] = []
        # per segment: the first sample an event may start on, plus the start-up the
        # filter (m samples) and the residual (3/K after r(0) = 0, beyond the blanking)
        # need before an offset present from the start shows
        first_idx: dict[int, int] = {}
        for (s0, s1), dt in zip(segs, dts, strict=True):
            if s1 - s0 < 1:
                continue
            ts = t_s[s0:s1]
            m = samples_for(_win(settings), dt)
            first_live = int(np.argmax(live_all[s0:s1]))  # the segment's first unblanked
            if live_all[s0 + first_live]:
                settle = max(0.0, 3.0 / gains[i] - settings.blank_s)
                extra = math.ceil(settle / dt) if dt > 0 else 0
                first_idx[s0] = s0 + first_live + m + extra
            for iv in intervals(
                ts,
                x_i[s0:s1],
                wf,
                h_i[s0:s1],
                blanked[s0:s1],
                release_fraction=settings.release_fraction,
                min_duration_s=settings.min_duration_s,
                merge_gap_s=settings.merge_gap_s,
            ):
                start, stop = s0 + iv.start, s0 + iv.stop
                confirm = s0 + (iv.fault_confirm if iv.fault_confirm >= 0 else iv.confirm)
                found.append(Found(start, stop, iv.fault_confirm >= 0, confirm, m, s0, s1))
        for k, f in enumerate(found):
            # the quiet after an event, up to the next one: evidence of how it ended
            nxt = found[k + 1] if k + 1 < len(found) else None
            f.tail = nxt.start if nxt is not None and nxt.seg_start == f.seg_start else f.seg_stop
        del x_i, h_i
        per_joint.append((found, first_idx))
    n_events = sum(len(found) for found, _ in per_joint)
    workers = None if n_events >= _PARALLEL_EVENTS else 1
    for i, joint in enumerate(joints):
        found, first_idx = per_joint[i]
        # the joint's columns made contiguous once, not by each compiled chunk of events,
        # and for one joint at a time (on a 7-joint hour each pair is 58 MB); not at all
        # when there is nothing to classify. The fit sees the fault measured from the
        # level before it, r − b
        r_i, u_i = r[:, i], u[:, i]
        if found:
            if base is not None:
                r_i = r_i - base[:, i]
            r_i, u_i = np.ascontiguousarray(r_i), np.ascontiguousarray(u_i)
        ctx = JointFit(t_s, r_i, u_i, act[i], gains[i], settings)
        fits = _classified(found, ctx, workers)
        found, fits = merge_fragments(found, fits, ctx)
        del ctx, r_i, u_i
        frac = beyond[i]
        # an event that is already on at the first analysed sample has no onset
        from_start = [k for k, f in enumerate(found) if f.start <= first_idx.get(f.seg_start, -1)]
        # a short excursion at the start is the observers' and filters' start-up (the
        # adaptive estimates settling, an r(0) = 0 transient), not a lasting mismatch:
        # it is not an event either
        span = float(t_s[live_all][-1] - t_s[live_all][0]) if live_all.any() else 0.0
        startup = [
            k for k in from_start
            if t_s[found[k].stop - 1] - t_s[found[k].start] < min(STARTUP_S, 0.2 * span)
        ]  # fmt: skip
        if startup:
            found = [f for k, f in enumerate(found) if k not in startup]
            fits = [x for k, x in enumerate(fits) if k not in startup]
            from_start = []
        if from_start:
            # off from the start and beyond the warning level most of the time: the
            # joint's later events are the same mismatch, not faults
            whole = frac > 0.5
            drop = set(range(len(found))) if whole else set(from_start)
            mismatch.append(
                mismatch_of(
                    joint, raw_filtered(i)[live_all], frac, len(drop), result.scheme, whole=whole
                )
            )
            found = [f for k, f in enumerate(found) if k not in drop]
            fits = [x for k, x in enumerate(fits) if k not in drop]
        # each event's largest |r̄| of all events at once; the mean is np.mean's own sum
        # (NumPy's pairwise add.reduce) over the count, without its per-call overhead
        peaks = abs_argmax(
            rf[:, i],
            np.array([f.start for f in found], np.int64),
            np.array([f.stop for f in found], np.int64),
        ).tolist()
        for f, (kind, fit), k_peak in zip(found, fits, peaks, strict=True):
            seg_r = rf[f.start : f.stop, i]
            mean = float(np.add.reduce(seg_r)) / (f.stop - f.start)
            peak = float(seg_r[k_peak])
            fit["confirm_s"] = float(t_s[f.confirm])
            events.append(
                Event(
                    joint=joint,
                    start_s=float(t_s[f.start]),
                    end_s=float(t_s[f.stop - 1]),
                    start_ns=int(t_ns[f.start]),
                    end_ns=int(t_ns[f.stop - 1]),
                    peak=peak,
                    mean=mean,
                    sign=1 if (mean if mean != 0 else peak) >= 0 else -1,
                    level="fault" if f.fault else "warning",
                    kind=kind,
                    fit=fit,
                    scheme=result.scheme,
                    candidate=candidate(fit) if kind == "unknown" else "",
                )
            )
    del base
    events.sort(key=lambda e: (e.start_s, joints.index(e.joint)))

    eff = settings.to_dict()
    eff["thresholds"] = info
    eff["filter"] = _filter_info(settings, whole_dt)
    eff["K"] = dict(zip(joints, gains, strict=True))
    eff["actuated"] = dict(zip(joints, act, strict=True))
    return Detection(
        events=events,
        r_filtered=rf,
        threshold_fault=h_f,
        warning_fraction=wf,
        settings=eff,
        joint_names=joints,
        scheme=result.scheme,
        blanked=blanked,
        mismatch=mismatch,
    )


def _classified(
    found: Sequence[Found], ctx: JointFit, workers: int | None
) -> list[tuple[FaultKind, dict[str, float]]]:
    """Type and fit of each of one joint's events, in compiled chunks of
    ``_CHUNK_EVENTS``; in ``workers`` threads side by side, the costliest chunks (most
    samples) first so no thread is left with a long one."""
    chunks = [
        (lo, min(lo + _CHUNK_EVENTS, len(found))) for lo in range(0, len(found), _CHUNK_EVENTS)
    ]

    def fit_chunk(k: int) -> list[tuple[FaultKind, dict[str, float]]]:
        lo, hi = chunks[k]
        return ctx.classify_all(found[lo:hi])

    def samples(k: int) -> int:
        lo, hi = chunks[k]
        return sum(f.stop - f.start for f in found[lo:hi])

    parts = thread_map(
        fit_chunk,
        len(chunks),
        workers=workers,
        order=sorted(range(len(chunks)), key=lambda k: -samples(k)),
    )
    return [fit for part in parts for fit in part]


def _init_fraction(result: ResidualResult) -> float:
    raw = result.settings.get("init_fraction", 1.0)
    try:
        f = float(raw)
    except (TypeError, ValueError):
        return 1.0
    return f if math.isfinite(f) and f > 0 else 1.0
