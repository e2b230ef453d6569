"""``fdi-replay batch LOG_OR_DIR... [--out DIR] [--workers N | --scheduler ADDRESS] [options]``.

Takes every option of the single-log command (they are defined once, in
:mod:`fdi_replay.cli.analyze`) and applies them to each log
(:func:`fdi_replay.fleet.command.run_batch`). Exit codes: 0 every log analysed;
1 some log could not be analysed (it is listed in the summary with its error); 3
with ``--fail-on-fault`` when every log was analysed and a fault was detected in
at least one; 2 bad options; 130 interrupted.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import textwrap
from pathlib import Path
from typing import Any

from fdi_replay.fleet.command import DEFAULT_LOG_TIMEOUT_S

__all__ = ["add_arguments", "run"]

#: options of the single-log command whose help reads differently for a batch
_HELP = {
    "log": "log files, ROS 2 bag folders, or folders to scan (recursively) for *.mcap, "
    "*.bag, *.db3 and bag folders; a folder with metadata.yaml is one log",
    "out": "folder for the fleet summary (summary.html, .json, logs/joints/events .csv and "
    ".parquet) and, in logs/<name>/, each log's report and cached result (default: reports/)",
    "formats": "each log's report formats, comma separated: html, png, json (default: html)",
    "config": "TOML file with any of these settings for every log, plus [[logs]] tables "
    "(match = GLOB, then settings) for the logs they match; a <stem>.fdi.toml beside a log "
    "adds that log's own; command-line options win (default: none)",
    "export": "also export each log's time series; the suffix of FILE (.csv, .parquet, "
    ".mcap) picks the format, written as logs/<name>/<stem><suffix> (default: no export)",
    "quiet": "no progress bar on stderr and no summary on stdout (default: off)",
    "fail_on_fault": "exit with code 3 when a fault is detected in any log, for CI "
    "(a failed log's code 1 wins) (default: off)",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The single-log command's options, LOG made repeatable, plus the fleet options."""
    from fdi_replay.cli import analyze

    analyze.add_arguments(parser, batch=True)
    parser.description = textwrap.fill(
        "Analyse many logs in parallel on Dask: a local cluster of worker processes, or an "
        "existing cluster with --scheduler. Each log gets its own report; the fleet summary "
        "lists failed logs first, then by severity, with event counts per joint (and rates "
        "from an hour of log on). Rerunning skips logs whose results are up to date, and "
        "logs that failed on the same content, so an interrupted batch resumes.",
        width=79,
    )
    parser.epilog = "\n".join(
        textwrap.fill(para, width=79)
        for para in (
            "exit codes: 0 all logs analysed, 1 some logs failed (listed in the summary), "
            "3 a fault was detected with --fail-on-fault, 2 bad options, 130 interrupted.",
            "Needs the fleet extra: pip install 'fdi-replay[fleet]'. With --scheduler, the "
            "workers must see the logs and --out at the same paths (a shared file system) and "
            "have fdi-replay installed.",
        )
    )
    for action in parser._actions:
        if action.dest == "log":
            action.nargs = "+"
            action.metavar = "LOG_OR_DIR"
        if action.dest in _HELP:
            action.help = _HELP[action.dest]
    fleet = parser.add_argument_group("fleet (Dask)")
    fleet.add_argument(
        "--workers",
        type=int,
        metavar="N",
        default=None,
        help="worker processes of the local Dask cluster, one thread each (default: one per CPU)",
    )
    fleet.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="use an existing Dask cluster, e.g. tcp://host:8786, instead of a local one "
        "(default: start a local cluster)",
    )
    fleet.add_argument(
        "--rerun",
        action="store_true",
        help="analyse every log again, ignoring the results cached under --out "
        "(default: skip logs whose results are up to date)",
    )
    fleet.add_argument(
        "--retry-failed",
        action="store_true",
        help="analyse again the logs that failed before with the same content and settings "
        "(default: their cached failure is reported again)",
    )
    fleet.add_argument(
        "--log-timeout",
        type=float,
        metavar="S",
        default=DEFAULT_LOG_TIMEOUT_S,
        help="time limit for one log in seconds; a log that takes longer is reported as "
        "failed and its worker restarted, so one hung log cannot stall the batch "
        f"(default: {DEFAULT_LOG_TIMEOUT_S:g})",
    )


def run(args: argparse.Namespace) -> int:
    """Run the batch; write the summary; return the exit code."""
    from fdi_replay.cli.analyze import given_values
    from fdi_replay.config import settings_from
    from fdi_replay.fleet.command import BatchOptions, exit_code, run_batch
    from fdi_replay.fleet.engine import require_distributed
    from fdi_replay.fleet.perlog import load_batch_config
    from fdi_replay.progress import Progress

    require_distributed()
    given = dict(vars(args))
    inputs = list(given.pop("log"))
    options = BatchOptions(
        workers=given.pop("workers", None),
        scheduler=given.pop("scheduler", None),
        rerun=bool(given.pop("rerun", False)),
        retry_failed=bool(given.pop("retry_failed", False)),
        log_timeout_s=float(given.pop("log_timeout", DEFAULT_LOG_TIMEOUT_S)),
    )
    config_path = given.pop("config", None)
    options.check()
    explicit = given_values(argparse.Namespace(**given))
    top, rules = load_batch_config(config_path) if config_path else ({}, [])
    settings = settings_from(top, explicit)
    command = "fdi-replay " + shlex.join(sys.argv[1:]) if sys.argv[1:] else ""
    shown: list[tuple[Progress, int]] = []  # the bar, once the logs are counted

    def on_start(total: int) -> None:
        shown.append((Progress(total, f"batch 0/{total} logs", quiet=settings.quiet), total))

    def on_done(_rec: dict[str, Any]) -> None:
        bar, total = shown[0]
        bar.label = f"batch {int(bar.done) + 1}/{total} logs"
        bar.update()

    try:
        records, written = run_batch(
            inputs,
            settings,
            options,
            command=command,
            rules=rules,
            locked=frozenset(explicit),
            on_start=on_start,
            on_done=on_done,
        )
    finally:
        for bar, _ in shown:
            bar.__exit__(None, None, None)  # clears the bar's line
    if not settings.quiet:
        _print_summary(records, written[0])
    return exit_code(records, settings.fail_on_fault)


def _print_summary(records: list[dict[str, Any]], page: Path) -> None:
    from fdi_replay.fleet.summary import totals

    t = totals(records)
    print(
        f"batch: {t['logs']} log(s), {t['analysed']} analysed ({t['up_to_date']} up to date), "
        f"{t['failed']} failed; {t['with_faults']} with faults; {t['hours'] * 60:.2f} min of log"
    )
    for r in records:
        if r.get("status") != "ok":
            err = str(r.get("error") or "failed")
            log = str(r.get("log"))
            print(f"  FAILED {err}" if log in err else f"  FAILED {log}: {err}")
    print(f"summary: {page}")
