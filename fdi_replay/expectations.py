"""Expectation files (``X.expected.json``): what a replay of log X must report.

Derived from the log's ground truth with the tolerances documented in
:mod:`fdi_replay.regress` (:func:`expectation_from_truth`), or written by hand, and
read back with one clear error per problem (:func:`load_expectation`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdi_replay import naming
from fdi_replay.errors import ConfigError
from fdi_replay.results import Truth

__all__ = [
    "DEFAULT_SCHEMES",
    "FORMAT_VERSION",
    "TOLERANCES",
    "U_DEPENDENT_KINDS",
    "Expectation",
    "ExpectedEvent",
    "ExpectedRun",
    "expectation_from_truth",
    "load_expectation",
]


FORMAT_VERSION = 1


#: Documented tolerances used to derive expectations from ground truth.
TOLERANCES: dict[str, Any] = {
    "max_delay_s": {"nominal": 0.05, "adaptive": 0.1, "adapt-detect": 0.1},
    "false_alarm_after_s": {"nominal": 1.0, "adaptive": 2.0, "adapt-detect": 2.0},
    "saturation_max_delay_s": 0.1,
    "early_s": 0.005,
    "end_window_s": [-0.3, 0.3],
    "fault_threshold": 0.025,
    "detectable_factor": 1.5,
}


#: kinds whose fault torque is a function of the command (c·u, u, u − clip(u)): the
#: residual (5) follows it and drops below the threshold wherever |u| is small
U_DEPENDENT_KINDS = ("partial", "total", "saturation")


#: Schemes replayed for a sample log derived from truth.
DEFAULT_SCHEMES = ("nominal", "adapt-detect")


@dataclass(frozen=True)
class ExpectedEvent:
    """One event the tool must (or, if not ``required``, may) report."""

    joint: str
    type: str | None
    start_s: float
    end_s: float
    start_window: tuple[float, float]
    end_window: tuple[float, float]
    required: bool = True
    also_accepted: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "joint": self.joint,
            "type": self.type,
            "also_accepted": list(self.also_accepted),
            "start_s": self.start_s,
            "end_s": self.end_s,
            "start_window": list(self.start_window),
            "end_window": list(self.end_window),
            "required": self.required,
        }


@dataclass(frozen=True)
class ExpectedRun:
    """One replay of the log: a scheme, its settings and the expected events."""

    scheme: str
    events: tuple[ExpectedEvent, ...]
    false_alarm_after_s: float
    max_false_alarms: int = 0
    settings: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Expectation:
    """A whole ``<stem>.expected.json``."""

    path: Path
    log: Path
    source: str
    runs: tuple[ExpectedRun, ...]
    settings: dict[str, Any]
    requires: tuple[str, ...] = ()


# --- deriving expectations from truth ------------------------------------------------
def expectation_from_truth(
    truth: Truth,
    log_name: str,
    *,
    schemes: Sequence[str] = DEFAULT_SCHEMES,
    settings: dict[str, Any] | None = None,
    requires: Sequence[str] = (),
    folder: bool = False,
) -> dict[str, Any]:
    """The expectation document for a log (a bag ``folder`` or a file), from its ground
    truth and :data:`TOLERANCES`."""
    tol = TOLERANCES
    settings = dict(settings or {"robot": truth.raw.get("robot", {}).get("name", "pendubot")})
    given = settings.get("threshold")
    if isinstance(given, list | tuple) and given:
        threshold = max(float(x) for x in given)
    elif isinstance(given, int | float):
        threshold = float(given)
    else:
        threshold = float(tol["fault_threshold"])
    runs = []
    for scheme in schemes:
        events = []
        for f in truth.faults:
            delay = float(tol["max_delay_s"][scheme])
            also: tuple[str, ...] = ()
            if f.kind == "saturation":
                delay = max(delay, float(tol["saturation_max_delay_s"]))
            size = f.params.get("b")
            required = True
            if f.kind == "bias" and size is not None:
                required = abs(size) >= tol["detectable_factor"] * threshold
            note = ""
            if not required:
                note = (
                    f"bias {size:g} N·m is below {tol['detectable_factor']:g} × the fault "
                    f"threshold {threshold:g} N·m: r settles at b (5), so a threshold detector "
                    "cannot promise it; only the absence of false alarms is required"
                )
            lo_end, hi_end = tol["end_window_s"]
            end_window = (f.end_s + lo_end, f.end_s + hi_end)
            if f.kind in U_DEPENDENT_KINDS:
                end_window = (f.start_s, f.end_s + hi_end)
            events.append(
                ExpectedEvent(
                    joint=f.joint,
                    type=f.kind,
                    start_s=f.start_s,
                    end_s=f.end_s,
                    start_window=(_r(f.start_s - tol["early_s"]), _r(f.start_s + delay)),
                    end_window=(_r(end_window[0]), _r(end_window[1])),
                    required=required,
                    also_accepted=also,
                ).to_dict()
                | ({"note": note} if note else {})
            )
        runs.append(
            {
                "scheme": scheme,
                "events": events,
                "false_alarms": {
                    "after_s": float(tol["false_alarm_after_s"][scheme]),
                    "max_count": 0,
                },
            }
        )
    doc: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "log": log_name,
        "source": "truth",
        "truth": naming.stem_of_name(log_name, folder=folder) + naming.TRUTH_SUFFIX,
        "tolerances": tol,
        "settings": settings,
        "runs": runs,
    }
    if requires:
        doc["requires"] = list(requires)
    return doc


def _r(x: float) -> float:
    return round(float(x), 6)


# --- reading expectations ---------------------------------------------------------------
def load_expectation(path: str | Path) -> Expectation:
    """Read and validate an expectation file (plain JSON, never evaluated)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ConfigError(f"{path}: not a readable expectation file: {err}") from None
    try:
        log_name = str(doc["log"])
        if Path(log_name).name != log_name.rstrip("/"):
            raise ConfigError(f"{path}: 'log' must name a file beside it, not {log_name!r}")
        runs = []
        for i, rdoc in enumerate(doc["runs"]):
            fa = rdoc.get("false_alarms", {})
            events = tuple(
                ExpectedEvent(
                    joint=str(e["joint"]),
                    type=None if e.get("type") is None else str(e["type"]),
                    start_s=float(e["start_s"]),
                    end_s=float(e["end_s"]),
                    start_window=_pair(e.get("start_window"), path, f"runs[{i}].start_window"),
                    end_window=_pair(e.get("end_window"), path, f"runs[{i}].end_window"),
                    required=bool(e.get("required", True)),
                    also_accepted=tuple(str(x) for x in e.get("also_accepted", ())),
                )
                for e in rdoc.get("events", [])
            )
            runs.append(
                ExpectedRun(
                    scheme=str(rdoc["scheme"]),
                    events=events,
                    false_alarm_after_s=float(fa.get("after_s", 0.0)),
                    max_false_alarms=int(fa.get("max_count", 0)),
                    settings=dict(rdoc.get("settings", {})),
                )
            )
    except ConfigError:  # already says what is wrong (a ValueError too)
        raise
    except (KeyError, TypeError, ValueError) as err:
        raise ConfigError(f"{path}: malformed expectation ({type(err).__name__}: {err})") from None
    return Expectation(
        path=path,
        log=path.parent / log_name.rstrip("/"),
        source=str(doc.get("source", "hand")),
        runs=tuple(runs),
        settings=dict(doc.get("settings", {})),
        requires=tuple(str(x) for x in doc.get("requires", ())),
    )


def _pair(value: Any, path: Path, where: str) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ConfigError(f"{path}: {where} must be a [low, high] pair of seconds")
    lo, hi = float(value[0]), float(value[1])
    if not lo <= hi:
        raise ConfigError(f"{path}: {where} has low {lo} above high {hi}")
    return lo, hi
