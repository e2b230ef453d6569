"""The self-contained HTML report: one file, figures inlined, no network.

Every string that can come from a log (file name, topics, joint names,
metadata, messages) goes through :func:`esc`. A Content-Security-Policy that
forbids scripts and remote resources is a second line of defence.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Mapping, Sequence
from importlib import resources
from typing import Any

from fdi_replay import __version__
from fdi_replay.report.model import ReportInput, SchemeOutcome

__all__ = ["esc", "render_html"]

CSP = (
    "default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
    "base-uri 'none'; form-action 'none'"
)


def esc(value: object) -> str:
    """HTML-escape ``value`` (quotes too) after turning it into text."""
    return html.escape(_fmt(value), quote=True)


def _fmt(value: object) -> str:
    if isinstance(value, bool) or value is None:
        return "—" if value is None else str(value).lower()
    if isinstance(value, float):
        if math.isnan(value):
            return "—"
        if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e6):
            return f"{value:.4g}"
        return f"{value:.4f}".rstrip("0").rstrip(".") if "." in f"{value:.4f}" else str(value)
    if isinstance(value, list | tuple):
        return ", ".join(_fmt(v) for v in value)
    return str(value)


def _css() -> str:
    try:
        return (resources.files("fdi_replay.report") / "report.css").read_text(encoding="utf-8")
    except (OSError, ModuleNotFoundError):
        return ""


def _table(headers: Sequence[str], rows: Sequence[Sequence[object]], cls: str = "") -> str:
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in rows)
    klass = f' class="{esc(cls)}"' if cls else ""
    return f"<table{klass}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _kv(rows: Sequence[tuple[str, object]]) -> str:
    body = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in rows)
    return f'<table class="kv"><tbody>{body}</tbody></table>'


def _value(value: Any, depth: int = 0) -> str:
    """Render a metrics value generically: dicts as key/value, lists of dicts as tables."""
    if isinstance(value, Mapping):
        if not value:
            return "<p>—</p>"
        scalars = [(str(k), v) for k, v in value.items() if not isinstance(v, Mapping | list)]
        nested = [(str(k), v) for k, v in value.items() if isinstance(v, Mapping | list)]
        parts = [_kv(scalars)] if scalars else []
        for k, v in nested:
            tag = "h4" if depth == 0 else "h5"
            parts.append(f"<{tag}>{esc(k)}</{tag}>{_value(v, depth + 1)}")
        return "".join(parts)
    if isinstance(value, list):
        if not value:
            return "<p>none</p>"
        if all(isinstance(v, Mapping) for v in value):
            keys: list[str] = []
            for v in value:
                for k in v:
                    if str(k) not in keys:
                        keys.append(str(k))
            rows = [[_cell(v.get(k)) for k in keys] for v in value]
            return _table(keys, rows)
        return f"<p>{esc(value)}</p>"
    return f"<p>{esc(value)}</p>"


def _cell(v: Any) -> object:
    if isinstance(v, Mapping):
        return ", ".join(f"{k}={_fmt(x)}" for k, x in v.items())
    return v


def _comparison(outcomes: Sequence[SchemeOutcome]) -> str:
    """One row per scheme from each metrics' ``summary`` (scheme comparison)."""
    summaries: list[tuple[str, Mapping[str, Any]]] = []
    for o in outcomes:
        sm = (o.metrics or {}).get("summary")
        if isinstance(sm, Mapping):
            summaries.append((o.scheme, sm))
    if not summaries:
        return ""
    keys: list[str] = []
    for _, sm in summaries:
        for k in sm:
            if str(k) not in keys:
                keys.append(str(k))
    rows = [[name, *[sm.get(k) for k in keys]] for name, sm in summaries]
    return "<h3>Scheme comparison</h3>" + _table(["scheme", *keys], rows, cls="events")


#: metadata keys the summary shows by name; the rest are listed under "More from the log"
_SHOWN_META = frozenset(
    {
        "path", "format", "duration_s", "rate_hz", "start_ns", "end_ns", "position_topic",
        "command_topic", "topics", "joint_map", "n_samples",
    }
)  # fmt: skip


