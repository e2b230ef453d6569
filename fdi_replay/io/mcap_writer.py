"""The project's one MCAP writer: ``mcap``'s own writer, opened on a temporary file.

The simulator's logs (:mod:`fdi_replay.io.writers`), the timeseries export
(:mod:`fdi_replay.report.export`) and the tests' fixture logs all write MCAP
through :func:`mcap_file` (or :class:`McapWriter` on an open file): the file
appears whole under its name or not at all.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from mcap.writer import CompressionType, Writer

from fdi_replay.atomic import atomic_path

__all__ = ["COMPRESSION", "CompressionType", "McapWriter", "mcap_file"]

#: chunk compression by name
COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class McapWriter(Writer):
    """``mcap``'s :class:`~mcap.writer.Writer` (zstd chunks of 1 MiB, CRCs, summary, index)."""


@contextlib.contextmanager
def mcap_file(
    path: str | os.PathLike[str],
    *,
    profile: str = "",
    library: str = "fdi-replay",
    compression: str = "zstd",
    chunk_size: int = 1 << 20,
    chunked: bool = True,
    crcs: bool = True,
) -> Iterator[McapWriter]:
    """Yield a started writer on a temporary file; finish it and rename it to ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        w = McapWriter(
            fh,
            compression=COMPRESSION[compression],
            chunk_size=chunk_size,
            use_chunking=chunked,
            enable_crcs=crcs,
        )
        w.start(profile=profile, library=library)
        yield w
        w.finish()  # type: ignore[no-untyped-call]
