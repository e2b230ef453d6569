"""Settings of the residual generators, with the paper's defaults (Sec. VI)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fdi_replay.errors import UsageError
from fdi_replay.robots.base import FloatArray

__all__ = ["Gain", "ObserverSettings"]

#: a gain given as one scalar, a sequence (one per joint for K, one per model
#: parameter for Γ, in the model's θ order) or a mapping by name.
Gain = float | Sequence[float] | Mapping[str, float]


@dataclass(frozen=True)
class ObserverSettings:
    """Gains and initialisation of the residual generators.

    * ``K``: residual gain K_i [1/s] of (4), (7), (14); scalar, one per joint
      (model order) or a mapping joint name → value. Time constant 1/K_i.
    * ``gamma_alpha``, ``gamma_p``: adaptation gains Γ_α, Γ_p of (9), (12), (15);
      scalar, one per model parameter (the model's θ_α / θ_p order), or a mapping
      by name — a model parameter name (``"a4"``, applies to every copy) or a
      result name (``"joint1.a4"``, ``"a2_p"``); unnamed parameters get 0.01.
    * ``T_fd``: finite-difference interval T [s] of (12), (15); ``None`` = one
      sample period (the median of the sample intervals).
    * ``init_fraction``: θ̂(0) as a fraction of the model's values (paper: 0.9);
      ignored by the nominal scheme, which uses the model's values.
    * ``bounds``: projection interval (lo, hi) as multiples of θ̂(0).
    * ``theta0``: initial estimates overriding ``init_fraction·θ`` by name (a model
      parameter name, or a result name for a single copy), absolute values.
    """

    K: Gain = 50.0
    gamma_alpha: Gain = 0.01
    gamma_p: Gain = 0.01
    T_fd: float | None = None
    init_fraction: float = 0.9
    bounds: tuple[float, float] = (0.5, 1.5)
    theta0: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check signs and ranges; raise :class:`UsageError` with one clear line."""
        _check_gain("K", self.K, strictly_positive=True)
        _check_gain("gamma_alpha", self.gamma_alpha, strictly_positive=False)
        _check_gain("gamma_p", self.gamma_p, strictly_positive=False)
        if self.T_fd is not None and not (_finite(self.T_fd) and self.T_fd > 0):
            raise UsageError(f"T_fd must be a positive number of seconds, not {self.T_fd!r}")
        if not (_finite(self.init_fraction) and self.init_fraction > 0):
            raise UsageError(f"init_fraction must be positive, not {self.init_fraction!r}")
        if len(self.bounds) != 2:
            raise UsageError(f"bounds must be two numbers (lo, hi), not {self.bounds!r}")
        lo, hi = self.bounds
        if not (_finite(lo) and _finite(hi) and 0 <= lo <= 1 <= hi):
            raise UsageError(
                f"bounds must satisfy 0 <= lo <= 1 <= hi (multiples of θ̂(0)), not {self.bounds!r}"
            )
        for name, value in self.theta0.items():
            if not _finite(value):
                raise UsageError(f"theta0[{name!r}] must be a finite number, not {value!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready view (recorded in the result and the report)."""
        return {
            "K": _plain(self.K),
            "gamma_alpha": _plain(self.gamma_alpha),
            "gamma_p": _plain(self.gamma_p),
            "T_fd": self.T_fd,
            "init_fraction": self.init_fraction,
            "bounds": list(self.bounds),
            "theta0": dict(self.theta0),
        }

    def K_vector(self, joint_names: Sequence[str]) -> FloatArray:
        """K_i per joint, in the order of ``joint_names``."""
        return _per_name("K", self.K, tuple(joint_names), default=None)


def _finite(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _check_gain(label: str, gain: Gain, *, strictly_positive: bool) -> None:
    if isinstance(gain, Mapping):
        items = list(gain.items())
    elif isinstance(gain, Sequence) and not isinstance(gain, str):
        items = [(str(i), v) for i, v in enumerate(gain)]
    else:
        items = [("", gain)]
    need = "positive" if strictly_positive else "non-negative"
    for key, value in items:
        where = f"{label}[{key}]" if key else label
        if not _finite(value):
            raise UsageError(f"{where} must be a finite number, not {value!r}")
        if value < 0 or (strictly_positive and value == 0):
            raise UsageError(f"{where} must be {need}, not {value!r}")


def _per_name(
    label: str, gain: Gain, names: tuple[str, ...], *, default: float | None
) -> FloatArray:
    """Expand a gain over ``names`` (scalar, sequence in that order, or mapping)."""
    if isinstance(gain, Mapping):
        unknown = sorted(set(gain) - set(names))
        if unknown:
            raise UsageError(f"{label}: unknown name(s) {unknown}; known: {list(names)}")
        if default is None and set(gain) != set(names):
            missing = sorted(set(names) - set(gain))
            raise UsageError(f"{label}: missing value(s) for {missing}")
        return np.array([float(gain.get(n, default or 0.0)) for n in names], dtype=np.float64)
    if isinstance(gain, Sequence) and not isinstance(gain, str):
        if len(gain) != len(names):
            raise UsageError(
                f"{label} has {len(gain)} values but {len(names)} are needed ({list(names)})"
            )
        return np.array([float(v) for v in gain], dtype=np.float64)
    return np.full(len(names), float(gain), dtype=np.float64)


def _plain(gain: Gain) -> float | list[float] | dict[str, float]:
    if isinstance(gain, Mapping):
        return {str(k): float(v) for k, v in gain.items()}
    if isinstance(gain, Sequence) and not isinstance(gain, str):
        return [float(v) for v in gain]
    return float(gain)
