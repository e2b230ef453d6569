"""Read budgets: how much one log may make the tool decompress, store, hold and compute.

Every reader checks these budgets *before* it allocates, so a small crafted file
cannot make the tool use gigabytes of memory or disk, or loop for hours. Each
budget is derived from the size of the log on disk (a genuine log's content is
bounded by its bytes) with a floor that every genuine small log fits in:

==============  ===================================  ==========================================
budget          what it bounds                       default
==============  ===================================  ==========================================
decompressed    bytes decompressed from one log      max(64 MiB, 256 × file size)
temp-disk       temporary disk for one log           decompressed, and 256 MiB left free
messages        records/messages in one log          max(2**20, file size / 2)
samples         samples of one signal (also rows     max(2**24, file size)
                of a table, points of ``--rate``)
joints          joint names of one topic; a table    1024
                may have 4 columns per joint + 16
cells           samples × joints of one topic        max(2**25, 8 × file size)
robot-joints    joints of a robot model (URDF)       32
message-bytes   one decompressed message             64 MiB
sqlite-steps    sqlite steps of one query of a       max(2**28, 64 × file size)
                ``.db3`` (a view may never end)
table-footer    the footer of a Parquet file         max(4 MiB, file size / 64)
==============  ===================================  ==========================================

A log over a budget is refused with one line naming the budget and the way to
raise it: ``--budget NAME=N`` (several comma separated or repeated; N may be
``1e9`` or carry a K/M/G suffix) or the environment variable
``FDI_REPLAY_BUDGET`` with the same syntax (read by batch workers too).
"""

from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass

from fdi_replay.errors import LogReadError, UsageError

__all__ = [
    "NAMES",
    "BudgetError",
    "Budgets",
    "Tally",
    "check",
    "configure",
    "for_size",
    "limit",
]

#: budget name -> (unit, what it bounds)
NAMES: dict[str, tuple[str, str]] = {
    "decompressed": ("bytes", "bytes decompressed from one log"),
    "temp-disk": ("bytes", "temporary disk used for one log"),
    "messages": ("records", "records and messages in one log"),
    "samples": ("samples", "samples of one signal"),
    "joints": ("names", "joint names of one topic or columns of a table"),
    "cells": ("values", "samples × joints of one topic"),
    "robot-joints": ("joints", "joints of a robot model"),
    "message-bytes": ("bytes", "one decompressed message"),
    "sqlite-steps": ("steps", "sqlite steps of one query of a .db3 file"),
    "table-footer": ("bytes", "the footer (schema and row groups) of a Parquet file"),
}
ENV = "FDI_REPLAY_BUDGET"
#: free space the temporary folder keeps whatever the budget
TEMP_RESERVE = 1 << 28
_MIB = 1 << 20
_overrides: dict[str, int] = {}


class BudgetError(LogReadError):
    """A log needs more than one of the read budgets allows."""


@dataclass(frozen=True)
class Budgets:
    """The concrete limits for one log of a given size on disk."""

    decompressed: int
    temp_disk: int
    messages: int
    samples: int
    joints: int
    cells: int
    robot_joints: int
    message_bytes: int
    sqlite_steps: int
    table_footer: int

    def get(self, name: str) -> int:
        """The limit called ``name`` (one of :data:`NAMES`)."""
        return int(getattr(self, name.replace("-", "_")))


