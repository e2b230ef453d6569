"""What a report is made of: plain data, independent of how it was computed.

:class:`ReportInput` bundles a log's signals, the outcome of each scheme run
(:class:`fdi_replay.results.SchemeOutcome`: residuals, detection, metrics), the
ground truth when known, and the effective settings. The figures, the HTML, the
JSON and the exports all read only this and the result model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fdi_replay import naming
from fdi_replay.errors import UsageError
from fdi_replay.results import SchemeOutcome, Truth
from fdi_replay.signals import Signals

__all__ = ["ReportInput", "SchemeDrawing"]


@dataclass(frozen=True)
class SchemeDrawing:
    """What the HTML page draws of one scheme's per-sample series, made while they are
    in memory so that they can go before the report is written
    (``analyze_log(draw_html=True)``): plain lists and text, a few kB per chart."""

    #: the chart group of r, r̄ and ±h (:func:`fdi_replay.report.interactive.residual_group`)
    residuals: dict[str, Any]
    #: the chart group of θ̂(t)/θ̂(0), None for a scheme without estimates
    parameters: dict[str, Any] | None
    #: the SVG close-ups of the first fault events, None when there are none
    closeups: str | None
    #: the joints whose residual has a finite sample (the others are "not analysed")
    finite: frozenset[str]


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
    #: per scheme, the HTML's drawing of series the analysis has already let go
    drawn: Mapping[str, SchemeDrawing] = field(default_factory=dict)
    #: :attr:`t_s` once made, with the signals it was made of
    _times: tuple[Signals, NDArray[np.float64]] | None = field(
        default=None, init=False, repr=False, compare=False
    )

    @property
    def t_s(self) -> NDArray[np.float64]:
        """The signals' sample times [s] (:attr:`Signals.t_s`), made once for all the
        report's charts and tables (an hour's is 29 MB)."""
        if self._times is None or self._times[0] is not self.signals:
            self._times = (self.signals, self.signals.t_s)
        return self._times[1]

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

    def require_series(self, what: str, *, drawn: bool = False) -> None:
        """Raise UsageError when the analysis let its per-sample arrays go
        (``analyze_log(keep_series=False)``): ``what`` (a report, an export) draws them.
        ``drawn``: a scheme's :class:`SchemeDrawing` stands in for its arrays (the HTML)."""
        if self.signals.n_samples and any(
            o.result.r.shape[0] == 0 and not (drawn and o.scheme in self.drawn)
            for o in self.outcomes
        ):
            raise UsageError(
                f"{what}: {self.log_path.name} was analysed with keep_series=False, so its "
                "residuals and thresholds were not kept; analyse it with keep_series=True"
            )

    @property
    def primary(self) -> SchemeOutcome:
        """The scheme exports and summaries use first (adapt-detect when run)."""
        return self.outcome("adapt-detect") or self.outcomes[0]

    def meta(self, key: str, default: Any = None) -> Any:
        """One entry of the log's metadata."""
        return self.signals.meta.get(key, default)
