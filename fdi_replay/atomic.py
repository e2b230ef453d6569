"""Write files atomically: a temporary file beside the target, then rename."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "safe_child"]


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it over ``target`` on success.

    On any exception (including KeyboardInterrupt) the temporary file is removed
    and an existing ``target`` is left untouched.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; give the file the mode a plain open() would (umask)
        umask = os.umask(0)
        os.umask(umask)
        if tmp_path.is_file():
            os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write_bytes(target: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp, open(tmp, "wb") as fh:
        _write_sync(fh, data)


def atomic_write_parts(
    target: str | os.PathLike[str], parts: Iterable[str], batch: int = 1 << 20
) -> None:
    """Write the UTF-8 text of ``parts`` joined to ``target`` atomically, about
    ``batch`` characters at a time: a long text is never held whole, nor encoded whole."""
    with atomic_path(target) as tmp, open(tmp, "wb") as fh:
        pending: list[str] = []
        size = 0
        for part in parts:
            pending.append(part)
            size += len(part)
            if size >= batch:
                fh.write("".join(pending).encode("utf-8"))
                pending.clear()
                size = 0
        _write_sync(fh, "".join(pending).encode("utf-8"))


def atomic_write_text(target: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``target`` atomically."""
    atomic_write_bytes(target, text.encode("utf-8"))


def safe_child(folder: str | os.PathLike[str], name: str) -> Path:
    """``folder/name`` for a name that may come from a log, never leaving ``folder``.

    Path separators and leading dots are replaced, so ``../../etc/x`` becomes a
    plain file name inside ``folder``.
    """
    cleaned = "".join(c if (c.isalnum() or c in "-_.+") else "_" for c in name).lstrip(".")
    if not cleaned:
        cleaned = "_"
    return Path(folder) / cleaned[:200]


def _write_sync(fh: IO[bytes], data: bytes) -> None:
    fh.write(data)
    fh.flush()
    os.fsync(fh.fileno())
