"""Replay logs against their expectation files (``fdi-replay regress``).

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
* a partial loss (u_f = c·u), a total failure (u_f = u) and a saturation
  (u_f = u − clip(u)) follow the command: r settles at u_f (5), which falls below
  the threshold wherever |u| is small (a saturation acts only while |u| exceeds its
  limit), so their events may end anywhere inside the window.
* a saturation's fault torque at onset is only the excess of |u| over the limit,
  smaller than the command, so r needs longer to reach the threshold
  (t = −ln(1 − h/|u_f|)/K): 100 ms for every scheme. Its type must be saturation
  under every scheme (the classifier tells it from a partial loss by how the event
  ends, see :mod:`fdi_replay.detect.classify`).
* the delay counts to the event's confirmation (``fit["confirm_s"]``: the residual
  held its level for the detector's minimum duration), the moment the tool knows.
* a bias smaller than ``detectable_factor`` × the fault threshold (the
  expectation's ``threshold`` setting, else the default 0.025 N·m) cannot be
  required: r settles at b (5), so with the threshold above or near b the fault
  is below what the detector can promise. Such faults are listed as
  ``"required": false`` — their window is not a false alarm either way.
* false alarms: no fault-level event outside every true fault window (each
  extended by its end tolerance) after ``false_alarm_after_s`` (1 s nominal,
  2 s adaptive).
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fdi_replay import naming
from fdi_replay.atomic import atomic_write_text
from fdi_replay.errors import ConfigError, FdiReplayError, UsageError
from fdi_replay.expectations import (
    DEFAULT_SCHEMES,
    TOLERANCES,
    Expectation,
    ExpectedRun,
    expectation_from_truth,
    load_expectation,
)
from fdi_replay.results import Event, load_truth

__all__ = [
    "TOLERANCES",
    "Expectation",
    "RunOutcome",
    "check_run",
    "expectation_from_truth",
    "find_cases",
    "load_expectation",
    "replay",
    "update",
]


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
            (
                e
                for e in on_joint
                if exp.start_window[0] <= e.start_s
                and float(e.fit.get("confirm_s", e.start_s)) <= exp.start_window[1]
            ),
            None,
        )
        where = f"{exp.joint} {exp.type or 'fault'} at {exp.start_s:g}–{exp.end_s:g} s"
        if hit is None:
            delays.append(None)
            if exp.required:
                near = [f"{e.start_s:.3f}" for e in on_joint]
                problems.append(
                    f"missed {where} (no event confirmed in "
                    f"[{exp.start_window[0]:g}, {exp.start_window[1]:g}] s"
                    + (f"; events on {exp.joint} start at {', '.join(near)} s)" if near else ")")
                )
            continue
        delays.append(round(float(hit.fit.get("confirm_s", hit.start_s)) - exp.start_s, 6))
        accepted = tuple(k for k in (exp.type, *exp.also_accepted) if k is not None)
        if exp.required and accepted and hit.kind not in accepted:
            problems.append(f"{where}: classified as {hit.kind}, expected {' or '.join(accepted)}")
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
            exp = naming.expected_path(p)
            if not exp.is_file():
                raise UsageError(f"{p}: no expectation file {exp.name} beside it")
            out.append(exp)
        else:
            raise UsageError(f"{p}: no such file or folder")
    return out


def _is_bag_folder(p: Path) -> bool:
    """A ROS 2 bag folder is one log; a folder holding expectations or truths is a set."""
    if naming.is_bag_folder(p):
        return True
    if any(p.glob("*.expected.json")) or any(p.glob("*.truth.json")):
        return False
    return naming.is_bag_folder(p, storage=True)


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
            result = analyze_log(exp.log, settings, keep_series=False)  # events only
        except FdiReplayError as err:
            outcomes.append(
                RunOutcome(exp.log.name, run_.scheme, len(run_.events), 0, [], [str(err)], 0)
            )
            continue
        events = [e for o in result.outcomes if o.scheme == run_.scheme for e in o.detection.events]
        outcomes.append(check_run(exp.log.name, run_, events))
    return outcomes


def derive(expected_path: Path, truth_path: Path, log_name: str) -> dict[str, Any]:
    """The expectation for ``log_name`` from its truth, keeping the settings, schemes and
    requirements of an existing truth-derived ``expected_path`` (those are the user's
    choice; only the events and tolerances come from the truth)."""
    truth = load_truth(truth_path)
    schemes: Sequence[str] = DEFAULT_SCHEMES
    settings: dict[str, Any] | None = None
    requires: Sequence[str] = ()
    if expected_path.is_file():
        old = json.loads(expected_path.read_text(encoding="utf-8"))
        schemes = [r["scheme"] for r in old.get("runs", [])] or list(DEFAULT_SCHEMES)
        settings = old.get("settings")
        requires = old.get("requires", ())
    return expectation_from_truth(
        truth,
        log_name,
        schemes=schemes,
        settings=settings,
        requires=requires,
        folder=(truth_path.parent / log_name).is_dir(),
    )


def truth_cases(paths: Sequence[str | Path]) -> list[tuple[Path, Path, str]]:
    """``(expected_path, truth_path, log_name)`` for every truth file under ``paths``
    whose log exists beside it."""
    out = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir() and not _is_bag_folder(p):
            truths = sorted(p.glob("*.truth.json"))
        elif p.name.endswith(".expected.json"):
            truths = [p.parent / p.name.replace(".expected.json", ".truth.json")]
        else:
            truths = [naming.truth_path(p)]
        for t in truths:
            if not t.is_file():
                raise UsageError(f"{t}: no truth file to derive an expectation from")
            try:
                log_name = str(json.loads(t.read_text(encoding="utf-8"))["log"])
            except (OSError, ValueError, KeyError, TypeError) as err:
                raise ConfigError(f"{t}: not a valid truth file: {err}") from None
            if Path(log_name).name != log_name.rstrip("/") or not (t.parent / log_name).exists():
                continue
            stem = t.name[: -len(".truth.json")]
            out.append((t.parent / f"{stem}.expected.json", t, log_name))
    return out


def update(paths: Sequence[str | Path]) -> list[str]:
    """Write expectations derived from truth (new or changed ones); return what to show.

    The text returned is each file's unified diff and one closing line, as lines
    ending in a newline. Hand-written expectations (``"source": "hand"``) are never
    touched."""
    shown: list[str] = []
    changed = 0
    for exp_path, truth_path, log_name in truth_cases(paths):
        old_text = exp_path.read_text(encoding="utf-8") if exp_path.is_file() else ""
        if old_text:
            try:
                source = json.loads(old_text).get("source")
            except ValueError as err:
                raise ConfigError(f"{exp_path}: not valid JSON: {err}") from None
            if source != "truth":
                shown.append(f"{exp_path.name}: written by hand, left as it is\n")
                continue
        new_text = dump(derive(exp_path, truth_path, log_name))
        if new_text != old_text:
            changed += 1
            shown.extend(
                difflib.unified_diff(
                    old_text.splitlines(keepends=True),
                    new_text.splitlines(keepends=True),
                    fromfile=f"{exp_path.name} (old)" if old_text else "/dev/null",
                    tofile=f"{exp_path.name} (from {truth_path.name})",
                )
            )
            atomic_write_text(exp_path, new_text)
    shown.append(f"{changed} expectation file(s) written from truth\n")
    return shown


def dump(doc: dict[str, Any]) -> str:
    """Stable JSON text of an expectation."""
    return json.dumps(doc, indent=2, sort_keys=False) + "\n"
