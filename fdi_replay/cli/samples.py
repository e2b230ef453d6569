"""``python -m fdi_replay.sim.samples [FOLDER] [NAME...]``: regenerate the bundled sample logs.

Deterministic (see :mod:`fdi_replay.sim.samples`); a full run also writes the
folder's ``MANIFEST.json``. Exit 2 for an unknown sample name.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from fdi_replay.sim.samples import SAMPLES, write_manifest, write_sample

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Regenerate all sample logs (or the named ones) into FOLDER."""
    parser = argparse.ArgumentParser(prog="python -m fdi_replay.sim.samples", description=__doc__)
    parser.add_argument("folder", nargs="?", default="sample_logs")
    parser.add_argument("names", nargs="*", help="only these outputs (default: all)")
    args = parser.parse_args(argv)
    names = args.names or [n for n, _, _ in SAMPLES]
    known = {n for n, _, _ in SAMPLES}
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"unknown sample(s): {', '.join(unknown)}", file=sys.stderr)
        return 2
    for name in names:
        log, truth = write_sample(args.folder, name)
        print(f"{log}  {truth.name}")
    if not args.names:
        print(write_manifest(args.folder))
    return 0
