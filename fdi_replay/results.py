"""The typed result model: what the stages hand on, independent of the report.

* :class:`ResidualResult` — what a residual generator returns (observers).
* :class:`Event` — one threshold event on one joint (detection).
* :class:`JointMismatch` — a joint whose residual is off throughout (detection).
* :class:`DetectionView` — one scheme's events and thresholds, shapes normalised.
* :class:`Metrics` — events measured against the truth (:func:`fdi_replay.detect.score`).
* :class:`SchemeOutcome` — one scheme's residuals, detection and metrics (pipeline).
* :class:`TrueFault`, :class:`Truth` — a log's ground truth (``<stem>.truth.json``).

The report (:mod:`fdi_replay.report`) reads these; nothing here imports it.
"""

from __future__ import annotations

import json
import math
from collections.abc import ItemsView, Iterator, Mapping, ValuesView
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "DEFAULT_K",
    "EVENT_FIELDS",
    "FAULT_KINDS",
    "SCHEMES",
    "DetectionRecord",
    "DetectionView",
    "Event",
    "FalseAlarms",
    "FaultKind",
    "FaultScore",
    "JointMismatch",
    "Metrics",
    "PackedFit",
    "ResidualResult",
    "Scheme",
    "SchemeOutcome",
    "ScoreSummary",
    "TrueFault",
    "Truth",
    "gains_per_joint",
    "load_truth",
]

FloatArray = NDArray[np.float64]

#: the residual gain K_i [1/s] assumed where a hand-built result records none
DEFAULT_K = 50.0

Scheme = Literal["nominal", "adaptive", "adapt-detect"]
SCHEMES: tuple[Scheme, ...] = ("nominal", "adaptive", "adapt-detect")

#: fault kinds: bias u_f = b; partial loss u_f = c·u (0 < c < 1); total failure
#: u_f = u; saturation (applied torque clipped); unknown (classification only).
FaultKind = Literal["bias", "partial", "total", "saturation", "unknown"]
FAULT_KINDS: tuple[FaultKind, ...] = ("bias", "partial", "total", "saturation", "unknown")


@dataclass
class ResidualResult:
    """Output of one residual generator over a log.

    ``t_s``: (N,) seconds from the first sample; ``r``: (N, n) residuals [N·m];
    ``theta``: parameter estimates over time by name, each (N,). Names are
    ``"<param>"`` for the shared vector of the adaptive scheme and
    ``"<joint>.<param>"`` for the per-joint copies of adapt-and-detect
    (e.g. ``"joint1.a4"``); ``theta0`` holds the initial values θ̂(0). The
    estimates are sampled at ``theta_times`` (every sample, unless the observer
    kept every k-th one to bound memory; then ``theta_t_s`` holds those times).
    ``K``: the residual gain K_i [1/s] of each joint (model order) of (4), (7),
    (14); the observers record it, and a result built by hand without it takes
    it from ``settings["K"]`` (one value, one per joint or by joint name;
    :data:`DEFAULT_K` where absent or not a positive number).
    """

    scheme: Scheme
    t_s: NDArray[np.float64]
    r: NDArray[np.float64]
    joint_names: tuple[str, ...]
    theta: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    theta0: dict[str, float] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    theta_t_s: NDArray[np.float64] | None = None
    K: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not self.K:
            self.K = gains_per_joint(self.settings.get("K", DEFAULT_K), self.joint_names)

    @property
    def theta_times(self) -> NDArray[np.float64]:
        """Times of the ``theta`` samples (``t_s`` unless strided)."""
        return self.t_s if self.theta_t_s is None else self.theta_t_s

    def theta_on_samples(self, name: str) -> NDArray[np.float64]:
        """θ̂ ``name`` at every residual sample (held from its last stored value)."""
        values = np.asarray(self.theta[name], dtype=np.float64)
        if self.theta_t_s is None:
            return values
        idx = np.searchsorted(self.theta_t_s, self.t_s, side="right") - 1
        out: NDArray[np.float64] = values[np.clip(idx, 0, values.shape[0] - 1)]
        return out

    def to_pandas(self) -> pd.DataFrame:
        """Columns ``t_s``, ``r_<joint>`` and ``theta_<name>`` (dots become underscores);
        strided estimates are held between their samples."""
        import pandas as pd

        cols: dict[str, NDArray[np.float64]] = {"t_s": self.t_s}
        for j, name in enumerate(self.joint_names):
            cols[f"r_{name}"] = self.r[:, j]
        for name in self.theta:
            cols[f"theta_{name.replace('.', '_')}"] = self.theta_on_samples(name)
        return pd.DataFrame(cols)


