"""Imported once by :mod:`clirun`'s fork server: the CLI imported and run once, warm.

One analysis of a bundled sample log with the HTML report loads what every later
child would otherwise load again: numba's cached kernels, matplotlib and its fonts.
A failure here only leaves the server cold (the children then load what they need).
"""

from __future__ import annotations

import contextlib
import io
import tempfile
from pathlib import Path

_SAMPLE = Path(__file__).resolve().parents[1] / "sample_logs" / "bias_joint1.mcap"


def _warm() -> None:
    from fdi_replay.cli import main

    with tempfile.TemporaryDirectory(prefix="clirun-warm-") as out:
        sink = io.StringIO()
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            main([str(_SAMPLE), "--quiet", "--report", "--out", out])
            main(["info", str(_SAMPLE)])


with contextlib.suppress(Exception):
    _warm()
