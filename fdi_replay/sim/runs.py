"""What every simulated run holds, whatever the robot: :class:`SimArrays`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fdi_replay.results import TrueFault
from fdi_replay.robots.base import FloatArray

__all__ = ["SimArrays"]


@dataclass
class SimArrays:
    """The run's arrays, (N, n) for N log samples and n joints, and its true faults.

    ``u_cmd`` is what the log records, ``u_applied`` what the actuator delivers and
    ``u_dist`` the drive ripple/noise on top of it; ``q_meas`` is the encoder's reading.
    """

    t_s: FloatArray
    t_ns: NDArray[np.int64]
    q_true: FloatArray
    qd_true: FloatArray
    q_meas: FloatArray
    u_cmd: FloatArray
    u_applied: FloatArray
    u_dist: FloatArray
    faults: list[TrueFault]

    @property
    def u_f(self) -> FloatArray:
        """Fault torque u_f = u_cmd − u_applied, (N, n)."""
        out: FloatArray = self.u_cmd - self.u_applied
        return out
