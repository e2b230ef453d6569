"""Benchmark: event classification, compiled and per-event NumPy against the reference.

Analyses the Pendubot sample logs (and any ``--log`` given) with all three schemes once
(untimed) and records every joint's events the detector classifies; then classifies
all of them again, in the same process: with ``method="reference"`` (one ``lstsq`` per
onset and saturation candidate, one event at a time), with ``method="batched"`` (the
candidates of an event scanned in compiled loops, the rest in NumPy, one event at a
time) and as the pipeline does, all events of a joint in one compiled call
(:func:`fdi_replay.detect.classify_many.classify_many`). Prints the time per event of
each and the ratios. Usage: ``python benchmarks/bench_classify.py [--repeat 3]
[--sample-logs N] [--log LONG.mcap]``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

from fdi_replay.config import Settings
from fdi_replay.detect import assemble, classify
from fdi_replay.detect.classify import Method
from fdi_replay.pipeline import analyze_log

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
LOGS = [
    "experiment1", "experiment2", "bias_joint1", "partial_joint1", "saturation_joint1",
    "total_joint1", "intermittent", "small_bias",
]  # fmt: skip

Batch = tuple[assemble.JointFit, list[assemble.Found]]


def record_events(logs: list[Path]) -> list[Batch]:
    """Every joint's events the detector classifies on ``logs``, with their context."""
    batches: list[Batch] = []
    original = assemble.JointFit.classify_all

    def spy(self: assemble.JointFit, found: Any) -> Any:
        batches.append((self, list(found)))
        return original(self, found)

    assemble.JointFit.classify_all = spy  # type: ignore[method-assign]
    workers = os.environ.get("FDI_REPLAY_WORKERS")
    os.environ["FDI_REPLAY_WORKERS"] = "1"  # classified here, where the spy sees them
    try:
        for log in logs:
            analyze_log(log, Settings(scheme=("nominal", "adaptive", "adapt-detect")))
    finally:
        assemble.JointFit.classify_all = original  # type: ignore[method-assign]
        if workers is None:
            del os.environ["FDI_REPLAY_WORKERS"]
        else:
            os.environ["FDI_REPLAY_WORKERS"] = workers
    return batches


def per_event(batches: list[Batch], method: Method) -> None:
    """Each event with :func:`classify` (``method``), one call per event."""
    for ctx, found in batches:
        for f in found:
            classify(
                ctx.t_s, ctx.r, ctx.u, f.start, f.stop, actuated=ctx.actuated, K=ctx.K,
                window_samples=f.m, lowpass_tau_s=ctx.settings.lowpass_tau_s,
                tail_stop=f.tail if f.tail > f.stop else None, method=method,
            )  # fmt: skip


def compiled(batches: list[Batch]) -> None:
    """Each joint's events in one compiled call, as the pipeline classifies them."""
    for ctx, found in batches:
        ctx.classify_all(found)


def best_of(fn: Any, repeat: int) -> float:
    """Best of ``repeat`` runs of ``fn()``, seconds."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--sample-logs", type=int, default=len(LOGS), metavar="N",
                        help=f"the first N of the {len(LOGS)} sample logs")  # fmt: skip
    parser.add_argument("--log", type=Path, action="append", default=[],
                        help="another log to take events from (e.g. a 10-minute one)")  # fmt: skip
    args = parser.parse_args()
    names = LOGS[: max(args.sample_logs, 0)]
    batches = record_events([SAMPLES / f"{name}.mcap" for name in names] + args.log)
    per_event(batches[:1], "batched")  # compiled kernels loaded before timing
    compiled(batches[:1])
    ref = best_of(lambda: per_event(batches, "reference"), args.repeat)
    bat = best_of(lambda: per_event(batches, "batched"), args.repeat)
    com = best_of(lambda: compiled(batches), args.repeat)
    n = max(sum(len(found) for _, found in batches), 1)
    print(f"{n} events from {len(names) + len(args.log)} logs, all three schemes")
    print(f"reference (one lstsq per candidate, per event): {1e3 * ref / n:8.3f} ms/event")
    print(f"batched (compiled candidate scans, per event):  {1e3 * bat / n:8.3f} ms/event")
    print(f"compiled (all of a joint's events in one call): {1e3 * com / n:8.3f} ms/event")
    print(f"ratio reference / batched:                      {ref / bat:8.2f}x")
    print(f"ratio batched / compiled:                       {bat / com:8.2f}x")


if __name__ == "__main__":
    main()