def _clip(value: object, limit: int = 300) -> str:
    text = _fmt(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _joints(data: ReportInput) -> str:
    mapping = data.meta("joint_map", {})
    if not isinstance(mapping, Mapping):
        mapping = {}
    parts = []
    for j in data.joint_names:
        src = mapping.get(j, j)
        parts.append(j if src == j else f"{j} ← {src}")
    return ", ".join(parts)


def _summary(data: ReportInput) -> str:
    s = data.signals
    t = s.t_s
    duration = data.meta("duration_s", float(t[-1]) if t.size else 0.0)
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
        ("Samples", s.n_samples),
        ("Rate [Hz]", rate),
        ("Start [ns]", data.meta("start_ns", int(s.t_ns[0]) if s.n_samples else None)),
        ("End [ns]", data.meta("end_ns", int(s.t_ns[-1]) if s.n_samples else None)),
        ("Position topic", data.meta("position_topic", "")),
        ("Command topic", data.meta("command_topic", "")),
        ("Joints (model ← log)", _joints(data)),
        ("Segments (split at gaps)", len(s.segments)),
        ("Robot model", data.robot),
        ("Truth file", str(data.truth_path) if data.truth_path else "none"),
        ("Schemes", [o.scheme for o in data.outcomes]),
    ]
    html_rows = _kv(rows)
    extra = [(str(k), _clip(v)) for k, v in data.signals.meta.items() if str(k) not in _SHOWN_META]
    if extra:
        html_rows += "<h3>More from the log</h3>" + _kv(extra)
    if topics and isinstance(topics, list):
        used = [str(data.meta("position_topic", "")), str(data.meta("command_topic", ""))]
        html_rows += "<h3>Topics in the log</h3>"
        if all(isinstance(x, Mapping) for x in topics):
            trows = [
                [
                    x.get("name", ""),
                    x.get("msgtype", x.get("type", "")),
                    x.get("count", ""),
                    x.get("rate_hz"),
                    "yes" if _is_used(str(x.get("name", "")), used) else "",
                ]
                for x in topics
            ]
            html_rows += _table(["topic", "type", "messages", "rate [Hz]", "used"], trows)
        else:
            html_rows += "<ul class='topics'>"
            html_rows += "".join(f"<li><code>{esc(x)}</code></li>" for x in topics)
            html_rows += "</ul>"
    return html_rows


#: finding kinds that describe the log rather than a problem with it
INFO_KINDS = frozenset({"rate", "topic_choice", "info"})


def _is_used(topic: str, used: Sequence[str]) -> bool:
    return any(u == topic or u.startswith(topic + ".") for u in used if u)


def _quality(data: ReportInput) -> str:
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
            _table(headers, [[f.kind, f.message, f.start_s, f.end_s, f.count] for f in problems])
        )
    else:
        out.append(
            "<p class='ok'>No data-quality findings: no gaps, duplicates, bad values or "
            "recovered bytes.</p>"
        )
    if notes:
        out.append("<h3>Notes from reading</h3>")
        out.append(
            _table(headers, [[f.kind, f.message, f.start_s, f.end_s, f.count] for f in notes])
        )
    return "".join(out)


#: classification keys shown in the events table (the full fit is in the JSON)
FIT_KEYS = (("b", "b"), ("c", "c"), ("r2", "R²"))


def _fit_brief(fit: Mapping[str, float]) -> str:
    return ", ".join(f"{label}={_fmt(fit[k])}" for k, label in FIT_KEYS if k in fit)


def _event_table(events: Sequence[Any]) -> str:
    rows = [
        [
            e.joint,
            e.level,
            e.start_s,
            e.end_s,
            e.end_s - e.start_s,
            e.peak,
            e.mean,
            "+" if e.sign > 0 else "−",
            e.kind,
            _fit_brief(e.fit),
        ]
        for e in events
    ]
    headers = ["joint", "level", "start [s]", "end [s]", "duration [s]", "peak [N·m]"]
    headers += ["mean [N·m]", "sign", "type", "fit"]
    return _table(headers, rows, cls="events")


#: rows shown per events table; the events JSON always has them all
MAX_ROWS = 100


def _capped(events: Sequence[Any]) -> str:
    table = _event_table(events[:MAX_ROWS])
    if len(events) > MAX_ROWS:
        table += (
            f"<p class='warn'>… and {len(events) - MAX_ROWS} more; every event is in "
            "<code>--format json</code>.</p>"
        )
    return table


