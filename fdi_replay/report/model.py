"""What a report is made of: plain data, independent of how it was computed.

:class:`ReportInput` bundles a log's signals, the residuals of each scheme run,
their detections, the ground truth and metrics when known, and the effective
settings. The figures, the HTML, the JSON and the exports all read only this.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fdi_replay import naming
from fdi_replay.results import Event, JointMismatch, ResidualResult, Truth
from fdi_replay.signals import Signals

__all__ = ["DetectionView", "ReportInput", "SchemeOutcome"]

FloatArray = NDArray[np.float64]


@dataclass
class DetectionView:
    """The parts of a detection a report shows, shapes normalised to (N, n).

    ``threshold_warning``/``threshold_fault`` are per joint and may vary in time
    (thresholds that tighten as adaptation converges); ``r_filtered`` is the
    residual the thresholds were applied to, when detection filtered it.
    """

    events: list[Event]
    threshold_warning: FloatArray | None = None
    threshold_fault: FloatArray | None = None
    r_filtered: FloatArray | None = None
    mismatch: list[JointMismatch] = field(default_factory=list)

    @classmethod
    def from_detection(cls, detection: Any, shape: tuple[int, int]) -> DetectionView:
        """Build from any object with ``events`` and optional threshold attributes.

        Thresholds given per joint ``(n,)``, as a scalar, or per sample ``(N, n)``
        are broadcast to ``shape``.
        """
        if isinstance(detection, DetectionView):
            return detection
        events = list(getattr(detection, "events", []) or [])
        return cls(
            events=events,
            threshold_warning=_as_grid(getattr(detection, "threshold_warning", None), shape),
            threshold_fault=_as_grid(getattr(detection, "threshold_fault", None), shape),
            r_filtered=_as_grid(getattr(detection, "r_filtered", None), shape),
            mismatch=list(getattr(detection, "mismatch", []) or []),
        )


def _as_grid(value: Any, shape: tuple[int, int]) -> FloatArray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[0] == shape[0] and arr.shape[1] == shape[1]:
        return arr
    if arr.ndim == 1 and arr.shape[0] == shape[0] and shape[1] == 1:
        return arr.reshape(shape)
    try:
        return np.array(np.broadcast_to(arr, shape), dtype=np.float64)
    except ValueError:
        return None


@dataclass
class SchemeOutcome:
    """One scheme's residuals, detection and (with truth) metrics."""

    result: ResidualResult
    detection: DetectionView
    metrics: dict[str, Any] | None = None

    @property
    def scheme(self) -> str:
        """The scheme name (``nominal``, ``adaptive``, ``adapt-detect``)."""
        return str(self.result.scheme)

    @property
    def fault_events(self) -> list[Event]:
        """Events that reached the fault level."""
        return [e for e in self.detection.events if e.level == "fault"]


@dataclass
class ReportInput:
    """Everything a report shows about one analysed log."""

    log_path: Path
    signals: Signals
    outcomes: list[SchemeOutcome]
    settings: Mapping[str, Any] = field(default_factory=dict)
    truth: Truth | None = None
    truth_path: Path | None = None
    robot: str = ""
    #: warnings about the analysis as a whole, e.g. a robot model that does not fit
    #: the log's joints (names, count or torque scale); shown at the top of the report
    warnings: list[str] = field(default_factory=list)

    @property
    def stem(self) -> str:
        """Log name without suffix (``experiment1`` for ``experiment1.mcap``)."""
        return naming.log_stem(self.log_path) or self.log_path.name

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in model order."""
        return tuple(self.signals.joint_names)

    def outcome(self, scheme: str) -> SchemeOutcome | None:
        """The outcome of ``scheme`` if it was run."""
        for o in self.outcomes:
            if o.scheme == scheme:
                return o
        return None

    @property
    def primary(self) -> SchemeOutcome:
        """The scheme exports and summaries use first (adapt-detect when run)."""
        return self.outcome("adapt-detect") or self.outcomes[0]

    def meta(self, key: str, default: Any = None) -> Any:
        """One entry of the log's metadata."""
        return self.signals.meta.get(key, default)


def events_of(outcomes: Sequence[SchemeOutcome]) -> list[Event]:
    """All events of all outcomes, in time order."""
    out = [e for o in outcomes for e in o.detection.events]
    return sorted(out, key=lambda e: (e.start_s, e.joint))
