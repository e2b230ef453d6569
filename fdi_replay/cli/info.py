"""``fdi-replay info LOG``: format, time span, topics and the signals that would be used.

What is described is :func:`fdi_replay.io.describe.describe`; this prints it as a
table or as JSON.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
import textwrap

from fdi_replay.cli.options import add_reading_arguments, reading_values
from fdi_replay.jsontext import pretty_json

__all__ = ["add_arguments", "run", "topic_table"]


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
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)


def _when(ns: int | None) -> str:
    if ns is None:
        return "-"
    stamp = _dt.datetime.fromtimestamp(ns / 1e9, tz=_dt.UTC)
    return f"{stamp.isoformat(timespec='milliseconds').replace('+00:00', 'Z')} ({ns} ns)"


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
    from fdi_replay.io.choice import SignalOptions
    from fdi_replay.io.describe import describe
    from fdi_replay.io.open import open_log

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
        print(pretty_json(info, allow_nan=True, ensure_ascii=True))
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