def gains_per_joint(raw: Any, joints: tuple[str, ...]) -> tuple[float, ...]:
    """K_i per joint from a settings value; :data:`DEFAULT_K` for what is not usable."""
    n = len(joints)
    try:
        if isinstance(raw, Mapping):
            ks = [float(raw.get(j, DEFAULT_K)) for j in joints]
        elif np.ndim(raw) == 0:
            ks = [float(raw)] * n
        else:
            ks = [float(x) for x in np.asarray(raw, dtype=np.float64).ravel()]
    except (TypeError, ValueError):
        ks = [DEFAULT_K] * n
    if len(ks) != n:
        ks = [ks[0] if ks else DEFAULT_K] * n
    return tuple(k if math.isfinite(k) and k > 0 else DEFAULT_K for k in ks)


class PackedFit(Mapping[str, float]):
    """An event's fit read from a column shared by many events (its values
    ``values[at : at + len(keys)]``, its keys a tuple shared too): a mapping of Python
    floats like the fit dict it was made from, in 56 bytes instead of 0.9 kB for 17
    values (a day's 0.76 M warnings of a pieced log). Pickled and copied as that dict."""

    __slots__ = ("_at", "_keys", "_values")

    def __init__(self, keys: tuple[str, ...], values: FloatArray, at: int) -> None:
        self._keys, self._values, self._at = keys, values, at

    def as_dict(self) -> dict[str, float]:
        """The fit as a dict (its values as the floats they were)."""
        at = self._at
        return dict(zip(self._keys, self._values[at : at + len(self._keys)].tolist(), strict=True))

    def __getitem__(self, key: str) -> float:
        try:
            k = self._keys.index(key)
        except ValueError:
            raise KeyError(key) from None
        return float(self._values[self._at + k])

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)

    def __contains__(self, key: object) -> bool:
        return key in self._keys

    def items(self) -> ItemsView[str, float]:  # one slice, not a lookup per key
        return self.as_dict().items()

    def values(self) -> ValuesView[float]:
        return self.as_dict().values()

    def __eq__(self, other: object) -> bool:
        return self.as_dict() == other if isinstance(other, Mapping) else NotImplemented

    __hash__ = None  # type: ignore[assignment]  # as a dict's

    def __repr__(self) -> str:
        return repr(self.as_dict())

    def __reduce__(self) -> tuple[type[dict[str, float]], tuple[dict[str, float]]]:
        return dict, (self.as_dict(),)


@dataclass(frozen=True, slots=True)
class Event:
    """One threshold event: residual of ``joint`` beyond its threshold.

    Times are seconds from the log start (``*_s``) and absolute nanoseconds
    (``*_ns``). ``level`` is ``"warning"`` or ``"fault"`` (the highest reached).
    ``kind`` is the classified fault type; ``fit`` holds the classification's
    estimates and quality (e.g. ``{"b": 0.05, "r2": 0.98}`` or ``{"c": 0.5, ...}``).
    """

    joint: str
    start_s: float
    end_s: float
    start_ns: int
    end_ns: int
    peak: float
    mean: float
    sign: int
    level: str
    kind: FaultKind = "unknown"
    fit: Mapping[str, float] = field(default_factory=dict)
    scheme: str = ""
    #: the best-fitting candidate type when ``kind`` is ``"unknown"`` (its R² in
    #: ``fit["r2"]`` was below the evidence bar), else ``""``
    candidate: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the ``events.json`` entry)."""
        d = {name: getattr(self, name) for name in EVENT_FIELDS}  # asdict deep-copies
        d["fit"] = dict(self.fit)
        d["type"] = d.pop("kind")
        return d


#: the fields of :class:`Event` in order (``dataclasses.fields`` is slow per event)
EVENT_FIELDS = tuple(f.name for f in fields(Event))


@dataclass(frozen=True)
class JointMismatch:
    """A joint whose residual is off from the first sample: the model, not a fault.

    ``size`` [N·m] is the typical (median) filtered residual over the log, ``fraction``
    the share of the analysed time the residual was beyond the warning threshold, and
    ``advice`` what to do (e.g. identify the robot from a healthy log).
    """

    joint: str
    size: float
    fraction: float
    advice: str
    scheme: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the ``model_mismatch`` entry of ``events.json``)."""
        return asdict(self)


