"""What a Dask worker does with one log: analyse it, write its report, return a small record.

:func:`process_log` runs in a worker process. It streams the log from disk
(workers and client share the file system: the same paths for the logs and
``--out``), writes the single-log report into ``<out>/logs/<name>/`` and the
record ``fleet-record.json`` beside it, and returns that record: events,
data-quality findings, durations. Time series never leave the worker.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fdi_replay import __version__
from fdi_replay.atomic import atomic_write_text, safe_child
from fdi_replay.config import Settings
from fdi_replay.errors import FdiReplayError
from fdi_replay.fleet.cache import cache_key, content_hash

__all__ = [
    "RECORD",
    "LogTask",
    "jsonable",
    "log_folder",
    "process_log",
    "store_record",
    "task_key",
]

#: the per-log record (and cache entry), inside the log's folder
RECORD = "fleet-record.json"
#: record layout version (bump when the record's fields change)
RECORD_VERSION = 1


@dataclass(frozen=True)
class LogTask:
    """One log of a batch, as sent to a worker (small: paths and settings only)."""

    log: str  # the path as the user gave it (shown in the summary)
    path: str  # absolute path (read by the worker)
    name: str  # folder name under <out>/logs
    out: str  # absolute --out
    settings: Settings
    formats: tuple[str, ...] = ("html",)
    export_suffix: str | None = None
    settings_key: dict[str, Any] = field(default_factory=dict)
    rerun: bool = False
    retry_failed: bool = False
    command: str = ""
    settings_from: tuple[str, ...] = ()  # per-log settings files and [[logs]] tables used


def log_folder(out: str | Path, name: str) -> Path:
    """``<out>/logs/<name>``: where one log's report and record live."""
    return safe_child(Path(out) / "logs", name)


def jsonable(obj: Any) -> Any:
    """``obj`` with NumPy scalars/arrays, paths and tuples turned into plain JSON values."""
    return json.loads(json.dumps(obj, default=_default, allow_nan=True))


def _default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, set | frozenset):
        return sorted(obj, key=str)
    return str(obj)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def _key(task: LogTask) -> str:
    from fdi_replay.pipeline import find_truth

    path = Path(task.path)
    truth = find_truth(path, task.settings.truth)
    robot = Path(task.settings.robot)
    return cache_key(
        {
            "record": RECORD_VERSION,
            "version": __version__,
            "log": content_hash(path),
            "truth": content_hash(truth) if truth is not None else None,
            "robot": content_hash(robot) if robot.is_file() else task.settings.robot,
            "settings": task.settings_key,
        }
    )


def _cached(task: LogTask, key: str) -> dict[str, Any] | None:
    record_path = log_folder(task.out, task.name) / RECORD
    try:
        rec = json.loads(record_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("key") != key:
        return None
    if rec.get("status") != "ok":  # a failure on this content: reported again unless retried
        return None if task.retry_failed else rec
    files = rec.get("files", [])
    if not isinstance(files, list) or not all((Path(task.out) / str(f)).is_file() for f in files):
        return None
    return rec


def _one_line(text: str) -> str:
    return " ".join(text.split())


def process_log(task: LogTask) -> dict[str, Any]:
    """Analyse one log (or reuse its up-to-date record); never raises for a bad log."""
    t0 = time.perf_counter()
    base: dict[str, Any] = {
        "log": task.log,
        "path": task.path,
        "name": task.name,
        "version": __version__,
        "record_version": RECORD_VERSION,
        "worker": _worker_name(),
    }
    key: str | None = None
    try:
        if Path(task.path).exists():
            key = _key(task)
            if not task.rerun:
                rec = _cached(task, key)
                if rec is not None:
                    rec.update(base, cached=True)
                    return rec
        rec = _analyse(task)
    except FdiReplayError as err:
        rec = {"status": "error", "error": _one_line(str(err)) or type(err).__name__}
    except OSError as err:
        rec = {"status": "error", "error": _one_line(f"{task.log}: cannot read ({err})")}
    except Exception as err:  # a bug must not stop the batch: report it on this log's line
        rec = {
            "status": "error",
            "error": _one_line(f"{task.log}: internal error ({type(err).__name__}: {err})"),
        }
    rec.update(base, key=key, cached=False, elapsed_s=time.perf_counter() - t0)
    if task.settings_from:
        rec["settings_from"] = list(task.settings_from)
    if key is not None:  # failures too: a rerun reports them again unless --retry-failed
        store_record(task, rec)
    return rec


def store_record(task: LogTask, rec: dict[str, Any]) -> None:
    """Write ``rec`` as the log's cached record (``<out>/logs/<name>/fleet-record.json``)."""
    folder = log_folder(task.out, task.name)
    atomic_write_text(folder / RECORD, json.dumps(rec, indent=1, allow_nan=True) + "\n")


def task_key(task: LogTask) -> str | None:
    """The cache key of ``task`` (None when its log cannot be read)."""
    try:
        return _key(task) if Path(task.path).exists() else None
    except (OSError, FdiReplayError):
        return None


def _analyse(task: LogTask) -> dict[str, Any]:
    from fdi_replay.pipeline import analyze_log
    from fdi_replay.report import export_timeseries, series_options, write_reports
    from fdi_replay.signals import INFO_KINDS

    keep, draw = series_options(task.formats, export=bool(task.export_suffix))
    result = analyze_log(Path(task.path), task.settings, keep_series=keep, draw_html=draw)
    folder = log_folder(task.out, task.name)
    data = result.report_input()
    written: list[Path] = []
    if task.formats:
        written = write_reports(
            data,
            folder,
            task.formats,
            settings_toml=result.settings_toml(),
            command=task.command,
        )
    if task.export_suffix:
        target = safe_child(folder, f"{data.stem}{task.export_suffix}")
        written.append(Path(export_timeseries(data, target)))
    out = Path(task.out)
    files = [p.relative_to(out).as_posix() for p in written]
    report = next((f for f in files if f.endswith(".html")), None)
    report = report or next((f for f in files if f.endswith(".events.json")), None)

    s = result.signals
    n = s.n_samples
    primary = data.primary.scheme if result.outcomes else ""
    quality = [
        {
            "kind": q.kind,
            "message": q.message,
            "count": int(q.count),
            "start_s": q.start_s,
            "end_s": q.end_s,
            "problem": q.kind not in INFO_KINDS,
        }
        for q in s.quality
    ]
    events = []
    for o in result.outcomes:
        for e in o.detection.events:
            d = e.to_dict()
            d["scheme"] = d.get("scheme") or o.scheme
            events.append(d)
    metrics = {o.scheme: o.metrics.summary.to_dict() for o in result.outcomes if o.metrics}
    rec: dict[str, Any] = jsonable(
        {
            "status": "ok",
            "error": None,
            "robot": result.robot,
            "joints": list(s.joint_names),
            "n_samples": n,
            "duration_s": s.duration_s,
            "start_ns": int(s.t_ns[0]) if n else None,
            "quality": quality,
            "quality_problems": sum(1 for q in s.quality if q.kind not in INFO_KINDS),
            "schemes": [o.scheme for o in result.outcomes],
            "primary": primary,
            "events": events,
            "fault_detected": bool(result.fault_detected),
            "metrics": metrics,
            "truth": str(result.truth_path) if result.truth_path is not None else None,
            "files": files,
            "report": report,
        }
    )
    return rec
