"""Runs of True in a mask, against a loop over its samples."""

from __future__ import annotations

import numpy as np
import pytest

from fdi_replay.runs import true_runs


def _loop(mask: list[bool]) -> tuple[list[int], list[int]]:
    starts, stops = [], []
    for k, on in enumerate(mask):
        before = mask[k - 1] if k else False
        if on and not before:
            starts.append(k)
        if before and not on:
            stops.append(k)
    if mask and mask[-1]:
        stops.append(len(mask))
    return starts, stops


@pytest.mark.parametrize(
    "mask",
    [[], [True], [False], [True, False, True], [False, True, True, False], [True] * 5,
     [False] * 5, [True, True, False, False, True]],
)  # fmt: skip
def test_runs_of_small_masks(mask: list[bool]) -> None:
    starts, stops = true_runs(np.array(mask, dtype=bool))
    assert (starts.tolist(), stops.tolist()) == _loop(mask)
    assert starts.dtype == stops.dtype == np.int64
    assert starts.flags.c_contiguous and stops.flags.c_contiguous


@pytest.mark.parametrize("p", [0.01, 0.5, 0.99])
def test_runs_of_random_masks(p: float) -> None:
    rng = np.random.default_rng(int(p * 100))
    for n in (1, 2, 3, 100, 10_001):
        mask = rng.random(n) < p
        starts, stops = true_runs(mask)
        assert (starts.tolist(), stops.tolist()) == _loop(mask.tolist())
