"""The progress bar: drawn by the command line on a terminal, never by the library.

The pipeline only advances the meters it is handed; ``fdi-replay`` hands it bars on
stderr that draw on a TTY and stay silent with ``--quiet`` or when stderr is a pipe.
"""

from __future__ import annotations

import os
import pty
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import pytest

from fdi_replay.config import Settings
from fdi_replay.pipeline import analyze_log
from fdi_replay.progress import Progress

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
LOG = SAMPLES / "bias_joint1.mcap"


class Recorder(Progress):
    """A meter that remembers its label, total and how far it was advanced."""

    seen: ClassVar[list[Recorder]] = []

    def __init__(self, total: float, label: str) -> None:
        super().__init__(total, label, quiet=True)
        Recorder.seen.append(self)

    def __exit__(self, *exc: object) -> None:
        self.closed = True


def test_the_pipeline_advances_the_meters_it_is_given() -> None:
    Recorder.seen = []
    res = analyze_log(LOG, Settings(scheme=("nominal", "adaptive")), progress=Recorder)
    labels = [m.label for m in Recorder.seen]
    assert labels == ["read", "replay"]
    read, replay = Recorder.seen
    assert read.done == pytest.approx(1.0)  # the whole log was read
    # two schemes over every sample: the replay meter's total, reached exactly
    n = res.signals.n_samples
    assert replay.total == pytest.approx(2.0 * n) and replay.done == pytest.approx(2.0 * n)
    assert all(m.closed for m in Recorder.seen)


def _run_on_terminal(*extra: str) -> str:
    """``fdi-replay LOG`` with stderr on a pseudo-terminal; what the terminal got."""
    leader, follower = pty.openpty()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "fdi_replay", str(LOG), *extra],
            stdout=subprocess.DEVNULL,
            stderr=follower,
            stdin=subprocess.DEVNULL,
        )
        os.close(follower)
        chunks: list[bytes] = []
        while True:
            try:
                data = os.read(leader, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        proc.wait(timeout=120)
    finally:
        os.close(leader)
    return b"".join(chunks).decode("utf-8", "replace")


def test_a_terminal_sees_the_bar_and_quiet_silences_it() -> None:
    shown = _run_on_terminal()
    assert "\rreplay [" in shown and "100.0%" in shown
    assert "\x1b[K" in shown  # the bar is erased when the stage ends
    assert "replay [" not in _run_on_terminal("--quiet")


def test_no_bar_when_stderr_is_not_a_terminal() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "fdi_replay", str(LOG)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert "replay [" not in done.stderr and "\r" not in done.stderr
