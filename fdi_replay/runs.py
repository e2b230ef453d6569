"""Runs of True in a boolean mask, the one rule the readers, detection and the figures share."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["true_runs"]


def true_runs(mask: NDArray[np.bool_]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(starts, stops)``: ``[start, stop)`` of each run of True in the 1-D ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return edges[0::2].astype(np.int64), edges[1::2].astype(np.int64)
