"""``fdi-replay regress``: replay logs against their expectation files.

Each log ``X`` in a folder may have ``X.expected.json`` beside it (for a bag
folder ``X/``, beside the folder). An expectation says which settings to run
with and which fault-level events the tool must report: joint, type, and start
and end windows. It is *derived from the log's ground truth* (``X.truth.json``)
by :func:`expectation_from_truth` with the documented tolerances below — never
from the tool's output — or written by hand for a real robot's log (events a
user confirmed), with ``"source": "hand"``.

Tolerances (:data:`TOLERANCES`), each from the residual dynamics (5),
``ṙ_i = −K_i r_i + K_i u_f,i``:

* detection delay: at most ``max_delay_s`` after the true start — 50 ms for the
  nominal scheme with the exact model, 100 ms for the adaptive schemes (issue
  requirement); an event may start up to ``early_s`` before the true start
  (causal filters cannot see the future, so only sample-time jitter).
* end: the last event overlapping the fault ends within ``end_window_s`` of the
  true end: after the fault the residual decays with time constant 1/K and the
  detector's filter lag and hysteresis add a few tens of ms; adaptation during
  the fault can end it earlier.
* a saturation acts only while the command exceeds its limit, so its event may
  end anywhere inside the window.
* a bias smaller than ``detectable_factor`` × the fault threshold cannot be
  required: r settles at b (5), so with the threshold above or near b the fault
  is below what the detector can promise. Such faults are listed as
  ``"required": false`` — their window is not a false alarm either way.
* false alarms: no fault-level event outside every true fault window (each
  extended by its end tolerance) after ``false_alarm_after_s`` (1 s nominal,
  2 s adaptive).
"""

from __future__ import annotations

import argparse
import difflib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdi_replay.atomic import atomic_write_text
from fdi_replay.errors import ConfigError, FdiReplayError, UsageError
from fdi_replay.results import Event, Truth, load_truth

__all__ = [
    "TOLERANCES",
    "Expectation",
    "RunOutcome",
    "check_run",
    "expectation_from_truth",
    "find_cases",
    "load_expectation",
    "run",
]

FORMAT_VERSION = 1

#: Documented tolerances used to derive expectations from ground truth.
TOLERANCES: dict[str, Any] = {
    "max_delay_s": {"nominal": 0.05, "adaptive": 0.1, "adapt-detect": 0.1},
    "false_alarm_after_s": {"nominal": 1.0, "adaptive": 2.0, "adapt-detect": 2.0},
    "early_s": 0.005,
    "end_window_s": [-0.3, 0.3],
    "fault_threshold": 0.025,
    "detectable_factor": 1.5,
}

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

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "joint": self.joint,
            "type": self.type,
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
) -> dict[str, Any]:
    """The expectation document for a log, from its ground truth and :data:`TOLERANCES`."""
    tol = TOLERANCES
    runs = []
    for scheme in schemes:
        delay = float(tol["max_delay_s"][scheme])
        events = []
        for f in truth.faults:
            size = f.params.get("b")
            required = True
            if f.kind == "bias" and size is not None:
                required = abs(size) >= tol["detectable_factor"] * tol["fault_threshold"]
            lo_end, hi_end = tol["end_window_s"]
            end_window = (f.end_s + lo_end, f.end_s + hi_end)
            if f.kind == "saturation":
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
                ).to_dict()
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
        "truth": _truth_name(log_name),
        "tolerances": tol,
        "settings": dict(settings or {"robot": truth.raw.get("robot", {}).get("name", "pendubot")}),
        "runs": runs,
    }
    if requires:
        doc["requires"] = list(requires)
    return doc


def _r(x: float) -> float:
    return round(float(x), 6)


def _truth_name(log_name: str) -> str:
    return f"{_stem(log_name)}.truth.json"


def _stem(name: str) -> str:
    name = name.rstrip("/")
    return name.rsplit(".", 1)[0] if "." in name else name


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


# --- checking one run ----------------------------------------------------------------------
@dataclass
class RunOutcome:
    """The verdict of one run against its expectation."""

    log: str
    scheme: str
    expected: int
    found: int
    delays_s: list[float | None]
    problems: list[str]
    false_alarms: int
    skipped: str = ""

    @property
    def passed(self) -> bool:
        """No problem found (skipped runs pass)."""
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "log": self.log,
            "scheme": self.scheme,
            "expected_events": self.expected,
            "found_events": self.found,
            "delays_s": self.delays_s,
            "false_alarms": self.false_alarms,
            "status": "SKIP" if self.skipped else ("PASS" if self.passed else "FAIL"),
            "problems": self.problems,
            "skipped": self.skipped,
        }


