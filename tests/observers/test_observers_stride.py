"""Strided θ̂ storage keeps memory bounded and stores exactly the every-sample values."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import pytest

from fdi_replay.observers import ObserverSettings, run_observer
from fdi_replay.observers.core import THETA_BUDGET
from fdi_replay.results import ResidualResult
from fdi_replay.robots import pendubot


def _data(N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(4)
    t = np.arange(N) * 1e-3
    w = np.array([1.3, 2.1])
    q = np.sin(w * t[:, None]) * np.array([0.8, 1.5])
    qd = np.cos(w * t[:, None]) * w * np.array([0.8, 1.5])
    u = np.stack([0.1 * np.sin(t) + 0.02 * rng.standard_normal(N), 0.0 * t], axis=1)
    return t, q, qd, u


def _kwargs(scheme: str, backend: str, N: int) -> dict[str, Any]:
    segs = [(0, 1800), (1900, N)]  # a gap: held estimates are strided too
    return dict(scheme=scheme, settings=ObserverSettings(), segments=segs, backend=backend,
                block_size=256)  # fmt: skip


@functools.cache
def _full(scheme: str, backend: str, N: int) -> ResidualResult:
    """The full history (stride 1), once per scheme and backend for every stride below."""
    t, q, qd, u = _data(N)
    return run_observer(pendubot(), t, q, qd, u, theta_stride=1, **_kwargs(scheme, backend, N))


@pytest.mark.parametrize("scheme", ["adaptive", "adapt-detect"])
@pytest.mark.parametrize("stride", [2, 7, 1000])
@pytest.mark.parametrize("backend", ["numba", "reference"])
def test_strided_estimates_are_the_full_history_subsampled(
    scheme: str, stride: int, backend: str
) -> None:
    N = 2500 if backend == "reference" else 5003
    t, q, qd, u = _data(N)
    full = _full(scheme, backend, N)
    part = run_observer(pendubot(), t, q, qd, u, theta_stride=stride, **_kwargs(scheme, backend, N))
    np.testing.assert_array_equal(part.r, full.r)
    assert part.theta_t_s is not None
    np.testing.assert_array_equal(part.theta_t_s, t[::stride])
    for name, values in full.theta.items():
        np.testing.assert_array_equal(part.theta[name], values[::stride])
        held = part.theta_on_samples(name)
        assert held.shape == (N,)
        np.testing.assert_array_equal(held[::stride], values[::stride])


def test_default_stride_fits_the_budget_and_is_one_for_short_logs() -> None:
    from fdi_replay.observers.core import _theta_stride

    t, q, qd, u = _data(3000)
    res = run_observer(pendubot(), t, q, qd, u, scheme="adapt-detect")
    assert res.theta_t_s is None and res.settings["theta_stride"] == 1
    n_hour = 3_600_000
    for P in (len(res.theta), 317):  # the Pendubot's copies; a 7-joint arm's
        s = _theta_stride(None, n_hour, P)
        stored = -(-n_hour // s) * P
        assert stored <= THETA_BUDGET  # within the memory budget ...
        assert s == 1 or -(-n_hour // (s - 1)) * P > THETA_BUDGET  # ... with the least loss


def test_frame_holds_strided_estimates() -> None:
    t, q, qd, u = _data(1000)
    res = run_observer(pendubot(), t, q, qd, u, scheme="adapt-detect", theta_stride=10)
    df = res.to_pandas()
    assert len(df) == 1000
    col = next(c for c in df.columns if c.startswith("theta_"))
    name = next(iter(res.theta))
    np.testing.assert_array_equal(df[col].to_numpy()[::10], res.theta[name])


def test_bad_stride_is_a_usage_error() -> None:
    from fdi_replay.errors import UsageError

    t, q, qd, u = _data(100)
    with pytest.raises(UsageError, match="theta_stride"):
        run_observer(pendubot(), t, q, qd, u, scheme="adaptive", theta_stride=0)
