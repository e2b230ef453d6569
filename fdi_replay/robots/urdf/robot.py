"""The URDF arm as a :class:`~fdi_replay.robots.base.RobotModel`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import ModelError
from fdi_replay.robots.base import Entries, FloatArray, RowColumns
from fdi_replay.robots.urdf.chain import (
    PHI_NAMES,
    Chain,
    inertia_coefficients,
    standard_regressors,
    to_frame,
)
from fdi_replay.robots.urdf.reduce import Reduced, random_states, reduce_columns, row_basis

IntArray = NDArray[np.int64]

#: samples per block where dynamics over a whole log go through the standard regressor
#: or the kinematics of every sample (which for a long log would not fit in memory)
_BLOCK = 1 << 13


def _every(n: int, width: int) -> Entries:
    """The (row, base column) of every entry of an (n, width) regressor, row by row."""
    return np.repeat(np.arange(n), width), np.tile(np.arange(width), n)


def _maps(
    n: int, parents: IntArray, rows: IntArray, std: IntArray, *, alpha: bool
) -> tuple[IntArray, IntArray]:
    """:func:`~fdi_replay.robots.urdf.kernel.entry_maps` of these entries, made once: an
    observer asks for the same entries block after block (on an hour, 1 758 blocks)."""
    key = (n, parents.tobytes(), np.asarray(rows, np.int64).tobytes(),
           np.asarray(std, np.int64).tobytes(), alpha)  # fmt: skip
    hit = _MAPS.get(key)
    if hit is None:
        from fdi_replay.robots.urdf.kernel import entry_maps

        hit = entry_maps(n, parents, rows, std, alpha=alpha)
        for a in hit:
            a.flags.writeable = False
        if len(_MAPS) >= 16:
            _MAPS.pop(next(iter(_MAPS)))
        _MAPS[key] = hit
    return hit


#: entry maps made (see :func:`_maps`), by their entries
_MAPS: dict[tuple[object, ...], tuple[IntArray, IntArray]] = {}


def _in_blocks(fn: Callable[..., FloatArray], *args: FloatArray) -> FloatArray:
    """``fn(*args)`` computed on blocks of at most ``_BLOCK`` samples (rows), written
    into one output array (no list of blocks to concatenate)."""
    N = args[0].shape[0]
    if N <= _BLOCK:
        return fn(*args)
    first = fn(*(x[:_BLOCK] for x in args))
    out = np.empty((N, *first.shape[1:]))
    out[:_BLOCK] = first
    for a in range(_BLOCK, N, _BLOCK):
        out[a : a + _BLOCK] = fn(*(x[a : a + _BLOCK] for x in args))
    return out


@dataclass(frozen=True)
class UrdfRobot:
    """A :class:`~fdi_replay.robots.base.DynamicsModel` of an arm read from a URDF.

    ``joint_names`` are the names used in logs (the URDF names through the
    TOML's ``[log_names]``). θ_p, θ_α are base parameters (module docstring);
    :meth:`Y_p_standard` and :meth:`Y_alpha_standard` give the regressors of the
    standard parameters :meth:`theta_standard`.
    """

    chain: Chain
    label: str
    log_names: tuple[str, ...]
    actuation: tuple[bool, ...]
    fv: FloatArray
    fc: FloatArray
    source: str = ""
    pin_model: Any = field(default=None, compare=False, repr=False)
    _p: Reduced = field(init=False, compare=False, repr=False)
    _a: Reduced = field(init=False, compare=False, repr=False)
    _rows: tuple[RowColumns, ...] = field(init=False, compare=False, repr=False)
    _dropped: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = field(
        init=False, compare=False, repr=False
    )

    def __post_init__(self) -> None:
        n = self.chain.n
        if not (len(self.log_names) == len(self.actuation) == n == self.fv.size == self.fc.size):
            raise ModelError(f"{self.label}: joint names, actuation and friction need {n} entries")
        q, qd = random_states(self.chain, 40 * self.chain.n, 7)
        Yp, Ya = self.Y_p_standard(q, qd), self.Y_alpha_standard(q, qd)
        std = self.theta_standard()
        names = self.standard_names
        object.__setattr__(self, "_p", reduce_columns(Yp, names, std))
        object.__setattr__(self, "_a", reduce_columns(Ya, names, std))
        Yp_b, Ya_b = Yp[:, :, self._p.cols], Ya[:, :, self._a.cols]
        rows, dropped = [], []
        for i in range(n):
            pc, pd = row_basis(Yp_b[:, i, :])
            ac, ad = row_basis(Ya_b[:, i, :])
            rows.append(RowColumns(p=pc, alpha=ac))
            dropped.append(
                (tuple(self._p.names[c] for c in pd), tuple(self._a.names[c] for c in ad))
            )
        object.__setattr__(self, "_rows", tuple(rows))
        object.__setattr__(self, "_dropped", tuple(dropped))

    # --- identity -----------------------------------------------------------------
    @property
    def name(self) -> str:
        """Model name."""
        return self.label

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names as in the log, model order."""
        return self.log_names

    @property
    def urdf_joint_names(self) -> tuple[str, ...]:
        """Joint names as in the URDF, model order."""
        return self.chain.names

    @property
    def actuated(self) -> tuple[bool, ...]:
        """Which joints are driven."""
        return self.actuation

    @property
    def viscous(self) -> FloatArray:
        """F_v, (n,)."""
        return self.fv.copy()

    @property
    def coulomb(self) -> FloatArray:
        """F_c, (n,)."""
        return self.fc.copy()

    # --- standard parametrization ---------------------------------------------------
    @property
    def standard_names(self) -> tuple[str, ...]:
        """``<joint>.<φ name>`` for every link, then ``<joint>.Fv`` and ``<joint>.Fc``."""
        j = self.log_names
        inertial = [f"{jn}.{pn}" for jn in j for pn in PHI_NAMES]
        return (*inertial, *(f"{jn}.Fv" for jn in j), *(f"{jn}.Fc" for jn in j))

    def theta_standard(self) -> FloatArray:
        """Standard parameters: 10 per link, then F_v and F_c per joint."""
        return np.concatenate([self.chain.phi.ravel(), self.fv, self.fc])

    def Y_p_standard(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Y_p of the standard parameters, (N, n, 12n); friction columns zero."""
        return self._standard(q, qd)[0]

    def Y_alpha_standard(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Y_α of the standard parameters, (N, n, 12n)."""
        return self._standard(q, qd)[1]

    def _standard(self, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, FloatArray]:
        q, qd = self._as2(q), self._as2(qd)
        n = self.chain.n
        yp, ya = standard_regressors(self.chain, q, qd)
        N = q.shape[0]
        Yp = np.zeros((N, n, 12 * n))
        Ya = np.zeros((N, n, 12 * n))
        Yp[:, :, : 10 * n] = yp
        Ya[:, :, : 10 * n] = ya
        idx = np.arange(n)
        Ya[:, idx, 10 * n + idx] = qd  # F_v q̇
        Ya[:, idx, 11 * n + idx] = np.sign(qd)  # F_c sign q̇
        return Yp, Ya

    # --- base parametrization (the RobotModel interface) ---------------------------------
    @property
    def theta_p_names(self) -> tuple[str, ...]:
        """Base parameters of Y_p."""
        return self._p.names

    @property
    def theta_alpha_names(self) -> tuple[str, ...]:
        """Base parameters of Y_α."""
        return self._a.names

    def theta_p(self) -> FloatArray:
        """Nominal θ_p (base)."""
        return self._p.theta.copy()

    def theta_alpha(self) -> FloatArray:
        """Nominal θ_α (base)."""
        return self._a.theta.copy()

    @property
    def base_maps(self) -> tuple[FloatArray, FloatArray]:
        """(G_p, G_α) with θ_p = G_p θ_std and θ_α = G_α θ_std."""
        return self._p.G.copy(), self._a.G.copy()

    def Y_p(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """(N, n, P): p = M(q) q̇ = Y_p θ_p (2)."""
        return self._base(q, qd, alpha=False)

    def Y_alpha(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """(N, n, A): α = Y_α θ_α (3)."""
        return self._base(q, qd, alpha=True)

    def regressors(self, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(Y_p, Y_α) in one pass (they share the kinematics)."""
        return self._run(q, qd, want_p=True, want_a=True, dot=False)

    def packed_regressors(
        self, q: FloatArray, qd: FloatArray, p: Entries, a: Entries
    ) -> tuple[FloatArray, FloatArray]:
        """``Y_p[:, rows, cols]`` and ``Y_α[:, rows, cols]`` of the entries ``p`` and ``a``
        (:func:`fdi_replay.robots.base.packed_regressors`), (N, M) each, written so by the
        kernel: the zero entries of the rows are never stored."""
        return self._run(q, qd, want_p=True, want_a=True, dot=False, entries=(p, a))

    def _base(self, q: FloatArray, qd: FloatArray, *, alpha: bool) -> FloatArray:
        return self._run(q, qd, want_p=not alpha, want_a=alpha, dot=False)[1 if alpha else 0]

    def _run(
        self,
        q: FloatArray,
        qd: FloatArray,
        *,
        want_p: bool,
        want_a: bool,
        dot: bool,
        entries: tuple[Entries, Entries] | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Compiled kernel over all samples; ``dot``: contract with the nominal θ;
        ``entries``: only those (rows, base columns) of Y_p and Y_α, (N, M) each."""
        from fdi_replay.robots.urdf.kernel import regressor_kernel

        packed = entries is not None
        q, qd = self._as2(q), self._as2(qd)
        N, n = q.shape
        c = self.chain
        cp = np.asarray(self._p.cols, dtype=np.int64)
        ca = np.asarray(self._a.cols, dtype=np.int64)
        if entries is None:  # every row's every base column, row by row
            entries = (_every(n, cp.size), _every(n, ca.size))
        (rows_p, base_p), (rows_a, base_a) = entries
        width_p, width_a = (n, n) if dot else (rows_p.size, rows_a.size)
        out_p = np.empty((N, width_p) if want_p else (0, 1))
        out_a = np.empty((N, width_a) if want_a else (0, 1))
        parents = np.asarray(c.parents, dtype=np.int64)
        at_p, zero_p = _maps(n, parents, rows_p, cp[base_p], alpha=False)
        at_a, zero_a = _maps(n, parents, rows_a, ca[base_a], alpha=True)
        regressor_kernel(
            np.ascontiguousarray(q), np.ascontiguousarray(qd),
            parents, np.asarray(c.prismatic, dtype=np.bool_),
            c.axes, c.R0, c.p0, c.gravity, cp, ca, self._p.theta, self._a.theta,
            at_p, at_a, zero_p, zero_a, out_p, out_a, want_p, want_a, dot,
        )  # fmt: skip
        if dot or packed:
            return out_p, out_a
        # the whole regressors, (N, n, P) and (N, n, A): the rows were written in order
        return out_p.reshape(-1, n, cp.size), out_a.reshape(-1, n, ca.size)

    def row_columns(self, i: int) -> RowColumns:
        """Base columns row ``i`` depends on and can identify (13)."""
        if not 0 <= i < self.chain.n:
            raise IndexError(f"{self.label} has joints 0..{self.chain.n - 1}, not {i}")
        return self._rows[i]

    @property
    def row_unidentifiable(self) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
        """Per joint, (θ_p, θ_α) base names in its row that the row alone cannot identify."""
        return self._dropped

    # --- dynamics ------------------------------------------------------------------------
    def momentum(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """p = M(q) q̇ = Y_p θ_p, (N, n), without storing Y_p."""
        return self._run(q, qd, want_p=True, want_a=False, dot=True)[0]

    def alpha(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """α of (3): g − ∂T/∂q + F_v q̇ + F_c sign q̇ = Y_α θ_α, (N, n)."""
        return self._run(q, qd, want_p=False, want_a=True, dot=True)[1]

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """M(q), (N, n, n): M_ij = Σ_k K(S_i, S_j)·φ_k over links k below both."""
        return _in_blocks(self._mass_matrix, self._as2(q))

    def _mass_matrix(self, q: FloatArray) -> FloatArray:
        """:meth:`mass_matrix` of one block of samples."""
        N, n = q.shape
        R, p, S, _ = self.chain.kinematics(q, np.zeros_like(q))
        M = np.zeros((N, n, n))
        for k in range(n):
            path = self.chain.path(k)
            Sk = {i: to_frame(R[:, k], p[:, k], S[:, i]) for i in path}
            for a, i in enumerate(path):
                for j in path[a:]:
                    m = inertia_coefficients(Sk[i], Sk[j]) @ self.chain.phi[k]
                    M[:, i, j] += m
                    if i != j:
                        M[:, j, i] += m
        return M

    def _contracted(self, *args: FloatArray) -> FloatArray:
        """``standard_regressors(chain, *args)[1] @ φ``, (N, n), in blocks of samples: the
        standard regressor of an hour-long 7-joint log alone would take about 45 GB."""
        phi = self.chain.phi.ravel()

        def block(*xs: FloatArray) -> FloatArray:
            out: FloatArray = standard_regressors(self.chain, *xs)[1] @ phi
            return out

        return _in_blocks(block, *args)

    def gravity(self, q: FloatArray) -> FloatArray:
        """g(q), (N, n)."""
        q = self._as2(q)
        return self._contracted(q, np.zeros_like(q))

    def coriolis(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """c(q, q̇) = C(q, q̇) q̇ of (1), (N, n)."""
        q, qd = self._as2(q), self._as2(qd)
        out: FloatArray = self._contracted(q, qd, np.zeros_like(q)) - self.gravity(q)
        return out

    def inverse_dynamics(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        """τ = M q̈ + c + g + F_v q̇ + F_c sign q̇, (N, n)."""
        q, qd, qdd = self._as2(q), self._as2(qd), self._as2(qdd)
        out: FloatArray = self._contracted(q, qd, qdd) + self.fv * qd + self.fc * np.sign(qd)
        return out

    def _as2(self, x: FloatArray) -> FloatArray:
        a = np.asarray(x, dtype=np.float64)
        a = a.reshape(1, -1) if a.ndim == 1 else a
        if a.ndim != 2 or a.shape[1] != self.chain.n:
            raise ModelError(
                f"{self.label}: expected states with {self.chain.n} joints, got shape {a.shape}"
            )
        return a
