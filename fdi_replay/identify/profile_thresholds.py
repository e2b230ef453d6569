"""The identified profile's threshold model, per joint

    h = c0 + c_qd|q̇| + c_qdd|q̈| + c_u|u| + c_du|Δu| + c_qddh|q̈|·h,

fitted by non-negative least squares to the healthy filtered residual and scaled so
that no healthy sample is above it and its 99.9th percentile is at most 1/margin of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from fdi_replay.detect.filters import filter_signal
from fdi_replay.robots.base import FloatArray
from fdi_replay.robots.planar2r import PlanarTwoR
from fdi_replay.robots.profile import ActuatorModel

TERMS = ("c0", "c_qd", "c_qdd", "c_u", "c_du", "c_qddh")

if TYPE_CHECKING:  # the profile module imports this one
    from fdi_replay.identify.profile import LogData, ProfileSettings


def healthy_residuals(
    log: LogData, model: PlanarTwoR, actuator: ActuatorModel, s: ProfileSettings
) -> tuple[FloatArray, NDArray[np.bool_], FloatArray]:
    """(r̄, blanked mask, u_a) of the analysis's nominal residual on one healthy log."""
    from fdi_replay.detect.thresholds import blank_mask
    from fdi_replay.observers import ObserverSettings, run_observer
    from fdi_replay.robots.profile import apply_actuator

    ua = apply_actuator(log.t_s, log.u, actuator, log.segments)
    res = run_observer(
        model, log.t_s, log.q, log.qd, ua, scheme="nominal",
        settings=ObserverSettings(K=float(s.K or 50.0)), segments=log.segments,
    )  # fmt: skip
    rf = filter_signal(
        log.t_s, res.r, window_s=s.window_s, lowpass_tau_s=0.0, segments=log.segments
    )
    blanked = blank_mask(log.t_s, log.segments, max(0.1, 3.0 / float(s.K or 50.0)))
    return rf, blanked, ua


def threshold_model(
    logs: Sequence[LogData], model: PlanarTwoR, actuator: ActuatorModel, s: ProfileSettings
) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    """Per joint the threshold model's coefficients and its median over the logs."""
    from fdi_replay.detect.thresholds import threshold_features

    feats: list[list[FloatArray]] = [[], []]
    target: list[list[FloatArray]] = [[], []]
    for log in logs:
        rf, blanked, ua = healthy_residuals(log, model, actuator, s)
        fx = threshold_features(log.t_s, log.qd, ua, s.window_s, log.segments)
        live = ~blanked
        for i in range(2):
            X = np.column_stack(
                [np.ones(int(live.sum()))]
                + [np.abs(fx[i][k][live]) for k in ("qd", "qdd", "u", "du", "qdd_h")]
            )
            feats[i].append(X)
            target[i].append(np.abs(rf[live, i]))
    out: dict[str, dict[str, float]] = {}
    median: dict[str, float] = {}
    for i, joint in enumerate(model.joint_names):
        X = np.concatenate(feats[i])
        y = np.concatenate(target[i])
        c = nnls(X, y)
        if c[0] <= 0:
            c[0] = max(float(np.median(y)), 1e-6)
        h = X @ c
        ratio = float(np.quantile(y / np.maximum(h, 1e-12), 0.999))
        # and no healthy log above the fault threshold, however short (a short or slow
        # log holds few of the pooled samples)
        worst = max(
            float(np.max(yy / np.maximum(XX @ c, 1e-12)))
            for XX, yy in zip(feats[i], target[i], strict=True)
            if yy.size
        )
        c *= max(s.margin * ratio, worst, 1e-6)
        out[joint] = {k: float(v) for k, v in zip(TERMS, c, strict=True) if v > 0 or k == "c0"}
        median[joint] = float(np.median(X @ c))
    return out, median


def nnls(X: FloatArray, y: FloatArray, iters: int = 200) -> FloatArray:
    """Non-negative least squares by projected coordinate descent on scaled columns."""
    norm = np.sqrt(np.sum(X * X, axis=0))
    live = norm > 1e-9 * max(float(norm.max()), 1e-300)  # a feature that never varies: 0
    Xs = X[:, live] / norm[live]
    c = np.zeros(Xs.shape[1])
    G = Xs.T @ Xs
    b = Xs.T @ y
    for _ in range(iters):
        for j in range(Xs.shape[1]):
            c[j] = max(0.0, c[j] + (b[j] - G[j] @ c) / G[j, j])
    out: FloatArray = np.zeros(X.shape[1])
    out[live] = c / norm[live]
    return out
