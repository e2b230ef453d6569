"""The report page's building blocks: escaping, number formatting, tables and nested values."""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["cell", "clip", "esc", "fmt", "kv", "table", "value_html"]


def esc(value: object) -> str:
    """HTML-escape ``value`` (quotes too) after turning it into text."""
    return html.escape(fmt(value), quote=True)


def fmt(value: object) -> str:
    if isinstance(value, bool) or value is None:
        return "—" if value is None else str(value).lower()
    if isinstance(value, float):
        if math.isnan(value):
            return "—"
        if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e6):
            return f"{value:.4g}"
        return f"{value:.4f}".rstrip("0").rstrip(".") if "." in f"{value:.4f}" else str(value)
    if isinstance(value, list | tuple):
        return ", ".join(fmt(v) for v in value)
    return str(value)


def table(headers: Sequence[str], rows: Sequence[Sequence[object]], cls: str = "") -> str:
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in rows)
    klass = f' class="{esc(cls)}"' if cls else ""
    return f"<table{klass}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def kv(rows: Sequence[tuple[str, object]]) -> str:
    body = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in rows)
    return f'<table class="kv"><tbody>{body}</tbody></table>'


def value_html(value: Any, depth: int = 0) -> str:
    """Render a metrics value generically: dicts as key/value, lists of dicts as tables."""
    if isinstance(value, Mapping):
        if not value:
            return "<p>—</p>"
        scalars = [(str(k), v) for k, v in value.items() if not isinstance(v, Mapping | list)]
        nested = [(str(k), v) for k, v in value.items() if isinstance(v, Mapping | list)]
        parts = [kv(scalars)] if scalars else []
        for k, v in nested:
            tag = "h4" if depth == 0 else "h5"
            parts.append(f"<{tag}>{esc(k)}</{tag}>{value_html(v, depth + 1)}")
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
            rows = [[cell(v.get(k)) for k in keys] for v in value]
            return table(keys, rows)
        return f"<p>{esc(value)}</p>"
    return f"<p>{esc(value)}</p>"


def cell(v: Any) -> object:
    if isinstance(v, Mapping):
        return ", ".join(f"{k}={fmt(x)}" for k, x in v.items())
    return v


def clip(value: object, limit: int = 300) -> str:
    text = fmt(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"
