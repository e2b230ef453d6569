"""Reports of an analysed log: HTML, PNG figures, events JSON and time-series exports.

``write_reports(data, out_dir, formats)`` writes, for a log ``<stem>.<ext>``:

* ``html`` → ``<out>/<stem>.html``: one self-contained page (figures inlined);
* ``png``  → ``<out>/<stem>.<figure>.png`` for each figure;
* ``json`` → ``<out>/<stem>.events.json`` (see :mod:`fdi_replay.report.events_json`).

Every file is written through :mod:`fdi_replay.atomic` (temporary file, then
rename), so an interrupted run never leaves a half-written report, and names
derived from the log go through :func:`fdi_replay.atomic.safe_child`.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from fdi_replay.atomic import atomic_write_bytes, atomic_write_parts, atomic_write_text, safe_child
from fdi_replay.errors import UsageError
from fdi_replay.report.export import EXPORT_SUFFIXES, export_timeseries, timeseries_frame
from fdi_replay.report.model import ReportInput

__all__ = [
    "EXPORT_SUFFIXES",
    "FORMATS",
    "ReportInput",
    "export_timeseries",
    "parse_formats",
    "series_options",
    "timeseries_frame",
    "write_reports",
]

FORMATS = ("html", "png", "json")


def parse_formats(text: str | Iterable[str]) -> tuple[str, ...]:
    """``"html,png"`` → ``("html", "png")``; unknown names raise UsageError."""
    items = text.split(",") if isinstance(text, str) else list(text)
    out: list[str] = []
    for raw in items:
        name = raw.strip().lower()
        if not name:
            continue
        if name not in FORMATS:
            raise UsageError(
                f"--format: unknown format {raw.strip()!r}; choose from {', '.join(FORMATS)}"
            )
        if name not in out:
            out.append(name)
    return tuple(out)


def series_options(formats: Iterable[str], *, export: bool = False) -> tuple[bool, bool]:
    """``analyze_log``'s ``(keep_series, draw_html)`` for writing ``formats`` (and
    an export when ``export``): the PNG figures and the exports draw the whole per-sample
    series (r, r̄, the thresholds, θ̂), so they are kept; the HTML page needs only its
    drawing of them, made per scheme as soon as its events are found; ``events.json``
    needs neither."""
    fmts = set(formats)
    keep = export or "png" in fmts
    return keep, not keep and "html" in fmts


def write_reports(
    data: ReportInput,
    out_dir: str | Path,
    formats: Iterable[str] = ("html",),
    *,
    settings_toml: str = "",
    command: str = "",
) -> list[Path]:
    """Write the requested report formats into ``out_dir``; return the paths written."""
    fmts = parse_formats(list(formats))
    if "png" in fmts:
        data.require_series("the " + "/".join(f for f in fmts if f != "json") + " report")
    elif "html" in fmts:  # a drawing made during the analysis stands in for the series
        data.require_series("the html report", drawn=True)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    written: list[Path] = []
    stem = data.stem
    if "html" in fmts:
        from fdi_replay.report.html import render_html

        page = render_html(data, settings_toml=settings_toml, command=command)
        target = safe_child(out, f"{stem}.html")
        atomic_write_text(target, page)
        written.append(target)
    if "png" in fmts:
        from fdi_replay.report.render import render_figures

        for name, (_caption, png) in render_figures(data).items():
            target = safe_child(out, f"{stem}.{name}.png")
            atomic_write_bytes(target, png)
            written.append(target)
    if "json" in fmts:
        from fdi_replay.report.events_json import dumps_parts

        target = safe_child(out, f"{stem}.events.json")
        atomic_write_parts(target, dumps_parts(data))
        written.append(target)
    return written
