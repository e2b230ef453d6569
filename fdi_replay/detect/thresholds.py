"""Per-joint thresholds: fixed, calibrated from a fault-free window or log, adaptive."""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any, cast

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fdi_replay.detect.filters import filter_signal
from fdi_replay.detect.numeric import gradient, median_large
from fdi_replay.detect.settings import DetectSettings, per_joint
from fdi_replay.errors import UsageError
from fdi_replay.parallel import thread_map

__all__ = [
    "blank_mask",
    "envelope_of",
    "fault_thresholds",
    "noise_scales",
    "profile_threshold",
    "robust_scale",
    "threshold_features",
]

#: 1/Φ⁻¹(3/4): makes the median absolute deviation a consistent estimate of σ
_MAD_TO_SIGMA = 1.4826
#: √(π/2): makes the mean absolute deviation a consistent estimate of σ
_MEAN_AD_TO_SIGMA = 1.2533

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def blank_mask(t_s: FloatArray, segments: Sequence[tuple[int, int]], blank_s: float) -> BoolArray:
    """True where a sample is within ``blank_s`` of its segment's first sample."""
    mask = np.zeros(t_s.shape[0], dtype=bool)
    covered = np.zeros(t_s.shape[0], dtype=bool)
    for start, stop in segments:
        if stop <= start:
            continue
        covered[start:stop] = True
        mask[start:stop] = t_s[start:stop] < t_s[start] + blank_s
    mask |= ~covered  # samples outside every segment never raise events
    return mask


def envelope_of(
    t_s: FloatArray,
    r_filtered: FloatArray,
    joints: Sequence[str],
    window: tuple[float, float] | None,
    blanked: BoolArray,
) -> dict[str, float]:
    """Max |r̄| per joint over ``window`` (whole log if None), blanked samples excluded."""
    sel = ~blanked
    if window is not None:
        sel &= (t_s >= window[0]) & (t_s <= window[1])
    if not sel.any():
        span = f"{window[0]:g}:{window[1]:g} s" if window is not None else "the log"
        raise UsageError(
            f"detection: calibration window {span} holds no usable sample "
            f"(log is {t_s[-1] - t_s[0]:.3f} s long, blanking excluded); choose another window"
        )
    peak = np.abs(r_filtered[sel]).max(axis=0)
    return {j: float(peak[i]) for i, j in enumerate(joints)}


#: −x beyond which exp(x) is 0 in doubles (it is below half the least subnormal, 2⁻¹⁰⁷⁵,
#: from x < −745.14 on)
_EXP_UNDERFLOW = 750.0


@njit(cache=True, nogil=True)
def _adaptive_column(  # noqa: PLR0917
    h: FloatArray,
    i: int,
    base: float,
    level: bool,
    gain: FloatArray,
    margin: FloatArray,
    eps_w: FloatArray,
) -> None:  # pragma: no cover - compiled
    """Column ``i`` of h_f ← (h_∞ if ``level`` else the model's h(t) it holds) ·
    (1 + (β − 1) w(t)) [+ |ū − r̄| · ε w_ε(t) where ``margin`` is given], sample by
    sample: the same products and sum as the whole-column NumPy steps, in one pass."""
    with_margin = margin.shape[0] > 0
    for k in range(h.shape[0]):
        x = (base if level else h[k, i]) * gain[k]
        if with_margin:
            x += abs(margin[k]) * eps_w[k]
        h[k, i] = x


