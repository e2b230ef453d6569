"""The benchmark scripts still run against the current APIs (tiny sizes, no timing checked).

Speed itself is measured by running the scripts in ``benchmarks/`` at full size; this
only guards them against API drift. bench_io also checks that its bulk loader and the
generic decoder give identical arrays (its exit code).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from clirun import run_script

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"

CASES = {
    "bench_observers.py": (["--seconds", "3", "--reference-samples", "300"], None),
    "bench_io.py": (["--minutes", "0.05"], None),
    "bench_urdf.py": (["--seconds", "2"], "pinocchio"),
    "bench_end_to_end.py": (
        ["--only", "10min", "--minutes", "0.1", "--first-run-only", "--repeat", "2"],
        None,
    ),
    "bench_classify.py": (["--repeat", "1", "--sample-logs", "2"], None),
}

#: simulate, decode and analyse (and spawn the command): tens of seconds
SLOW = {"bench_end_to_end.py", "bench_urdf.py", "bench_classify.py"}


@pytest.mark.parametrize(
    "script",
    [
        pytest.param(name, marks=pytest.mark.slow) if name in SLOW else name
        for name in sorted(CASES)
    ],
)
def test_benchmark_script_runs(script: str) -> None:
    args, needs = CASES[script]
    if needs is not None and importlib.util.find_spec(needs) is None:
        pytest.skip(f"{script} needs {needs}")
    # forked from the warm server (clirun): the script's own work, not a new interpreter
    # loading numba again; bench_end_to_end still starts the command in a new one
    proc = run_script(BENCH / script, args, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert proc.stdout.strip()
    if "--repeat" in args and script == "bench_end_to_end.py":
        assert "(whole command, median of 2: " in proc.stdout  # each command run twice
        assert "(mean of before and after: " in proc.stdout  # a short baseline taken again
