"""Independent pieces of one analysis run side by side in forked worker processes.

:func:`fork_map` runs ``fn(k)`` for ``k = 0 … n−1`` in worker processes started by
``fork``: they inherit the arrays the tasks read, so nothing but the small results
is pickled. It runs in the calling process instead (same results, same order) where
a fork is unsafe or useless: not Linux, one core, a process with other Python threads (a fork
copies only the calling thread; pytest-xdist, Dask and the batch's threads have
them), a daemonic process (it may not have children), a nested call, or
``FDI_REPLAY_WORKERS=1`` in the environment (a number caps the workers).

:func:`thread_map` is the same map in threads, for tasks that run in compiled kernels
that release the GIL (the event classification): no fork, so it also runs beside
other threads.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

__all__ = ["core_cap", "default_workers", "fork_map", "thread_map"]

T = TypeVar("T")

#: the job the forked workers run (inherited by fork, never pickled)
_JOB: list[Callable[[int], Any]] = []
_MAX_WORKERS = 4


def _run(k: int) -> Any:
    return _JOB[0](k)


def _worker_start() -> None:
    """A worker leaves Ctrl-C to the parent and dies at once on SIGTERM."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _can_fork() -> bool:
    """Linux (macOS's system libraries break after a fork) and not already a worker."""
    return sys.platform.startswith("linux") and not _JOB


def core_cap() -> int:
    """Threads or processes one analysis may keep busy: the cores it may run on, up to 4,
    capped by ``FDI_REPLAY_WORKERS`` (1: everything in the calling thread)."""
    cap = _MAX_WORKERS
    given = os.environ.get("FDI_REPLAY_WORKERS", "").strip()
    if given.isdigit():
        cap = max(1, int(given))
    return max(1, min(len(os.sched_getaffinity(0)), cap))


def default_workers(n_tasks: int) -> int:
    """Worker processes for ``n_tasks``: one per core up to 4; 1 where a fork is unsafe."""
    if n_tasks < 2 or not _can_fork() or threading.active_count() > 1:
        return 1
    if multiprocessing.current_process().daemon:
        return 1
    return min(core_cap(), n_tasks)


def fork_map(
    fn: Callable[[int], T],
    n: int,
    *,
    workers: int | None = None,
    order: Sequence[int] | None = None,
    chunksize: int = 1,
) -> list[T]:
    """``[fn(0), …, fn(n − 1)]``, computed by up to ``workers`` forked processes.

    ``order``: the order tasks are handed out in (the costliest first balances the
    workers); the result is in index order whatever it is. ``workers=1`` or an unsafe
    fork (see the module docstring) computes them here, one after another.
    """
    w = default_workers(n) if workers is None else max(1, min(workers, n))
    if w == 1 or not _can_fork():
        return [fn(k) for k in range(n)]
    idx = list(range(n)) if order is None else list(order)
    _JOB.append(fn)
    try:
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(w, initializer=_worker_start) as pool:  # exit: workers terminated
            got = pool.map(_run, idx, chunksize=max(1, chunksize))
    finally:
        _JOB.clear()
    out: list[Any] = [None] * n
    for k, value in zip(idx, got, strict=True):
        out[k] = value
    return out


def thread_map(
    fn: Callable[[int], T],
    n: int,
    *,
    workers: int | None = None,
    order: Sequence[int] | None = None,
) -> list[T]:
    """``[fn(0), …, fn(n − 1)]``, computed by up to ``workers`` threads: for tasks that
    spend their time in compiled kernels that release the GIL. Unlike :func:`fork_map`
    it needs no fork, so it runs beside other threads (the observers', a batch's) and
    copies nothing. ``workers=None``: one per core up to 4 (``FDI_REPLAY_WORKERS`` caps
    it); ``order`` as for :func:`fork_map`; the results are in index order."""
    w = max(1, min(core_cap() if workers is None else workers, n))
    if w == 1:
        return [fn(k) for k in range(n)]
    from concurrent.futures import ThreadPoolExecutor

    idx = list(range(n)) if order is None else list(order)
    with ThreadPoolExecutor(w, thread_name_prefix="fdi-replay") as pool:
        futures = {k: pool.submit(fn, k) for k in idx}
        try:
            return [futures[k].result() for k in range(n)]
        except BaseException:
            for f in futures.values():
                f.cancel()
            raise
