"""Cache keys: a log's content hash + the settings + the tool version.

A rerun of ``fdi-replay batch`` skips a log whose stored record carries the same
key (and whose report files still exist), so an interrupted batch resumes.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

__all__ = ["cache_key", "content_hash"]

_CHUNK = 1 << 20


def _hash_file(h: Any, path: Path) -> None:
    with open(path, "rb") as fh:
        while block := fh.read(_CHUNK):
            h.update(block)


def content_hash(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes, streamed; for a folder, of its files' names and bytes.

    Folder files are taken in sorted order of their relative paths, each framed by
    its name and size, so renaming or editing any of them changes the hash.
    Hidden files (``.name``) are left out.
    """
    p = Path(path)
    h = hashlib.sha256()
    if not p.is_dir():
        h.update(b"file\0")
        _hash_file(h, p)
        return h.hexdigest()
    h.update(b"folder\0")
    files = sorted(
        f
        for f in p.rglob("*")
        if f.is_file() and not any(part.startswith(".") for part in f.relative_to(p).parts)
    )
    for f in files:
        rel = f.relative_to(p).as_posix().encode("utf-8")
        h.update(len(rel).to_bytes(8, "little") + rel)
        h.update(f.stat().st_size.to_bytes(8, "little"))
        _hash_file(h, f)
    return h.hexdigest()


def cache_key(parts: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of ``parts`` (log hash, settings, version, ...)."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
