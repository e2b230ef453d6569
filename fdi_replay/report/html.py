"""The self-contained HTML report: one file, figures and scripts inlined, no network.

Order: the answer first (report-wide warnings, one verdict per joint, the
timeline), then the events, the figures (interactive charts, then the close-ups of
the events), the glossary, and collapsed at the end the log's details and the
settings snippet. The timeline and the close-ups are inline SVG
(:mod:`fdi_replay.report.svg_figures`): they show without scripts and print; an
HTML report draws nothing with matplotlib (``--format png`` does).

Every string that can come from a log (file name, topics, joint names,
metadata, messages) goes through :func:`esc`, and the charts' data through
:func:`fdi_replay.report.interactive.json_for_html`. The Content-Security-Policy
allows no remote resource and exactly the page's own two scripts (uPlot and the
charts' glue) by their SHA-256, so an injected ``<script>`` would not run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from importlib import resources
from typing import Any

from fdi_replay import __version__
from fdi_replay.report.html_blocks import esc, fmt, table, value_html
from fdi_replay.report.html_log import (
    quality_section,
    summary_section,
    truth_section,
    warnings_section,
)
from fdi_replay.report.model import ReportInput, SchemeDrawing
from fdi_replay.results import ResidualResult, SchemeOutcome

__all__ = ["draw_parameters", "draw_scheme", "esc", "render_html"]

#: the policy without scripts; :func:`csp` adds the scripts' hashes
CSP = (
    "default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
    "base-uri 'none'; form-action 'none'"
)


def csp(script_hashes: Sequence[str]) -> str:
    """The page's Content-Security-Policy: :data:`CSP` plus exactly these scripts."""
    if not script_hashes:
        return CSP + "; script-src 'none'"
    return CSP + "; script-src " + " ".join(script_hashes)


def _css() -> str:
    try:
        return (resources.files("fdi_replay.report") / "report.css").read_text(encoding="utf-8")
    except (OSError, ModuleNotFoundError):
        return ""


def _comparison(outcomes: Sequence[SchemeOutcome]) -> str:
    """One row per scheme from each metrics' ``summary`` (scheme comparison)."""
    summaries: list[tuple[str, Mapping[str, Any]]] = []
    for o in outcomes:
        if o.metrics is not None:
            summaries.append((o.scheme, o.metrics.summary.to_dict()))
    if not summaries:
        return ""
    keys: list[str] = []
    for _, sm in summaries:
        for k in sm:
            if str(k) not in keys:
                keys.append(str(k))
    rows = [[name, *[sm.get(k) for k in keys]] for name, sm in summaries]
    return "<h3>Scheme comparison</h3>" + table(["scheme", *keys], rows, cls="events")


#: classification keys shown in the events table (the full fit is in the JSON)
FIT_KEYS = (("b", "b"), ("c", "c"), ("r2", "R²"))


def _fit_brief(fit: Mapping[str, float]) -> str:
    return ", ".join(f"{label}={fmt(fit[k])}" for k, label in FIT_KEYS if k in fit)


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
    return table(headers, rows, cls="events")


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


_BADGE = {
    "fault": "bad",
    "model mismatch": "mismatch",
    "not analysed": "na",
    "healthy": "ok",
}


def _verdict_rows(data: ReportInput) -> tuple[list[str], str]:
    from fdi_replay.report.verdict import evidence, joint_verdicts

    verdicts = joint_verdicts(data)
    rows = []
    quiet: list[str] = []  # healthy everywhere, no warnings: one row for all of them
    for v in verdicts:
        if v.verdict == "healthy" and not v.n_warnings and not any(v.others.values()):
            quiet.append(v.joint)
            continue
        badge = f"<span class='badge {_BADGE[v.verdict]}'>{esc(v.verdict)}</span>"
        when = size = kind = ev = "—"
        if v.mismatch is not None:
            m = v.mismatch
            size = f"typical |r| {esc(abs(m.size))} N·m, beyond the warning level {m.fraction:.0%}"
            kind = "model mismatch"
            ev = esc(m.advice)
        elif v.first is not None:
            e = v.first
            when = f"{e.start_s:.3f} s"
            size = f"peak {e.peak:+.4g} N·m, mean {e.mean:+.4g} N·m"
            kind = esc(e.kind)
            ev = esc(evidence(e))
        notes = []
        if v.n_faults > 1:
            notes.append(f"{v.n_faults} fault events")
        if v.n_warnings:
            notes.append(f"{v.n_warnings} warning(s)")
        for scheme, other in v.others.items():
            notes.append(f"{esc(scheme)}: " + (f"{other.start_s:.3f} s" if other else "no fault"))
        rows.append(
            f"<tr><th class='joint'>{esc(v.joint)}</th><td>{badge}</td><td class='num'>{when}</td>"
            f"<td>{size}</td><td>{kind}</td><td>{ev}</td><td>{'; '.join(notes) or '—'}</td></tr>"
        )
    if quiet:
        # one healthy joint is named in its row; several share one row that lists them
        label = esc(quiet[0]) if len(quiet) == 1 else f"{len(quiet)} joints"
        which = "" if len(quiet) == 1 else f"{esc(', '.join(quiet))}: "
        rows.append(
            f"<tr><th class='joint'>{label}</th><td><span class='badge ok'>healthy</span></td>"
            f"<td colspan='5'>{which}no event in any scheme</td></tr>"
        )
    by: dict[str, list[str]] = {}
    for v in verdicts:
        by.setdefault(v.verdict, []).append(v.joint)
    from fdi_replay.report.verdict import VERDICTS

    order = sorted(by, key=VERDICTS.index)
    parts = [
        f"{k}: {len(by[k])} joints"
        if k == "healthy" and len(by[k]) > 2
        else f"{k}: {', '.join(by[k])}"
        for k in order
    ]
    return rows, "; ".join(parts)


