"""The fleet summary: per log, per joint across the fleet, and every event.

Written into ``--out`` (all through :mod:`fdi_replay.atomic`):

* ``summary.html`` — totals, the logs sorted by severity (each linking to its
  report), per-joint event counts, and rates (events per hour of log) for the
  joints with at least ``MIN_RATE_HOURS`` of log (below that a rate is noise);
* ``summary.json`` — the same, plus each log's events and data-quality findings;
* ``logs.csv``/``.parquet``, ``joints.csv``/``.parquet``, ``events.csv``/``.parquet``.

Severity, most severe first: ``error`` (the log could not be analysed: listed
first, since nothing is known about it), ``fault`` (a fault-level event),
``warning`` (warning-level events only), ``quality`` (data-quality problems only),
``ok``.
"""

from __future__ import annotations

import html
import io
import json
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

from fdi_replay.atomic import atomic_path, atomic_write_text
from fdi_replay.results import FAULT_KINDS

__all__ = [
    "MIN_RATE_HOURS",
    "SEVERITY",
    "events_table",
    "joints_table",
    "log_status",
    "logs_table",
    "render_html",
    "totals",
    "write_summary",
]

#: status → rank (higher is more severe)
SEVERITY = {"error": 5, "fault": 4, "warning": 2, "quality": 1, "ok": 0}
#: hours of log a joint needs before its events are given as a rate per hour
MIN_RATE_HOURS = 1.0


def _primary_events(rec: Mapping[str, Any]) -> list[dict[str, Any]]:
    primary = rec.get("primary", "")
    return [e for e in rec.get("events", []) if e.get("scheme", primary) == primary]


def log_status(rec: Mapping[str, Any]) -> str:
    """``fault``, ``error``, ``warning``, ``quality`` or ``ok`` (see the module doc)."""
    if rec.get("status") != "ok":
        return "error"
    if rec.get("fault_detected"):
        return "fault"
    if rec.get("events"):
        return "warning"
    if rec.get("quality_problems"):
        return "quality"
    return "ok"


def _by_joint(events: Iterable[Mapping[str, Any]], level: str) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for e in events:
        if e.get("level") == level:
            kinds = out.setdefault(str(e.get("joint")), {})
            kind = str(e.get("type", "unknown"))
            kinds[kind] = kinds.get(kind, 0) + 1
    return out


def _by_joint_text(counts: Mapping[str, Mapping[str, int]]) -> str:
    return "; ".join(
        f"{j}: " + ", ".join(f"{k} ×{n}" for k, n in sorted(kinds.items()))
        for j, kinds in sorted(counts.items())
    )


def _max_peak(events: Iterable[Mapping[str, Any]]) -> float:
    peaks = [abs(float(e.get("peak", 0.0))) for e in events if e.get("level") == "fault"]
    return max(peaks, default=0.0)


def _count(value: Any) -> int | None:
    """A count from the metrics summary (a number, or a dict with ``count``), else None."""
    if isinstance(value, Mapping):
        value = value.get("count")
    if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
        return int(value)
    return None


def _severity_key(row: Mapping[str, Any]) -> tuple[Any, ...]:
    return (
        -SEVERITY[row["status"]],
        -row["fault_events"],
        -row["max_fault_peak"],
        -row["warning_events"],
        -row["quality_problems"],
        str(row["log"]),
    )


