"""Per-joint thresholds: fixed, calibrated from a fault-free window or log, adaptive."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fdi_replay.detect.settings import DetectSettings, per_joint
from fdi_replay.errors import UsageError

__all__ = ["blank_mask", "envelope_of", "fault_thresholds"]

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
        ts = t_s[start:stop]
        w[start:stop] = np.exp(-np.clip(ts - tb, 0.0, None) / tau_s)
    return w


def fault_thresholds(
    t_s: FloatArray,
    r_filtered: FloatArray,
    applied: FloatArray,
    joints: Sequence[str],
    *,
    settings: DetectSettings,
    segments: Sequence[tuple[int, int]],
    blanked: BoolArray,
) -> tuple[FloatArray, dict[str, Any]]:
    """Fault threshold ``h_f`` (N, n) and a JSON-ready record of how it was made.

    ``applied``: (N, n) estimate of the applied torque (ū − r̄, 0 on passive joints)
    that the model-uncertainty term scales with.
    """
    N, n = r_filtered.shape
    fixed = per_joint(settings.threshold, joints, "threshold")
    floor = per_joint(settings.floor, joints, "floor")
    env_window: dict[str, float] | None = None
    if settings.calibrate is not None:
        env_window = envelope_of(t_s, r_filtered, joints, settings.calibrate, blanked)
    w = _decay(t_s, segments, settings.blank_s, settings.adapt_tau_s)
    w_eps = _decay(t_s, segments, settings.blank_s, settings.uncertainty_tau_s)
    h = np.empty((N, n))
    info: dict[str, Any] = {}
    for i, joint in enumerate(joints):
        mode = settings.mode_of(joint)
        env: float | None = None
        if settings.envelope is not None and joint in settings.envelope:
            env = float(settings.envelope[joint])
        elif env_window is not None:
            env = env_window[joint]
        if mode == "calibrated" and env is None:
            raise UsageError(
                f"detection: joint {joint} uses calibrated thresholds but no calibration "
                "window (--calibrate START:END) or fault-free envelope was given"
            )
        # fixed, or no calibration source: the fixed value; otherwise (calibrated, or
        # adaptive with a calibration source) a margin over the fault-free envelope
        base = fixed[i] if mode == "fixed" or env is None else max(floor[i], settings.margin * env)
        rec: dict[str, Any] = {"mode": mode, "h_inf": base}
        if env is not None:
            rec["envelope"] = env
        if mode == "adaptive":
            # h_f(t) = h_∞ (1 + (β − 1) w(t)) + ε w_ε(t) |ū(t)|, w = exp(−(t − t_b)/τ_a)
            h[:, i] = base * (1.0 + (settings.adapt_gain - 1.0) * w)
            if settings.uncertainty > 0:
                h[:, i] += settings.uncertainty * w_eps * np.abs(applied[:, i])
            rec.update(
                adapt_gain=settings.adapt_gain,
                adapt_tau_s=settings.adapt_tau_s,
                uncertainty=settings.uncertainty,
                uncertainty_tau_s=settings.uncertainty_tau_s,
            )
        else:
            h[:, i] = base
        info[joint] = rec
    return h, info
