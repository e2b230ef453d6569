"""Decompressing a log's chunks without trusting their declared sizes.

MCAP and ROS 1 chunks declare their uncompressed size; a crafted log may declare
gigabytes or carry a decompression bomb. :func:`decompress_chunk` refuses sizes
over :data:`MAX_CHUNK_BYTES` before allocating, never produces more than the
declared size, and turns every codec error into a :class:`LogReadError`.
"""

from __future__ import annotations

from fdi_replay.errors import LogReadError

__all__ = ["MAX_CHUNK_BYTES", "decompress_chunk"]

#: largest uncompressed chunk the readers accept (recorders write a few MB)
MAX_CHUNK_BYTES = 1 << 28


def decompress_chunk(data: bytes, compression: str, usize: int, where: str) -> bytes:
    """``data`` decompressed with ``compression`` ("" or "none", "zstd", "lz4", "bz2")
    to exactly ``usize`` bytes; ``where`` names the chunk in errors."""
    if usize > MAX_CHUNK_BYTES:
        raise LogReadError(f"{where}: chunk declares {usize} bytes, beyond the reader's limit")
    out: bytes
    try:
        if compression in ("", "none"):
            out = data
        elif compression == "zstd":
            import zstandard

            declared = zstandard.frame_content_size(data)
            if declared not in (-1, usize):
                raise LogReadError(f"{where}: chunk sizes disagree; the log is corrupt")
            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        elif compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=usize)
        elif compression == "bz2":
            import bz2

            out = bz2.BZ2Decompressor().decompress(data, max_length=usize)
        else:
            raise LogReadError(f"{where}: unsupported chunk compression {compression!r}")
    except LogReadError:
        raise
    except Exception as err:  # each codec raises its own error types
        raise LogReadError(
            f"{where}: chunk does not decompress ({err}); the log is corrupt"
        ) from None
    if len(out) != usize:
        raise LogReadError(f"{where}: chunk decompresses to {len(out)} bytes, not {usize}")
    return bytes(out)
