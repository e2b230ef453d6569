"""From a log to aligned ``Signals``: open the container, read its streams, align them.

The stages, each in its module: :mod:`~fdi_replay.io.open` recognises the
container, :mod:`~fdi_replay.io.choice` picks the topics,
:mod:`~fdi_replay.io.streams` reads each joint's samples (through
:mod:`~fdi_replay.io.decode`), and :mod:`~fdi_replay.io.align` puts them on one
time base with the data-quality findings (its docstring states the rule).
Nothing here prints: notes on the topic choice go to ``on_note`` and the
fraction read to ``on_progress`` when the caller gives them.
"""

from __future__ import annotations

from pathlib import Path

from fdi_replay.errors import SignalError
from fdi_replay.io.align import align
from fdi_replay.io.choice import SignalOptions
from fdi_replay.io.open import open_log
from fdi_replay.io.source import NoteCallback, ProgressCallback
from fdi_replay.signals import QualityFinding, Signals

__all__ = ["load_signals"]


def load_signals(
    path: str | Path,
    options: SignalOptions | None = None,
    *,
    on_note: NoteCallback | None = None,
    on_progress: ProgressCallback | None = None,
    window_ns: tuple[int, int] | None = None,
) -> Signals:
    """Read positions and commands of ``path`` and align them.

    ``on_note`` receives each note on how a topic was chosen (they are also
    ``topic_choice`` findings); ``on_progress`` the fraction of the log read.
    ``window_ns``: only the messages logged in ``[lo, hi)`` ns are read (one piece of
    a long log; an MCAP file with a summary skips the chunks outside it unread).
    Nothing is printed.
    """
    options = options or SignalOptions()
    options.validate()
    try:
        return _load(path, options, on_note, on_progress, window_ns)
    except SignalError as err:
        # name the log in every signal problem (the stages below name topic and joint)
        text = str(err)
        if str(path) in text:
            raise
        raise type(err)(f"{path}: {text}") from None


def _load(
    path: str | Path,
    options: SignalOptions,
    on_note: NoteCallback | None,
    on_progress: ProgressCallback | None,
    window_ns: tuple[int, int] | None = None,
) -> Signals:
    quality: list[QualityFinding] = []
    try:
        with open_log(
            path, msg_dir=options.msg_dir, strict=options.strict, on_progress=on_progress
        ) as reader:
            reader.window_ns = window_ns
            quality.extend(reader.quality)
            n_open = len(quality)
            meta: dict[str, object] = {
                "path": str(path),
                "format": reader.format,
                "log_start_ns": reader.start_ns,
                "log_end_ns": reader.end_ns,
                "topics": [t.as_dict() for t in reader.topics.values()],
                "time_base": options.time_base,
            }
            raw = reader.read_streams(options, quality, meta, on_note)
            # damage found while reading (after opening) belongs with the reader's findings
            quality[n_open:n_open] = [f for f in reader.quality if f not in quality]
            origin = reader.start_ns if options.time_base == "log" and reader.start_ns else None
        if on_progress is not None:
            on_progress(1.0)  # the readers report where each chunk starts; now it is all read
        meta["position_topic"] = raw.position_name
        meta["command_topic"] = raw.command_name
        meta["joint_map"] = {j: options.joint_map.get(j, j) for j in raw.joints}
        return align(raw, options, quality, meta, origin)
    except SignalError as err:
        # too little left to analyse: say when the log was damaged, the likely reason
        damage = [f.message for f in quality if f.is_damage]
        if not damage:
            raise
        raise type(err)(f"{err}; the log is damaged: {damage[0]}") from None
