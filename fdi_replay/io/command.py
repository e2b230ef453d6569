"""``fdi-replay info LOG``: format, time span, topics and the signals that would be used.

Reads only the summary/index where the format has one (MCAP summary, ROS 1
index, sqlite3 aggregate query), plus the first message of the chosen topics
for their joint names, so it is instant on large logs.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys

from fdi_replay.errors import FdiReplayError
from fdi_replay.io.base import BaseReader
from fdi_replay.io.load import (
    SignalOptions,
    _table_streams,
    choose_command_topic,
    choose_position_topic,
    first_joint_names,
)
from fdi_replay.io.open import open_log
from fdi_replay.io.table import TableReader

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fdi-replay info``."""
    parser.add_argument("log", help="MCAP file, ROS 1 .bag, ROS 2 bag folder or .db3, CSV/Parquet")
    parser.add_argument("--position-topic", help="JointState topic with positions")
    parser.add_argument("--command-topic", help="command topic (or /topic.field)")
    parser.add_argument("--msg-dir", help="folder of .msg files for custom message types")
    parser.add_argument("--json", action="store_true", help="print a JSON object instead")
    parser.add_argument(
        "--budget",
        action="append",
        metavar="NAME=N",
        help="raise a read budget, e.g. samples=1e8 (names in fdi_replay/budgets.py; "
        "default: derived from the log's size)",
    )


def _clean(text: object) -> str:
    """Log-provided text made safe for a terminal (control characters escaped)."""
    s = str(text)
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)


def _when(ns: int | None) -> str:
    if ns is None:
        return "-"
    stamp = _dt.datetime.fromtimestamp(ns / 1e9, tz=_dt.UTC)
    return f"{stamp.isoformat(timespec='milliseconds').replace('+00:00', 'Z')} ({ns} ns)"


def describe(reader: BaseReader, options: SignalOptions) -> dict[str, object]:
    """Everything ``info`` prints, as a dict."""
    start, end = reader.start_ns, reader.end_ns
    out: dict[str, object] = {
        "path": str(reader.path),
        "format": reader.format,
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) * 1e-9 if start is not None and end is not None else None,
        "topics": [t.as_dict() for t in reader.topics.values()],
        "quality": [q.message for q in reader.quality],
    }
    if isinstance(reader, TableReader):
        try:
            joints, _, _, _, _, pcols, ccols = _table_streams(reader, options)
            out["positions"] = {"topic": pcols, "joints": list(joints)}
            out["commands"] = {"topic": ccols, "joints": list(joints)}
            out["time_column"] = options.time_column or reader.time_column
        except FdiReplayError as err:
            out["signals_error"] = str(err)
        return out
    notes: list[str] = []
    try:
        pos = choose_position_topic(reader, options, notes)
    except FdiReplayError as err:
        out["signals_error"] = str(err)
        return out
    out["positions"] = {"topic": pos, "joints": list(first_joint_names(reader, pos))}
    try:
        cmd, fld = choose_command_topic(reader, options, pos, notes)
    except FdiReplayError as err:
        out["signals_error"] = str(err)
    else:
        cmd_joints: list[str] = []
        if reader.topics[cmd].msgtype.endswith("JointState"):
            cmd_joints = list(first_joint_names(reader, cmd))
        out["commands"] = {"topic": f"{cmd}.{fld}", "joints": cmd_joints}
    out["notes"] = notes
    return out


def run(args: argparse.Namespace) -> int:
    """Print the description of ``args.log``."""
    from fdi_replay import budgets

    budgets.configure(args.budget)
    options = SignalOptions(
        position_topic=args.position_topic, command_topic=args.command_topic, msg_dir=args.msg_dir
    )
    with open_log(args.log, msg_dir=args.msg_dir) as reader:
        info = describe(reader, options)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    w = sys.stdout.write
    w(f"log:      {_clean(info['path'])}\n")
    w(f"format:   {info['format']}\n")
    w(f"start:    {_when(info['start_ns'])}\n")  # type: ignore[arg-type]
    w(f"end:      {_when(info['end_ns'])}\n")  # type: ignore[arg-type]
    dur = info["duration_s"]
    w(f"duration: {dur:.3f} s\n" if isinstance(dur, float) else "duration: -\n")
    topics = info["topics"]
    assert isinstance(topics, list)
    w(f"topics ({len(topics)}):\n")
    width = max((len(_clean(t["name"])) for t in topics), default=5)
    for t in topics:
        rate = t["rate_hz"]
        rate_s = f"{rate:10.2f} Hz" if isinstance(rate, float) else f"{'-':>10}   "
        w(
            f"  {_clean(t['name']):<{width}}  {_clean(t['msgtype']):<36} "
            f"{_clean(t['encoding']):<6} "
            f"{t['count']:>9} msgs {rate_s}\n"
        )
    for key, label in (("positions", "positions"), ("commands", "commands")):
        sig = info.get(key)
        if isinstance(sig, dict):
            joints = ", ".join(_clean(j) for j in sig["joints"]) or "(names not in the message)"
            w(f"{label + ':':<11}{_clean(sig['topic'])}  joints: {joints}\n")
    if "signals_error" in info:
        w(f"signals:  not usable as is: {_clean(info['signals_error'])}\n")
    for note in [*info.get("notes", []), *info.get("quality", [])]:  # type: ignore[misc]
        w(f"note:     {_clean(note)}\n")
    return 0
