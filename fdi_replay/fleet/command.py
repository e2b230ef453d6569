"""A batch of logs: its tasks, their cache keys, the run on Dask and the exit code.

:func:`run_batch` is what ``fdi-replay batch`` (:mod:`fdi_replay.cli.batch`) calls
with the settings every log shares. Exit codes: 0 every log analysed; 1 some log
could not be analysed (it is listed in the summary with its error); 3 with
``--fail-on-fault`` when every log was analysed and a fault was detected in at
least one.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from fdi_replay import __version__
from fdi_replay.config import Settings
from fdi_replay.errors import UsageError
from fdi_replay.fleet.discover import find_logs, log_names, safe_resolve
from fdi_replay.fleet.perlog import LogRule, apply_overrides, log_overrides
from fdi_replay.fleet.worker import LogTask

__all__ = [
    "DEFAULT_LOG_TIMEOUT_S",
    "EXIT_FAILED",
    "EXIT_FAULT",
    "BatchOptions",
    "exit_code",
    "export_suffix",
    "make_tasks",
    "report_formats",
    "run_batch",
    "settings_key",
]

#: some logs could not be analysed
EXIT_FAILED = 1
#: ``--fail-on-fault`` and a fault was detected (same code as the single-log command)
EXIT_FAULT = 3
#: default ``--log-timeout``: generous (a 1 kHz log of hours takes minutes)
DEFAULT_LOG_TIMEOUT_S = 3600.0

_EXPORT_SUFFIXES = (".csv", ".parquet", ".mcap")


def export_suffix(value: str | None) -> str | None:
    """The export format of ``--export FILE`` (its suffix), checked; ``None``: no export."""
    if not value:
        return None
    suffix = Path(value).suffix.lower() or "." + value.lower().lstrip(".")
    if suffix not in _EXPORT_SUFFIXES:
        raise UsageError(
            f"--export {value}: unknown format; use a name ending in {', '.join(_EXPORT_SUFFIXES)}"
        )
    return suffix


def report_formats(settings: Settings) -> tuple[str, ...]:
    """Each log's report formats: those asked for, html first with ``report``; else html."""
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
    formats = report_formats(settings)
    suffix = export_suffix(settings.export)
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
                export_suffix=suffix,
                settings_key=settings_key(per_log, formats, suffix),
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


@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs (not what each log's analysis does: that is the settings)."""

    #: worker processes of a local cluster (``None``: one per CPU)
    workers: int | None = None
    #: address of an existing Dask scheduler instead of a local cluster
    scheduler: str | None = None
    #: analyse every log again, ignoring cached results
    rerun: bool = False
    #: analyse again the logs whose cached result is a failure
    retry_failed: bool = False
    #: time limit for one log [s]
    log_timeout_s: float = DEFAULT_LOG_TIMEOUT_S

    def check(self) -> None:
        """Raise :class:`UsageError` for options that contradict each other or are out of range."""
        t = self.log_timeout_s
        if not (t > 0 and t < float("inf")):
            raise UsageError(f"--log-timeout must be a positive number of seconds, got {t}")
        if self.workers is not None and self.scheduler:
            raise UsageError(
                "--workers sizes the local cluster; with --scheduler the cluster's own workers "
                "run the batch (drop one of them)"
            )
        if self.workers is not None and self.workers < 1:
            raise UsageError(f"--workers must be at least 1, got {self.workers}")


def run_batch(
    inputs: list[str],
    settings: Settings,
    options: BatchOptions,
    *,
    command: str = "",
    rules: Sequence[LogRule] = (),
    locked: frozenset[str] = frozenset(),
    on_start: Callable[[int], None] | None = None,
    on_done: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[list[dict[str, Any]], list[Path]]:
    """Analyse every log on Dask and write the fleet summary; ``(records, files written)``.

    ``on_start(n_logs)`` is called once the logs are found, ``on_done(record)`` as each
    log finishes (for a progress display).
    """
    from fdi_replay.fleet.engine import open_client, require_distributed, run_tasks
    from fdi_replay.fleet.summary import write_summary

    require_distributed()
    options.check()
    tasks = make_tasks(
        inputs,
        settings,
        rerun=options.rerun,
        retry_failed=options.retry_failed,
        command=command,
        rules=rules,
        locked=locked,
    )
    out = Path(tasks[0].out)
    t0 = time.monotonic()
    with open_client(options.workers, options.scheduler) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        if on_start is not None:
            on_start(len(tasks))
        records = run_tasks(client, tasks, on_done, log_timeout_s=options.log_timeout_s)
    primary = "adapt-detect" if "adapt-detect" in settings.scheme else settings.scheme[0]
    meta = {
        "version": __version__,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": command,
        "scheduler": options.scheduler or "local",
        "workers": n_workers,
        "elapsed_s": time.monotonic() - t0,
        "schemes": [primary],
        "settings": settings_key(
            settings, report_formats(settings), export_suffix(settings.export)
        ),
        "log_timeout_s": options.log_timeout_s,
    }
    return records, write_summary(records, out, meta)
