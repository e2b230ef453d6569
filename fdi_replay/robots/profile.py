"""What a robot file adds to the rigid-body model: the actuator, the threshold model
and the analysis settings the threshold model was fitted with.

* :class:`ActuatorModel` — per joint, the torque the joint receives from the logged
  command u: ``u_applied(t) = L_τ[u](t − d) − o`` (a dead time ``d``, then a
  first-order lag of time constant ``τ``, minus a static torque offset ``o``).
  Applied to the command before the residual generators, so that (1)'s u is the
  torque the joint receives in a healthy run and u_f keeps the meaning of a fault.
* ``threshold_model`` — per joint the coefficients of
  :func:`fdi_replay.detect.thresholds.profile_threshold`.
* ``analysis`` — observer gain ``K``, ``velocity`` method and detection ``window_s``
  the threshold model holds for (the analysis uses them unless told otherwise).

``fdi-replay identify`` writes all three; the built-in robots may carry a threshold
model for their simulated sensors.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ActuatorModel", "RobotProfile", "apply_actuator"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ActuatorModel:
    """Per joint (model order): dead time ``delay_s``, lag ``lag_s`` [s], offset [N·m],
    and ``gain`` (the torque per unit of command; identified relative to joint 1's)."""

    delay_s: tuple[float, ...]
    lag_s: tuple[float, ...]
    offset: tuple[float, ...]
    gain: tuple[float, ...] = ()

    def gain_of(self, i: int) -> float:
        """Joint ``i``'s gain (1 when not given)."""
        return float(self.gain[i]) if i < len(self.gain) else 1.0

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-ready view."""
        return {
            "delay_s": list(self.delay_s),
            "lag_s": list(self.lag_s),
            "offset_Nm": list(self.offset),
            "gain": [self.gain_of(i) for i in range(len(self.delay_s))],
        }


@dataclass(frozen=True)
class RobotProfile:
    """The robot file's actuator model, threshold model and analysis settings."""

    actuator: ActuatorModel | None = None
    threshold_model: Mapping[str, Mapping[str, float]] | None = None
    analysis: Mapping[str, Any] = field(default_factory=dict)


def delayed(t_s: FloatArray, u: FloatArray, delay_s: float) -> FloatArray:
    """u(t − d) for a zero-order-held command: the latest sample at or before t − d
    (the first sample before the log's start)."""
    if delay_s == 0:
        return np.array(u, dtype=np.float64)
    idx = np.searchsorted(t_s, t_s - delay_s, side="right") - 1
    out: FloatArray = np.asarray(u, dtype=np.float64)[np.clip(idx, 0, None)]
    return out


def lagged(t_s: FloatArray, u: FloatArray, tau_s: float) -> FloatArray:
    """First-order lag τ ẏ = u − y, exact for u held over each sample, y(0) = u(0)."""
    u = np.asarray(u, dtype=np.float64)
    if tau_s <= 0 or u.shape[0] < 2:
        return np.array(u)
    from fdi_replay.detect.filters import lowpass

    # the detection's exact low-pass, started at rest at u(0)
    y: FloatArray = lowpass(t_s, u - u[0], tau_s) + u[0]
    return y


def apply_actuator(
    t_s: FloatArray,
    u: FloatArray,
    model: ActuatorModel,
    segments: list[tuple[int, int]] | None = None,
) -> FloatArray:
    """The torque each joint receives, (N, n), from the logged commands ``u`` (N, n).

    Each segment (between gaps) is treated on its own, as the observers do.
    """
    u = np.asarray(u, dtype=np.float64)
    out = np.empty_like(u)
    segs = segments or [(0, u.shape[0])]
    for a, b in segs:
        t = t_s[a:b]
        for i in range(u.shape[1]):
            x = delayed(t, u[a:b, i], float(model.delay_s[i]))
            lag = lagged(t, x, float(model.lag_s[i]))
            out[a:b, i] = model.gain_of(i) * lag - float(model.offset[i])
    return out