def check_run(log: str, run: ExpectedRun, events: Iterable[Event]) -> RunOutcome:
    """Compare the fault-level ``events`` of one scheme with ``run``'s expectation."""
    found = sorted((e for e in events if e.level == "fault"), key=lambda e: e.start_s)
    problems: list[str] = []
    delays: list[float | None] = []
    for exp in run.events:
        on_joint = [e for e in found if e.joint == exp.joint]
        hit = next(
            (e for e in on_joint if exp.start_window[0] <= e.start_s <= exp.start_window[1]),
            None,
        )
        where = f"{exp.joint} {exp.type or 'fault'} at {exp.start_s:g}–{exp.end_s:g} s"
        if hit is None:
            delays.append(None)
            if exp.required:
                near = [f"{e.start_s:.3f}" for e in on_joint]
                problems.append(
                    f"missed {where} (no event starting in "
                    f"[{exp.start_window[0]:g}, {exp.start_window[1]:g}] s"
                    + (f"; events on {exp.joint} start at {', '.join(near)} s)" if near else ")")
                )
            continue
        delays.append(round(hit.start_s - exp.start_s, 6))
        if exp.required and exp.type is not None and hit.kind != exp.type:
            problems.append(f"{where}: classified as {hit.kind}, expected {exp.type}")
        overlapping = [e for e in on_joint if e.start_s <= exp.end_s and e.end_s >= exp.start_s]
        last_end = max(e.end_s for e in overlapping)
        if exp.required and not exp.end_window[0] <= last_end <= exp.end_window[1]:
            problems.append(
                f"{where}: ended at {last_end:.3f} s, expected within "
                f"[{exp.end_window[0]:g}, {exp.end_window[1]:g}] s"
            )
    false_alarms = [
        e
        for e in found
        if e.end_s >= run.false_alarm_after_s
        and not any(
            e.joint == x.joint and e.start_s <= x.end_window[1] and e.end_s >= x.start_window[0]
            for x in run.events
        )
    ]
    if len(false_alarms) > run.max_false_alarms:
        listed = ", ".join(f"{e.joint} {e.start_s:.3f}–{e.end_s:.3f} s" for e in false_alarms[:5])
        problems.append(
            f"{len(false_alarms)} false alarm(s) after {run.false_alarm_after_s:g} s "
            f"(allowed {run.max_false_alarms}): {listed}"
        )
    return RunOutcome(
        log=log,
        scheme=run.scheme,
        expected=len(run.events),
        found=len(found),
        delays_s=delays,
        problems=problems,
        false_alarms=len(false_alarms),
    )


# --- finding cases and replaying -------------------------------------------------------------
def find_cases(paths: Sequence[str | Path]) -> list[Path]:
    """Expectation files named by ``paths``: folders (their ``*.expected.json``),
    expectation files, or logs (the expectation beside each)."""
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.name.endswith(".expected.json"):
            if not p.is_file():
                raise UsageError(f"{p}: no such expectation file")
            out.append(p)
        elif p.is_dir() and not _is_bag_folder(p):
            found = sorted(p.glob("*.expected.json"))
            if not found:
                raise UsageError(f"{p}: no *.expected.json files in this folder")
            out.extend(found)
        elif p.exists():
            exp = p.parent / f"{_stem(p.name)}.expected.json"
            if not exp.is_file():
                raise UsageError(f"{p}: no expectation file {exp.name} beside it")
            out.append(exp)
        else:
            raise UsageError(f"{p}: no such file or folder")
    return out


def _is_bag_folder(p: Path) -> bool:
    return (p / "metadata.yaml").is_file() or any(p.glob("*.db3")) or any(p.glob("*.mcap"))


def _missing_requirements(exp: Expectation) -> list[str]:
    import importlib.util

    return [m for m in exp.requires if importlib.util.find_spec(m) is None]


def replay(exp: Expectation, *, quiet: bool = True) -> list[RunOutcome]:
    """Replay the log of ``exp`` once per expected run and check each."""
    from fdi_replay.config import settings_from_mapping
    from fdi_replay.pipeline import analyze_log

    missing = _missing_requirements(exp)
    if missing:
        return [
            RunOutcome(
                exp.log.name,
                r.scheme,
                len(r.events),
                0,
                [],
                [],
                0,
                skipped=f"needs {', '.join(missing)}",
            )
            for r in exp.runs
        ]
    outcomes = []
    for run_ in exp.runs:
        merged = {**exp.settings, **run_.settings, "scheme": [run_.scheme], "quiet": quiet}
        settings = settings_from_mapping(merged, source=str(exp.path), base=exp.path.parent)
        try:
            result = analyze_log(exp.log, settings)
        except FdiReplayError as err:
            outcomes.append(
                RunOutcome(exp.log.name, run_.scheme, len(run_.events), 0, [], [str(err)], 0)
            )
            continue
        events = [e for o in result.outcomes if o.scheme == run_.scheme for e in o.detection.events]
        outcomes.append(check_run(exp.log.name, run_, events))
    return outcomes