def _defaults(size: int) -> dict[str, int]:
    size = max(int(size), 0)
    decompressed = max(64 * _MIB, 256 * size)
    return {
        "decompressed": decompressed,
        "temp-disk": decompressed,
        "messages": max(1 << 20, size // 2),
        "samples": max(1 << 24, size),
        "joints": 1024,
        "cells": max(1 << 25, 8 * size),
        "robot-joints": 32,
        "message-bytes": 64 * _MIB,
        "sqlite-steps": max(1 << 28, 64 * size),
        "table-footer": max(4 * _MIB, size // 64),
    }


def for_size(size: int) -> Budgets:
    """The budgets of a log of ``size`` bytes, with the user's overrides applied."""
    vals = _defaults(size)
    vals.update(_env_overrides())
    vals.update(_overrides)
    return Budgets(**{k.replace("-", "_"): v for k, v in vals.items()})


def limit(name: str, size: int) -> int:
    """One budget of a log of ``size`` bytes."""
    return for_size(size).get(name)


def _raise_hint(name: str) -> str:
    return f"raise it with --budget {name}=N (or {ENV}) if the log is genuine"


def check(name: str, need: int, size: int, where: str) -> None:
    """Refuse ``need`` units of budget ``name`` for a log of ``size`` bytes if over the limit."""
    lim = limit(name, size)
    if need > lim:
        unit = NAMES[name][0]
        raise BudgetError(
            f"{where}: needs {need} {unit} ({NAMES[name][1]}), over the {name} budget of "
            f"{lim}; {_raise_hint(name)}"
        )


class Tally:
    """Running totals of one read of one log, checked against its budgets."""

    def __init__(self, size: int, where: str) -> None:
        self.size = max(int(size), 0)
        self.where = where
        self.budgets = for_size(self.size)
        self.used: dict[str, int] = dict.fromkeys(NAMES, 0)

    def take(self, name: str, n: int, where: str | None = None) -> None:
        """Count ``n`` more units of ``name``; refuse before they are allocated if over."""
        total = self.used[name] + max(int(n), 0)
        lim = self.budgets.get(name)
        if total > lim:
            unit = NAMES[name][0]
            raise BudgetError(
                f"{where or self.where}: the log needs more than {lim} {unit} "
                f"({NAMES[name][1]}), its {name} budget; {_raise_hint(name)}"
            )
        self.used[name] = total

    def check(self, name: str, need: int, where: str | None = None) -> None:
        """Refuse ``need`` units of ``name`` at once (not a running total) if over the limit."""
        lim = self.budgets.get(name)
        if need > lim:
            unit = NAMES[name][0]
            raise BudgetError(
                f"{where or self.where}: needs {need} {unit} ({NAMES[name][1]}), over the "
                f"{name} budget of {lim}; {_raise_hint(name)}"
            )

    def reset(self, *names: str) -> None:
        """Start counting ``names`` afresh (a new pass over the same log)."""
        for name in names:
            self.used[name] = 0

    def take_temp(self, n: int, folder: str, where: str | None = None) -> None:
        """Count ``n`` more bytes written to ``folder``; also refuse a nearly full disk."""
        self.take("temp-disk", n, where)
        try:
            free = shutil.disk_usage(folder).free
        except OSError:
            return
        if free < TEMP_RESERVE:
            raise BudgetError(
                f"{where or self.where}: the temporary folder {folder} has only {free} bytes "
                f"free (the temp-disk budget keeps {TEMP_RESERVE} free); set TMPDIR to a "
                "larger disk"
            )


_NUM = re.compile(r"^\s*([0-9]+(?:\.[0-9]*)?(?:[eE][+]?[0-9]{1,2})?)\s*([kKmMgGtT]?)(?:i?B)?\s*$")
_SUFFIX = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def parse(text: str, source: str = "--budget") -> dict[str, int]:
    """``"samples=1e8,decompressed=4G"`` -> ``{"samples": 100000000, ...}``."""
    out: dict[str, int] = {}
    for item in text.split(","):
        if not item.strip():
            continue
        name, sep, value = item.partition("=")
        name = name.strip().lower()
        if not sep or name not in NAMES:
            raise UsageError(
                f"{source}: expected NAME=N with NAME one of {', '.join(NAMES)}, "
                f"got {item.strip()[:40]!r}"
            )
        m = _NUM.match(value)
        if m is None:
            raise UsageError(f"{source}: {name}: expected a count such as 1e9 or 4G")
        n = float(m.group(1)) * _SUFFIX[m.group(2).lower()]
        if not 1 <= n <= 1 << 60:
            raise UsageError(f"{source}: {name}: {value.strip()} is out of range [1, 2**60]")
        out[name] = int(n)
    return out


def _env_overrides() -> dict[str, int]:
    text = os.environ.get(ENV, "")
    return parse(text, ENV) if text.strip() else {}


def configure(values: list[str] | str | None) -> None:
    """Set the overrides given on the command line (``--budget``, possibly repeated)."""
    _overrides.clear()
    if not values:
        return
    for text in [values] if isinstance(values, str) else values:
        _overrides.update(parse(text))