class DetectionRecord(Protocol):
    """What a detection result provides (:class:`fdi_replay.detect.Detection` has it)."""

    events: list[Event]
    r_filtered: FloatArray
    threshold_fault: FloatArray
    mismatch: list[JointMismatch]

    @property
    def threshold_warning(self) -> FloatArray:
        """The warning level (N, n)."""


@dataclass
class DetectionView:
    """One scheme's detection as the results hold it, shapes normalised to (N, n).

    ``threshold_warning``/``threshold_fault`` are per joint and may vary in time
    (thresholds that tighten as adaptation converges); ``r_filtered`` is the
    residual the thresholds were applied to, when detection filtered it. A view that
    does not hold ``threshold_warning`` may hold ``warning_fraction`` instead: h_w =
    warning_fraction · h_f, made one joint at a time by :meth:`warning_of`.
    """

    events: list[Event]
    threshold_warning: FloatArray | None = None
    threshold_fault: FloatArray | None = None
    r_filtered: FloatArray | None = None
    mismatch: list[JointMismatch] = field(default_factory=list)
    warning_fraction: float | None = None

    def warning_of(self, j: int) -> FloatArray | None:
        """Joint ``j``'s warning level h_w (N,), held or made from h_f (None without)."""
        if self.threshold_warning is not None:
            return self.threshold_warning[:, j]
        if self.warning_fraction is None or self.threshold_fault is None:
            return None
        return self.warning_fraction * self.threshold_fault[:, j]

    @classmethod
    def from_detection(
        cls,
        detection: DetectionRecord,
        shape: tuple[int, int],
        scheme: str = "",
        *,
        series: bool = True,
        warning: bool = True,
    ) -> DetectionView:
        """Copy a detection; arrays broadcast to ``shape``, unnamed events given ``scheme``.
        ``series=False``: the events and the mismatch only, no arrays. ``warning=False``:
        the warning level as its fraction of h_f (a :class:`fdi_replay.detect.Detection`
        has one), not as an array of its own."""
        events = [
            e if e.scheme or not scheme else _with_scheme(e, scheme) for e in detection.events
        ]
        if not series:
            return cls(events=events, mismatch=list(detection.mismatch))
        fraction = None if warning else getattr(detection, "warning_fraction", None)
        return cls(
            events=events,
            threshold_warning=None
            if fraction is not None
            else _as_grid(detection.threshold_warning, shape),
            warning_fraction=None if fraction is None else float(fraction),
            threshold_fault=_as_grid(detection.threshold_fault, shape),
            r_filtered=_as_grid(detection.r_filtered, shape),
            mismatch=list(detection.mismatch),
        )


def _with_scheme(e: Event, scheme: str) -> Event:
    return replace(e, scheme=scheme)


def _as_grid(value: FloatArray | float | None, shape: tuple[int, int]) -> FloatArray | None:
    """``value`` per joint ``(n,)``, as a scalar or per sample ``(N, n)`` as an (N, n) array
    (``None`` when it cannot be broadcast)."""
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


