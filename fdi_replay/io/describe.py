"""What ``fdi-replay info LOG`` shows: format, time span, topics, the signals that would be used.

Reads only the summary/index where the format has one (MCAP summary, ROS 1
index, sqlite3 aggregate query), plus the first message of the chosen topics
for their joint names, so it is instant on large logs.
"""

from __future__ import annotations

from fdi_replay.io.choice import SignalOptions
from fdi_replay.io.source import Source

__all__ = ["MAX_RATE_HZ", "describe"]

#: a rate above this is not a recording rate: the time stamps are synthetic or broken
MAX_RATE_HZ = 1e5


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
