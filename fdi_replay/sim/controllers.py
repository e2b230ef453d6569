"""Controllers: open-loop torque profiles and the PID packing for the kernel.

Open-loop terms (sine, constant, window, steps, chirp) are summed per joint and
evaluated at the log samples; the command is held (zero-order hold) over each
log period. A PID on a joint runs at the log rate inside the kernel from the
*measured* (quantized) position, as on the real robot.
"""

from __future__ import annotations

import math

import numpy as np

from fdi_replay.robots.base import FloatArray
from fdi_replay.sim.scenario import CommandTerm, PidSpec

__all__ = ["feedforward", "pid_table"]


def _gate(t: FloatArray, p: dict[str, object]) -> FloatArray:
    """1 where ``start_s <= t < end_s`` (defaults: always)."""
    s = float(p.get("start_s", -math.inf))  # type: ignore[arg-type]
    e = float(p.get("end_s", math.inf))  # type: ignore[arg-type]
    return window_mask(t, s, e).astype(np.float64)


def window_mask(t: FloatArray, start_s: float, end_s: float) -> np.ndarray:
    """Samples with ``start_s <= t < end_s``, tolerant to float rounding of t."""
    eps = 1e-9
    out: np.ndarray = (t >= start_s - eps) & (t < end_s - eps)
    return out


def _term(t: FloatArray, term: CommandTerm) -> FloatArray:
    p = term.params
    if term.kind == "sine":
        omega = (
            float(p["omega"]) if "omega" in p else 2 * math.pi * float(p.get("frequency_hz", 1.0))
        )
        y = float(p["amplitude"]) * np.sin(omega * t + float(p.get("phase", 0.0)))
        y = y + float(p.get("offset", 0.0))
    elif term.kind in ("constant", "window"):
        y = np.full_like(t, float(p["value"]))
    elif term.kind == "steps":
        y = np.zeros_like(t)
        for ts, v in sorted(p["steps"], key=lambda sv: sv[0]):
            y[t >= float(ts) - 1e-9] = float(v)
    elif term.kind == "chirp":
        # linear chirp from f0 at start_s to f1 at end_s (or the run's end)
        s = float(p.get("start_s", 0.0))
        e = float(p.get("end_s", t[-1] if t.size else 1.0))
        f0, f1 = float(p["f0_hz"]), float(p["f1_hz"])
        tau = np.clip(t - s, 0.0, None)
        rate = (f1 - f0) / max(e - s, 1e-12)
        y = float(p["amplitude"]) * np.sin(2 * math.pi * (f0 * tau + 0.5 * rate * tau**2))
    else:  # pragma: no cover - validated in parse_scenario
        raise ValueError(term.kind)
    out: FloatArray = y * _gate(t, p)
    return out


def feedforward(
    t: FloatArray, terms: tuple[CommandTerm, ...], joints: tuple[str, ...]
) -> FloatArray:
    """Sum of the open-loop terms per joint at the log sample times, (N, n)."""
    ff = np.zeros((t.shape[0], len(joints)))
    for term in terms:
        ff[:, joints.index(term.joint)] += _term(t, term)
    return ff


def pid_table(pids: tuple[PidSpec, ...], joints: tuple[str, ...]) -> FloatArray:
    """Kernel rows ``[on, kp, ki, kd, reference, limit]`` per joint, (n, 6)."""
    out = np.zeros((len(joints), 6))
    out[:, 5] = np.inf
    for p in pids:
        out[joints.index(p.joint)] = [1.0, p.kp, p.ki, p.kd, p.reference, p.limit]
    return out
