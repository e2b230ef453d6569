"""The report page's sections about the log itself.

Its joints and topics, data quality, the truth file and the warnings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from fdi_replay.report.html_blocks import clip, esc, fmt, kv, table
from fdi_replay.report.model import ReportInput
from fdi_replay.signals import INFO_KINDS  # kinds that describe the log, not a problem

__all__ = [
    "joints_section",
    "quality_section",
    "summary_section",
    "truth_section",
    "warnings_section",
]


#: metadata keys the summary shows by name; the rest are listed under "More from the log"
_SHOWN_META = frozenset(
    {
        "path", "format", "duration_s", "rate_hz", "start_ns", "end_ns", "position_topic",
        "command_topic", "topics", "joint_map", "n_samples",
    }
)  # fmt: skip


def joints_section(data: ReportInput) -> str:
    mapping = data.meta("joint_map", {})
    if not isinstance(mapping, Mapping):
        mapping = {}
    parts = []
    for j in data.joint_names:
        src = mapping.get(j, j)
        parts.append(j if src == j else f"{j} ← {src}")
    return ", ".join(parts)


def summary_section(data: ReportInput) -> str:
    s = data.signals
    t = data.t_s
    duration = data.meta("duration_s", s.duration_s)
    rate = data.meta("rate_hz")
    if rate is None and t.size > 1:
        rate = (t.size - 1) / float(t[-1] - t[0]) if t[-1] > t[0] else None
    topics = data.meta("topics", [])
    if isinstance(topics, Mapping):
        topics = [
            {"name": k, **(v if isinstance(v, Mapping) else {"type": v})} for k, v in topics.items()
        ]
    rows: list[tuple[str, object]] = [
        ("File", str(data.meta("path", data.log_path))),
        ("Format", data.meta("format", "")),
        ("Duration [s]", duration),
        ("Samples", data.meta("n_samples", s.n_samples)),
        ("Rate [Hz]", rate),
        ("Start [ns]", data.meta("start_ns", int(s.t_ns[0]) if s.n_samples else None)),
        ("End [ns]", data.meta("end_ns", int(s.t_ns[-1]) if s.n_samples else None)),
        ("Position topic", data.meta("position_topic", "")),
        ("Command topic", data.meta("command_topic", "")),
        ("Joints (model ← log)", joints_section(data)),
        ("Segments (split at gaps)", len(s.segments)),
        ("Robot model", data.robot),
        ("Truth file", str(data.truth_path) if data.truth_path else "none"),
        ("Schemes", [o.scheme for o in data.outcomes]),
    ]
    html_rows = kv(rows)
    extra = [(str(k), clip(v)) for k, v in data.signals.meta.items() if str(k) not in _SHOWN_META]
    if extra:
        html_rows += "<h3>More from the log</h3>" + kv(extra)
    if topics and isinstance(topics, list):
        used = [str(data.meta("position_topic", "")), str(data.meta("command_topic", ""))]
        if all(isinstance(x, Mapping) and x.get("type") == "column" for x in topics):
            sig = data.settings.get("signals") if isinstance(data.settings, Mapping) else None
            given = sig.get("time_column") if isinstance(sig, Mapping) else None
            used.append(str(given or "time"))  # a table's time column
        html_rows += "<h3>Topics in the log</h3>"
        if all(isinstance(x, Mapping) for x in topics):
            trows = [
                [
                    x.get("name", ""),
                    x.get("msgtype", x.get("type", "")),
                    x.get("count", ""),
                    x.get("rate_hz"),
                    _used_as(str(x.get("name", "")), used),
                ]
                for x in topics
            ]
            html_rows += table(["topic", "type", "messages", "rate [Hz]", "used"], trows)
        else:
            html_rows += "<ul class='topics'>"
            html_rows += "".join(f"<li><code>{esc(x)}</code></li>" for x in topics)
            html_rows += "</ul>"
    return html_rows


def _is_used(topic: str, used: Sequence[str]) -> bool:
    return bool(_used_as(topic, used))


def _used_as(topic: str, used: Sequence[str]) -> str:
    """What ``topic`` (or a table's column) was used for: ``positions``, ``commands`` or ""
    (``used`` = the position and command topics, a table's as comma-separated columns,
    then a table's time column)."""
    roles = []
    for role, spec in zip(("positions", "commands", "time stamps"), used, strict=False):
        for raw in spec.split(",") if spec else []:
            u = raw.strip()
            if u and (u == topic or u.startswith(topic + ".")):
                roles.append(role)
                break
    return ", ".join(roles)


def quality_section(data: ReportInput) -> str:
    q = data.signals.quality
    problems = [f for f in q if f.kind not in INFO_KINDS]
    notes = [f for f in q if f.kind in INFO_KINDS]
    headers = ["kind", "finding", "start [s]", "end [s]", "count"]
    out = []
    if problems:
        out.append(
            f"<p class='warn'>{len(problems)} data-quality finding(s): this log is not clean; "
            "read the results with them in mind.</p>"
        )
        out.append(
            table(headers, [[f.kind, f.message, f.start_s, f.end_s, f.count] for f in problems])
        )
    else:
        out.append(
            "<p class='ok'>No data-quality findings: no gaps, duplicates, bad values or "
            "recovered bytes.</p>"
        )
    if notes:
        out.append("<h3>Notes from reading</h3>")
        out.append(
            table(headers, [[f.kind, f.message, f.start_s, f.end_s, f.count] for f in notes])
        )
    return "".join(out)


def truth_section(data: ReportInput) -> str:
    if data.truth is None:
        return ""
    rows = [
        [
            f.joint,
            f.kind,
            f.start_s,
            f.end_s,
            ", ".join(f"{k}={fmt(v)}" for k, v in f.params.items()),
        ]
        for f in data.truth.faults
    ]
    return "<h3>True faults</h3>" + table(["joint", "type", "start [s]", "end [s]", "params"], rows)


def warnings_section(data: ReportInput) -> str:
    """Report-wide warnings and data-quality problems, at the top."""
    items = [esc(w) for w in data.warnings]
    problems = [f for f in data.signals.quality if f.kind not in INFO_KINDS]
    if problems:
        kinds = sorted({f.kind for f in problems})
        items.append(
            f"{len(problems)} data-quality finding(s) ({esc(', '.join(kinds))}): this log is "
            "not clean; read the results with them in mind (<a href='#quality'>details</a>)."
        )
    if not items:
        return ""
    body = "".join(f"<li>{i}</li>" for i in items)
    return f"<div class='warnbox' role='alert'><strong>Warnings</strong><ul>{body}</ul></div>"
