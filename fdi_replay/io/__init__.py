"""Log readers: MCAP, ROS 1 bags, ROS 2 bags (sqlite3/mcap), CSV and Parquet tables.

``open_log(path)`` recognises the format from the content (magic bytes, folder
layout), not the suffix, and returns a :class:`Reader`; ``load_signals`` turns a
log into aligned :class:`fdi_replay.signals.Signals`.
"""

from __future__ import annotations

from fdi_replay.io.base import (
    BaseReader,
    FieldArrays,
    JointStateArrays,
    Message,
    Reader,
    TopicInfo,
)
from fdi_replay.io.load import SignalOptions, TopicChoice, choose_topics, load_signals
from fdi_replay.io.open import detect_format, open_log
from fdi_replay.io.options import add_signal_arguments, signal_options_from_args

__all__ = [
    "BaseReader",
    "FieldArrays",
    "JointStateArrays",
    "Message",
    "Reader",
    "SignalOptions",
    "TopicChoice",
    "TopicInfo",
    "add_signal_arguments",
    "choose_topics",
    "detect_format",
    "load_signals",
    "open_log",
    "signal_options_from_args",
]
