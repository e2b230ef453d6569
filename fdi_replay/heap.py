"""Handing freed memory back to the system between the stages of a long analysis.

Reading a long log decodes it batch by batch into many arrays of tens of kilobytes.
glibc serves those from its heap; once they are freed (the batches are joined into
one array per signal), the heap keeps their pages, and the large arrays the later
stages allocate come from fresh mappings beside them. ``malloc_trim(0)`` returns the
free heap pages: on a one-hour log about 375 MB, in some 40 ms. Elsewhere (not glibc)
nothing is done.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import sys
from collections.abc import Callable

__all__ = ["release_free_memory"]


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, looked up once; None where there is none."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim = libc.malloc_trim  # glibc only; musl has none
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


def release_free_memory() -> bool:
    """Return the heap's free pages to the system; True where that could be done."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
