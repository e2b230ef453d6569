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
import textwrap

from fdi_replay.cliopts import add_reading_arguments, reading_values
from fdi_replay.io.choice import SignalOptions
from fdi_replay.io.open import open_log
from fdi_replay.io.source import Source

__all__ = ["add_arguments", "run"]


#: a rate above this is not a recording rate: the time stamps are synthetic or broken
MAX_RATE_HZ = 1e5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fdi-replay info``."""
    parser.description = textwrap.fill(
        "Describe a log (MCAP, ROS 1 .bag, ROS 2 bag folder or .db3, CSV/Parquet): format, "
        "time span, topics with message counts and rates, and the position and command "
        "signals an analysis would use. Reads only the log's index where it has one.",
        width=79,
    )
    parser.add_argument("log", metavar="LOG", help="the log file or ROS 2 bag folder (read only)")
    add_reading_arguments(parser, window=False)
    parser.add_argument(
        "--json", action="store_true", help="print a JSON object instead of the table"
    )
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


def describe(reader: Source, options: SignalOptions) -> dict[str, object]:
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
    notes: list[str] = []
    dense = []
    for t in out["topics"]:  # type: ignore[attr-defined]
        rate = t["rate_hz"]
        if isinstance(rate, float) and rate > MAX_RATE_HZ:
            dense.append(
                f"{t['name']} ({t['count']} in {(t['end_ns'] - t['start_ns']) * 1e-3:g} µs)"
            )
            t["rate_hz"] = None
    if dense:
        notes.append(
            f"no rate shown for {', '.join(dense)}: messages closer together than "
            f"1/{MAX_RATE_HZ:g} s are not a recording rate (synthetic or broken time stamps)"
        )
    out.update(reader.describe_signals(options, notes))
    out["notes"] = notes
    return out


def topic_table(topics: list[dict[str, object]]) -> list[str]:
    """One aligned line per topic: name, type, encoding, messages, rate (``-``: none)."""
    rows = []
    for t in topics:
        rate = t["rate_hz"]
        rows.append(
            (
                _clean(t["name"]),
                _clean(t["msgtype"]),
                _clean(t["encoding"]),
                f"{t['count']} msgs",
                f"{rate:.2f} Hz" if isinstance(rate, float) else "-",
            )
        )
    widths = [max((len(r[k]) for r in rows), default=0) for k in range(5)]
    return [
        f"{r[0]:<{widths[0]}}  {r[1]:<{widths[1]}}  {r[2]:<{widths[2]}}  "
        f"{r[3]:>{widths[3]}}  {r[4]:>{widths[4]}}".rstrip()
        for r in rows
    ]


def run(args: argparse.Namespace) -> int:
    """Print the description of ``args.log``."""
    from fdi_replay import budgets

    budgets.configure(getattr(args, "budget", None))
    given = reading_values(args)
    options = SignalOptions(
        position_topic=given.get("position_topic"),
        command_topic=given.get("command_topic"),
        msg_dir=given.get("msg_dir"),
        strict=bool(given.get("strict", False)),
    )
    with open_log(args.log, msg_dir=options.msg_dir, strict=options.strict) as reader:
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
    for line in topic_table(topics):
        w(f"  {line}\n")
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
