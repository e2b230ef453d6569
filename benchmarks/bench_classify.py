"""Benchmark: event classification, batched candidates against the one-by-one reference.

Analyses the Pendubot sample logs with all three schemes once (untimed) and records
every event window the detector classifies; then classifies all of them again with
``method="reference"`` (one ``lstsq`` per onset and saturation candidate) and with
``method="batched"`` (all candidates of an event as the columns of one array), in
the same process, and prints the time per event of each and their ratio.
Usage: ``python benchmarks/bench_classify.py [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from fdi_replay.config import Settings
from fdi_replay.detect import assemble, classify
from fdi_replay.pipeline import analyze_log

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
LOGS = [
    "experiment1", "experiment2", "bias_joint1", "partial_joint1", "saturation_joint1",
    "total_joint1", "intermittent", "small_bias",
]  # fmt: skip


def record_windows() -> list[tuple[Any, ...]]:
    """Every (args, kwargs) the detector classifies on the sample logs."""
    calls: list[tuple[Any, ...]] = []
    original = assemble.classify

    def spy(*args: Any, **kwargs: Any) -> Any:
        calls.append((args, kwargs))
        return original(*args, **kwargs)

    assemble.classify = spy  # type: ignore[assignment]
    try:
        for name in LOGS:
            analyze_log(
                SAMPLES / f"{name}.mcap", Settings(scheme=("nominal", "adaptive", "adapt-detect"))
            )
    finally:
        assemble.classify = original
    return calls


def time_method(calls: list[tuple[Any, ...]], method: str, repeat: int) -> float:
    """Best of ``repeat`` runs over all windows, seconds."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for args, kwargs in calls:
            classify(*args, **{**kwargs, "method": method})
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    calls = record_windows()
    time_method(calls[:5], "batched", 1)  # compile and warm up
    ref = time_method(calls, "reference", args.repeat)
    bat = time_method(calls, "batched", args.repeat)
    n = max(len(calls), 1)
    print(f"{len(calls)} event windows from {len(LOGS)} sample logs, all three schemes")
    print(f"reference (one lstsq per candidate): {1e3 * ref / n:8.2f} ms/event")
    print(f"batched (candidates as columns):     {1e3 * bat / n:8.2f} ms/event")
    print(f"ratio reference / batched:           {ref / bat:8.2f}x")


if __name__ == "__main__":
    main()
