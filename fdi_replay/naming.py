"""Names derived from a log's path: its stem, the files beside it, and what a bag folder is.

One rule for every command: a log *file* loses its last suffix (``run.v2.mcap``
→ ``run.v2``), a log *folder* (a ROS 2 bag) keeps its whole name (``run.v2/`` →
``run.v2``). The simulator writes ``<stem>.truth.json`` beside a log; ``analyze``
and ``regress`` look for that same name, and expectations are
``<stem>.expected.json``.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = [
    "BAG_METADATA",
    "BAG_STORAGE_SUFFIXES",
    "EXPECTED_SUFFIX",
    "TRUTH_SUFFIX",
    "expected_path",
    "is_bag_folder",
    "log_stem",
    "stem_of_name",
    "truth_path",
]

#: the file that makes a folder a ROS 2 bag (one log, never scanned inside)
BAG_METADATA = "metadata.yaml"
TRUTH_SUFFIX = ".truth.json"
EXPECTED_SUFFIX = ".expected.json"


#: rosbag2 storage files, plain or zstd-compressed ("file" compression mode)
BAG_STORAGE_SUFFIXES = (".db3", ".mcap", ".db3.zstd", ".mcap.zstd")


def is_bag_folder(path: str | os.PathLike[str], *, storage: bool = False) -> bool:
    """A ROS 2 bag: a folder with ``metadata.yaml``; with ``storage``, also a folder with
    rosbag2 storage files directly inside (a bag whose ``metadata.yaml`` is lost)."""
    p = Path(path)
    if not p.is_dir():
        return False
    if (p / BAG_METADATA).is_file():
        return True
    return storage and any(f.name.endswith(BAG_STORAGE_SUFFIXES) for f in p.iterdir())


def stem_of_name(name: str, *, folder: bool) -> str:
    """The stem of a log named ``name``: a folder keeps its name, a file loses its suffix."""
    name = name.rstrip("/")
    if folder or "." not in name:
        return name
    return name.rsplit(".", 1)[0]


def log_stem(path: str | os.PathLike[str]) -> str:
    """The stem of the log at ``path`` (a folder, existing or named with a trailing ``/``,
    keeps its whole name)."""
    text = os.fspath(path)
    p = Path(text)
    name = p.name or p.resolve().name
    return stem_of_name(name, folder=text.endswith(("/", os.sep)) or p.is_dir())


def truth_path(log: str | os.PathLike[str]) -> Path:
    """``<stem>.truth.json`` beside the log."""
    return Path(log).with_name(log_stem(log) + TRUTH_SUFFIX)


def expected_path(log: str | os.PathLike[str]) -> Path:
    """``<stem>.expected.json`` beside the log."""
    return Path(log).with_name(log_stem(log) + EXPECTED_SUFFIX)
