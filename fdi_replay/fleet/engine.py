"""The Dask side: a client for a local or remote cluster, and running a batch's tasks.

A local run and ``--scheduler ADDRESS`` take the same path: :func:`open_client`
gives a :class:`distributed.Client` either way and :func:`run_tasks` submits one
task per log (:func:`fdi_replay.fleet.worker.process_log`) and gathers the small
records as they finish.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from fdi_replay.errors import UsageError
from fdi_replay.fleet.worker import LogTask, process_log

__all__ = ["FLEET_HINT", "default_workers", "open_client", "require_distributed", "run_tasks"]

FLEET_HINT = "fdi-replay batch needs Dask: pip install 'fdi-replay[fleet]'"


def require_distributed() -> Any:
    """``distributed`` (Dask's scheduler), or a one-line UsageError when it is not installed.

    Imported by name, so that the package type-checks and imports without Dask.
    """
    try:
        return importlib.import_module("distributed")
    except ImportError:
        raise UsageError(FLEET_HINT) from None


def default_workers() -> int:
    """One worker process per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A client of an existing cluster (``scheduler``) or of a new LocalCluster.

    The local cluster has ``workers`` processes with one thread each (the
    analysis holds the GIL in places; a process per core is what scales) and no
    fixed ports; it is shut down on exit.
    """
    dist = require_distributed()

    if scheduler:
        try:
            client = dist.Client(scheduler, timeout="10s")
        except Exception as err:
            raise UsageError(
                f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                f"({type(err).__name__}: {' '.join(str(err).split())})"
            ) from None
        try:
            yield client
        finally:
            client.close()
        return
    n = default_workers() if workers is None else workers
    if n < 1:
        raise UsageError(f"--workers must be at least 1, got {n}")
    with _sigint_ignored():  # the workers inherit it: Ctrl-C stops the client, which stops them
        cluster = dist.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # any free port: never clashes with another cluster
            silence_logs=logging.CRITICAL,  # a log's failure is reported in its record
        )
    try:
        client = dist.Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT while worker processes are spawned (main thread only).

    A process started with SIGINT ignored keeps it ignored (Python installs its
    KeyboardInterrupt handler only when SIGINT is at its default), so Ctrl-C
    reaches only the client, which closes the cluster, instead of printing a
    traceback from every worker.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_tasks(
    client: Any,
    tasks: Sequence[LogTask],
    on_done: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``tasks`` on the cluster; return their records in the order of ``tasks``.

    Larger logs are submitted first (the batch then ends with short tasks, keeping
    all workers busy). A task whose worker died (e.g. killed for memory) becomes
    an error record for that log; the batch goes on.
    """
    dist = require_distributed()
    order = sorted(range(len(tasks)), key=lambda i: -_size(tasks[i].path))
    futures = [client.submit(process_log, tasks[i], pure=False) for i in order]
    index = {f.key: i for f, i in zip(futures, order, strict=True)}
    records: list[dict[str, Any] | None] = [None] * len(tasks)
    try:
        for fut in dist.as_completed(futures):
            i = index[fut.key]
            try:
                rec = fut.result()
            except Exception as err:
                rec = _lost(tasks[i], err)
            records[i] = rec
            fut.release()
            if on_done is not None:
                on_done(rec)
    finally:
        for f in futures:
            f.cancel()
    return [r if r is not None else _lost(tasks[i], None) for i, r in enumerate(records)]


def _lost(task: LogTask, err: BaseException | None) -> dict[str, Any]:
    what = f"{type(err).__name__}: {err}" if err is not None else "no result"
    if isinstance(err, ImportError):
        what += "; install fdi-replay on every worker"
    return {
        "log": task.log,
        "path": task.path,
        "name": task.name,
        "status": "error",
        "error": " ".join(f"{task.log}: the worker failed ({what})".split()),
        "cached": False,
    }


def _size(path: str) -> int:
    try:
        if os.path.isdir(path):
            return sum(
                e.stat().st_size for e in os.scandir(path) if e.is_file(follow_symlinks=False)
            )
        return os.path.getsize(path)
    except OSError:
        return 0