def logs_table(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per log, most severe first; counts are of the primary scheme's events."""
    rows = []
    for rec in records:
        ev = _primary_events(rec)
        faults = _by_joint(ev, "fault")
        warnings = _by_joint(ev, "warning")
        problems = [q for q in rec.get("quality", []) if q.get("problem")]
        summary = rec.get("metrics", {}).get(rec.get("primary", ""), {}) or {}
        rows.append(
            {
                "log": rec.get("log", ""),
                "name": rec.get("name", ""),
                "status": log_status(rec),
                "duration_s": rec.get("duration_s"),
                "n_samples": rec.get("n_samples"),
                "robot": rec.get("robot"),
                "joints": ",".join(rec.get("joints", [])),
                "scheme": rec.get("primary"),
                "quality_problems": int(rec.get("quality_problems", 0) or 0),
                "quality_first": str(problems[0].get("message", "")) if problems else "",
                "fault_events": sum(sum(k.values()) for k in faults.values()),
                "warning_events": sum(sum(k.values()) for k in warnings.values()),
                "faults_by_joint": _by_joint_text(faults),
                "warnings_by_joint": _by_joint_text(warnings),
                "max_fault_peak": _max_peak(ev),
                "truth_faults": _count(summary.get("faults")),
                "truth_detected": _count(summary.get("detected")),
                "false_alarms": _count(summary.get("false_alarms")),
                "cached": bool(rec.get("cached", False)),
                "elapsed_s": rec.get("elapsed_s"),
                "report": rec.get("report"),
                "error": rec.get("error") or "",
            }
        )
    rows.sort(key=_severity_key)
    for rank, row in enumerate(rows, 1):
        row["rank"] = rank
    return rows


def joints_table(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per scheme and joint across the fleet: event counts and rates per hour of log.

    The hours are those of the analysed logs that have the joint, so rates of
    robots with different joints are not diluted by each other's logs. Below
    ``MIN_RATE_HOURS`` of log the rates are NaN (the counts stand alone).
    """
    hours: dict[str, float] = {}
    nlogs: Counter[str] = Counter()
    for rec in records:
        if rec.get("status") == "ok":
            for j in rec.get("joints", []):
                hours[j] = hours.get(j, 0.0) + float(rec.get("duration_s") or 0.0) / 3600.0
                nlogs[j] += 1
    counts: dict[tuple[str, str], Counter[str]] = {}
    faulty: dict[tuple[str, str], set[str]] = {}
    for rec in records:
        if rec.get("status") != "ok":
            continue
        for scheme in rec.get("schemes", []):
            for j in rec.get("joints", []):
                counts.setdefault((scheme, j), Counter())
        for e in rec.get("events", []):
            key = (str(e.get("scheme", rec.get("primary", ""))), str(e.get("joint")))
            c = counts.setdefault(key, Counter())
            level = str(e.get("level"))
            c[level] += 1
            if level == "fault":
                c[f"fault_{e.get('type', 'unknown')}"] += 1
                faulty.setdefault(key, set()).add(str(rec.get("name")))
    rows = []
    for (scheme, joint), c in sorted(counts.items()):
        h = hours.get(joint, 0.0)
        row: dict[str, Any] = {
            "scheme": scheme,
            "joint": joint,
            "logs": nlogs[joint],
            "hours": h,
            "logs_with_faults": len(faulty.get((scheme, joint), ())),
            "fault_events": c["fault"],
            "warning_events": c["warning"],
        }
        for kind in FAULT_KINDS:
            row[f"fault_{kind}"] = c[f"fault_{kind}"]
        rated = h >= MIN_RATE_HOURS
        row["faults_per_hour"] = c["fault"] / h if rated else math.nan
        row["warnings_per_hour"] = c["warning"] / h if rated else math.nan
        rows.append(row)
    return rows


def events_table(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Every event of every scheme, one row each (log, scheme, joint, level, type, times, peak)."""
    rows = []
    for rec in records:
        for e in rec.get("events", []):
            rows.append(
                {
                    "log": rec.get("log"),
                    "name": rec.get("name"),
                    "scheme": e.get("scheme"),
                    "joint": e.get("joint"),
                    "level": e.get("level"),
                    "type": e.get("type"),
                    "start_s": e.get("start_s"),
                    "end_s": e.get("end_s"),
                    "start_ns": e.get("start_ns"),
                    "end_ns": e.get("end_ns"),
                    "peak": e.get("peak"),
                    "mean": e.get("mean"),
                }
            )
    return rows


def totals(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts over the whole batch."""
    statuses = Counter(log_status(r) for r in records)
    ok = [r for r in records if r.get("status") == "ok"]
    return {
        "logs": len(records),
        "analysed": len(ok),
        "up_to_date": sum(1 for r in ok if r.get("cached")),
        "failed": len(records) - len(ok),
        "with_faults": statuses["fault"],
        "with_warnings_only": statuses["warning"],
        "hours": sum(float(r.get("duration_s") or 0.0) for r in ok) / 3600.0,
        "fault_events": sum(1 for r in ok for e in _primary_events(r) if e.get("level") == "fault"),
        "warning_events": sum(
            1 for r in ok for e in _primary_events(r) if e.get("level") == "warning"
        ),
    }


def _write_table(
    rows: list[dict[str, Any]], columns: list[str], out: Path, stem: str
) -> list[Path]:
    import pandas as pd

    frame = pd.DataFrame(rows, columns=columns)
    for col in columns:
        if col in _INT_COLUMNS:
            frame[col] = frame[col].astype("Int64")  # missing values stay missing, not NaN floats
    csv_path = out / f"{stem}.csv"
    buf = io.StringIO()
    frame.to_csv(buf, index=False)
    atomic_write_text(csv_path, buf.getvalue())
    pq_path = out / f"{stem}.parquet"
    with atomic_path(pq_path) as tmp:
        frame.to_parquet(tmp, index=False)
    return [csv_path, pq_path]


_INT_COLUMNS = frozenset(
    {"rank", "n_samples", "quality_problems", "fault_events", "warning_events", "truth_faults",
     "truth_detected", "false_alarms", "start_ns", "end_ns"}
)  # fmt: skip
_LOG_COLUMNS = [
    "rank", "log", "name", "status", "duration_s", "n_samples", "robot", "joints", "scheme",
    "quality_problems", "quality_first", "fault_events", "warning_events", "faults_by_joint",
    "warnings_by_joint", "max_fault_peak", "truth_faults", "truth_detected", "false_alarms",
    "cached", "elapsed_s", "report", "error",
]  # fmt: skip
_JOINT_COLUMNS = [
    "scheme", "joint", "logs", "hours", "logs_with_faults", "fault_events", "warning_events",
    *(f"fault_{k}" for k in FAULT_KINDS), "faults_per_hour", "warnings_per_hour",
]  # fmt: skip
_EVENT_COLUMNS = [
    "log", "name", "scheme", "joint", "level", "type", "start_s", "end_s", "start_ns", "end_ns",
    "peak", "mean",
]  # fmt: skip


def write_summary(
    records: Sequence[Mapping[str, Any]], out: str | Path, meta: Mapping[str, Any]
) -> list[Path]:
    """Write the summary files into ``out``; return their paths (HTML first)."""
    out = Path(out)
    logs = logs_table(records)
    joints = joints_table(records)
    events = events_table(records)
    tot = totals(records)
    by_name = {str(r.get("name")): r for r in records}
    doc = {
        "tool": "fdi-replay batch",
        **dict(meta),
        "totals": tot,
        "severity_order": list(SEVERITY),
        "logs": [
            {
                **row,
                "faults": _by_joint(_primary_events(by_name.get(row["name"], {})), "fault"),
                "warnings": _by_joint(_primary_events(by_name.get(row["name"], {})), "warning"),
                "quality": by_name.get(row["name"], {}).get("quality", []),
                "events": by_name.get(row["name"], {}).get("events", []),
            }
            for row in logs
        ],
        "joints": joints,
    }
    page = out / "summary.html"
    atomic_write_text(page, render_html(logs, joints, tot, meta))
    written = [page]
    js = out / "summary.json"
    atomic_write_text(js, json.dumps(_finite(doc), indent=1) + "\n")
    written.append(js)
    written += _write_table(logs, _LOG_COLUMNS, out, "logs")
    written += _write_table(joints, _JOINT_COLUMNS, out, "joints")
    written += _write_table(events, _EVENT_COLUMNS, out, "events")
    return written


def _finite(obj: Any) -> Any:
    """NaN/inf → None, so the JSON is standard."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


# ----------------------------------------------------------------------------- HTML

_CSS = """
body{font-family:system-ui,sans-serif;margin:2em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}
th,td{border:1px solid #ccc;padding:0.25em 0.5em;text-align:left;vertical-align:top}
th{background:#f0f0f0}
td.num{text-align:right;font-variant-numeric:tabular-nums}
.fault{background:#fdd}.error{background:#fec}.warning{background:#ffd}
.quality{background:#eef}.ok{background:#efe}
code{font-size:0.9em}
"""


def _e(value: Any) -> str:
    return html.escape("" if value is None else str(value), quote=True)


def _num(value: Any, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return format(value, fmt)


def _link(report: str | None, label: str) -> str:
    if not report:
        return _e(label)
    return f'<a href="{_e(quote(report))}">{_e(label)}</a>'


def render_html(
    logs: Sequence[Mapping[str, Any]],
    joints: Sequence[Mapping[str, Any]],
    tot: Mapping[str, Any],
    meta: Mapping[str, Any],
) -> str:
    """The summary page; every string that came from a log or its path is escaped."""
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>fdi-replay fleet summary</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>fdi-replay fleet summary</h1>",
        f"<p>{tot['logs']} log(s): {tot['analysed']} analysed ({tot['up_to_date']} up to date "
        f"from an earlier run), <b>{tot['failed']} failed</b>; {tot['with_faults']} with fault "
        f"events, {tot['with_warnings_only']} with warnings only; "
        f"{tot['hours'] * 60:.2f} min of log in total.</p>",
        f"<p>fdi-replay {_e(meta.get('version', ''))}, scheme counted: "
        f"{_e(', '.join(meta.get('schemes', [])))}; created {_e(meta.get('created', ''))}"
        f"{', command: <code>' + _e(meta['command']) + '</code>' if meta.get('command') else ''}"
        "</p>",
        "<h2>Logs, most severe first</h2>",
        "<table><tr><th>#</th><th>log (report)</th><th>status</th><th>duration [s]</th>"
        "<th>data quality</th><th>fault events by joint and type</th>"
        "<th>warnings by joint and type</th><th>max |peak| [N·m]</th><th>vs truth</th>"
        "<th>error</th></tr>",
    ]
    for row in logs:
        truth = ""
        if row.get("truth_faults") is not None:
            truth = (
                f"{_e(row.get('truth_detected'))} of {_e(row.get('truth_faults'))} detected, "
                f"{_e(row.get('false_alarms'))} false alarm(s)"
            )
        quality = ""
        if row["quality_problems"]:
            quality = f"{row['quality_problems']} finding(s): {_e(row['quality_first'])}"
        elif row["status"] != "error":
            quality = "clean"
        parts.append(
            f"<tr class='{_e(row['status'])}'><td class='num'>{row['rank']}</td>"
            f"<td>{_link(row.get('report'), str(row['log']))}</td><td>{_e(row['status'])}"
            f"{' (up to date)' if row.get('cached') else ''}</td>"
            f"<td class='num'>{_num(row.get('duration_s'), '.3f')}</td><td>{quality}</td>"
            f"<td>{_e(row['faults_by_joint'])}</td><td>{_e(row['warnings_by_joint'])}</td>"
            f"<td class='num'>{_num(row['max_fault_peak'] or None, '.4f')}</td><td>{truth}</td>"
            f"<td>{_e(row['error'])}</td></tr>"
        )
    parts.append("</table>")
    parts += [
        "<h2>Joints across the fleet</h2>",
        f"<p>Rates are events per hour of analysed log that has the joint, given from "
        f"{MIN_RATE_HOURS:g} h of such log on; below that only the counts are shown.</p>",
        "<table><tr><th>scheme</th><th>joint</th><th>logs</th><th>hours</th>"
        "<th>logs with faults</th><th>fault events</th>"
        + "".join(f"<th>{k}</th>" for k in FAULT_KINDS)
        + "<th>faults / h</th><th>warnings</th><th>warnings / h</th></tr>",
    ]
    for j in joints:
        parts.append(
            f"<tr><td>{_e(j['scheme'])}</td><td>{_e(j['joint'])}</td>"
            f"<td class='num'>{j['logs']}</td><td class='num'>{_num(j['hours'], '.4f')}</td>"
            f"<td class='num'>{j['logs_with_faults']}</td>"
            f"<td class='num'>{j['fault_events']}</td>"
            + "".join(f"<td class='num'>{j[f'fault_{k}']}</td>" for k in FAULT_KINDS)
            + f"<td class='num'>{_num(j['faults_per_hour'], '.1f') or '—'}</td>"
            f"<td class='num'>{j['warning_events']}</td>"
            f"<td class='num'>{_num(j['warnings_per_hour'], '.1f') or '—'}</td></tr>"
        )
    parts.append("</table>")
    parts.append(
        "<p>Tables: <a href='logs.csv'>logs.csv</a>, <a href='joints.csv'>joints.csv</a>, "
        "<a href='events.csv'>events.csv</a> (and .parquet), <a href='summary.json'>"
        "summary.json</a>.</p></body></html>\n"
    )
    return "\n".join(parts)
