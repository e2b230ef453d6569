"""Fault type of one event from its residual and the joint's commanded torque.

The residual is a first-order lag of the fault torque, (5) ṙ = −K r + K u_f, so each
candidate fault signal is passed through the same lag before it is compared with r:

* bias          u_f = b                 r ≈ b·L[1]
* partial loss  u_f = c·u, 0 < c < 1    r ≈ c·L[u]
* total failure u_f = u                 r ≈ L[u]
* saturation    u_f = u − clip(u, ±s)   r ≈ L[u − clip(u, ±s)]

where L is the lag 1/(1 + s/K) started from rest at the window's first sample. The
lag's unknown state there is one more regressor, its free response r₀·e^{−K(t−t₀)},
so the window may start after the fault did. It may also start before (an event
opened by a pre-fault excursion): the onset t_on of u_f·H(t − t_on) is searched over
the first 0.3 s of the window and kept (``fit["onset_s"]``) only when it fits
significantly better than an onset at the window start. The last ``2/K + window`` seconds of
the event are left out (there the fault has usually ended and r decays back). When
the residual was smoothed for detection, the same linear filter is applied to r and
to every candidate, which keeps the model exact.

Fit quality: ``rms`` of the fit residual and ``r2 = 1 − Σe²/Σr²`` (uncentred — a
constant r is explained by a constant model with r2 ≈ 1, which the centred R² would
not show). Choice: each model is compared with the general fit b + c·u; its excess
``(rms² − rms_general²)`` is measured in noise variances per independent sample
(``f_bias``, ``f_cu``; the smoothing makes about one independent sample per filter
length). The c·u family (partial, or total when 0.8 ≤ c ≤ 1.2) wins when its excess
is the smaller and bias's is significant (> 4). When neither is significantly worse —
the commanded torque barely varies in the window, so L[1] and L[u] are collinear, or
noise dominates — bias is chosen by parsimony and ``fit["ambiguous"] = 1``.
``fit["mixed"] = 1`` when both are significantly worse than b + c·u together (e.g. a
fault seen through a model error that scales with u). Saturation is chosen when its
fit is significantly better than the chosen one; when it is no worse, by how the event
ended: over the quiet after the event (at most 0.5 s, before any next event on the
joint) each model is continued with its window coefficients, and saturation wins when
it fits that tail significantly better and explains at least half of the chosen
model's misfit there (``tail_s``, ``rms_tail``, ``rms_tail_saturation``). Where |u|
varies little in the window, u − s·sign u and c·u fit alike, but a saturation's
residual returns to zero where |u| falls below its limit while u goes on, which a
bias or a partial loss (without an end of its own) does not. A best r2 below 0.5 gives
``unknown``. On a passive joint (no actuator) any fault is a total failure of the
commanded torque.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from fdi_replay.detect.filters import median_1d
from fdi_replay.detect.fits import WindowFilter, lstsq_many, onset_rms, saturation_rms, tail_rms
from fdi_replay.results import FaultKind

__all__ = ["MIN_R2", "classify"]

FloatArray = NDArray[np.float64]
Method = Literal["batched", "reference"]

_SMOOTH_S = 0.05  # the fit's moving average [s] (at least the detection's)
_SIGNIFICANT = 4.0  # excess over the best fit, in noise variances per independent sample
#: the evidence bar: a type is given only when its fit explains at least half of the
#: (filtered) residual's energy, R² ≥ 0.5; below it the event is "unknown" with its
#: best candidate named
MIN_R2 = 0.5
_ONSET_S = 0.3  # onset searched over the first 0.3 s (at most a third) of the window
_ONSET_STEPS = 31
_MAX_FIT_S = 60.0  # a long event is classified on its first minute
_TOTAL_BAND = (0.8, 1.2)  # c in this band reads as total failure
_MIN_SAMPLES = 10
_TAIL_S = 0.5  # the quiet after an event compared, at most (before any next event)
_LEVEL_Q = np.linspace(0.05, 0.95, 19)  # saturation levels: these quantiles of |u| …
_LEVEL_LOW = np.linspace(0.2, 1, 17)  # … and these fractions of min |u|


def _lstsq(A: FloatArray, y: FloatArray) -> tuple[FloatArray, float]:
    coef = np.asarray(np.linalg.lstsq(A, y, rcond=None)[0], dtype=np.float64)
    e = y - A @ coef
    return coef, float(np.sqrt(np.mean(e * e)))


def _quantiles(x: FloatArray, q: FloatArray) -> FloatArray:
    """``np.quantile(x, q)`` (linear method, finite ``x``): the same arithmetic, which
    costs a quarter of numpy's checks and dispatch on the short windows of events."""
    s = np.sort(x)
    n = s.shape[0]
    v = (n - 1) * q  # the virtual index of the linear method (Hyndman & Fan 7)
    lo = np.floor(v)
    gamma = v - lo
    i = lo.astype(np.intp)
    a, b = s[np.minimum(i, n - 1)], s[np.minimum(i + 1, n - 1)]
    d = b - a
    return np.asarray(np.where(gamma >= 0.5, b - d * (1 - gamma), a + d * gamma))


