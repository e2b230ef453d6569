"""Fault models and their ground truth.

Each fault turns the torque the actuator would deliver, ``v`` (initially the
command ``u``), into what it does deliver; ``u_f = u − u_applied``:

* bias ``{"b": b}``: ``v ← v − b`` (u_f = b);
* partial loss ``{"c": c}``, 0 < c < 1: ``v ← (1 − c) v`` (u_f = c·u);
* total failure ``{}``: ``v ← 0`` (u_f = u);
* saturation ``{"limit": L}``: ``v ← clip(v, −L, L)`` (u_f = u − clip(u)).

Several faults active on one joint at once apply in scenario order. A passive
joint (Pendubot joint 2) delivers nothing, ever: only ``total`` faults may be
declared on it, and any command it receives must fall inside one of them.
"""

from __future__ import annotations

import numpy as np

from fdi_replay.errors import ConfigError
from fdi_replay.results import FaultKind, TrueFault
from fdi_replay.robots.base import FloatArray
from fdi_replay.sim.dynamics import FAULT_CODES
from fdi_replay.sim.scenario import FaultSpec

__all__ = ["FaultArrays", "fault_arrays", "true_faults"]

IntArray = np.ndarray
_PARAM_KEY = {"bias": "b", "partial": "c", "saturation": "limit"}


class FaultArrays:
    """Faults packed for the kernel: kind code, joint index, sample window, parameter."""

    def __init__(self, specs: tuple[FaultSpec, ...], joints: tuple[str, ...], rate_hz: float):
        n = len(specs)
        self.kind: IntArray = np.zeros(n, dtype=np.int64)
        self.joint: IntArray = np.zeros(n, dtype=np.int64)
        self.k0: IntArray = np.zeros(n, dtype=np.int64)
        self.k1: IntArray = np.zeros(n, dtype=np.int64)
        self.param: FloatArray = np.zeros(n, dtype=np.float64)
        for i, f in enumerate(specs):
            self.kind[i] = FAULT_CODES[f.kind]
            self.joint[i] = joints.index(f.joint)
            # active at samples start_s <= t_k < end_s
            self.k0[i] = int(np.ceil(f.start_s * rate_hz - 1e-6))
            self.k1[i] = int(np.ceil(f.end_s * rate_hz - 1e-6))
            key = _PARAM_KEY.get(f.kind)
            self.param[i] = f.params[key] if key else 0.0


def fault_arrays(
    specs: tuple[FaultSpec, ...],
    joints: tuple[str, ...],
    actuated: tuple[bool, ...],
    rate_hz: float,
) -> FaultArrays:
    """Validate faults against the robot and pack them for the kernel."""
    for f in specs:
        j = joints.index(f.joint)
        if not actuated[j] and f.kind != "total":
            raise ConfigError(
                f"scenario fault on {f.joint}: the joint is passive, so only a 'total' failure "
                f"of a commanded torque can happen there, not {f.kind!r}"
            )
    return FaultArrays(specs, joints, rate_hz)


def true_faults(specs: tuple[FaultSpec, ...]) -> list[TrueFault]:
    """Ground-truth records of the scenario's faults."""
    out = []
    for f in specs:
        kind: FaultKind = f.kind  # type: ignore[assignment]
        out.append(
            TrueFault(
                joint=f.joint, kind=kind, start_s=f.start_s, end_s=f.end_s, params=dict(f.params)
            )
        )
    return out
