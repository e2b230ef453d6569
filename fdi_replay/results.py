"""Result records shared by the observers, detection, report and regression.

* :class:`ResidualResult` — what a residual generator returns (observers).
* :class:`Event` — one threshold event on one joint (detection).
* :class:`TrueFault` — one fault of a log's ground truth (``<stem>.truth.json``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "FAULT_KINDS",
    "SCHEMES",
    "Event",
    "FaultKind",
    "JointMismatch",
    "ResidualResult",
    "Scheme",
    "TrueFault",
    "Truth",
    "load_truth",
]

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
    """

    scheme: Scheme
    t_s: NDArray[np.float64]
    r: NDArray[np.float64]
    joint_names: tuple[str, ...]
    theta: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    theta0: dict[str, float] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    theta_t_s: NDArray[np.float64] | None = None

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


@dataclass(frozen=True)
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
    fit: dict[str, float] = field(default_factory=dict)
    scheme: str = ""
    #: the best-fitting candidate type when ``kind`` is ``"unknown"`` (its R² in
    #: ``fit["r2"]`` was below the evidence bar), else ``""``
    candidate: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the ``events.json`` entry)."""
        d = asdict(self)
        d["type"] = d.pop("kind")
        return d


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
