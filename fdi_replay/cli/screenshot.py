"""``python -m fdi_replay.cli.screenshot PAGE.html OUT.png``: a report as headless Chromium
shows it (what :mod:`fdi_replay.report.browser` drives)."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Screenshot the top of PAGE at the given size."""
    from fdi_replay.report.browser import screenshot

    ap = argparse.ArgumentParser(prog="python -m fdi_replay.cli.screenshot")
    ap.add_argument("page", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=900)
    args = ap.parse_args(argv)
    screenshot(args.page, args.out, width=args.width, height=args.height)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
