"""Aligned signals: positions, commands and estimated velocities on one time base.

``Signals`` is the hand-off between the log readers (``fdi_replay.io``) and the
analysis (observers, detection, report). Times are integer nanoseconds at the
I/O boundary (``t_ns``) and float seconds from the first sample inside the
analysis (``t_s``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["QualityFinding", "Signals"]


@dataclass(frozen=True)
class QualityFinding:
    """One data-quality finding (gap, duplicate stamp, NaN, recovered bytes, ...)."""

    kind: str
    message: str
    start_s: float | None = None
    end_s: float | None = None
    count: int = 1

    def as_dict(self) -> dict[str, object]:
        """Plain dict for JSON reports."""
        return {
            "kind": self.kind,
            "message": self.message,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "count": self.count,
        }


@dataclass
class Signals:
    """Positions ``q`` and commanded torques ``u`` of ``n`` joints at ``N`` samples.

    ``q``, ``u``: (N, n); ``t_ns``: (N,) int64 absolute time; ``joint_names`` in
    model order. ``qd`` is filled by velocity differentiation. ``segments`` lists
    ``(start, stop)`` sample-index ranges the observers run on separately (split
    at gaps); by default the whole log is one segment.
    """

    t_ns: NDArray[np.int64]
    q: NDArray[np.float64]
    u: NDArray[np.float64]
    joint_names: tuple[str, ...]
    qd: NDArray[np.float64] | None = None
    segments: list[tuple[int, int]] = field(default_factory=list)
    quality: list[QualityFinding] = field(default_factory=list)
    meta: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.segments:
            self.segments = [(0, int(self.t_ns.shape[0]))]

    @property
    def t_s(self) -> NDArray[np.float64]:
        """Seconds from the first sample."""
        out: NDArray[np.float64] = (self.t_ns - self.t_ns[0]).astype(np.float64) * 1e-9
        return out

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t_ns.shape[0])
