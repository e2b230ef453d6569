"""Log readers: MCAP, ROS 1 bags, ROS 2 bags (sqlite3/mcap), CSV and Parquet tables.

Three layers: containers (:mod:`~fdi_replay.io.source` and one module per format)
behind the :class:`Source` protocol, chosen by :func:`open_log` from the content
(magic bytes, folder layout), not the suffix; decoding
(:mod:`~fdi_replay.io.decode`: JointState and numeric fields in bulk); and the
signals stage (:mod:`~fdi_replay.io.choice`, :mod:`~fdi_replay.io.streams`,
:mod:`~fdi_replay.io.align`), which :func:`load_signals` runs to give aligned
:class:`fdi_replay.signals.Signals`.
"""

from __future__ import annotations

from fdi_replay.io.choice import SignalOptions, TopicChoice, choose_topics
from fdi_replay.io.decode import FieldArrays, JointStateArrays
from fdi_replay.io.load import load_signals
from fdi_replay.io.open import detect_format, open_log
from fdi_replay.io.source import BaseReader, Message, Source, TopicInfo

__all__ = [
    "BaseReader",
    "FieldArrays",
    "JointStateArrays",
    "Message",
    "SignalOptions",
    "Source",
    "TopicChoice",
    "TopicInfo",
    "choose_topics",
    "detect_format",
    "load_signals",
    "open_log",
]
