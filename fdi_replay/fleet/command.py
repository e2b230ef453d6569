"""``fdi-replay batch LOG_OR_DIR... [--out DIR] [--workers N | --scheduler ADDRESS] [options]``.

Takes every option of the single-log command (they are defined once, in
:mod:`fdi_replay.analyze`) and applies them to each log. Exit codes: 0 every log
analysed; 1 some log could not be analysed (it is listed in the summary with its
error); 3 with ``--fail-on-fault`` when every log was analysed and a fault was
detected in at least one; 2 bad options; 130 interrupted.
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
import textwrap
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from fdi_replay import __version__
from fdi_replay.config import Settings
from fdi_replay.errors import UsageError
from fdi_replay.fleet.discover import find_logs, log_names, safe_resolve
from fdi_replay.fleet.perlog import LogRule, apply_overrides, load_batch_config, log_overrides
from fdi_replay.fleet.worker import LogTask

__all__ = [
    "DEFAULT_LOG_TIMEOUT_S",
    "EXIT_FAILED",
    "EXIT_FAULT",
    "add_arguments",
    "exit_code",
    "make_tasks",
    "run",
    "settings_key",
]

#: some logs could not be analysed
EXIT_FAILED = 1
#: ``--fail-on-fault`` and a fault was detected (same code as the single-log command)
EXIT_FAULT = 3
#: default ``--log-timeout``: generous (a 1 kHz log of hours takes minutes)
DEFAULT_LOG_TIMEOUT_S = 3600.0

_EXPORT_SUFFIXES = (".csv", ".parquet", ".mcap")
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
    from fdi_replay import analyze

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


def _export_suffix(value: str | None) -> str | None:
    if not value:
        return None
    suffix = Path(value).suffix.lower() or "." + value.lower().lstrip(".")
    if suffix not in _EXPORT_SUFFIXES:
        raise UsageError(
            f"--export {value}: unknown format; use a name ending in {', '.join(_EXPORT_SUFFIXES)}"
        )
    return suffix


def _formats(settings: Settings) -> tuple[str, ...]:
    formats = list(settings.formats)
    if settings.report and "html" not in formats:
        formats.insert(0, "html")
    return tuple(formats) or ("html",)


def make_tasks(
    inputs: list[str],
    settings: Settings,
    *,
    rerun: bool = False,
    retry_failed: bool = False,
    command: str = "",
    rules: Sequence[LogRule] = (),
    locked: frozenset[str] = frozenset(),
) -> list[LogTask]:
    """The batch's logs as worker tasks (discovery, names, settings and cache-key parts).

    Each log's settings are ``settings`` plus its own (:mod:`fdi_replay.fleet.perlog`:
    matching ``rules`` and a ``<stem>.fdi.toml`` beside it), except the ``locked``
    keys, which were given on the command line.
    """
    out = Path(settings.out).resolve()
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {settings.out}: exists and is not a folder")
    formats = _formats(settings)
    export_suffix = _export_suffix(settings.export)
    logs = find_logs(inputs, exclude=[out / "logs"])
    names = log_names(logs)
    tasks = []
    for p, name in zip(logs, names, strict=True):
        overrides, sources = log_overrides(p, rules)
        own = apply_overrides(settings, overrides, locked)
        robot = own.robot
        if Path(robot).is_file():  # a robot file: the same file for workers in other folders
            robot = str(Path(robot).resolve())
        per_log = dataclasses.replace(
            own,
            robot=robot,
            quiet=True,
            out=str(out),
            report=False,
            formats=(),
            export=None,
            fail_on_fault=False,
        )
        tasks.append(
            LogTask(
                log=str(p),
                path=str(safe_resolve(p)),
                name=name,
                out=str(out),
                settings=per_log,
                formats=formats,
                export_suffix=export_suffix,
                settings_key=settings_key(per_log, formats, export_suffix),
                rerun=rerun,
                retry_failed=retry_failed,
                command=command,
                settings_from=tuple(sources),
            )
        )
    return tasks


def settings_key(
    settings: Settings, formats: tuple[str, ...], export: str | None
) -> dict[str, Any]:
    """The settings part of a log's cache key (what changes its results and files)."""
    key = settings.to_dict()
    for k in ("out", "quiet", "report", "formats", "export", "fail_on_fault"):
        key.pop(k, None)
    key["outputs"] = {"formats": list(formats), "export": export}
    return key


def exit_code(records: list[dict[str, Any]], fail_on_fault: bool) -> int:
    """1 when a log failed; else 3 when ``fail_on_fault`` and a fault was found; else 0."""
    if any(r.get("status") != "ok" for r in records):
        return EXIT_FAILED
    if fail_on_fault and any(r.get("fault_detected") for r in records):
        return EXIT_FAULT
    return 0


def run(args: argparse.Namespace) -> int:
    """Run the batch; write the summary; return the exit code."""
    from fdi_replay.analyze import given_values
    from fdi_replay.config import settings_from
    from fdi_replay.fleet.engine import open_client, require_distributed, run_tasks
    from fdi_replay.fleet.summary import write_summary
    from fdi_replay.progress import Progress

    require_distributed()
    given = dict(vars(args))
    inputs = list(given.pop("log"))
    workers = given.pop("workers", None)
    scheduler = given.pop("scheduler", None)
    rerun = bool(given.pop("rerun", False))
    retry_failed = bool(given.pop("retry_failed", False))
    log_timeout = float(given.pop("log_timeout", DEFAULT_LOG_TIMEOUT_S))
    config_path = given.pop("config", None)
    if not (log_timeout > 0 and log_timeout < float("inf")):
        raise UsageError(f"--log-timeout must be a positive number of seconds, got {log_timeout}")
    if workers is not None and scheduler:
        raise UsageError(
            "--workers sizes the local cluster; with --scheduler the cluster's own workers run "
            "the batch (drop one of them)"
        )
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be at least 1, got {workers}")
    explicit = given_values(argparse.Namespace(**given))
    top, rules = load_batch_config(config_path) if config_path else ({}, [])
    settings = settings_from(top, explicit)
    command = "fdi-replay " + shlex.join(sys.argv[1:]) if sys.argv[1:] else ""
    tasks = make_tasks(
        inputs,
        settings,
        rerun=rerun,
        retry_failed=retry_failed,
        command=command,
        rules=rules,
        locked=frozenset(explicit),
    )
    out = Path(tasks[0].out)
    t0 = time.monotonic()
    with open_client(workers, scheduler) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        total = len(tasks)
        with Progress(total, f"batch 0/{total} logs", quiet=settings.quiet) as bar:

            def on_done(_rec: dict[str, Any]) -> None:
                bar.label = f"batch {int(bar.done) + 1}/{total} logs"
                bar.update()

            records = run_tasks(client, tasks, on_done, log_timeout_s=log_timeout)
    primary = "adapt-detect" if "adapt-detect" in settings.scheme else settings.scheme[0]
    meta = {
        "version": __version__,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": command,
        "scheduler": scheduler or "local",
        "workers": n_workers,
        "elapsed_s": time.monotonic() - t0,
        "schemes": [primary],
        "settings": settings_key(settings, _formats(settings), _export_suffix(settings.export)),
        "log_timeout_s": log_timeout,
    }
    written = write_summary(records, out, meta)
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
