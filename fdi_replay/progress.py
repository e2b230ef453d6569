"""A minimal progress bar on stderr, shown only on a terminal and not with --quiet."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """``with Progress(total, "replay") as bar: bar.update(k)``.

    Silent when ``quiet`` is set or the stream is not a TTY; redraws at most
    ten times a second so it costs nothing in a hot loop.
    """

    def __init__(
        self, total: float, label: str, *, quiet: bool = False, stream: TextIO | None = None
    ) -> None:
        self.total = max(float(total), 1e-12)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = not quiet and bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = 0.0
        self._t0 = time.monotonic()
        self._last = 0.0

    def update(self, advance: float = 1.0) -> None:
        """Advance by ``advance`` units and redraw when due."""
        self.done += advance
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.1 and self.done < self.total:
            return
        self._last = now
        frac = min(self.done / self.total, 1.0)
        width = 30
        fill = int(frac * width)
        elapsed = now - self._t0
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * fill + "-" * (width - fill)
        self.stream.write(f"\r{self.label} [{bar}] {frac:6.1%} ETA {eta:5.1f}s")
        self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