def _answer(data: ReportInput) -> str:
    rows, brief = _verdict_rows(data)
    scheme = data.primary.scheme if data.outcomes else "—"
    head = (
        "<tr><th>joint</th><th>verdict</th><th>first fault [s]</th><th>size</th>"
        "<th>type</th><th>evidence for the type</th><th>other schemes, warnings</th></tr>"
    )
    parts = [
        "<section id='verdict'><h2>Verdict</h2>",
        f"<p class='lead'>{esc(brief)} <span class='muted'>(per joint, from the "
        f"{esc(scheme)} scheme; words explained in the <a href='#glossary'>glossary</a>)"
        "</span></p>",
        f"<table class='verdicts'><thead>{head}</thead><tbody>{''.join(rows)}</tbody></table>",
    ]
    if data.joint_names:
        from fdi_replay.report.svg_figures import svg_timeline

        parts.append(f"<figure id='fig-timeline' class='timeline'>{svg_timeline(data)}</figure>")
    parts.append("</section>")
    return "".join(parts)


def _glossary() -> str:
    from fdi_replay.report.glossary import GLOSSARY

    items = "".join(f"<dt>{esc(term)}</dt><dd>{esc(text)}</dd>" for term, text in GLOSSARY)
    return f"<section id='glossary'><h2>Glossary</h2><dl>{items}</dl></section>"


def _figures(data: ReportInput, interactive: bool) -> str:
    from fdi_replay.report.svg_figures import svg_closeups

    parts = ["<section id='figures'><h2>Figures</h2>"]
    if interactive:
        parts.append(
            "<p class='help'>All charts share one time axis. Zoom: drag across a chart, or "
            "the mouse wheel; pan: shift + wheel or shift + drag; reset: double-click. "
            "Hover for values. Visible: <span id='fdi-range'>—</span> "
            "<button id='fdi-reset' type='button' hidden>Reset zoom</button></p>"
            "<noscript><p class='warn'>Scripts are off, so the interactive charts do not "
            "show; the timeline and the close-ups do. <code>--format png</code> writes every "
            "figure as PNG.</p></noscript>"
            "<div id='fdi-charts'></div>"
        )
    drawn = data.drawn  # schemes whose series the analysis drew and let go
    closeups = [
        (o.scheme, drawn[o.scheme].closeups if o.scheme in drawn else svg_closeups(data, o))
        for o in data.outcomes
    ]
    if any(svg for _, svg in closeups):
        parts.append("<h3>Close-ups of the events</h3>")
        for scheme, svg in closeups:
            if svg:
                parts.append(
                    f"<figure id='fig-closeups-{esc(scheme)}'>{svg}<figcaption>Close-ups of "
                    f"the first fault events, {esc(scheme)} scheme (bar at the bottom: "
                    "detected interval; grey: true fault)</figcaption></figure>"
                )
    parts.append(
        "<p class='muted'>The same figures as PNG, for e-mail, print and CI: "
        "<code>--format png</code>.</p></section>"
    )
    return "".join(parts)


def _events_section(data: ReportInput) -> str:
    parts = ["<section id='events'><h2>Events</h2>"]
    for o in data.outcomes:
        parts.append(f"<h3>{esc(o.scheme)}</h3>{_events(o)}")
        if o.detection.mismatch:
            rows = [
                [m.joint, abs(m.size), f"{m.fraction:.0%}", m.advice] for m in o.detection.mismatch
            ]
            parts.append(
                "<p class='warn'>Model mismatch: these joints' residuals are off from the "
                "start, so their events are not fault evidence.</p>"
                + table(["joint", "typical |r| [N·m]", "time beyond warning", "advice"], rows)
            )
    parts.append(truth_section(data))
    parts.append("<h3 id='metrics'>Metrics against the truth</h3>")
    if data.truth is None:
        parts.append("<p>No truth file: metrics need <code>&lt;log stem&gt;.truth.json</code> ")
        parts.append("beside the log or <code>--truth FILE</code>.</p>")
    else:
        parts.append(_comparison(data.outcomes))
        for o in data.outcomes:
            parts.append(
                f"<details><summary>{esc(o.scheme)}: per fault and false alarms</summary>"
                f"{value_html(o.metrics.to_dict() if o.metrics else {})}</details>"
            )
    parts.append("</section>")
    return "".join(parts)


