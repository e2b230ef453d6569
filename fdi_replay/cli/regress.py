"""``fdi-replay regress [PATH...] [--format table|json] [--update]``.

Replays each log against its ``X.expected.json`` (:mod:`fdi_replay.regress`);
exit 0 only when every run passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from fdi_replay.cli.options import add_quiet_argument

if TYPE_CHECKING:
    from fdi_replay.regress import RunOutcome

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fdi-replay regress``."""
    parser.add_argument(
        "paths",
        nargs="*",
        default=["sample_logs"],
        metavar="PATH",
        help="folders of logs with *.expected.json, expectation files, or logs "
        "(default: sample_logs)",
    )
    parser.add_argument(
        "--format", choices=("table", "json"), default="table", help="output format on stdout"
    )
    parser.add_argument(
        "--update",
        action="store_true",
        help="write expectations derived from each log's .truth.json (new ones, and "
        "truth-derived ones that changed; never from the tool's output) and show the diff",
    )
    add_quiet_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Run the regression; exit 0 only when every run passes."""
    from fdi_replay.progress import Progress
    from fdi_replay.regress import (
        find_cases,
        load_expectation,
        replay,
        update,
    )

    if args.update:
        sys.stdout.writelines(update(args.paths))
        return 0
    cases = find_cases(args.paths)
    expectations = [load_expectation(p) for p in cases]
    outcomes: list[RunOutcome] = []
    with Progress(len(expectations), "regress", quiet=getattr(args, "quiet", False)) as bar:
        for exp in expectations:
            outcomes.extend(replay(exp, quiet=True))
            bar.update()
    ok = all(o.passed for o in outcomes)
    if args.format == "json":
        print(json.dumps({"passed": ok, "runs": [o.to_dict() for o in outcomes]}, indent=2))
    else:
        print(format_table(outcomes))
    return 0 if ok else 1


def format_table(outcomes: Sequence[RunOutcome]) -> str:
    """A plain-text table: log, scheme, expected vs found, delays, false alarms, verdict."""
    header = ("log", "scheme", "expected", "found", "delays [ms]", "false alarms", "result")
    rows = []
    for o in outcomes:
        delays = ", ".join("—" if d is None else f"{d * 1e3:.0f}" for d in o.delays_s) or "—"
        status = "SKIP" if o.skipped else ("PASS" if o.passed else "FAIL")
        rows.append(
            (o.log, o.scheme, str(o.expected), str(o.found), delays, str(o.false_alarms), status)
        )
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)
    ]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    for o in outcomes:
        lines += [f"  {o.log} [{o.scheme}]: {p}" for p in o.problems]
        if o.skipped:
            lines.append(f"  {o.log} [{o.scheme}]: skipped, {o.skipped}")
    passed = sum(o.passed and not o.skipped for o in outcomes)
    failed = sum(not o.passed for o in outcomes)
    skipped = sum(bool(o.skipped) for o in outcomes)
    lines.append(f"regress: {passed} passed, {failed} failed, {skipped} skipped")
    return "\n".join(lines)
