"""Sensor and drive realism, drawn up front from the scenario's seed.

* Encoder quantization: positions are rounded to ``2π / counts`` (mid-tread), so
  every logged position is an integer multiple of the encoder step.
* Position noise: Gaussian, added before quantization (an encoder flickering
  between neighbouring counts).
* Drive disturbance on driven joints (the paper's PWM): white Gaussian torque
  noise held over each log period, plus a ripple tone ``A sin(2π f t + φ)``.

Each effect draws from its own child of ``SeedSequence(seed)``, so turning one
off does not change the others, and a seed reproduces a run bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fdi_replay.robots.base import FloatArray
from fdi_replay.sim.scenario import SensorSpec

__all__ = ["SensorDraws", "draw_sensors", "encoder_step"]


def encoder_step(counts: int) -> float:
    """Quantization step [rad] of an encoder with ``counts`` per revolution (0: none)."""
    return 2.0 * math.pi / counts if counts > 0 else 0.0


@dataclass(frozen=True)
class SensorDraws:
    """Pre-drawn noise: ``q_noise`` [rad] and ``dist`` [N·m], both (N, n)."""

    step: FloatArray
    q_noise: FloatArray
    dist: FloatArray


def draw_sensors(
    spec: SensorSpec, t_s: FloatArray, actuated: tuple[bool, ...], seed: int
) -> SensorDraws:
    """Draw the noise of one run."""
    n = len(actuated)
    N = t_s.shape[0]
    ss = np.random.SeedSequence(seed)
    g_pos, g_tau, g_phase = (np.random.Generator(np.random.PCG64(s)) for s in ss.spawn(3))
    step = np.full(n, encoder_step(spec.encoder_counts))
    q_noise = np.zeros((N, n))
    if spec.position_noise_std > 0:
        q_noise = spec.position_noise_std * g_pos.standard_normal((N, n))
    dist = np.zeros((N, n))
    drive = np.array(actuated, dtype=np.float64)
    if spec.torque_noise_std > 0:
        dist += spec.torque_noise_std * g_tau.standard_normal((N, n)) * drive
    if spec.ripple_amplitude > 0:
        phase = g_phase.uniform(0.0, 2 * math.pi, n)
        tone = spec.ripple_amplitude * np.sin(2 * math.pi * spec.ripple_hz * t_s[:, None] + phase)
        dist += tone * drive
    return SensorDraws(step=step, q_noise=q_noise, dist=dist)