def classify(
    t_s: FloatArray,
    r: FloatArray,
    u: FloatArray,
    start: int,
    stop: int,
    *,
    actuated: bool,
    K: float = 50.0,
    window_samples: int = 1,
    lowpass_tau_s: float = 0.0,
    trim_s: float | None = None,
    method: Method = "batched",
    tail_stop: int | None = None,
) -> tuple[FaultKind, dict[str, float]]:
    """Fault type and fit of the event on samples ``[start, stop)`` of one joint.

    ``r`` is the joint's residual (unfiltered), ``u`` its commanded torque, ``K`` the
    observer gain of (4). ``window_samples``/``lowpass_tau_s`` are the detection
    filter; the fit smooths r and every candidate alike with a moving average of at
    least ``_SMOOTH_S`` (and the low-pass), skipping the filter's start-up samples.
    ``trim_s`` (default ``2/K`` plus the filter length) is left out at the end; an
    event longer than a minute is classified on its first minute. ``method``: the
    onset and saturation candidates scanned in compiled loops (``batched``, see
    :mod:`fdi_replay.detect.fits`) or fitted one by one with :func:`numpy.linalg.lstsq`
    (``reference``).
    ``tail_stop``: end of the quiet samples after the event (before any next one),
    the evidence of how it ended (see the module's note on saturation). Returns the kind
    and a dict with ``b``, ``c``, ``r2``, ``rms`` (of the chosen model), ``rms_bias``,
    ``rms_partial``, ``rms_total``, ``rms_general`` (b + c·u), ``f_bias``/``f_cu``
    (excess of each model over the general one in units of the noise variance per
    independent sample), ``u_variation``, ``u_corr``, ``onset_s``, ``ambiguous``,
    ``mixed``, ``n``, and for saturation ``saturation`` (the clip level) and
    ``rms_saturation``.
    """
    if not (math.isfinite(K) and K > 0):
        K = 50.0
    t_all = np.asarray(t_s, dtype=np.float64)
    start = max(0, int(start))
    stop = min(int(stop), t_all.shape[0])
    event_stop = stop
    dt = median_1d(np.diff(t_all[start : min(stop, start + 1001)])) if stop - start > 1 else 0.0
    if trim_s is None:
        trim_s = 2.0 / K + window_samples * dt
    if stop - start > 1:
        end_t = t_all[stop - 1] - trim_s
        fit_stop = int(np.searchsorted(t_all[start:stop], end_t, side="right")) + start
        if fit_stop - start >= max(_MIN_SAMPLES, (stop - start) // 2):
            stop = fit_stop
    if dt > 0 and t_all[stop - 1] - t_all[start] > _MAX_FIT_S:  # long events: first minute
        stop = int(np.searchsorted(t_all, t_all[start] + _MAX_FIT_S, side="right"))
    n = stop - start
    if n < _MIN_SAMPLES or not dt > 0:
        return "unknown", {"n": float(n)}
    # smoothing for the fit: at least _SMOOTH_S, at most a quarter of the window
    m = max(window_samples, min(round(_SMOOTH_S / dt), n // 4), 1)
    skip = min(m - 1 + math.ceil(3.0 * lowpass_tau_s / dt), n - _MIN_SAMPLES)
    t = t_all[start:stop]
    uu = np.asarray(u[start:stop], dtype=np.float64)

    wf = WindowFilter.of(t, K, m, skip, lowpass_tau_s)
    lag, smooth = wf.lag, wf.smooth
    y = smooth(np.asarray(r[start:stop], dtype=np.float64))
    free = smooth(np.exp(-K * (t - t[0])))  # free response of the lag's initial state
    ff = float(free @ free)
    # fault onset inside the window (the event may start with a pre-fault excursion):
    # u_f = (b + c·u)·H(t − t_on), t_on on a grid over the first part of the window,
    # chosen by the general fit; t_on = t₀ when the fault began before the window
    ones = np.ones(n)
    k_max = min(n // 3, round(_ONSET_S / dt))
    n_eff = max(1.0, (n - skip) / m)  # roughly independent samples after smoothing
    ks = (
        np.unique(np.linspace(0, k_max, _ONSET_STEPS).astype(np.int64))
        if k_max > 0
        else np.zeros(1, dtype=np.int64)
    )
    if method == "reference":
        rows = np.arange(n)
        rms_at = np.empty(ks.shape[0])
        for j, k in enumerate(ks):
            H = (rows >= k).astype(np.float64)
            A = np.column_stack([smooth(lag(H)), smooth(lag(H * uu)), free])
            rms_at[j] = _lstsq(A, y)[1]
    else:  # all onsets in one compiled scan (the columns built in its loop)
        rms_at = onset_rms(wf, uu, y, free, ks)
    j_best = int(np.argmin(rms_at))  # the first minimum, as over the grid in order
    # a later onset only when it explains r significantly better than "from the start"
    gain = (rms_at[0] ** 2 - rms_at[j_best] ** 2) / max(rms_at[j_best] ** 2 / n_eff, 1e-30)
    best_k = int(ks[j_best]) if gain >= _SIGNIFICANT else 0
    H_on = (np.arange(n) >= best_k).astype(np.float64)
    L1 = smooth(lag(ones * H_on))
    Lu = smooth(lag(uu * H_on))
    energy = float(np.sqrt(np.mean(y * y)))

    # bias b·L[1], partial c·L[u], total L[u] (r₀ only) and general b + c·u, each with
    # the free response: one batched fit, smaller designs padded with zero columns
    zero = np.zeros_like(y)
    designs = np.stack(
        [
            np.column_stack([L1, free, zero]),
            np.column_stack([Lu, free, zero]),
            np.column_stack([free, zero, zero]),
            np.column_stack([L1, Lu, free]),
        ]
    )
    coefs, rms4 = lstsq_many(designs, np.stack([y, y, y - Lu, y]))
    (b, r0_b), (c, r0_p), r0_t = coefs[0, :2], coefs[1, :2], coefs[2, 0]
    rms_b, rms_p, rms_t, rms_g = (float(v) for v in rms4)
    # how much u varies: correlation of L[1] and L[u] after removing the free response
    res1 = L1 - free * float(free @ L1) / ff
    resu = Lu - free * float(free @ Lu) / ff
    denom = float(np.linalg.norm(res1) * np.linalg.norm(resu))
    corr = abs(float(res1 @ resu) / denom) if denom > 0 else 1.0
    u_rms = float(np.sqrt(np.mean(uu * uu)))
    u_var = float(np.std(uu) / u_rms) if u_rms > 0 else 0.0
    noise = max(rms_g**2, 1e-12 * max(energy**2, 1e-30)) / n_eff

    def excess(rms: float) -> float:
        """(rms² − rms_general²) per noise variance of one independent sample."""
        return max(0.0, rms**2 - rms_g**2) / noise

    def r2(rms: float) -> float:
        return 1.0 - (rms / energy) ** 2 if energy > 0 else 0.0

    # c·u family: total when c ≈ 1 (its fixed-c fit then is the relevant one)
    if _TOTAL_BAND[0] <= c <= _TOTAL_BAND[1]:
        cu_kind: FaultKind = "total"
        rms_cu = min(rms_p, rms_t)
    elif 0.0 < c < _TOTAL_BAND[0]:
        cu_kind = "partial"
        rms_cu = rms_p
    else:
        cu_kind = "unknown"
        rms_cu = rms_p
    f_b, f_cu = excess(rms_b), excess(rms_cu)
    fit: dict[str, float] = {
        "b": float(b),
        "c": float(c),
        "rms_bias": rms_b,
        "rms_partial": rms_p,
        "rms_total": rms_t,
        "rms_general": rms_g,
        "f_bias": f_b,
        "f_cu": f_cu,
        "u_variation": u_var,
        "u_corr": corr,
        "onset_s": float(t[best_k]),
        "ambiguous": 0.0,
        "n": float(n),
    }

    if not actuated:
        # passive joint: the commanded torque is never delivered, u_f = u
        fit.update(rms=rms_t, r2=r2(rms_t))
        return ("total" if fit["r2"] >= MIN_R2 else "unknown"), fit

    kind: FaultKind
    if cu_kind == "unknown" or (f_b < _SIGNIFICANT and f_cu < _SIGNIFICANT) or f_b <= f_cu:
        # neither b nor c·u is significantly worse than the other (u nearly constant in
        # the window, or noise dominating): a constant by parsimony, flagged ambiguous
        kind, rms = "bias", rms_b
        fit["ambiguous"] = float(cu_kind != "unknown" and f_cu < _SIGNIFICANT)
    else:
        kind, rms = cu_kind, rms_cu
    fit["mixed"] = float(min(f_b, f_cu) > _SIGNIFICANT)

    # saturation: u_f = u − clip(u, ±s), s searched over the |u| levels in the window
    # and below them (a limit under every |u| of the window: u_f = u − s·sign u there)
    au = np.abs(uu)
    best_sat: tuple[float, float] | None = None
    levels = np.concatenate([_quantiles(au, _LEVEL_Q), float(au.min()) * _LEVEL_LOW])
    levels = levels[levels > 0]
    if levels.size and method == "reference":
        for level in levels:
            s = float(level)
            Ls = smooth(lag((uu - np.clip(uu, -s, s)) * H_on))
            _, rms_s = _lstsq(free[:, None], y - Ls)
            if best_sat is None or rms_s < best_sat[1]:
                best_sat = (s, rms_s)
    elif levels.size:  # all levels in one compiled scan; r₀·free removed in closed form
        rms_l = saturation_rms(wf, uu, H_on, y, free, levels)
        j = int(np.argmin(rms_l))
        best_sat = (float(levels[j]), float(rms_l[j]))
    if best_sat is not None:
        fit["rms_saturation"] = best_sat[1]
        gain = (rms**2 - best_sat[1] ** 2) / max(min(rms_g, best_sat[1]) ** 2 / n_eff, 1e-30)
        if gain > _SIGNIFICANT:
            fit["saturation"] = best_sat[0]
            kind, rms = "saturation", best_sat[1]
        elif tail_stop is not None and -gain < _SIGNIFICANT:
            # as good as the chosen model inside the window: decide by how the event
            # ended. A saturation stops loading the joint where |u| falls below its
            # limit; a bias or a c·u fault would go on (or need an end of its own)
            unit = kind == "total" and rms_t <= rms_p  # the c = 1 fit, not c's own
            r0_c = r0_b if kind == "bias" else (r0_t if unit else r0_p)
            tail_end = min(int(tail_stop), event_stop + round(_TAIL_S / dt))
            if tail_end - event_stop >= max(_MIN_SAMPLES, m):
                sat_f = uu - np.clip(uu, -best_sat[0], best_sat[0])
                z = y - smooth(lag(sat_f * H_on))
                r0_s = float(free @ z) / ff if ff > 0 else 0.0  # one regressor: closed form
                t_tail = t_all[start:tail_end]
                tail = tail_rms(
                    WindowFilter.of(t_tail, K, m, skip, lowpass_tau_s), t_tail,
                    np.asarray(r[start:tail_end], dtype=np.float64),
                    np.asarray(u[start:tail_end], dtype=np.float64),
                    first=event_stop - start, onset=best_k, level=best_sat[0],
                    bias=kind == "bias", coef=1.0 if unit else float(b if kind == "bias" else c),
                    r0_c=float(r0_c), r0_s=float(r0_s),
                )  # fmt: skip
                rms_tc, rms_ts, n_tail = tail
                fit.update(tail_s=n_tail * dt, rms_tail=rms_tc, rms_tail_saturation=rms_ts)
                tail_gain = (rms_tc**2 - rms_ts**2) / max(rms_g**2 / max(1.0, n_tail / m), 1e-30)
                # significant, and saturation explains at least half of the misfit the
                # chosen model leaves after the event (the evidence bar, as R² ≥ 0.5)
                explains = rms_tc > 0 and 1.0 - (rms_ts / rms_tc) ** 2 >= MIN_R2
                if tail_gain > _SIGNIFICANT and explains:
                    fit["saturation"] = best_sat[0]
                    kind, rms = "saturation", best_sat[1]

    fit.update(rms=rms, r2=r2(rms))
    if fit["r2"] < MIN_R2:
        kind = "unknown"
    return kind, fit
