"""CSV and Parquet tables: one time column and one column per joint signal.

Columns are the "topics" of a table (type ``column``); :func:`fdi_replay.io.load_signals`
maps a time column, position columns and command columns to the robot's joints.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from fdi_replay.budgets import BudgetError
from fdi_replay.errors import LogReadError
from fdi_replay.io.source import BaseReader, Batch, NoteCallback, TopicInfo
from fdi_replay.signals import QualityFinding

if TYPE_CHECKING:
    from fdi_replay.io.choice import SignalOptions
    from fdi_replay.io.streams import RawStreams

__all__ = ["TIME_COLUMNS", "TableReader", "time_to_ns"]

#: time column names tried in this order when none is given (seconds unless named *_ns)
TIME_COLUMNS = ("time", "t", "timestamp", "time_s", "stamp", "time_ns", "timestamp_ns")


def time_to_ns(column: str, values: NDArray[np.float64]) -> NDArray[np.int64]:
    """Time column to int64 ns: ``*_ns`` columns are ns already, others are seconds."""
    v = np.asarray(values, dtype=np.float64)
    if column.endswith("_ns"):
        return np.round(v).astype(np.int64)
    return np.round(v * 1e9).astype(np.int64)


class TableReader(BaseReader):
    """Read a CSV or Parquet table into memory (sizes checked against the budgets first)."""

    def __init__(
        self,
        path: str | Path,
        *,
        kind: str,
        msg_dir: str | Path | None = None,
        strict: bool = False,
    ) -> None:
        super().__init__(path, msg_dir=msg_dir, strict=strict)
        self.format = kind
        self._times: dict[str, NDArray[np.int64]] = {}
        try:
            if kind == "parquet":
                self._check_parquet()
                self.table = pd.read_parquet(self.path)
            else:
                self._check_csv()
                self.table = pd.read_csv(self.path, comment="#", skipinitialspace=True)
        except LogReadError:
            raise
        except RecursionError:
            raise LogReadError(f"{self.path}: the {kind} table is nested too deeply") from None
        except Exception as err:  # pandas and pyarrow raise their own error types
            raise LogReadError(
                f"{self.path}: cannot read the {kind} table ({type(err).__name__}: "
                f"{_clean(str(err).splitlines()[0] if str(err) else '')[:150]})"
            ) from None
        self.table.columns = [str(c).strip() for c in self.table.columns]
        if self.table.shape[0] == 0:
            raise LogReadError(f"{self.path}: the table has no rows")
        self.time_column = next((c for c in TIME_COLUMNS if c in self.table.columns), None)
        lo = hi = None
        if self.time_column is not None:
            t = self.time_ns(self.time_column)
            lo, hi = int(t.min()), int(t.max())
        n = int(self.table.shape[0])
        for c in self.table.columns:
            self._topics[c] = TopicInfo(c, "column", kind, n, lo, hi)

    def _check_columns(self, n: int, where: str) -> None:
        """A table may have 4 columns per joint of the joints budget, and 16 more."""
        lim = 4 * self.tally.budgets.joints + 16
        if n > lim:
            raise BudgetError(
                f"{where}: {n} columns, over the {lim} (4 per joint + 16) that the joints "
                "budget allows; raise it with --budget joints=N (or FDI_REPLAY_BUDGET) if the "
                "log is genuine"
            )

    def _check_parquet(self) -> None:
        """Rows and columns from the footer, before any data is read."""
        import pyarrow.parquet as pq

        size = self.tally.size
        with open(self.path, "rb") as fh:
            if size >= 12:
                fh.seek(size - 8)
                (footer,) = struct.unpack("<i", fh.read(4))
                # the footer (schema, row groups) is parsed whole: a huge one only costs time
                self.tally.check("table-footer", footer, f"{self.path}: Parquet footer")
        meta = pq.read_metadata(self.path)
        where = f"{self.path}: Parquet table"
        self._check_columns(meta.num_columns, where)
        self.tally.check("samples", meta.num_rows, where)
        self.tally.check("cells", meta.num_rows * max(meta.num_columns, 1), where)

    def _check_csv(self) -> None:
        """Columns from the header line (rows are bounded by the file's size)."""
        with open(self.path, "rb") as fh:
            head = b""
            while line := fh.readline(1 << 20):
                if not line.lstrip().startswith(b"#"):
                    head = line
                    break
        self._check_columns(head.count(b",") + 1, f"{self.path}: CSV header")

    def time_ns(self, column: str) -> NDArray[np.int64]:
        """The time column in int64 ns; rows whose time is blank, not a number or out of
        range are dropped from the table (once, with a finding)."""
        if column in self._times:
            return self._times[column]
        raw = self.table[column]
        try:
            v = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64)
        except (TypeError, ValueError):  # cells that are lists or other objects
            raise LogReadError(
                f"{self.path}: time column {_clean(column)!r} holds values that are not "
                "numbers (lists or objects)"
            ) from None
        scale = 1.0 if column.endswith("_ns") else 1e9
        ok = np.isfinite(v) & (np.abs(v * scale) < 9.2e18)
        n_bad = int((~ok).sum())
        if n_bad == v.shape[0]:
            raise LogReadError(
                f"{self.path}: time column {_clean(column)!r} holds no usable times "
                "(blank, not numbers or out of range)"
            )
        if n_bad:
            first = int(np.flatnonzero(~ok)[0])
            self.table = self.table[ok].reset_index(drop=True)
            self._times.clear()
            v = v[ok]
            self.quality.append(
                QualityFinding(
                    "bad_time",
                    f"{self.path.name}: {n_bad} rows with a blank, non-numeric or out-of-range "
                    f"time in {_clean(column)!r} dropped (first at data row {first + 1})",
                    count=n_bad,
                )
            )
            for c in list(self._topics):
                old = self._topics[c]
                self._topics[c] = TopicInfo(
                    old.name, old.msgtype, old.encoding, int(v.shape[0]), old.start_ns, old.end_ns
                )
        t = time_to_ns(column, v)
        self._times[column] = t
        return t

    def batches(self, topics: set[str]) -> Iterator[Batch]:
        """A table has no messages: LogReadError."""
        raise LogReadError(f"{self.path}: a {self.format} table has columns, not messages")
        yield  # pragma: no cover

    def read_streams(
        self,
        options: SignalOptions,
        quality: list[QualityFinding],
        meta: dict[str, object],
        on_note: NoteCallback | None = None,
    ) -> RawStreams:
        """Positions and commands from the table's columns (``quality`` and ``meta`` are
        not added to: the table's own findings are in ``self.quality``)."""
        from fdi_replay.io.streams import table_streams

        return table_streams(self, options)

    def describe_signals(self, options: SignalOptions, notes: list[str]) -> dict[str, object]:
        """The columns and joints an analysis would use."""
        from fdi_replay.io.streams import describe_table_signals

        return describe_table_signals(self, options)


def _clean(text: str) -> str:
    """Text safe for a terminal: control characters escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