def _decay(
    t_s: FloatArray, segments: Sequence[tuple[int, int]], blank_s: float, tau_s: float
) -> FloatArray:
    """w(t) = exp(−(t − t_b)/τ) after blanking (1 before), per segment; 1 if τ = ∞."""
    w = np.ones(t_s.shape[0])
    if not np.isfinite(tau_s):
        return w
    for start, stop in segments:
        if stop <= start:
            continue
        tb = t_s[start] + blank_s
        # exp(−clip(t − t_b, 0)/τ), the steps in place in w's own rows (no temporary: an
        # hour's (N,) is 29 MB, and this is made at detection's peak); exp is taken only
        # where it is not 0 in doubles (past 745 τ it underflows, and with τ_a = 1 s that
        # is most of a long log: exp is the costly step)
        seg = w[start:stop]
        np.subtract(t_s[start:stop], tb, out=seg)
        np.clip(seg, 0.0, None, out=seg)
        np.negative(seg, out=seg)
        np.divide(seg, tau_s, out=seg)
        under = np.less_equal(seg, -_EXP_UNDERFLOW)
        np.exp(seg, out=seg, where=~under)
        seg[under] = 0.0
        del under
    return w


@njit(cache=True, nogil=True)
def _track(  # noqa: PLR0917 - a compiled loop takes its arrays positionally
    t: FloatArray,
    x: FloatArray,
    h: FloatArray,
    fraction: float,
    blocked: BoolArray,
    tau: float,
    release: float,
    out: FloatArray,
) -> None:
    b = 0.0
    alarm = False
    for k in range(x.shape[0]):
        if blocked[k]:
            b = 0.0
            alarm = False
            out[k] = 0.0
            continue
        d = x[k] - b
        h_w = fraction * h[k]  # the warning level, made here: no (N,) array of it
        if alarm:
            if abs(d) < release * h_w:
                alarm = False
        elif abs(d) > h_w:
            alarm = True
        if not alarm and k > 0:
            b += (1.0 - np.exp(-(t[k] - t[k - 1]) / tau)) * (x[k] - b)
        out[k] = b


def track_baseline(
    t_s: FloatArray,
    rf: FloatArray,
    h_w: FloatArray,
    blocked: BoolArray,
    *,
    tau_s: float,
    release: float,
    fraction: float = 1.0,
) -> FloatArray:
    """The residual's slow baseline b(t), per joint: a first-order follower of r̄ with
    time constant ``tau_s`` that starts at 0 after each blanking and holds while
    |r̄ − b| is beyond the warning level (until it falls below ``release``·h_w), so a
    fault is measured from the level before it and never absorbed.

    Under adaptation the fault-free residual sits at −(Y_α θ̃_α + Ẏ_p θ̃_p) (8), a level
    that moves only as slowly as θ̂ converges and the robot's configuration changes;
    thresholding r̄ − b instead of r̄ measures that level rather than bounding it.
    ``fraction``: the warning level is ``fraction``·``h_w`` (pass h_f and the warning
    fraction: the level is made sample by sample, not as an array).
    """
    out = np.zeros_like(rf)
    blocked = np.ascontiguousarray(blocked)

    def column(i: int) -> None:
        # the columns as they are (strided views, no copies), each joint in its own
        # thread beside the others (_track releases the GIL)
        _track(
            t_s, rf[:, i], h_w[:, i], float(fraction), blocked, float(tau_s), float(release),
            out[:, i],
        )  # fmt: skip

    thread_map(column, rf.shape[1])
    return out


def robust_scale(x: FloatArray) -> float:
    """σ̂ = 1.4826 · median |x − median x|: the noise scale of ``x``, robust to a fault
    (or any excursion) covering less than half of the samples; at least 1.2533 · mean
    |x − median x|, which a quantized signal cannot collapse to 0."""
    if x.size == 0:
        return 0.0
    med = median_large(x)
    dev = np.subtract(x, med)
    np.abs(dev, out=dev)
    # the MAD collapses to 0 on a quantized or mostly constant signal (more than half
    # of the deviations exactly 0); the mean absolute deviation (×√(π/2), Gaussian-
    # consistent) then keeps the scale of the rest. (median_large: NumPy's median, its
    # middle found by the values' bits on a long log)
    mean_ad = float(np.mean(dev))
    mad = median_large(dev)
    return max(_MAD_TO_SIGMA * mad, _MEAN_AD_TO_SIGMA * mean_ad)