@dataclass(frozen=True)
class FaultScore:
    """One true fault measured against the events attributed to it.

    ``delay_s``, ``confirm_delay_s`` and ``peak`` are None when it was not detected.
    """

    joint: str
    kind: str
    start_s: float
    end_s: float
    joint_known: bool
    detected: bool
    wrong_joint_events: int
    isolated: bool
    isolated_at_detection: bool
    type_detected: str | None
    type_correct: bool
    events: int
    delay_s: float | None = None
    confirm_delay_s: float | None = None
    peak: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready; an undetected fault has no delay or peak keys."""
        d = asdict(self)
        if not self.detected:
            for key in ("delay_s", "confirm_delay_s", "peak"):
                d.pop(key)
        return d


@dataclass(frozen=True)
class FalseAlarms:
    """Counted events attributed to no true fault."""

    count: int
    total_s: float
    fraction: float
    per_minute: float
    events: tuple[Event, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready; each event as joint, span, level, type and peak."""
        return {
            "count": self.count,
            "total_s": self.total_s,
            "fraction": self.fraction,
            "per_minute": self.per_minute,
            "events": [
                {
                    "joint": e.joint,
                    "start_s": e.start_s,
                    "end_s": e.end_s,
                    "level": e.level,
                    "type": e.kind,
                    "peak": e.peak,
                }
                for e in self.events
            ],
        }


@dataclass(frozen=True)
class ScoreSummary:
    """The counts a scheme comparison shows."""

    faults: int
    detected: int
    isolated: int
    type_correct: int
    max_confirm_delay_s: float | None
    mean_confirm_delay_s: float | None
    false_alarms: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return asdict(self)


@dataclass(frozen=True)
class Metrics:
    """One scheme's events measured against the log's ground truth."""

    level: str
    after_s: float
    tail_s: float
    duration_s: float
    faults: tuple[FaultScore, ...]
    false_alarms: FalseAlarms
    summary: ScoreSummary

    def to_dict(self) -> dict[str, Any]:
        """The ``metrics`` object of ``events.json``."""
        return {
            "level": self.level,
            "after_s": self.after_s,
            "tail_s": self.tail_s,
            "duration_s": self.duration_s,
            "faults": [f.to_dict() for f in self.faults],
            "false_alarms": self.false_alarms.to_dict(),
            "summary": self.summary.to_dict(),
        }


@dataclass
class SchemeOutcome:
    """One scheme's residuals, detection and (with truth) metrics."""

    result: ResidualResult
    detection: DetectionView
    metrics: Metrics | None = None

    @property
    def scheme(self) -> str:
        """The scheme name (``nominal``, ``adaptive``, ``adapt-detect``)."""
        return str(self.result.scheme)

    @property
    def fault_events(self) -> list[Event]:
        """Events that reached the fault level."""
        return [e for e in self.detection.events if e.level == "fault"]


@dataclass(frozen=True)
class TrueFault:
    """One fault of the ground truth: on ``joint`` of ``kind`` over [start_s, end_s]."""

    joint: str
    kind: FaultKind
    start_s: float
    end_s: float
    params: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The ``faults`` entry of a truth file."""
        return {
            "joint": self.joint,
            "kind": self.kind,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "params": dict(self.params),
        }


@dataclass(frozen=True)
class Truth:
    """A log's ground truth as written by the simulator (``<stem>.truth.json``)."""

    faults: tuple[TrueFault, ...]
    raw: dict[str, Any]

    @property
    def scenario(self) -> str:
        """Scenario name."""
        return str(self.raw.get("scenario", {}).get("name", ""))


def load_truth(path: str | Path) -> Truth:
    """Read ``<stem>.truth.json``; plain JSON only (never evaluated)."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
        faults = tuple(
            TrueFault(
                joint=str(f["joint"]),
                kind=f["kind"],
                start_s=float(f["start_s"]),
                end_s=float(f["end_s"]),
                params={k: float(v) for k, v in dict(f.get("params", {})).items()},
            )
            for f in raw["faults"]
        )
    except RecursionError:
        raise ConfigError(f"{path}: not a valid truth file: nested too deeply") from None
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{path}: not a valid truth file: {str(err)[:200]}") from None
    for f in faults:
        if f.kind not in FAULT_KINDS:
            raise ConfigError(f"{path}: unknown fault kind {f.kind!r} for joint {f.joint}")
    return Truth(faults=faults, raw=raw)
