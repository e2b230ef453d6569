"""Runs of True in a boolean mask, the one rule the readers, detection and the figures share."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["true_runs"]


def true_runs(mask: NDArray[np.bool_]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(starts, stops)``: ``[start, stop)`` of each run of True in the 1-D ``mask``.

    The edges are where a sample differs from the one before it (one comparison of
    the mask with itself shifted, no padded copy of it), plus 0 and N where the mask
    starts or ends True."""
    m = np.asarray(mask, dtype=np.bool_)
    n = m.shape[0]
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    edges = np.flatnonzero(m[1:] != m[:-1]) + 1
    if m[0] or m[-1]:
        none = np.zeros(0, edges.dtype)
        first = np.zeros(1, edges.dtype) if m[0] else none
        edges = np.concatenate((first, edges, np.full(1, n, edges.dtype) if m[-1] else none))
    return edges[0::2].astype(np.int64), edges[1::2].astype(np.int64)
