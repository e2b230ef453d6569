"""CSV and Parquet tables: one time column and one column per joint signal.

Columns are the "topics" of a table (type ``column``); :func:`fdi_replay.io.load_signals`
maps a time column, position columns and command columns to the robot's joints.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from fdi_replay.errors import LogReadError
from fdi_replay.io.base import BaseReader, Batch, TopicInfo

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
    """Read a CSV or Parquet table into memory."""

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
        try:
            if kind == "parquet":
                self.table = pd.read_parquet(self.path)
            else:
                self.table = pd.read_csv(self.path, comment="#", skipinitialspace=True)
        except (ValueError, OSError, pd.errors.ParserError, UnicodeDecodeError) as err:
            raise LogReadError(f"{self.path}: cannot read the {kind} table ({err})") from None
        except Exception as err:  # pyarrow raises its own error types
            raise LogReadError(f"{self.path}: cannot read the {kind} table ({err})") from None
        self.table.columns = [str(c).strip() for c in self.table.columns]
        if self.table.shape[0] == 0:
            raise LogReadError(f"{self.path}: the table has no rows")
        self.time_column = next((c for c in TIME_COLUMNS if c in self.table.columns), None)
        lo = hi = None
        if self.time_column is not None:
            t = time_to_ns(self.time_column, self.table[self.time_column].to_numpy())
            lo, hi = int(t.min()), int(t.max())
        n = int(self.table.shape[0])
        for c in self.table.columns:
            self._topics[c] = TopicInfo(c, "column", kind, n, lo, hi)

    def _batches(self, topics: set[str]) -> Iterator[Batch]:
        raise LogReadError(f"{self.path}: a {self.format} table has columns, not messages")
        yield  # pragma: no cover
