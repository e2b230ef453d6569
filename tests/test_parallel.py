"""fork_map and thread_map: workers give the serial results in index order; detection
with its events classified side by side gives the same events as one thread."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fdi_replay.detect.core as detect_core
from fdi_replay.config import Settings
from fdi_replay.parallel import fork_map, thread_map
from fdi_replay.pipeline import analyze_log

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"


def test_results_come_back_in_index_order_whatever_the_order_handed_out() -> None:
    data = np.arange(40.0)

    def task(k: int) -> tuple[int, float, int]:
        return k, float(data[k] ** 2), os.getpid()

    got = fork_map(task, 40, workers=2, order=list(range(39, -1, -1)), chunksize=3)
    assert [g[:2] for g in got] == [(k, float(k * k)) for k in range(40)]
    assert all(pid != os.getpid() for *_, pid in got)  # computed in the workers
    alone = fork_map(task, 40, workers=1)
    assert {pid for *_, pid in alone} == {os.getpid()}


@pytest.mark.parametrize("map_", [fork_map, thread_map], ids=["fork_map", "thread_map"])
def test_a_failing_task_raises_in_the_caller(map_: Callable[..., list[int]]) -> None:
    def task(k: int) -> int:
        if k == 5:
            raise ValueError("task 5 failed")
        return k

    with pytest.raises(ValueError, match="task 5 failed"):
        map_(task, 8, workers=2)


def test_a_nested_call_runs_in_its_worker() -> None:
    def inner(k: int) -> int:
        return os.getpid()

    def outer(k: int) -> set[int]:
        return set(fork_map(inner, 4, workers=2))

    (a, b) = fork_map(outer, 2, workers=2)
    assert len(a) == 1 and len(b) == 1  # each worker computed its inner tasks itself


@pytest.mark.parametrize("log", ["experiment1.mcap", "intermittent.mcap"])
def test_events_classified_side_by_side_are_the_serial_ones(
    log: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = Settings(scheme=("nominal", "adapt-detect"), quiet=True)

    threads: set[str] = set()

    def side_by_side(fn: Any, n: int, **kw: Any) -> list[Any]:
        # the first two tasks handed out wait for each other: both run at once, so on two
        # workers (a pool adds its second thread only while the first is busy, and a
        # quick first task could otherwise leave it to take every task alone)
        first = set(list(kw.get("order") or range(n))[:2])
        meet = threading.Barrier(2, timeout=60) if n >= 2 else None

        def task(k: int) -> Any:
            threads.add(threading.current_thread().name)
            if meet is not None and k in first:
                meet.wait()
            return fn(k)

        return thread_map(task, n, **{**kw, "workers": 2})

    monkeypatch.setenv("FDI_REPLAY_WORKERS", "1")  # the serial run: one thread
    serial = analyze_log(SAMPLES / log, settings)
    monkeypatch.delenv("FDI_REPLAY_WORKERS")
    monkeypatch.setattr(detect_core, "_PARALLEL_EVENTS", 1)
    monkeypatch.setattr(detect_core, "_CHUNK_EVENTS", 3)  # several chunks per joint
    monkeypatch.setattr(detect_core, "thread_map", side_by_side)
    side = analyze_log(SAMPLES / log, settings)
    # the chunks really were shared out: two worker threads (a joint with one chunk of
    # events is classified in the caller's thread)
    assert len(threads - {"MainThread"}) == 2
    for a, b in zip(serial.outcomes, side.outcomes, strict=True):
        assert a.detection.events, a.scheme  # the comparison has events to compare
        assert [e.to_dict() for e in a.detection.events] == [
            e.to_dict() for e in b.detection.events
        ]


def test_thread_map_keeps_index_order() -> None:
    got = thread_map(lambda k: (k, threading.current_thread().name), 30, workers=2,
                     order=list(range(29, -1, -1)))  # fmt: skip
    assert [k for k, _ in got] == list(range(30))
    assert all(name.startswith("fdi-replay") for _, name in got)
    here = thread_map(lambda k: threading.current_thread().name, 5, workers=1)
    assert set(here) == {threading.current_thread().name}