def noise_scales(rf: FloatArray, live: BoolArray, window: int) -> tuple[float, float]:
    """(σ̂_fast, σ̂) of one joint's filtered residual r̄ over the ``live`` samples.

    σ̂_fast is the robust scale of r̄_k − r̄_{k−m} (m = the filter window, so the
    two are independent samples of white noise) divided by √2: the residual's noise,
    which a fault — a slow signal next to it — enters only at its edges. σ̂ is the
    robust scale of r̄ itself, which also holds the slow model error (adaptation
    transients, unmodelled dynamics) and is not inflated by a fault covering less
    than half of the log.
    """
    x = rf[live]
    m = max(int(window), 1)
    fast = 0.0
    if x.shape[0] > m:
        d = np.subtract(x[m:], x[:-m])
        fast = robust_scale(np.divide(d, np.sqrt(2.0), out=d))
        del d
    return fast, robust_scale(x)


def threshold_features(
    t_s: FloatArray,
    qd: FloatArray,
    u: FloatArray,
    window_s: float,
    segments: Sequence[tuple[int, int]],
    *,
    dts: Sequence[float] | None = None,
    names: Collection[str] | None = None,
) -> list[dict[str, FloatArray]]:
    """Per joint the signals a threshold model scales with, smoothed like r̄:
    ``qd`` (q̇), ``qdd`` (q̈, the slope of the smoothed q̇), ``u`` and ``du`` (the
    command's mean absolute deviation from its moving average: chatter, which an
    actuator lag turns into torque error) and ``qdd_h`` (|q̈|·h, h the sample period:
    a velocity differenced over h is off by about q̈·h/2, which p̂ = M q̇ carries into r
    — what a slow log adds). ``dts``: each segment's median sampling interval, if known.
    ``names``: only these features (default all; :func:`features_used` gives a model's)."""
    want = set(FEATURES if names is None else names)

    def smooth(x: FloatArray) -> FloatArray:
        return filter_signal(
            t_s, x, window_s=window_s, lowpass_tau_s=0.0, segments=segments, dts=dts
        )

    n = qd.shape[1]
    out: list[dict[str, FloatArray]] = [{} for _ in range(n)]

    def put(name: str, columns: FloatArray) -> None:
        """Feature ``name`` of every joint: its column of ``columns``."""
        for i in range(n):
            out[i][name] = columns[:, i]

    if want & {"qd", "qdd", "qdd_h"}:
        qdf = smooth(qd)
        if want & {"qdd", "qdd_h"}:
            qdd = np.zeros_like(qdf)
            for a, b in segments:
                if b - a > 2:  # np.gradient, compiled
                    qdd[a:b] = gradient(np.ascontiguousarray(qdf[a:b]), t_s[a:b])
            if "qdd_h" in want:
                h = np.zeros(t_s.shape[0])
                for a, b in segments:
                    if b - a > 2:
                        h[a + 1 : b] = np.diff(t_s[a:b])
                        h[a] = h[a + 1]
                h = smooth(h)
                for i in range(n):
                    out[i]["qdd_h"] = np.abs(qdd[:, i]) * h
                del h
            if "qdd" in want:
                put("qdd", qdd)
            del qdd
        if "qd" in want:
            put("qd", qdf)
        del qdf
    if want & {"u", "du"}:
        uf = smooth(u)
        if "du" in want:
            put("du", smooth(np.abs(u - uf)))
        if "u" in want:
            put("u", uf)
        del uf
    return [{k: d[k] for k in FEATURES if k in d} for d in out]


#: a threshold model's coefficients and the features they scale, in the order of the sum
_TERMS = (("c_qd", "qd"), ("c_qdd", "qdd"), ("c_u", "u"), ("c_du", "du"), ("c_qddh", "qdd_h"))
#: the features :func:`threshold_features` makes
FEATURES = tuple(name for _, name in _TERMS)


