"""``<log stem>.events.json``: the events, metrics, settings and data quality.

Shape (stable; more keys may be added)::

    {"log": "experiment1.mcap", "scheme": "adapt-detect" | "all",
     "schemes": ["adapt-detect"], "joints": ["joint1", "joint2"],
     "events": [{"joint": ..., "start_s": ..., "end_s": ..., "peak": ...,
                 "type": "bias", "scheme": ..., ...}],
     "metrics": {...},                       # of the one scheme, or {scheme: {...}}
     "by_scheme": {scheme: {"events": [...], "metrics": {...}}},
     "settings": {...}, "quality": [{"kind": ..., "message": ..., ...}],
     "log_info": {...}, "truth": {...} | null}

NaN and infinite numbers become ``null`` so the file is strict JSON. The text is
indented down to the lists of records; each record (an event, a finding, a fault) is
written on one line, so a long log's thousands of events stay quick to write and
to read with ``grep``.
"""

from __future__ import annotations

import itertools
import math
import operator
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np

from fdi_replay.jsontext import LazyRecords, RawJSON, pretty_json_parts, record_encoder
from fdi_replay.report.model import ReportInput
from fdi_replay.results import EVENT_FIELDS, Event, SchemeOutcome

__all__ = ["dumps", "dumps_parts", "events_document", "jsonable"]


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON types (numpy scalars/arrays, tuples, paths, NaN → null)."""
    kind = type(value)  # the exact built-in types first: the ABC checks below are slow
    if kind is float:
        return value if math.isfinite(value) else None
    if kind is str or kind is int or kind is bool or value is None:
        return value
    if kind is dict or isinstance(value, Mapping):
        return _plain_dict(value)
    if isinstance(value, list | tuple | set):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def _plain_dict(value: Mapping[Any, Any]) -> dict[str, Any]:
    """:func:`jsonable` of a mapping."""
    return _plain_items(value.items())


def _plain_items(items: Iterable[tuple[Any, Any]]) -> dict[str, Any]:
    """:func:`jsonable` of the mapping of ``items``, its plain scalars taken in the loop
    (an event's dozens of numbers without a call each)."""
    out: dict[str, Any] = {}
    for k, v in items:
        key = k if type(k) is str else str(k)
        t = type(v)
        if t is float:
            out[key] = v if math.isfinite(v) else None
        elif t is str or t is int or t is bool or v is None:
            out[key] = v
        else:
            out[key] = jsonable(v)
    return out


#: an event's keys in ``Event.to_dict``'s order, and what reads their values at once
_EVENT_KEYS = (*(n for n in EVENT_FIELDS if n != "kind"), "type")
_event_values = operator.attrgetter(*(n for n in EVENT_FIELDS if n != "kind"), "kind")


def _event_dict(e: Event, fallback: str) -> dict[str, Any]:
    """``e`` as ``Event.to_dict`` has it (its values as they are, not copied), its
    scheme ``fallback`` where it names none."""
    d = dict(zip(_EVENT_KEYS, _event_values(e), strict=True))
    if type(e.fit) is not dict:  # a packed fit (a pieced log's): the encoder takes dicts
        d["fit"] = dict(e.fit.items())
    if not d["scheme"]:
        d["scheme"] = fallback
    return d


def _event_dicts(outcome: SchemeOutcome) -> Iterator[dict[str, Any]]:
    """Each event of ``outcome`` as :func:`_event_dict` makes it, under its scheme."""
    for e in outcome.detection.events:
        yield _event_dict(e, outcome.scheme)


def _plain_events(outcome: SchemeOutcome) -> list[dict[str, Any]]:
    """``jsonable(e.to_dict())`` of each event, its scheme filled in (its numbers taken
    in one loop: a long log has tens of thousands of events)."""
    return [_plain_items(d.items()) for d in _event_dicts(outcome)]


#: the C encoder of an event's line as it is, NaN and ±∞ written as tokens (so a record
#: holding one is seen and made plain instead), and the strict one of pretty_json
_AS_IS = record_encoder(allow_nan=True).encode
_STRICT = record_encoder().encode


def _line(d: dict[str, Any]) -> str:
    """An event's line of ``events.json``: the JSON text of its :func:`_plain_events`
    dict. Encoded from its values as they are, with no pass that makes them plain first,
    when that gives the same text: every value a plain str, int or finite float (a NaN
    or ±∞ would be written as a token, a NumPy integer refused); any other event is made
    plain first."""
    try:
        text = _AS_IS(d)
    except TypeError:  # a value the encoder does not know (e.g. a NumPy integer)
        text = ""
    if not text or "NaN" in text or "Infinity" in text:  # (also in a string: as safe)
        text = _STRICT(_plain_items(d.items()))
    return text


def _event_lines(outcome: SchemeOutcome) -> list[RawJSON]:
    """Each event's line of ``events.json`` (:func:`_line`), encoded once for both of
    the lists it is in."""
    return [RawJSON(_line(d)) for d in _event_dicts(outcome)]


def _event_items(outcome: SchemeOutcome) -> list[tuple[Event, str]]:
    """Each event with the scheme it is listed under when it names none: what
    :func:`_item_line` encodes as it is written."""
    return [(e, outcome.scheme) for e in outcome.detection.events]


def _item_line(item: tuple[Event, str]) -> str:
    """The line of an event of :func:`_event_items` (the text of :func:`_event_lines`)."""
    return _line(_event_dict(*item))


#: events from which ``events.json``'s lines are encoded as they are written, twice (an
#: event is in "events" and in its scheme's "by_scheme" list), rather than once and
#: held: a day's 757 114 warnings of the nominal scheme are 0.6 GB of lines
_LAZY_EVENTS = 100_000


def _metrics(outcome: SchemeOutcome) -> dict[str, Any]:
    return outcome.metrics.to_dict() if outcome.metrics is not None else {}


def events_document(data: ReportInput) -> dict[str, Any]:
    """The JSON document for ``data`` (see module docstring)."""
    return _document(data, _plain_events)


def _document(
    data: ReportInput,
    records: Callable[[SchemeOutcome], Sequence[Any]],
    lazy: Callable[[Any], str] | None = None,
) -> dict[str, Any]:
    """The document with ``records(outcome)`` standing for each scheme's events: their
    plain dicts, or their lines of text (:func:`dumps`); with ``lazy``, its lists are
    :class:`LazyRecords` that ``lazy`` encodes as they are written."""
    # each event made once: the same record is listed in "events" and in its scheme's
    # "by_scheme" entry (and written once, see dumps)
    by_scheme = {o.scheme: o for o in data.outcomes}
    plain = {scheme: records(o) for scheme, o in by_scheme.items()}
    # by the event's own time and joint
    order = sorted(
        (
            (e.start_s, e.joint, p)
            for scheme, o in by_scheme.items()
            for e, p in zip(o.detection.events, plain[scheme], strict=True)
        ),
        key=lambda item: (item[0], item[1]),
    )
    single = len(data.outcomes) == 1
    meta = {k: v for k, v in data.signals.meta.items() if k != "raw"}
    doc: dict[str, Any] = {
        "log": data.log_path.name,
        "scheme": data.outcomes[0].scheme if single else "all",
        "schemes": [o.scheme for o in data.outcomes],
        "joints": list(data.joint_names),
        "events": None,  # the plain events go in after jsonable
        "metrics": _metrics(data.outcomes[0])
        if single
        else {o.scheme: _metrics(o) for o in data.outcomes},
        "by_scheme": {o.scheme: {"events": None, "metrics": _metrics(o)} for o in data.outcomes},
        "settings": dict(data.settings),
        "quality": [asdict(f) for f in data.signals.quality],
        "log_info": meta,
        "robot": data.robot,
        "truth": None
        if data.truth is None
        else {
            "file": str(data.truth_path) if data.truth_path else None,
            "faults": [asdict(f) for f in data.truth.faults],
        },
    }
    result: dict[str, Any] = jsonable(doc)
    result["events"] = [p for _, _, p in order]
    for scheme, entry in result["by_scheme"].items():
        entry["events"] = list(plain[scheme])
    if lazy is not None:
        result["events"] = LazyRecords(result["events"], lazy)
        for entry in result["by_scheme"].values():
            entry["events"] = LazyRecords(entry["events"], lazy)
    return result


def dumps(data: ReportInput) -> str:
    """The document as indented strict JSON text (see module docstring): the text of
    ``pretty_json(events_document(data))``, each event's line encoded straight from it."""
    return "".join(dumps_parts(data))


def dumps_parts(data: ReportInput, lazy_from: int = _LAZY_EVENTS) -> Iterator[str]:
    """:func:`dumps`'s text as the pieces it is joined from, made as they are taken
    (written a batch at a time: a day's events make a text of a gigabyte). From
    ``lazy_from`` events on, each event's line is encoded where it is written (twice),
    not once and held; the text is the same."""
    n = sum(len(o.detection.events) for o in data.outcomes)
    if n >= lazy_from:
        doc = _document(data, _event_items, lazy=_item_line)
    else:
        doc = _document(data, _event_lines)
    return itertools.chain(pretty_json_parts(doc), ("\n",))