def update(cases: Sequence[Path], *, stream: Any) -> int:
    """Rewrite truth-derived expectations from their truth files, printing the diff."""
    changed = 0
    for path in cases:
        old_text = path.read_text(encoding="utf-8")
        try:
            old = json.loads(old_text)
        except ValueError as err:
            raise ConfigError(f"{path}: not valid JSON: {err}") from None
        if old.get("source") != "truth":
            print(f"{path.name}: written by hand, left as it is", file=stream)
            continue
        truth_path = path.parent / str(old.get("truth", _truth_name(str(old["log"]))))
        truth = load_truth(truth_path)
        schemes = [r["scheme"] for r in old.get("runs", [])] or list(DEFAULT_SCHEMES)
        new = expectation_from_truth(
            truth,
            str(old["log"]),
            schemes=schemes,
            settings=old.get("settings"),
            requires=old.get("requires", ()),
        )
        new_text = dump(new)
        if new_text != old_text:
            changed += 1
            diff = difflib.unified_diff(
                old_text.splitlines(keepends=True),
                new_text.splitlines(keepends=True),
                fromfile=f"{path.name} (old)",
                tofile=f"{path.name} (from {truth_path.name})",
            )
            stream.writelines(diff)
            atomic_write_text(path, new_text)
    print(f"{changed} expectation file(s) rewritten from truth", file=stream)
    return 0


def dump(doc: dict[str, Any]) -> str:
    """Stable JSON text of an expectation."""
    return json.dumps(doc, indent=2, sort_keys=False) + "\n"


# --- CLI --------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fdi-replay regress``."""
    parser.add_argument(
        "paths",
        nargs="*",
        default=["sample_logs"],
        help="folders of logs with *.expected.json, expectation files, or logs",
    )
    parser.add_argument(
        "--format", choices=("table", "json"), default="table", help="output format on stdout"
    )
    parser.add_argument(
        "--update",
        action="store_true",
        help="rewrite truth-derived expectations from their .truth.json "
        "(never from the tool's output) and show the diff",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args: argparse.Namespace) -> int:
    """Run the regression; exit 0 only when every run passes."""
    import sys

    from fdi_replay.progress import Progress

    cases = find_cases(args.paths)
    if args.update:
        return update(cases, stream=sys.stdout)
    expectations = [load_expectation(p) for p in cases]
    outcomes: list[RunOutcome] = []
    with Progress(len(expectations), "regress", quiet=args.quiet) as bar:
        for exp in expectations:
            outcomes.extend(replay(exp, quiet=True))
            bar.update()
    ok = all(o.passed for o in outcomes)
    if args.format == "json":
        print(json.dumps({"passed": ok, "runs": [o.to_dict() for o in outcomes]}, indent=2))
    else:
        print(format_table(outcomes))
    return 0 if ok else 1


def format_table(outcomes: Sequence[RunOutcome]) -> str:
    """A plain-text table: log, scheme, expected vs found, delays, false alarms, verdict."""
    header = ("log", "scheme", "expected", "found", "delays [ms]", "false alarms", "result")
    rows = []
    for o in outcomes:
        delays = ", ".join("—" if d is None else f"{d * 1e3:.0f}" for d in o.delays_s) or "—"
        status = "SKIP" if o.skipped else ("PASS" if o.passed else "FAIL")
        rows.append(
            (o.log, o.scheme, str(o.expected), str(o.found), delays, str(o.false_alarms), status)
        )
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)
    ]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    for o in outcomes:
        lines += [f"  {o.log} [{o.scheme}]: {p}" for p in o.problems]
        if o.skipped:
            lines.append(f"  {o.log} [{o.scheme}]: skipped, {o.skipped}")
    passed = sum(o.passed and not o.skipped for o in outcomes)
    failed = sum(not o.passed for o in outcomes)
    skipped = sum(bool(o.skipped) for o in outcomes)
    lines.append(f"regress: {passed} passed, {failed} failed, {skipped} skipped")
    return "\n".join(lines)
