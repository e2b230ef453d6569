"""JSON text that people read and machines write quickly: indented down to the lists
of records, each record on one line.

``json.dumps(indent=...)`` selects the pure-Python encoder, seconds for a document of
tens of thousands of records (a long log's events, a bag's topics); here only the
outline is walked in Python and every record goes through the C encoder.
"""

from __future__ import annotations

import json
from typing import Any

__all__ = ["RawJSON", "pretty_json", "pretty_json_parts", "record_encoder"]


class RawJSON(str):
    """A record already encoded as one line of JSON: :func:`pretty_json` writes it as
    it is (what the caller encoded with :func:`record_encoder`)."""


def record_encoder(*, allow_nan: bool = False, ensure_ascii: bool = False) -> json.JSONEncoder:
    """The C encoder :func:`pretty_json` writes each one-line record with."""
    return json.JSONEncoder(allow_nan=allow_nan, ensure_ascii=ensure_ascii, separators=(", ", ": "))


def _expanded(value: Any) -> bool:
    """A list of dicts or lists, or a dict with a list inside, is written over lines.

    (Exact type checks: the document is plain lists and dicts.)"""
    kind = type(value)
    if kind is list:
        return any(type(v) is dict or type(v) is list or type(v) is RawJSON for v in value)
    if kind is dict:
        for v in value.values():
            if type(v) is list or (type(v) is dict and _expanded(v)):
                return True
    return False


def _pretty(
    value: Any, depth: int, out: list[str], memo: dict[int, str], one: json.JSONEncoder
) -> None:
    """Append ``value`` as JSON text, indented where :func:`_expanded`, else on one line
    (a one-line dict listed twice, as an event is, encoded once: ``memo`` by its id;
    a :class:`RawJSON` record as it is)."""
    if type(value) is RawJSON:
        out.append(value)
        return
    text = memo.get(id(value))
    if text is not None:  # a one-line dict met before
        out.append(text)
        return
    if not _expanded(value):
        text = one.encode(value)
        if type(value) is dict:
            memo[id(value)] = text
        out.append(text)
        return
    pad, inner = "\n" + "  " * depth, "\n" + "  " * (depth + 1)
    is_dict = type(value) is dict
    out.append("{" if is_dict else "[")
    for k, (key, v) in enumerate(value.items() if is_dict else enumerate(value)):
        out.append(("," if k else "") + inner)
        if is_dict:
            out.append(one.encode(key) + ": ")
        _pretty(v, depth + 1, out, memo, one)
    out.append(pad + ("}" if is_dict else "]"))


def pretty_json(value: Any, *, allow_nan: bool = False, ensure_ascii: bool = False) -> str:
    """``value`` (plain dicts, lists and scalars) as indented JSON text, no final newline.

    ``allow_nan=False`` refuses NaN and infinities (strict JSON) as :func:`json.dumps`
    does; ``ensure_ascii`` escapes every non-ASCII character."""
    return "".join(pretty_json_parts(value, allow_nan=allow_nan, ensure_ascii=ensure_ascii))


def pretty_json_parts(
    value: Any, *, allow_nan: bool = False, ensure_ascii: bool = False
) -> list[str]:
    """:func:`pretty_json`'s text as the pieces it is joined from (a record's line is
    one), for a writer that writes them a batch at a time rather than join them all."""
    one = record_encoder(allow_nan=allow_nan, ensure_ascii=ensure_ascii)
    out: list[str] = []
    _pretty(value, 0, out, {}, one)  # the caller's value is alive while the memo's ids are
    return out
