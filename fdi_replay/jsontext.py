"""JSON text that people read and machines write quickly: indented down to the lists
of records, each record on one line.

``json.dumps(indent=...)`` selects the pure-Python encoder, seconds for a document of
tens of thousands of records (a long log's events, a bag's topics); here only the
outline is walked in Python and every record goes through the C encoder.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Sequence
from typing import Any

__all__ = ["LazyRecords", "RawJSON", "pretty_json", "pretty_json_parts", "record_encoder"]


class RawJSON(str):
    """A record already encoded as one line of JSON: :func:`pretty_json` writes it as
    it is (what the caller encoded with :func:`record_encoder`)."""


class LazyRecords:
    """A list of records, each encoded by ``encode`` (to its one line of JSON) only as it
    is written, so a long list's lines are never all held; written as a list of
    :class:`RawJSON` would be."""

    def __init__(self, items: Sequence[Any], encode: Callable[[Any], str]) -> None:
        self.items = items
        self.encode = encode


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
            if type(v) is list or type(v) is LazyRecords or (type(v) is dict and _expanded(v)):
                return True
    return False


def _pretty(value: Any, depth: int, memo: dict[int, str], one: json.JSONEncoder) -> Iterator[str]:
    """``value``'s JSON text, piece by piece: indented where :func:`_expanded`, else on
    one line (a one-line dict listed twice, as an event is, encoded once: ``memo`` by its
    id; a :class:`RawJSON` record as it is; a :class:`LazyRecords` item as its encoder
    makes it, when it is reached)."""
    if type(value) is RawJSON:
        yield value
        return
    pad, inner = "\n" + "  " * depth, "\n" + "  " * (depth + 1)
    if type(value) is LazyRecords:
        if not value.items:
            yield "[]"
            return
        yield "["
        for k, item in enumerate(value.items):
            yield ("," if k else "") + inner
            yield value.encode(item)
        yield pad + "]"
        return
    text = memo.get(id(value))
    if text is not None:  # a one-line dict met before
        yield text
        return
    if not _expanded(value):
        text = one.encode(value)
        if type(value) is dict:
            memo[id(value)] = text
        yield text
        return
    is_dict = type(value) is dict
    yield "{" if is_dict else "["
    for k, (key, v) in enumerate(value.items() if is_dict else enumerate(value)):
        yield ("," if k else "") + inner
        if is_dict:
            yield one.encode(key) + ": "
        yield from _pretty(v, depth + 1, memo, one)
    yield pad + ("}" if is_dict else "]")


def pretty_json(value: Any, *, allow_nan: bool = False, ensure_ascii: bool = False) -> str:
    """``value`` (plain dicts, lists and scalars) as indented JSON text, no final newline.

    ``allow_nan=False`` refuses NaN and infinities (strict JSON) as :func:`json.dumps`
    does; ``ensure_ascii`` escapes every non-ASCII character."""
    return "".join(pretty_json_parts(value, allow_nan=allow_nan, ensure_ascii=ensure_ascii))


def pretty_json_parts(
    value: Any, *, allow_nan: bool = False, ensure_ascii: bool = False
) -> Iterator[str]:
    """:func:`pretty_json`'s text as the pieces it is joined from (a record's line is
    one), made as they are taken: for a writer that writes them a batch at a time."""
    one = record_encoder(allow_nan=allow_nan, ensure_ascii=ensure_ascii)
    # the caller's value is alive while the memo's ids are
    return _pretty(value, 0, {}, one)
