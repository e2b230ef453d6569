"""Aligned signals: positions, commands and estimated velocities on one time base.

``Signals`` is the hand-off between the log readers (``fdi_replay.io``) and the
analysis (observers, detection, report). Times are integer nanoseconds at the
I/O boundary (``t_ns``) and float seconds from the first sample inside the
analysis (``t_s``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum, StrEnum

import numpy as np
from numpy.typing import NDArray

__all__ = ["INFO_KINDS", "FindingKind", "FindingRole", "QualityFinding", "Signals"]


class FindingRole(Enum):
    """What a finding means for the analysis."""

    #: bytes of the log were lost (cut off, undecodable messages)
    DAMAGE = "damage"
    #: samples were dropped from the signals (named when too few are left)
    DROP = "drop"
    #: a note, not a problem (how signals were chosen, the sample rate)
    INFO = "info"
    #: any other data-quality problem
    PROBLEM = "problem"


class FindingKind(StrEnum):
    """Every kind of data-quality finding, each with its :class:`FindingRole`."""

    role: FindingRole

    def __new__(cls, value: str, role: FindingRole = FindingRole.PROBLEM) -> FindingKind:
        # called once per member at class creation; FindingKind("gap") looks a member up
        member = str.__new__(cls, value)
        member._value_ = value
        member.role = role
        return member

    # container damage and how the log was read
    TRUNCATED = "truncated", FindingRole.DAMAGE
    UNDECODABLE = "undecodable", FindingRole.DAMAGE
    NO_SUMMARY = "no_summary", FindingRole.PROBLEM
    NO_INDEX = "no_index", FindingRole.PROBLEM
    MALFORMED = "malformed", FindingRole.PROBLEM
    BAD_TIME = "bad_time", FindingRole.PROBLEM
    # topic choice and time base
    TOPIC_CHOICE = "topic_choice", FindingRole.INFO
    COMMAND_ORDER = "command_order", FindingRole.PROBLEM
    TIME_BASE = "time_base", FindingRole.PROBLEM
    # alignment
    NON_MONOTONIC = "non_monotonic", FindingRole.PROBLEM
    DUPLICATE = "duplicate", FindingRole.DROP
    JOINT_MISSING = "joint_missing", FindingRole.DROP
    NAN = "nan", FindingRole.DROP
    RESAMPLE = "resample", FindingRole.PROBLEM
    BEFORE_FIRST_COMMAND = "before_first_command", FindingRole.DROP
    STALE_COMMAND = "stale_command", FindingRole.DROP
    GAP = "gap", FindingRole.DROP
    SEGMENTS = "segments", FindingRole.PROBLEM
    RATE = "rate", FindingRole.INFO
    # checks of the analysis
    SHORT_SEGMENT = "short_segment", FindingRole.PROBLEM
    #: a piece of a long log (fdi_replay/pieces.py) that could not be analysed
    UNANALYSED = "unanalysed", FindingRole.DROP
    OBSERVER_RATE = "observer_rate", FindingRole.PROBLEM
    INFO = "info", FindingRole.INFO

    @property
    def is_damage(self) -> bool:
        """Bytes of the log were lost."""
        return self.role is FindingRole.DAMAGE

    @property
    def is_info(self) -> bool:
        """A note, not a data-quality problem."""
        return self.role is FindingRole.INFO

    @property
    def drops_samples(self) -> bool:
        """Samples were dropped from the signals."""
        return self.role is FindingRole.DROP


#: kinds that are notes, not problems (the report lists them apart)
INFO_KINDS = frozenset(k for k in FindingKind if k.is_info)


@dataclass(frozen=True)
class QualityFinding:
    """One data-quality finding (gap, duplicate stamp, NaN, recovered bytes, ...).

    ``kind`` is given as its text (``"gap"``) or a :class:`FindingKind`; it is stored as
    the :class:`FindingKind` (a ``str``), which knows the finding's role.
    """

    kind: str
    message: str
    start_s: float | None = None
    end_s: float | None = None
    count: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", FindingKind(self.kind))

    @property
    def role(self) -> FindingRole:
        """Damage, dropped samples, a note or another problem."""
        return FindingKind(self.kind).role

    @property
    def is_damage(self) -> bool:
        """Bytes of the log were lost."""
        return FindingKind(self.kind).is_damage

    @property
    def is_info(self) -> bool:
        """A note, not a data-quality problem."""
        return FindingKind(self.kind).is_info

    @property
    def drops_samples(self) -> bool:
        """Samples were dropped from the signals."""
        return FindingKind(self.kind).drops_samples

    def as_dict(self) -> dict[str, object]:
        """Plain dict for JSON reports."""
        return {
            "kind": str(self.kind),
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
    def duration_s(self) -> float:
        """Seconds from the first sample to the last (``t_s[-1]``, without making
        ``t_s``); 0 with no samples."""
        if not self.t_ns.shape[0]:
            return 0.0
        return float(np.float64(self.t_ns[-1] - self.t_ns[0]) * 1e-9)

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t_ns.shape[0])
