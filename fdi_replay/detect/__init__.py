"""Detection: residuals → thresholds → per-joint events → fault type → metrics.

* :class:`DetectSettings` / :data:`DEFAULTS` — threshold modes, hysteresis, filtering.
* :func:`detect` — events of one :class:`~fdi_replay.results.ResidualResult`.
* :func:`classify` — bias / partial / total / saturation / unknown of one window.
* :func:`score` — events against a log's ground truth.
* :func:`envelope` — fault-free envelope of a separate log, for calibration.
* :func:`recommended_observer_settings` — observer settings the defaults assume.
"""

from __future__ import annotations

from typing import Any

from fdi_replay.detect.classify import classify
from fdi_replay.detect.core import Detection, detect, envelope, observer_gains
from fdi_replay.detect.score import score
from fdi_replay.detect.settings import (
    DEFAULTS,
    NOMINAL_DEFAULTS,
    DetectSettings,
    ThresholdMode,
    defaults_for,
)

__all__ = [
    "DEFAULTS",
    "NOMINAL_DEFAULTS",
    "DetectSettings",
    "Detection",
    "ThresholdMode",
    "classify",
    "defaults_for",
    "detect",
    "envelope",
    "observer_gains",
    "recommended_observer_settings",
    "score",
]


def recommended_observer_settings() -> dict[str, Any]:
    """Observer settings the tool's defaults use (ObserverSettings kwargs).

    The paper's settings (K = 50, Γ_α = Γ_p = 0.01, T = 1 ms) stay the observers'
    own defaults; the tool changes two of them for logs whose velocities come from
    differenced encoder counts:

    * ``T_fd = 0.2`` s for the finite difference of (12)/(15): at T = 1 ms,
      (Y_p(t) − Y_p(t−T))/T is mostly differenced quantization noise, correlated
      with the noise in r, and drives θ̂_p in bursts; a longer T divides it by T.
    * ``gamma_p = 0``: θ̂_p held at θ̂_p(0). The term K·Y_p·θ̃_p enters r directly
      (7), (14), so any drift of θ̂_p — from the noisy update, or from adapting
      during a fault — shows up one-to-one in the residual after the fault ends.
      The paper's own argument needs Γ_p "sufficiently small" (Sec. IV). On the
      nine simulated sample scenarios (realistic sensors, adapt-and-detect,
      detection defaults) Γ_p = 0.01 / 1e-4 / 1e-5 / 0 gave 14 / 6 / 0 / 0 false
      alarms after 2 s, 3 / 3 / 3 / 1 wrong fault types, and a worst confirmed
      detection delay of 0.21 / 0.24 / 0.21 / 0.07 s. θ̂_α keeps
      the paper's Γ_α = 0.01. Pass ``--gamma-p`` to adapt θ̂_p as well.
    """
    return {"T_fd": 0.2, "gamma_p": 0.0}
