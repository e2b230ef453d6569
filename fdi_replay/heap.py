"""Handing freed memory back to the system between the stages of a long analysis.

Reading a long log decodes it batch by batch into many arrays of tens of kilobytes.
glibc serves those from its heap; once they are freed (the batches are joined into
one array per signal), the heap keeps their pages, and the large arrays the later
stages allocate come from fresh mappings beside them. ``malloc_trim(0)`` returns the
free heap pages: on a one-hour log about 375 MB, in some 40 ms. Elsewhere (not glibc)
nothing is done.

Only arrays of :data:`ALWAYS_MAPPED` bytes or more always get fresh mappings. Smaller
ones (a 10-minute log's) are carved from the heap's free pages, once glibc's mmap
threshold has grown past them (at the first free of one): there the free pages are
reused, and handing them back would only make the kernel fault and zero them again at
the next touch (on a 10-minute log 10k page faults, 30-80 ms).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import sys
from collections.abc import Callable

__all__ = ["ALWAYS_MAPPED", "release_free_memory"]

#: glibc's largest dynamic mmap threshold on 64-bit systems (32 MiB): an allocation this
#: large is always mapped on its own, never taken from the heap's free pages
ALWAYS_MAPPED = 32 << 20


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


def release_free_memory(before: int | None = None) -> bool:
    """Return the heap's free pages to the system; True where that was done.

    ``before``: the size [bytes] of the largest arrays the caller allocates next; under
    :data:`ALWAYS_MAPPED` they reuse the free pages, which are then kept (False)."""
    trim = _malloc_trim()
    if trim is None or (before is not None and before < ALWAYS_MAPPED):
        return False
    trim(0)
    return True