def _events(outcome: SchemeOutcome) -> str:
    ev = outcome.detection.events
    if not ev:
        return "<p class='ok'>No events.</p>"
    faults = [e for e in ev if e.level == "fault"]
    warnings = [e for e in ev if e.level != "fault"]
    out = [_capped(faults) if faults else "<p class='ok'>No fault events.</p>"]
    if warnings:
        out.append(
            f"<details><summary>{len(warnings)} warning event(s) (below the fault level)"
            f"</summary>{_capped(warnings)}</details>"
        )
    return "".join(out)


def _truth(data: ReportInput) -> str:
    if data.truth is None:
        return ""
    rows = [
        [
            f.joint,
            f.kind,
            f.start_s,
            f.end_s,
            ", ".join(f"{k}={_fmt(v)}" for k, v in f.params.items()),
        ]
        for f in data.truth.faults
    ]
    return "<h3>True faults</h3>" + _table(
        ["joint", "type", "start [s]", "end [s]", "params"], rows
    )


def render_html(
    data: ReportInput,
    figures: Mapping[str, tuple[str, bytes]],
    *,
    settings_toml: str = "",
    command: str = "",
) -> str:
    """The full report page for ``data`` with PNG ``figures`` inlined."""
    title = f"fdi-replay report — {data.stem}"
    parts: list[str] = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(title)}</title>",
        f"<style>{_css()}</style>",
        "</head><body>",
        f"<h1>{esc(title)}</h1>",
    ]
    total = sum(len(o.fault_events) for o in data.outcomes)
    per = ", ".join(f"{o.scheme}: {len(o.fault_events)}" for o in data.outcomes)
    verdict = (
        f"<p class='verdict bad'>Fault detected — fault events per scheme: {esc(per)}.</p>"
        if total
        else f"<p class='verdict ok'>No fault detected ({esc(per)}).</p>"
    )
    parts.append(verdict)
    parts.append("<nav><a href='#summary'>Log</a> · <a href='#quality'>Data quality</a> · ")
    parts.append("<a href='#events'>Events</a> · <a href='#metrics'>Metrics</a> · ")
    parts.append("<a href='#figures'>Figures</a> · <a href='#settings'>Settings</a></nav>")
    parts.append(f"<section id='summary'><h2>Log</h2>{_summary(data)}</section>")
    parts.append(f"<section id='quality'><h2>Data quality</h2>{_quality(data)}</section>")
    parts.append("<section id='events'><h2>Events</h2>")
    for o in data.outcomes:
        parts.append(f"<h3>{esc(o.scheme)}</h3>{_events(o)}")
    parts.append(_truth(data))
    parts.append("</section>")
    parts.append("<section id='metrics'><h2>Metrics against the truth</h2>")
    if data.truth is None:
        parts.append("<p>No truth file: metrics need <code>&lt;log stem&gt;.truth.json</code> ")
        parts.append("beside the log or <code>--truth FILE</code>.</p>")
    else:
        parts.append(_comparison(data.outcomes))
        for o in data.outcomes:
            parts.append(
                f"<details><summary>{esc(o.scheme)}: per fault and false alarms</summary>"
                f"{_value(o.metrics or {})}</details>"
            )
    parts.append("</section>")
    parts.append("<section id='figures'><h2>Figures</h2>")
    for name, (caption, png) in figures.items():
        b64 = base64.b64encode(png).decode("ascii")
        parts.append(
            f"<figure id='fig-{esc(name)}'><img alt='{esc(caption)}' "
            f"src='data:image/png;base64,{b64}'><figcaption>{esc(caption)}</figcaption></figure>"
        )
    parts.append("</section>")
    parts.append("<section id='settings'><h2>Settings</h2>")
    parts.append("<p>Effective settings of this run. Save the snippet below as ")
    parts.append("<code>SETTINGS.toml</code> and run this to repeat it:</p>")
    if command:
        parts.append(f"<pre class='cmd'>{esc(command)}</pre>")
    parts.append(f"<pre class='toml'>{esc(settings_toml)}</pre>")
    parts.append("</section>")
    parts.append(f"<footer>Made by fdi-replay {esc(__version__)}.</footer>")
    parts.append("</body></html>")
    return "\n".join(parts)