def _settings_section(data: ReportInput, settings_toml: str, command: str) -> str:
    from fdi_replay.report.snippet import settings_snippet

    snippet = settings_snippet(data.settings, data.log_path.name) if data.settings else ""
    snippet = snippet or settings_toml
    return (
        "<section id='settings'><details><summary><h2>Settings</h2> "
        "(a snippet to reuse on any log)</summary>"
        "<p>Effective settings of this run, reusable from any folder and on any log: save "
        "them as <code>SETTINGS.toml</code> and run</p>"
        + (f"<pre class='cmd'>{esc(command)}</pre>" if command else "")
        + f"<pre class='toml'>{esc(snippet)}</pre></details></section>"
    )


def draw_parameters(data: ReportInput, result: ResidualResult) -> dict[str, Any] | None:
    """The page's charts of ``result``'s estimates θ̂(t)/θ̂(0) (None without any), for
    :func:`draw_scheme`: they need no detection, so the analysis draws them first and
    lets θ̂ go before the scheme's events are found."""
    from fdi_replay.report.interactive import parameter_group

    return parameter_group(data, result)


def draw_scheme(
    data: ReportInput, outcome: SchemeOutcome, parameters: dict[str, Any] | None
) -> SchemeDrawing:
    """What the page draws of ``outcome``'s per-sample series (its residual charts, its
    close-ups, which joints have a finite residual) beside its ``parameters``
    (:func:`draw_parameters`): the same parts :func:`render_html` would draw from them,
    made while the analysis still holds them (``data`` gives the signals and the truth)."""
    from fdi_replay.report import interactive as ia
    from fdi_replay.report.svg_figures import svg_closeups
    from fdi_replay.report.verdict import finite_residual

    return SchemeDrawing(
        residuals=ia.residual_group(data, outcome),
        parameters=parameters,
        closeups=svg_closeups(data, outcome),
        finite=frozenset(j for j in data.joint_names if finite_residual(outcome, j)),
    )


def render_html(
    data: ReportInput,
    *,
    settings_toml: str = "",
    command: str = "",
    interactive: bool = True,
) -> str:
    """The full report page for ``data``; when ``interactive``, the zoomable charts
    inlined."""
    from fdi_replay.report import interactive as ia

    title = f"fdi-replay report — {data.stem}"
    bodies = ia.scripts() if interactive else []
    css = _css() + ("\n" + ia.uplot_css() if interactive else "")
    s = data.signals
    duration = data.meta("duration_s", s.duration_s)
    pieces = f"in {esc(data.meta('pieces'))} pieces · " if data.meta("pieces") else ""
    sub = (
        f"{esc(data.log_path.name)} · {esc(duration)} s · "
        f"{esc(data.meta('n_samples', s.n_samples))} samples · {pieces}"
        f"robot {esc(data.robot or '—')} · schemes {esc([o.scheme for o in data.outcomes])}"
    )
    parts: list[str] = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{csp(ia.script_hashes(bodies))}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(title)}</title>",
        f"<style>{css}</style>",
        "</head><body>",
        f"<h1>{esc(title)}</h1>",
        f"<p class='sub'>{sub}</p>",
        warnings_section(data),
        "<nav><a href='#verdict'>Verdict</a> · <a href='#events'>Events</a> · "
        "<a href='#figures'>Figures</a> · <a href='#glossary'>Glossary</a> · "
        "<a href='#log'>Log details</a> · <a href='#settings'>Settings</a></nav>",
        _answer(data),
        _events_section(data),
        _figures(data, interactive),
        _glossary(),
        "<section id='log'><details><summary><h2>Log details</h2> (file, time stamps, "
        "topics, reader counters, data quality)</summary>",
        f"<h3>Log</h3>{summary_section(data)}",
        f"<section id='quality'><h3>Data quality</h3>{quality_section(data)}</section>",
        "</details></section>",
        _settings_section(data, settings_toml, command),
        f"<footer>Made by fdi-replay {esc(__version__)}.</footer>",
    ]
    if interactive:
        parts.append(
            "<script type='application/json' id='fdi-data'>"
            f"{ia.json_for_html(ia.chart_data(data))}</script>"
        )
        parts.extend(f"<script>{body}</script>" for body in bodies)
    parts.append("</body></html>")
    return "\n".join(parts)
