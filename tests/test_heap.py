"""Freed heap pages go back to the system between stages (glibc's malloc_trim)."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from fdi_replay import heap


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_freed_small_arrays_are_returned_to_the_system() -> None:
    if heap._malloc_trim() is None:
        pytest.skip("this C library has no malloc_trim")
    heap.release_free_memory()
    before = _rss_mb()
    # 20 000 arrays of 8 kB, each below glibc's mmap threshold (from the heap), as the
    # decoded batches of a long log are; every tenth kept, so the heap cannot just shrink
    # from its top when the rest are freed
    blocks = [np.ones(1000) for _ in range(20_000)]
    keep = blocks[::10]
    del blocks
    held = _rss_mb()
    assert held - before > 100  # the 160 MB were touched
    assert heap.release_free_memory()
    after = _rss_mb()
    assert held - after > 70  # most of the 144 MB freed went back
    assert len(keep) == 2_000


def test_without_malloc_trim_nothing_is_done(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(heap, "_malloc_trim", lambda: None)
    assert heap.release_free_memory() is False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_free_pages_are_kept_for_arrays_the_heap_will_serve() -> None:
    """Arrays under glibc's largest mmap threshold reuse the heap's free pages: before
    those, the pages are kept (handing them back would fault them in again); before
    arrays that large or larger (always mapped apart), they go back."""
    if heap._malloc_trim() is None:
        pytest.skip("this C library has no malloc_trim")
    heap.release_free_memory()
    blocks = [np.ones(1000) for _ in range(20_000)]
    keep = blocks[::10]
    del blocks
    held = _rss_mb()
    assert heap.release_free_memory(before=heap.ALWAYS_MAPPED - 1) is False
    assert held - _rss_mb() < 10  # the 144 MB freed are still there for the next arrays
    assert heap.release_free_memory(before=heap.ALWAYS_MAPPED)
    assert held - _rss_mb() > 70  # and now went back
    assert heap.ALWAYS_MAPPED == 32 * 1024 * 1024  # glibc's DEFAULT_MMAP_THRESHOLD_MAX
    assert len(keep) == 2_000