def features_used(coeffs: Mapping[str, float]) -> frozenset[str]:
    """The features a threshold model's h(t) reads: those of its nonzero coefficients."""
    return frozenset(name for key, name in _TERMS if float(coeffs.get(key, 0.0)))


def profile_threshold(
    coeffs: dict[str, float], features: dict[str, FloatArray], n: int | None = None
) -> FloatArray:
    """A threshold model's h(t) = c0 + c_qd|q̇| + c_qdd|q̈| + c_u|u| + c_du|Δu|
    + c_qddh|q̈|h [N·m].

    ``features`` holds the joint's ``qd``, ``qdd``, ``u``, ``du`` and ``qdd_h`` (already smoothed
    over the detection filter); missing ones count as 0. ``n``: the number of samples,
    needed only when ``features`` is empty. A model that reads none of them is the
    constant c0: then h is a read-only view of that one number, not n copies.
    """
    if n is None:
        n = next(iter(features.values())).shape[0]
    c0 = float(coeffs.get("c0", 0.0))
    if not any(float(coeffs.get(key, 0.0)) and name in features for key, name in _TERMS):
        return np.broadcast_to(np.float64(c0), (n,))
    h = np.full(n, c0)
    for key, name in _TERMS:
        c = float(coeffs.get(key, 0.0))
        if c and name in features:
            h += c * np.abs(features[name])
    return h


@njit(cache=True, nogil=True)
def _mean_squares(u: FloatArray, sel: BoolArray) -> FloatArray:  # pragma: no cover - compiled
    """Per column the mean of u² over the rows ``sel`` picks, summed row after row as
    ``np.mean(u[sel] ** 2, axis=0)`` sums a C-ordered array (without its copy: an hour
    of a 7-joint arm is 200 MB)."""
    n, m = u.shape
    acc = np.zeros(m)
    rows = 0
    for k in range(n):
        if sel[k]:
            rows += 1
            for j in range(m):
                acc[j] += u[k, j] * u[k, j]
    for j in range(m):
        acc[j] /= rows
    return acc


def _torque_floor(u: FloatArray, sel: BoolArray) -> list[float]:
    """1 % of each joint's torque scale (RMS of u; the largest joint's if u is 0)."""
    if not sel.any():
        sel = np.ones(u.shape[0], dtype=bool)
    c = np.ascontiguousarray(u, dtype=np.float64)
    rms = np.sqrt(_mean_squares(c, sel)) if u.size else np.zeros(u.shape[1])
    top = float(rms.max()) if rms.size else 0.0
    return [max(0.01 * (float(v) if v > 0 else top), 1e-9) for v in rms]


