"""Recognise a log's format from its content and open the matching reader."""

from __future__ import annotations

import importlib
import os
from pathlib import Path

from fdi_replay.errors import LogFormatError, LogReadError
from fdi_replay.io.mcap_records import MAGIC
from fdi_replay.io.source import BaseReader, ProgressCallback, Source
from fdi_replay.naming import is_bag_folder

__all__ = ["READERS", "detect_format", "open_log"]

#: format (from :func:`detect_format`) → the container that reads it: module, class
#: and extra keyword arguments; each class implements :class:`Source`. A new format
#: is a row here and a case in :func:`detect_format`. Imported when first used.
READERS: dict[str, tuple[str, str, dict[str, str]]] = {
    "mcap": ("fdi_replay.io.mcap_format", "McapReader", {}),
    "ros1": ("fdi_replay.io.ros1", "Ros1Reader", {}),
    "ros2-folder": ("fdi_replay.io.ros2", "Ros2Reader", {}),
    "ros2-sqlite3": ("fdi_replay.io.ros2", "SqliteReader", {}),
    "csv": ("fdi_replay.io.table", "TableReader", {"kind": "csv"}),
    "parquet": ("fdi_replay.io.table", "TableReader", {"kind": "parquet"}),
}

_ROSBAG = b"#ROSBAG V"
_SQLITE = b"SQLite format 3\x00"
_PARQUET = b"PAR1"


def detect_format(path: str | os.PathLike[str]) -> str:
    """One of ``mcap``, ``ros1``, ``ros2-folder``, ``ros2-sqlite3``, ``csv``, ``parquet``."""
    p = Path(path)
    if not p.exists():
        raise LogReadError(f"{p}: no such file or folder")
    if p.is_dir():
        if is_bag_folder(p, storage=True):
            return "ros2-folder"  # the folder reader explains a missing metadata.yaml
        below = sorted(
            str(sub) for sub in p.iterdir() if not sub.name.startswith(".") and is_bag_folder(sub)
        )
        if below:
            shown = ", ".join(below[:5]) + (f" and {len(below) - 5} more" if len(below) > 5 else "")
            raise LogFormatError(
                f"{p}: a folder that is not a ROS 2 bag itself (no metadata.yaml); the bag "
                f"folder(s) below it: {shown}; pass one of those"
            )
        raise LogFormatError(
            f"{p}: a folder that is not a ROS 2 bag (no metadata.yaml, no .db3/.mcap files)"
        )
    try:
        with open(p, "rb") as fh:
            head = fh.read(64)
    except OSError as err:
        raise LogReadError(f"{p}: cannot open ({err.strerror})") from None
    if not head:
        raise LogReadError(f"{p}: the file is empty (0 bytes)")
    if head.startswith(MAGIC):
        return "mcap"
    if head.startswith(_ROSBAG):
        if not head.startswith(b"#ROSBAG V2.0"):
            version = head[9:12].decode("ascii", errors="replace")
            raise LogFormatError(f"{p}: ROS bag version {version} is not supported (only 2.0)")
        return "ros1"
    if head.startswith(_SQLITE):
        return "ros2-sqlite3"
    if head.startswith(_PARQUET):
        return "parquet"
    if _looks_like_csv(head):
        return "csv"
    raise LogFormatError(
        f"{p}: not a recognised log (MCAP, ROS 1 bag, ROS 2 bag, CSV, Parquet) — "
        "its first bytes match none of them"
    )


def _looks_like_csv(head: bytes) -> bool:
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return False
    first = text.splitlines()[0] if text.splitlines() else ""
    return "," in first and all(c.isprintable() or c in "\t\r\n" for c in text)


def open_log(
    path: str | os.PathLike[str],
    *,
    msg_dir: str | os.PathLike[str] | None = None,
    strict: bool = False,
    on_progress: ProgressCallback | None = None,
) -> Source:
    """Open a log for reading (use as a context manager).

    ``on_progress`` is called with the fraction of the log read so far, where the
    container can tell it (MCAP).

    Raises :class:`LogReadError`/:class:`LogFormatError` with one line when the
    path is missing, empty, not a log, damaged, or holds no messages.
    """
    fmt = detect_format(path)
    path = Path(path)
    msg_dir = Path(msg_dir) if msg_dir is not None else None
    module, cls, extra = READERS[fmt]
    reader_cls = getattr(importlib.import_module(module), cls)
    reader: BaseReader = reader_cls(path, msg_dir=msg_dir, strict=strict, **extra)
    if sum(t.count for t in reader.topics.values()) == 0:
        reader.close()
        names = ", ".join(sorted(reader.topics)) or "none"
        raise LogReadError(f"{path}: the log holds no messages (topics: {names})")
    reader.on_progress = on_progress
    return reader
