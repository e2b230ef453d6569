"""The batched classification (all candidates of an event fitted at once) against the
one-candidate-at-a-time reference: the same events, types and fits on sample logs."""

from __future__ import annotations

import functools
import importlib
import math
from pathlib import Path

import numpy as np
import pytest

from fdi_replay.config import Settings
from fdi_replay.detect import assemble, classify
from fdi_replay.detect.classify import lstsq_many
from fdi_replay.detect.filters import median_1d
from fdi_replay.pipeline import analyze_log

#: the module (``fdi_replay.detect.classify`` the attribute is the function)
classify_module = importlib.import_module("fdi_replay.detect.classify")

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def test_lstsq_many_matches_numpy_lstsq_also_rank_deficient() -> None:
    rng = np.random.default_rng(7)
    A = rng.normal(size=(6, 200, 3))
    A[3, :, 2] = 2.0 * A[3, :, 0]  # collinear columns: another solution, the same fit
    A[4] = 0.0  # an all-zero design: coefficients 0, rms of y
    A[5, :, 1] *= 1e-9  # badly scaled but full rank: still solved
    y = rng.normal(size=200)
    coef, rms = lstsq_many(A, y)
    for g in range(A.shape[0]):
        ref = np.linalg.lstsq(A[g], y, rcond=None)[0]
        if g != 3:  # coefficients to about cond(A)·eps: 1e-7 for the badly scaled one
            np.testing.assert_allclose(coef[g], ref, rtol=1e-9 if g != 5 else 1e-6, atol=1e-12)
        else:  # the basic solution: the dependent column's coefficient 0
            assert np.count_nonzero(coef[g]) == 2
        fit_atol = 1e-12 if g != 5 else 1e-6  # both methods are stable to cond(A)·eps
        np.testing.assert_allclose(A[g] @ coef[g], A[g] @ ref, rtol=1e-9, atol=fit_atol)
        e = y - A[g] @ ref
        assert rms[g] == pytest.approx(math.sqrt(float(np.mean(e * e))), rel=1e-12)
    assert rms[4] == pytest.approx(math.sqrt(float(np.mean(y * y))), rel=1e-15)


def test_lstsq_many_on_fewer_samples_than_columns() -> None:
    rng = np.random.default_rng(5)
    A = rng.normal(size=(2, 2, 3))
    y = rng.normal(size=2)
    coef, rms = lstsq_many(A, y)
    for g in range(2):  # an exact fit through the two samples
        np.testing.assert_allclose(A[g] @ coef[g], y, rtol=1e-12, atol=1e-12)
        assert rms[g] == pytest.approx(0.0, abs=1e-12)


def test_lstsq_many_with_one_target_per_design_and_zero_padding() -> None:
    rng = np.random.default_rng(11)
    a, b = rng.normal(size=(2, 150))
    Y = rng.normal(size=(2, 150))
    zero = np.zeros(150)
    A = np.stack([np.column_stack([a, zero, zero]), np.column_stack([a, b, zero])])
    coef, rms = lstsq_many(A, Y)
    # a zero column pads a smaller design: its coefficient is 0, the rest is that fit
    one = np.linalg.lstsq(a[:, None], Y[0], rcond=None)[0]
    two = np.linalg.lstsq(np.column_stack([a, b]), Y[1], rcond=None)[0]
    np.testing.assert_allclose(coef[0], [one[0], 0.0, 0.0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(coef[1], [*two, 0.0], rtol=1e-12, atol=1e-14)
    e = Y[1] - np.column_stack([a, b]) @ two
    assert rms[1] == pytest.approx(math.sqrt(float(np.mean(e * e))), rel=1e-12)


def test_quantiles_and_median_are_numpys_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    q = np.linspace(0.05, 0.95, 19)
    for n in [*range(1, 60), 999, 1000]:
        for x in (
            np.abs(rng.normal(size=n)) * 10.0 ** rng.uniform(-6, 3),
            np.round(rng.uniform(0, 2, size=n), 1),  # ties
            np.full(n, 0.37),
        ):
            assert np.array_equal(classify_module._quantiles(x, q), np.quantile(x, q)), n
            assert median_1d(x) == float(np.median(x)), n


def _events(log: Path, monkeypatch: pytest.MonkeyPatch, method: str) -> list[tuple]:
    with monkeypatch.context() as m:
        m.setattr(assemble, "classify", functools.partial(classify, method=method))
        result = analyze_log(log, Settings(scheme=("nominal", "adaptive", "adapt-detect")))
    return [
        (e.scheme, e.joint, e.start_s, e.end_s, e.level, e.kind, dict(e.fit))
        for o in result.outcomes
        for e in o.detection.events
    ]


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["saturation_joint1", "experiment1", "intermittent", "partial_joint1"]
)
def test_batched_classification_equals_reference(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    batched = _events(SAMPLES / f"{name}.mcap", monkeypatch, "batched")
    reference = _events(SAMPLES / f"{name}.mcap", monkeypatch, "reference")
    assert len(batched) == len(reference) > 0
    for got, want in zip(batched, reference, strict=True):
        assert got[:6] == want[:6]
        assert got[6].keys() == want[6].keys()
        for key, value in want[6].items():
            assert got[6][key] == pytest.approx(value, rel=1e-7, abs=1e-12), key
