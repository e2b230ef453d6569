"""Benchmark: ``fdi-replay batch`` throughput, logs per minute with 1 and 2 Dask workers.

Copies the Pendubot sample logs (MCAP files, ROS 1 bags, ROS 2 bag folders with
mcap storage, each with its truth file) into a temporary folder until there are
``--logs`` of them (default 24), then for 1 and for 2 worker processes:

1. starts a LocalCluster exactly as the command does (untimed);
2. warms every worker up with one untimed log of each format (imports, numba's
   cached JIT, matplotlib's first figure), so the timing is of steady-state work;
3. times the batch (each log analysed and its report written, as the command's
   default ``--format html``; nothing cached) and checks every log succeeded.

Prints both rates, their ratio (target >= 1.6x on a 2-core machine) and the load
average before and after (other processes on the machine disturb the figures).
Usage: ``python benchmarks/bench_fleet.py [--logs 24] [--format html]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from fdi_replay.config import Settings
from fdi_replay.fleet.command import make_tasks
from fdi_replay.fleet.engine import open_client, run_tasks
from fdi_replay.fleet.worker import process_log

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


def sample_logs() -> list[Path]:
    """The Pendubot samples that the default settings read (not the Panda, not zstd bags)."""
    logs = [p for p in sorted(SAMPLES.glob("*.mcap")) if not p.name.startswith("panda")]
    logs += sorted(SAMPLES.glob("*.bag"))
    logs += sorted(p for p in SAMPLES.glob("*_ros2mcap") if p.is_dir())
    return logs


def make_fleet(folder: Path, n: int) -> list[Path]:
    """``n`` logs in ``folder``: copies of the samples, cycling, each with its truth file."""
    src = sample_logs()
    out = []
    for i in range(n):
        s = src[i % len(src)]
        stem = s.name.split(".", maxsplit=1)[0]
        name = f"log{i:03d}_{s.name}"
        target = folder / name
        if s.is_dir():
            shutil.copytree(s, target)
        else:
            shutil.copy(s, target)
        truth = SAMPLES / f"{stem}.truth.json"
        if truth.is_file():
            shutil.copy(truth, folder / f"{name.split('.', maxsplit=1)[0]}.truth.json")
        out.append(target)
    return out


def timed_batch(workers: int, fleet: Path, scratch: Path, formats: tuple[str, ...]) -> float:
    """Seconds for one batch over ``fleet`` on ``workers`` warmed-up processes."""
    settings = Settings(out=str(scratch / f"out{workers}"), quiet=True, formats=formats)
    tasks = make_tasks([str(fleet)], settings)
    with open_client(workers=workers) as client:
        addresses = list(client.scheduler_info()["workers"])
        # one untimed log of each format on every worker: imports, JIT, first figure
        kinds = {p.suffix or "folder": p for p in sample_logs()}
        warm = make_tasks(
            [str(p) for p in kinds.values()],
            Settings(out=str(scratch / "warm"), quiet=True, formats=formats),
            rerun=True,
        )
        warmups = [
            client.submit(process_log, t, workers=[a], allow_other_workers=False, pure=False)
            for a in addresses
            for t in warm
        ]
        for rec in client.gather(warmups):
            assert rec["status"] == "ok", rec["error"]
        t0 = time.perf_counter()
        records = run_tasks(client, tasks)
        elapsed = time.perf_counter() - t0
    failed = [r for r in records if r["status"] != "ok" or r.get("cached")]
    if failed:
        sys.exit(f"benchmark invalid: {failed[0].get('log')}: {failed[0].get('error')}")
    used = {r["worker"] for r in records}
    print(f"  {workers} worker(s): {len(records)} logs in {elapsed:.2f} s "
          f"on {len(used)} worker process(es)")  # fmt: skip
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=24, help="number of logs (default: 24)")
    ap.add_argument("--format", default="html", help="report formats per log (default: html)")
    args = ap.parse_args()
    formats = tuple(f for f in args.format.split(",") if f)
    with tempfile.TemporaryDirectory(prefix="bench_fleet_") as tmp:
        root = Path(tmp)
        fleet = root / "fleet"
        fleet.mkdir()
        logs = make_fleet(fleet, args.logs)
        size = sum(f.stat().st_size for p in logs for f in ([p] if p.is_file() else p.rglob("*")))
        print(f"fleet: {len(logs)} logs ({size / 1e6:.1f} MB), report formats {formats or 'none'}")
        print(f"  load average before: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
        t1 = timed_batch(1, fleet, root, formats)
        t2 = timed_batch(2, fleet, root, formats)
        print(f"  load average after:  {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    r1 = len(logs) / t1 * 60
    r2 = len(logs) / t2 * 60
    print(f"1 worker : {r1:7.1f} logs/min")
    print(f"2 workers: {r2:7.1f} logs/min")
    print(f"ratio    : {r2 / r1:.2f}x (target >= 1.6x)")
    print("(each worker was warmed up with one untimed log per format before timing)")


if __name__ == "__main__":
    main()
