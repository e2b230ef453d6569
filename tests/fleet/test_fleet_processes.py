"""``fdi-replay batch --scheduler`` on a real cluster of separate processes, and --log-timeout.

A ``dask scheduler`` and two ``dask worker`` processes are started here on
127.0.0.1 (as a user would on other machines), one worker is killed with SIGKILL
while it analyses a log, and every process is stopped by its PID at the end.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from fdi_replay.cli import main
from fdi_replay.fleet.worker import RECORD, LogTask, log_folder

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
DASK = [sys.executable, "-m", "dask"]

#: worker processes and Dask clusters: tens of seconds (Dask imported by the tests that
#: run, not by every pytest worker collecting this module)
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="no Dask"),
]


def _distributed() -> Any:
    import distributed

    return distributed


def _wait_for(what: str, check: Any, limit_s: float = 120.0) -> Any:
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit_s:
        got = check()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"{what}: not within {limit_s} s")


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=20)


@pytest.fixture()
def cluster(tmp_path: Path) -> Iterator[tuple[str, dict[int, subprocess.Popen[bytes]]]]:
    """Scheduler + 2 workers (no nanny: the worker PID is the process that runs tasks)."""
    sfile = tmp_path / "scheduler.json"
    logs = tmp_path / "dask-logs"
    logs.mkdir()
    procs: list[subprocess.Popen[bytes]] = []

    def start(args: list[str], name: str) -> subprocess.Popen[bytes]:
        with open(logs / f"{name}.log", "wb") as fh:
            proc = subprocess.Popen([*DASK, *args], stdout=fh, stderr=subprocess.STDOUT)
        procs.append(proc)
        return proc

    try:
        start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address",
               ":0", "--scheduler-file", str(sfile)], "scheduler")  # fmt: skip
        _wait_for("scheduler file", lambda: sfile.is_file() and sfile.stat().st_size > 0)
        address = json.loads(sfile.read_text())["address"]
        workers = {}
        for name in ("w1", "w2"):
            p = start(["worker", "--scheduler-file", str(sfile), "--nthreads", "1",
                       "--no-nanny", "--host", "127.0.0.1", "--name", name,
                       "--death-timeout", "60"], name)  # fmt: skip
            workers[p.pid] = p
        with _distributed().Client(address, timeout="30s") as client:
            _wait_for("2 workers", lambda: len(client.scheduler_info()["workers"]) == 2)
        yield address, workers
    finally:
        for proc in reversed(procs):
            _stop(proc)


def test_batch_survives_a_worker_killed_mid_task(
    cluster: tuple[str, dict[int, subprocess.Popen[bytes]]], tmp_path: Path
) -> None:
    address, workers = cluster
    folder = tmp_path / "logs"
    folder.mkdir()
    names = ["experiment1", "experiment2", "bias_joint1", "partial_joint1", "total_joint1",
             "experiment1_nofault"]  # fmt: skip
    for n in names:
        shutil.copy(SAMPLES / f"{n}.mcap", folder / f"{n}.mcap")
        shutil.copy(SAMPLES / f"{n}.truth.json", folder / f"{n}.truth.json")
    out = tmp_path / "out"
    result: list[int] = []
    batch = threading.Thread(
        target=lambda: result.append(
            main(["batch", str(folder), "--out", str(out), "--scheduler", address, "-q"])
        )
    )
    with _distributed().Client(address, timeout="30s") as client:
        by_pid = {pid: a for a, pid in client.run(os.getpid).items()}
        assert set(by_pid) == set(workers)  # the processes started above, by PID
        victim_pid = sorted(workers)[0]
        victim = by_pid[victim_pid]
        batch.start()
        held = _wait_for("a task on the victim", lambda: client.processing().get(victim), 300)
        os.kill(victim_pid, signal.SIGKILL)  # mid-task: its log is being analysed
        workers[victim_pid].wait(timeout=30)
        batch.join(timeout=900)
    assert not batch.is_alive() and result == [0]
    doc = json.loads((out / "summary.json").read_text())
    assert doc["totals"]["analysed"] == len(names) and doc["totals"]["failed"] == 0
    survivor = next(a for p, a in by_pid.items() if p != victim_pid)
    records = [json.loads(p.read_text()) for p in (out / "logs").glob(f"*/{RECORD}")]
    assert len(records) == len(names)
    # the log the victim held was analysed again, on the surviving worker
    assert sum(r["worker"] == survivor for r in records) >= 1
    assert {r["status"] for r in records} == {"ok"}
    print(
        f"killed worker {victim} (pid {victim_pid}) while it held {list(held)}; exit {result[0]}; "
        f"records by worker: {sorted((r['name'], r['worker']) for r in records)}"
    )
    for r in records:
        truth = json.loads((folder / f"{r['name']}.truth.json").read_text())
        faulty = {e["joint"] for e in r["events"] if e["level"] == "fault"}
        assert {f["joint"] for f in truth["faults"]} <= faulty, r["name"]


def _slow_or_quick(task: LogTask) -> dict[str, Any]:
    """The task function of the timeout test: a log named ``hang`` never finishes."""
    if task.name == "hang":
        time.sleep(3600)
    return {"log": task.log, "name": task.name, "status": "ok", "events": []}


def test_log_timeout_stops_a_hung_log_and_the_batch_goes_on(tmp_path: Path) -> None:
    import cloudpickle

    from fdi_replay.config import Settings
    from fdi_replay.fleet.engine import open_client, run_tasks

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests/
    out = tmp_path / "out"
    tasks = []
    for name in ("hang", "a", "b"):
        p = tmp_path / f"{name}.mcap"
        p.write_bytes(name.encode() * 10)
        tasks.append(LogTask(log=str(p), path=str(p), name=name, out=str(out), settings=Settings()))
    with open_client(workers=1) as client:  # one worker: the hung log holds the only slot
        # 4 s: the hung log is stopped soon, and a restarted worker still has time to import
        # what the quick logs need on a loaded machine (their clock starts at submission)
        records = run_tasks(client, tasks, log_timeout_s=4.0, fn=_slow_or_quick)
        assert len(client.scheduler_info()["workers"]) == 1  # restarted, not lost
    by_name = {r["name"]: r for r in records}
    assert by_name["hang"]["status"] == "error" and "--log-timeout 4 s" in by_name["hang"]["error"]
    assert by_name["a"]["status"] == by_name["b"]["status"] == "ok"
    cached = json.loads((log_folder(out, "hang") / RECORD).read_text())
    assert cached["status"] == "error" and cached["timed_out"] and cached["key"]
