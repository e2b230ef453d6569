"""``python -m fdi_replay.identify.dfki [FOLDER] [--json FILE]``: the DFKI Pendubot study.

What it computes is :mod:`fdi_replay.identify.dfki`; this prints its summary and
writes the numbers as JSON when asked.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from fdi_replay.errors import FdiReplayError, LogReadError
from fdi_replay.identify.dfki import UNPERTURBED, find_folder, study, summary_text

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Command-line entry of the study."""
    parser = argparse.ArgumentParser(prog="python -m fdi_replay.identify.dfki")
    parser.add_argument("folder", nargs="?", help="the dfki_pendubot folder")
    parser.add_argument("--json", help="also write the numbers as JSON")
    parser.add_argument("--window", type=float, default=0.2, help="identification window [s]")
    args = parser.parse_args(argv)
    try:
        folder = Path(args.folder) if args.folder else find_folder()
        if folder is None or not (folder / UNPERTURBED).is_file():
            raise LogReadError("no dfki_pendubot folder found; pass its path")
        s = study(folder, window_s=args.window)
    except FdiReplayError as err:
        print(f"fdi-replay: error: {err}", file=sys.stderr)
        return err.exit_code
    print(summary_text(s))
    if args.json:
        from fdi_replay.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(s, indent=2, default=float) + "\n")
    return 0
