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
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from fdi_replay.errors import UsageError
from fdi_replay.fleet.worker import LogTask, process_log, store_record, task_key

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
    *,
    log_timeout_s: float | None = None,
    fn: Callable[[LogTask], dict[str, Any]] = process_log,
) -> list[dict[str, Any]]:
    """Run ``tasks`` on the cluster; return their records in the order of ``tasks``.

    Larger logs go first (the batch then ends with short tasks, keeping all
    workers busy). At most one task per worker thread is in flight, so a task's
    submission time is close to its start: one that runs longer than
    ``log_timeout_s`` becomes an error record (cached like any failure) and its
    worker is restarted, freeing the slot. A task whose worker died (killed, out
    of memory) is retried by Dask on another worker; when it cannot finish, it
    becomes an error record for that log. The batch goes on either way.
    """
    dist = require_distributed()
    order = sorted(range(len(tasks)), key=lambda i: -_size(tasks[i].path))
    pending = list(order)
    records: list[dict[str, Any] | None] = [None] * len(tasks)
    running: dict[Any, tuple[int, float]] = {}  # future -> (task index, submitted at)

    def finish(i: int, rec: dict[str, Any]) -> None:
        records[i] = rec
        if on_done is not None:
            on_done(rec)

    try:
        while pending or running:
            slots = max(1, _threads(client))
            while pending and len(running) < slots:
                i = pending.pop(0)
                running[client.submit(fn, tasks[i], pure=False)] = (i, time.monotonic())
            wait_s = 1.0
            if log_timeout_s is not None:
                oldest = min(t0 for _, t0 in running.values())
                wait_s = max(0.05, min(wait_s, oldest + log_timeout_s - time.monotonic()))
            try:
                done = dist.wait(list(running), timeout=wait_s, return_when="FIRST_COMPLETED").done
            except dist.TimeoutError:
                done = set()
            except TimeoutError:
                done = set()
            for fut in done:
                i, _ = running.pop(fut)
                try:
                    rec = fut.result()
                except Exception as err:
                    rec = _lost(tasks[i], err)
                fut.release()
                finish(i, rec)
            if log_timeout_s is not None:
                now = time.monotonic()
                late = [f for f, (_, t0) in running.items() if now - t0 > log_timeout_s]
                if late:
                    _stop(client, late)
                for fut in late:
                    i, _ = running.pop(fut)
                    finish(i, _timed_out(tasks[i], log_timeout_s))
    finally:
        for f in running:
            f.cancel()
    return [r if r is not None else _lost(tasks[i], None) for i, r in enumerate(records)]


def _threads(client: Any) -> int:
    workers = client.scheduler_info().get("workers", {})
    return sum(int(w.get("nthreads", 1)) for w in workers.values())


def _stop(client: Any, futures: list[Any]) -> None:
    """Cancel ``futures`` and restart the workers running them (a hung task holds its thread)."""
    keys = {f.key for f in futures}
    try:
        busy = [w for w, ks in client.processing().items() if keys & set(ks)]
    except Exception:  # the scheduler may be gone; the futures are cancelled below anyway
        busy = []
    for f in futures:
        f.cancel()
    if busy:
        with contextlib.suppress(Exception):  # no nanny: the worker cannot be restarted
            client.restart_workers(busy, timeout=60)


def _timed_out(task: LogTask, limit_s: float) -> dict[str, Any]:
    rec: dict[str, Any] = {
        "log": task.log,
        "path": task.path,
        "name": task.name,
        "status": "error",
        "error": f"{task.log}: not finished within --log-timeout {limit_s:g} s; stopped "
        "(its worker was restarted)",
        "cached": False,
        "timed_out": True,
    }
    key = task_key(task)
    if key is not None:
        rec["key"] = key
        store_record(task, rec)
    return rec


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