def fault_thresholds(
    t_s: FloatArray,
    r_filtered: FloatArray | Callable[[int], FloatArray],
    applied: FloatArray | Callable[[int], FloatArray],
    joints: Sequence[str],
    *,
    settings: DetectSettings,
    segments: Sequence[tuple[int, int]],
    blanked: BoolArray,
    u: FloatArray | None = None,
    levels: list[FloatArray | None] | None = None,
    init_fraction: float = 1.0,
    scheme: str = "",
    window_samples: int = 1,
    tracked: bool = False,
    memo: dict[tuple[Any, ...], Any] | None = None,
    drop_levels: bool = False,
) -> tuple[FloatArray, dict[str, Any]]:
    """Fault threshold ``h_f`` (N, n) and a JSON-ready record of how it was made.

    ``r_filtered``: (N, n) the filtered residual whose noise (or calibration window)
    sets a level, or a function that makes the column of joint i (called at most once
    per joint, only for the joints that need it; the noise scales' threads each make
    their own); ``applied``: (N, n) estimate of the applied torque (ū − r̄, 0 on passive
    joints) that the model-uncertainty term scales with, or a function that makes the
    column of joint i (called only for the joints that need it).
    ``u``: the commanded torques (for the default floor); ``levels``: per joint the
    threshold model's h(t) (:func:`profile_threshold` of ``settings.profile``; None where
    a joint has none); ``init_fraction``: where the adaptive estimates started
    (θ̂(0) = f·θ), which sets the default uncertainty margin. ``memo``: a dict kept
    across the schemes of one log (the same ``u``, stamps and ``levels``), where the
    numbers that do not depend on the residual (the torque floor, a threshold model's
    median level) are kept for the next scheme. ``drop_levels``: each joint's entry of
    ``levels`` is set to None once its h_f is made (a caller that keeps them for no other
    scheme: on a 7-joint hour each is 29 MB).
    """
    segs_key = (float(settings.blank_s), tuple((int(a), int(b)) for a, b in segments))
    N, n = t_s.shape[0], len(joints)

    # joint i's r̄: a column of the array, or made by the function (only if it is needed)
    def rf_of(i: int) -> FloatArray:
        return r_filtered(i) if callable(r_filtered) else r_filtered[:, i]

    def applied_of(i: int) -> FloatArray:
        return applied(i) if callable(applied) else applied[:, i]

    fixed = (
        per_joint(settings.threshold, joints, "threshold")
        if settings.threshold is not None
        else None
    )
    if settings.floor is not None:
        floor = per_joint(settings.floor, joints, "floor")
    else:
        # of the log's commands (when given): the same for every scheme of the log
        key = ("floor", *segs_key)
        if u is not None and memo is not None and key in memo:
            floor = memo[key]
        else:
            cmd = u if u is not None else np.column_stack([applied_of(i) for i in range(n)])
            floor = _torque_floor(cmd, ~blanked)
            if u is not None and memo is not None:
                memo[key] = floor
            del cmd
    if settings.uncertainty is not None:
        eps = float(settings.uncertainty)
    elif scheme == "nominal":
        eps = 0.0
    else:
        eps = 1.5 * abs(1.0 - float(init_fraction))
    env_window: dict[str, float] | None = None
    if settings.calibrate is not None:
        every = np.column_stack([rf_of(i) for i in range(n)])
        env_window = envelope_of(t_s, every, joints, settings.calibrate, blanked)
        del every
    # with the slow level followed (``tracked``), the margin for the estimates' start
    # error hands over to the follower: it decays over two of its time constants
    eps_tau = settings.uncertainty_tau_s
    if tracked and settings.baseline_tau_s:
        eps_tau = min(eps_tau, 0.5 * float(settings.baseline_tau_s))
    # the joints' common factors of h_f(t) below, made when a joint first needs them:
    # 1 + (β − 1) w(t) and ε w_ε(t), w = exp(−(t − t_b)/τ) after blanking (``_decay``)
    gain_t: FloatArray | None = None
    eps_t: FloatArray | None = None
    # each joint's column contiguous (an (N, n) view of an (n, N) array): h_f is made,
    # and read by detection and the report, one joint's column at a time
    h = np.empty((n, N)).T
    info: dict[str, Any] = {}

    def envelope_for(joint: str) -> float | None:
        if settings.envelope is not None and joint in settings.envelope:
            return float(settings.envelope[joint])
        return env_window[joint] if env_window is not None else None

    def model_of(i: int, joint: str) -> tuple[dict[str, float], FloatArray] | None:
        """Joint i's threshold model and its h(t), where it has both."""
        if settings.profile is None or joint not in settings.profile or levels is None:
            return None
        model_h = levels[i]
        return None if model_h is None else (dict(settings.profile[joint]), model_h)

    def source_of(i: int, joint: str) -> str:
        """Where joint i's level comes from, in this precedence: a calibration source >
        --threshold > the threshold model > the log's noise."""
        if envelope_for(joint) is not None and settings.mode_of(joint) != "fixed":
            return "calibrated"
        if fixed is not None:
            return "fixed"
        return "profile" if model_of(i, joint) is not None else "noise"

    sources = [source_of(i, joint) for i, joint in enumerate(joints)]
    # the joints whose level is the log's noise: their noise scales side by side, in
    # threads (medians of the whole log, GIL released)
    noisy = [i for i, source in enumerate(sources) if source == "noise"]
    scales: dict[int, tuple[float, float]] = {}
    if noisy:
        live = ~blanked  # made here, once: not by each thread

        def scale(k: int) -> tuple[float, float]:
            # each thread makes its joint's r̄ (when it is made at all) and lets it go:
            # one column per thread held, not every joint's at once
            return noise_scales(rf_of(noisy[k]), live, window_samples)

        scales = dict(zip(noisy, thread_map(scale, len(noisy)), strict=True))
        del live
    for i, joint in enumerate(joints):
        mode = settings.mode_of(joint)
        env = envelope_for(joint)
        if mode == "calibrated" and env is None:
            raise UsageError(
                f"detection: joint {joint} uses calibrated thresholds but no calibration "
                "window (--calibrate START:END) or fault-free envelope was given"
            )
        rec: dict[str, Any] = {"mode": mode}
        base_t: FloatArray | None = None
        source = sources[i]
        if source == "calibrated":
            base = max(floor[i], settings.margin * cast(float, env))
            rec.update(envelope=env, source=source)
        elif source == "fixed":
            base = cast(list[float], fixed)[i]
            rec["source"] = source
        elif source == "profile":
            profile, model_h = cast(tuple[dict[str, float], FloatArray], model_of(i, joint))
            # max(h(t), floor) straight into joint i's column of h_f, which the
            # adaptive factors below then scale in place
            base_t = np.maximum(model_h, floor[i], out=h[:, i])
            # its median of the model's h(t), the same for every scheme (``levels`` is
            # one list, kept across them with ``memo``)
            h_key = ("h_inf", id(model_h), floor[i], *segs_key)
            if memo is not None and h_key in memo:
                base = memo[h_key]
            else:
                live_t = base_t[~blanked]  # a copy already: the median may sort it in place
                base = (
                    float(np.median(live_t, overwrite_input=True))
                    if live_t.size
                    else float(base_t[0])
                )
                del live_t
                if memo is not None:
                    memo[h_key] = base
            del model_h
            if drop_levels and levels is not None:
                levels[i] = None  # h[:, i] holds what h_f needs of it
            rec.update(source=source, profile=profile)
        else:
            sigma, slow = scales[i]
            base = max(floor[i], settings.noise_k * sigma, settings.slow_k * slow)
            rec.update(
                source=source,
                sigma=sigma,
                sigma_slow=slow,
                noise_k=settings.noise_k,
                slow_k=settings.slow_k,
            )
        rec.update(h_inf=base, floor=floor[i])
        level = base_t is None  # h[:, i] is h_∞ (else it holds the model's h(t))
        del base_t
        if mode != "adaptive" and level:
            h[:, i] = base
        if mode == "adaptive":
            # h_f(t) = h_∞ (1 + (β − 1) w(t)) + ε w_ε(t) |ū(t)|, w = exp(−(t − t_b)/τ_a)
            if gain_t is None:  # in place: 1 + (β − 1) w, w's array reused
                gain_t = _decay(t_s, segments, settings.blank_s, settings.adapt_tau_s)
                np.multiply(gain_t, settings.adapt_gain - 1.0, out=gain_t)
                np.add(gain_t, 1.0, out=gain_t)
            margin = eps_w = gain_t[:0]  # (none)
            if eps > 0:
                if eps_t is None:
                    eps_t = _decay(t_s, segments, settings.blank_s, eps_tau)
                    np.multiply(eps_t, eps, out=eps_t)
                margin, eps_w = np.ascontiguousarray(applied_of(i)), eps_t
            _adaptive_column(h, i, base, level, gain_t, margin, eps_w)
            del margin, eps_w
            rec.update(
                adapt_gain=settings.adapt_gain,
                adapt_tau_s=settings.adapt_tau_s,
                uncertainty=eps,
                uncertainty_tau_s=eps_tau,
            )
        info[joint] = rec
    return h, info
