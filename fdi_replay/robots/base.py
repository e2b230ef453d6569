"""The robot-model interface the residual generators use, and nothing else.

Shapes, for ``N`` samples of an ``n``-joint robot:

* ``q``, ``qd``: ``(N, n)`` joint positions [rad] and velocities [rad/s].
* ``Y_p(q, qd)``: ``(N, n, P)`` with ``p = M(q) q̇ = Y_p θ_p`` (paper Sec. IV).
* ``Y_alpha(q, qd)``: ``(N, n, A)`` with ``α = Y_α θ_α``, α as in (3).
* ``momentum``/``alpha``: ``(N, n)``.

Row ``i`` of the regressors, restricted to its non-zero columns
(:meth:`RobotModel.row_columns`), is what the overparametrized scheme (13)–(15)
gives its own parameter copies θ_p^i, θ_α^i (paper, footnote 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DynamicsModel",
    "Entries",
    "FloatArray",
    "RobotModel",
    "RowColumns",
    "nonzero_columns",
    "packed_regressors",
    "regressors",
]

FloatArray = NDArray[np.float64]
#: entries of an (N, n, C) regressor: their rows and their columns, (M,) each
Entries = tuple[NDArray[np.int64], NDArray[np.int64]]


@dataclass(frozen=True)
class RowColumns:
    """Indices of the non-zero regressor columns of one joint's row.

    ``p`` indexes into θ_p (columns of ``Y_p``), ``alpha`` into θ_α.
    """

    p: tuple[int, ...]
    alpha: tuple[int, ...]


@runtime_checkable
class RobotModel(Protocol):
    """What a residual generator needs from a robot: p, α and their regressors."""

    @property
    def name(self) -> str:
        """Short model name (for reports)."""
        ...

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, in model order; logs are matched to these by name."""
        ...

    @property
    def actuated(self) -> tuple[bool, ...]:
        """Which joints have an actuator (a passive joint has u = u_f, paper Sec. VI)."""
        ...

    @property
    def theta_p_names(self) -> tuple[str, ...]:
        """Names of the momentum parameters θ_p (columns of Y_p)."""
        ...

    @property
    def theta_alpha_names(self) -> tuple[str, ...]:
        """Names of the α parameters θ_α (columns of Y_α)."""
        ...

    def theta_p(self) -> FloatArray:
        """Nominal θ_p, shape (P,)."""
        ...

    def theta_alpha(self) -> FloatArray:
        """Nominal θ_α, shape (A,)."""
        ...

    def Y_p(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Momentum regressor, (N, n, P): p = Y_p(q, q̇) θ_p."""
        ...

    def Y_alpha(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """α regressor, (N, n, A): α = Y_α(q, q̇) θ_α, eq. (3)."""
        ...

    def momentum(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Generalized momentum p = M(q) q̇, (N, n)."""
        ...

    def alpha(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """α(q, q̇) of (3), (N, n): ṗ = u − u_f − α."""
        ...

    def row_columns(self, i: int) -> RowColumns:
        """Non-zero columns of row ``i`` of Y_p and Y_α (overparametrization (13))."""
        ...


@runtime_checkable
class DynamicsModel(RobotModel, Protocol):
    """A robot model that can also be simulated (forward dynamics)."""

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Inertia matrix M(q), (N, n, n)."""
        ...

    def coriolis(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Coriolis and centrifugal vector c(q, q̇) of (1), (N, n)."""
        ...

    def gravity(self, q: FloatArray) -> FloatArray:
        """Gravity vector g(q), (N, n)."""
        ...

    @property
    def viscous(self) -> FloatArray:
        """Viscous friction coefficients F_v, (n,)."""
        ...

    @property
    def coulomb(self) -> FloatArray:
        """Coulomb friction coefficients F_c, (n,)."""
        ...


def nonzero_columns(
    model: RobotModel, i: int, *, samples: int = 64, seed: int = 0, tol: float = 1e-12
) -> RowColumns:
    """Non-zero columns of row ``i`` found numerically over random states.

    A generic fallback for models that do not know their sparsity pattern.
    """
    rng = np.random.default_rng(seed)
    n = len(model.joint_names)
    q = rng.uniform(-np.pi, np.pi, (samples, n))
    qd = rng.uniform(-3.0, 3.0, (samples, n))
    yp = np.abs(model.Y_p(q, qd)[:, i, :]).max(axis=0)
    ya = np.abs(model.Y_alpha(q, qd)[:, i, :]).max(axis=0)
    return RowColumns(
        p=tuple(int(k) for k in np.flatnonzero(yp > tol)),
        alpha=tuple(int(k) for k in np.flatnonzero(ya > tol)),
    )


def packed_regressors(
    model: RobotModel, q: FloatArray, qd: FloatArray, p: Entries, a: Entries
) -> tuple[FloatArray, FloatArray]:
    """``(Y_p[:, rows_p, cols_p], Y_α[:, rows_α, cols_α])``, (N, M) each: the entries
    ``p = (rows_p, cols_p)`` and ``a`` of the regressors (what an observer reads of
    them, in its order), written so by a model that can (a URDF arm's kernel), else
    taken from :func:`regressors`."""
    own = getattr(model, "packed_regressors", None)
    if callable(own):
        Yp, Ya = own(q, qd, p, a)
        return np.asarray(Yp, dtype=np.float64), np.asarray(Ya, dtype=np.float64)
    Yp, Ya = regressors(model, q, qd)
    return _take(Yp, p), _take(Ya, a)


def _take(Y: FloatArray, entries: Entries) -> FloatArray:
    """``Y[:, rows, cols]`` of an (N, n, C) regressor, C-contiguous."""
    rows, cols = entries
    N, _, C = Y.shape
    out: FloatArray = np.ascontiguousarray(Y).reshape(N, -1)[:, rows * C + cols]
    return out


def regressors(model: RobotModel, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(Y_p, Y_α)`` of ``model``: in one pass where the model offers one (a URDF arm's
    kernel shares the kinematics of both), else with two calls."""
    both = getattr(model, "regressors", None)
    if callable(both):
        Yp, Ya = both(q, qd)
        return np.asarray(Yp, dtype=np.float64), np.asarray(Ya, dtype=np.float64)
    return model.Y_p(q, qd), model.Y_alpha(q, qd)
