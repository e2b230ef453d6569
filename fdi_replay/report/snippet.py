"""The report's settings snippet: a TOML config that repeats the analysis on any log.

It is built from the run's effective settings (:attr:`ReportInput.settings`) so that
it can be reused from any folder and on any log:

* every key is written once: an option of the log reader given at the top level
  (``command_topic``, ``joint_map``, ``strict``, ...) is not repeated in
  ``[signals]``, and a gain kept in ``[observer]``/``[detect]`` (``K``,
  ``threshold``, ...) is not repeated at the top;
* the truth file is left out (the run's own is named in a comment): with the
  snippet, each log is scored against ``<its stem>.truth.json`` beside it, or the
  file given with ``--truth``;
* paths (a robot file, ``msg_dir``) are made absolute, said in a comment;
* where the outputs go (``out``, ``formats``, ``report``, ``quiet``, ...) belongs to
  the command line, not to the analysis, and is left out.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fdi_replay.config import to_toml

__all__ = ["reusable_settings", "settings_snippet"]

#: top-level option → the [signals] key it sets (the top-level one is written)
_SIGNAL_OPTIONS = {
    "position_topic": "position_topic",
    "command_topic": "command_topic",
    "joint_map": "joint_map",
    "time": "time_base",
    "start": "start_s",
    "end": "end_s",
    "rate": "rate_hz",
    "strict": "strict",
}
#: [signals] keys derived from the robot model, never written
_DERIVED_SIGNALS = ("joints",)
#: top-level options whose effective value lives in a stage table
_IN_STAGES = {
    "K": ("observer", "K"),
    "gamma": ("observer", "gamma_alpha"),
    "gamma_p": ("observer", "gamma_p"),
    # a top-level option is kept only when its table does not hold the value
    "theta0_scale": ("observer", "init_fraction"),
    "threshold": ("detect", "threshold"),
    "calibrate": ("detect", "calibrate"),
    "velocity": ("velocity", "method"),
}
#: where the outputs of one run go: the command line's business
_OUTPUT_KEYS = ("report", "formats", "out", "export", "fail_on_fault", "quiet", "truth")


def _absolute(value: str) -> str:
    return str(Path(value).expanduser().resolve())


def reusable_settings(settings: Mapping[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """``settings`` as a reusable config mapping, and the comments that explain it."""
    notes: list[str] = []
    out: dict[str, Any] = {}
    signals = dict(settings.get("signals") or {})
    for key, value in settings.items():
        if key in _OUTPUT_KEYS or key == "joints":
            continue
        if key in _IN_STAGES:
            table, inner = _IN_STAGES[key]
            body = settings.get(table)
            if isinstance(body, Mapping) and body.get(inner) is not None:
                continue  # the stage table holds the effective value
            if isinstance(value, Mapping):
                continue
        if isinstance(value, Mapping) and key != "joint_map":
            continue
        out[key] = value
    # one key for each reader option: the effective value from [signals], at the top
    for top, sig in _SIGNAL_OPTIONS.items():
        value = signals.pop(sig, None)
        if value is None:
            value = out.get(top)
        if value is None or (top == "joint_map" and not value):
            out.pop(top, None)
            continue
        out[top] = dict(value) if isinstance(value, Mapping) else value
    for key in _DERIVED_SIGNALS:
        signals.pop(key, None)
    robot = out.get("robot")
    if isinstance(robot, str) and ("/" in robot or robot.endswith((".toml", ".urdf"))):
        out["robot"] = _absolute(robot)
        notes.append("robot: the robot file's absolute path")
    msg_dir = signals.get("msg_dir")
    if isinstance(msg_dir, str) and msg_dir:
        signals["msg_dir"] = _absolute(msg_dir)
        notes.append("[signals] msg_dir: an absolute path")
    for table in ("signals", "velocity", "observer", "detect"):
        body = signals if table == "signals" else settings.get(table)
        if isinstance(body, Mapping):
            clean = {k: v for k, v in body.items() if v is not None}
            if clean:
                out[table] = clean
    truth = settings.get("truth")
    if truth:
        notes.append(
            f"truth file left out (this run used {_absolute(str(truth))}): each log is "
            "scored against <its stem>.truth.json beside it, or pass --truth FILE"
        )
    return out, notes


def settings_snippet(settings: Mapping[str, Any], log_name: str = "") -> str:
    """The reusable TOML snippet for ``settings`` (see the module docstring)."""
    body, notes = reusable_settings(settings)
    header = [
        f"fdi-replay settings{' of the run on ' + log_name if log_name else ''}",
        "reuse on any log, from any folder: fdi-replay LOG --config THIS_FILE",
        "(outputs --out/--format/--report are left to the command line)",
        *notes,
    ]
    return to_toml(body, header="\n".join(header))
