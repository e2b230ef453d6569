"""Which logs a batch analyses, and the folder name each log's results get."""

from __future__ import annotations

import hashlib
import os
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

from fdi_replay import naming
from fdi_replay.atomic import safe_child
from fdi_replay.errors import UsageError
from fdi_replay.fleet.worker import RECORD

__all__ = ["LOG_SUFFIXES", "find_logs", "is_bag_folder", "log_names", "log_stem", "safe_resolve"]

#: file suffixes taken as logs when scanning a folder (an explicit file is taken as it is)
LOG_SUFFIXES = (".mcap", ".bag", ".db3")


def is_bag_folder(path: Path) -> bool:
    """A ROS 2 bag: a folder with ``metadata.yaml`` (one log, never scanned inside)."""
    return naming.is_bag_folder(path)


def find_logs(
    inputs: Sequence[str | os.PathLike[str]], *, exclude: Iterable[Path] = ()
) -> list[Path]:
    """Expand files and folders into logs, in the order given (folders sorted, recursive).

    A folder is scanned for ``*.mcap``, ``*.bag``, ``*.db3`` files and ROS 2 bag
    folders (each one log); hidden names, the ``exclude`` folders (the batch's
    own ``<out>/logs``) and any folder holding a batch's per-log record (an
    earlier batch's results, which may hold ``.mcap`` exports) are skipped. A
    path that does not exist is kept: its analysis fails with a one-line error
    like any other bad log. The same log given twice is analysed once.
    """
    skip = {safe_resolve(p) for p in exclude}
    found: list[Path] = []
    for raw in inputs:
        p = Path(raw)
        if p.is_dir() and not is_bag_folder(p):
            found.extend(_scan(p, skip))
        else:
            found.append(p)
    seen: set[Path] = set()
    out: list[Path] = []
    for p in found:
        key = safe_resolve(p)
        if key not in seen:
            seen.add(key)
            out.append(p)
    if not out:
        names = ", ".join(str(x) for x in inputs) or "(nothing given)"
        raise UsageError(
            f"no logs found in {names}: looked for *.mcap, *.bag, *.db3 files and ROS 2 bag "
            "folders (with metadata.yaml)"
        )
    return out


def safe_resolve(path: Path) -> Path:
    """``path.resolve()``, or its absolute path when it is a symlink loop (kept, and its
    analysis then fails with one line like any unreadable log)."""
    try:
        return path.resolve()
    except (RuntimeError, OSError):  # "Symlink loop" (RuntimeError before Python 3.13)
        return Path(os.path.abspath(path))


def _scan(folder: Path, skip: set[Path]) -> list[Path]:
    out: list[Path] = []
    for root, dirs, files in os.walk(folder):
        here = Path(root)
        if safe_resolve(here) in skip:
            dirs[:] = []
            continue
        keep = []
        for d in sorted(dirs):
            sub = here / d
            if d.startswith(".") or safe_resolve(sub) in skip or (sub / RECORD).is_file():
                continue
            if is_bag_folder(sub):
                out.append(sub)
            else:
                keep.append(d)
        dirs[:] = keep
        for f in sorted(files):
            if not f.startswith(".") and f.lower().endswith(LOG_SUFFIXES):
                out.append(here / f)
    return sorted(out, key=str)


def log_stem(path: Path) -> str:
    """``experiment1`` for ``experiment1.mcap``; a bag folder keeps its name."""
    return naming.log_stem(path)


def log_names(logs: Sequence[Path]) -> list[str]:
    """One folder name per log: its safe stem, plus a short hash of its path when two clash.

    Names are compared case-insensitively (macOS and Windows folders), and the
    hash is of the absolute path, so a log keeps its name when the batch grows.
    """
    base = [safe_child(".", log_stem(p)).name for p in logs]
    counts = Counter(b.lower() for b in base)
    out = []
    for b, p in zip(base, logs, strict=True):
        if counts[b.lower()] > 1:
            digest = hashlib.sha1(str(safe_resolve(p)).encode("utf-8")).hexdigest()[:8]
            out.append(f"{b[:180]}-{digest}")
        else:
            out.append(b)
    return out
