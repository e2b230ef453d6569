"""Any serial (or tree-shaped) arm from its URDF, with Pinocchio as the parser.

Pinocchio (``pip install 'fdi-replay[urdf]'``) reads the URDF: joint placements,
axes, merged link inertias and gravity. The regressors are then evaluated here
with NumPy, vectorised over all samples, from the same spatial-vector algebra
Pinocchio uses (its own functions check them in the tests).

Parameters. Link ``k`` has the 10 standard inertial parameters in Pinocchio's
order, about the origin of its joint frame,
``φ_k = (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)``, and joint
``i`` a viscous ``F_v,i`` and a Coulomb ``F_c,i`` coefficient. With ``K(u, w)``
the coefficients of the bilinear form ``uᵀ 𝕀(φ) w`` (spatial inertia 𝕀), joint
axes ``S_i``, body twists ``v_k`` and the gravity acceleration ``a_g`` (all moved
into link ``k``'s frame), row ``i`` of the regressors has, for each link ``k`` in
the subtree of joint ``i``::

    Y_p[i, φ_k] = K(S_i, v_k)                             p = M q̇     (2)
    Y_α[i, φ_k] = K(S_i, a_g) − K(v_i × S_i, v_k)         α of (3)

The second term is ∂T/∂q_i = ½ q̇ᵀ ∂M/∂q_i q̇ = (Cᵀq̇)_i, T the kinetic energy,
i.e. Pinocchio's regressor at (q, q̇, 0) minus the Ṁq̇ term; Y_α also carries
``q̇_i`` and ``sign q̇_i`` in the friction columns of joint ``i`` (zero in Y_p).

Identifiability. Many standard parameters do not show in the dynamics at all or
only in fixed combinations. θ_p and θ_α are therefore the *base* parameters of
Y_p and of Y_α (each reduced on its own): scanning the standard columns in order
over random states, a column is kept when it is not a linear combination of
those kept before it, and a dropped column's value is added to the kept ones
with its exact combination coefficients, so ``Y_p θ_p = M q̇`` and ``Y_α θ_α = α``
still hold exactly. A base entry keeps the name of its standard column with a
``+`` when something was folded into it (e.g. ``"panda_joint2.Izz+"``).
Standard parameters that are not identifiable are thus dropped from every row
(folded into identifiable ones). For adapt-and-detect (13)–(15), row ``i`` then
takes the base columns that are non-zero over random states. Should a row still
have base columns it cannot tell apart (linearly dependent within that row
alone; none on the Panda), they stay in the row, because dropping one would
change the row's nominal torque with no copy left to carry it; they are listed
in :attr:`UrdfRobot.row_unidentifiable`. See :func:`load_urdf` for the TOML beside a URDF.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.metadata
import math
import os
import sys
import tempfile
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from fdi_replay.errors import ConfigError, ModelError
from fdi_replay.robots.base import FloatArray, RowColumns

__all__ = [
    "INSTALL_HINT",
    "PANDA_ARM",
    "PHI_NAMES",
    "Chain",
    "UrdfRobot",
    "load_urdf",
    "panda_arm",
    "panda_urdf",
    "require_pinocchio",
]

INSTALL_HINT = "pip install 'fdi-replay[urdf]'"
#: Pinocchio's order of the standard inertial parameters (about the joint frame origin).
PHI_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
_CHUNK = 16384
_TOML_KEYS = {"name", "joints", "passive", "lock", "log_names", "viscous", "coulomb", "gravity"}


def require_pinocchio() -> ModuleType:
    """Import Pinocchio or raise :class:`ModelError` saying what to install."""
    try:
        return importlib.import_module("pinocchio")
    except ImportError as err:
        msg = f"URDF robots need Pinocchio, which is not installed: {INSTALL_HINT}"
        raise ModelError(msg) from err


def panda_urdf() -> Path:
    """Path of the Franka Panda URDF shipped by ``example-robot-data``."""
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError as err:
        raise ModelError(f"the Panda URDF comes with example-robot-data: {INSTALL_HINT}") from err
    for f in files:
        if str(f).endswith("panda_description/urdf/panda.urdf"):
            return Path(str(f.locate()))
    raise ModelError("example-robot-data is installed but has no panda_description/urdf/panda.urdf")


# --- spatial-vector algebra, vectorised over the leading axis ----------------------
# A motion vector is (N, 6) = (ω, ν); in world coordinates ν is the velocity of the
# point at the world origin; in a link frame, that of the frame origin.


def _cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def _mcross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Motion cross product a × b = (ω_a × ω_b, ω_a × ν_b + ν_a × ω_b)."""
    wa, na, wb, nb = a[:, :3], a[:, 3:], b[:, :3], b[:, 3:]
    return np.concatenate([_cross3(wa, wb), _cross3(wa, nb) + _cross3(na, wb)], axis=1)


def _to_frame(R: FloatArray, p: FloatArray, m: FloatArray) -> FloatArray:
    """World motion vector → coordinates of the frame at (R, p): (Rᵀω, Rᵀ(ν + ω × p))."""
    w, nu = m[:, :3], m[:, 3:]
    wl = np.einsum("nji,nj->ni", R, w)
    nl = np.einsum("nji,nj->ni", R, nu + _cross3(w, p))
    return np.concatenate([wl, nl], axis=1)


def _K(u: FloatArray, w: FloatArray) -> FloatArray:
    """Coefficients of uᵀ 𝕀(φ) w in φ (PHI_NAMES order), (N, 10); u, w in the link frame.

    uᵀ𝕀w = m ν_u·ν_w + mc·(ν_w × ω_u + ν_u × ω_w) + ω_uᵀ I_o ω_w.
    """
    wu, nu, ww, nw = u[:, :3], u[:, 3:], w[:, :3], w[:, 3:]
    out = np.empty((u.shape[0], 10))
    out[:, 0] = np.einsum("ni,ni->n", nu, nw)
    out[:, 1:4] = _cross3(nw, wu) + _cross3(nu, ww)
    ux, uy, uz = wu[:, 0], wu[:, 1], wu[:, 2]
    vx, vy, vz = ww[:, 0], ww[:, 1], ww[:, 2]
    out[:, 4] = ux * vx
    out[:, 5] = ux * vy + uy * vx
    out[:, 6] = uy * vy
    out[:, 7] = ux * vz + uz * vx
    out[:, 8] = uy * vz + uz * vy
    out[:, 9] = uz * vz
    return out


def _rot(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """Rotation matrices about a unit ``axis`` (3,) by ``angle`` (N,), (N, 3, 3)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    R = np.empty((angle.shape[0], 3, 3))
    R[:, 0, 0] = c + x * x * C
    R[:, 0, 1] = x * y * C - z * s
    R[:, 0, 2] = x * z * C + y * s
    R[:, 1, 0] = y * x * C + z * s
    R[:, 1, 1] = c + y * y * C
    R[:, 1, 2] = y * z * C - x * s
    R[:, 2, 0] = z * x * C - y * s
    R[:, 2, 1] = z * y * C + x * s
    R[:, 2, 2] = c + z * z * C
    return R


@dataclass(frozen=True)
class Chain:
    """Kinematic tree and inertias of ``n`` one-degree-of-freedom joints.

    ``parents[i]`` is the index of joint ``i``'s parent joint (−1: the base);
    parents come before children. ``R0``, ``p0``: placement of joint frame ``i``
    in its parent's frame at ``q_i = 0``; ``axes[i]``: unit axis in frame ``i``;
    ``prismatic[i]``: slides instead of turning; ``phi``: (n, 10) standard
    parameters of the link each joint moves; ``gravity``: (3,) [m/s²] in the base.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    prismatic: tuple[bool, ...]
    axes: FloatArray
    R0: FloatArray
    p0: FloatArray
    phi: FloatArray
    gravity: FloatArray

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.names)

    def path(self, k: int) -> tuple[int, ...]:
        """Joints from the base to ``k`` (inclusive), base first."""
        out: list[int] = []
        while k >= 0:
            out.append(k)
            k = self.parents[k]
        return tuple(reversed(out))

    def kinematics(
        self, q: FloatArray, qd: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """World poses ``R`` (N,n,3,3), ``p`` (N,n,3); axes ``S`` and twists ``v`` (N,n,6)."""
        N, n = q.shape
        R = np.empty((N, n, 3, 3))
        p = np.empty((N, n, 3))
        S = np.empty((N, n, 6))
        v = np.empty((N, n, 6))
        for i in range(n):
            a = self.axes[i]
            par = self.parents[i]
            if par < 0:
                Rp, pp = self.R0[i][None], self.p0[i][None]
            else:
                Rp = R[:, par] @ self.R0[i]
                pp = p[:, par] + R[:, par] @ self.p0[i]
            if self.prismatic[i]:
                R[:, i] = Rp
                p[:, i] = pp + (Rp @ a) * q[:, i, None]
                S[:, i, :3] = 0.0
                S[:, i, 3:] = R[:, i] @ a
            else:
                R[:, i] = Rp @ _rot(a, q[:, i])
                p[:, i] = pp
                w = R[:, i] @ a
                S[:, i, :3] = w
                S[:, i, 3:] = _cross3(p[:, i], w)  # velocity at the world origin
            v[:, i] = S[:, i] * qd[:, i, None]
            if par >= 0:
                v[:, i] += v[:, par]
        return R, p, S, v


def chain_from_pinocchio(model: Any) -> Chain:
    """Extract a :class:`Chain` from a Pinocchio model of 1-DoF joints."""
    names: list[str] = []
    parents: list[int] = []
    prismatic: list[bool] = []
    axes, R0, p0, phi = [], [], [], []
    fixed = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
    for j in range(1, model.njoints):
        jm = model.joints[j]
        short = str(jm.shortname())
        if jm.nv != 1:
            raise ModelError(
                f"joint {model.names[j]} is a {short} with {jm.nv} degrees of freedom; "
                "only revolute, continuous and prismatic joints are supported"
            )
        kind = short.removeprefix("JointModel")
        if kind.startswith(("R", "P")) and kind[1:] in fixed:
            axis = np.array(fixed[kind[1:]])
        elif kind in ("RevoluteUnaligned", "PrismaticUnaligned", "RevoluteUnboundedUnaligned"):
            axis = np.asarray(jm.extract().axis, dtype=np.float64).ravel()
        elif kind.startswith("RUB") and kind[3:] in fixed:
            axis = np.array(fixed[kind[3:]])
        else:
            raise ModelError(f"joint {model.names[j]}: unsupported joint type {short}")
        names.append(str(model.names[j]))
        parents.append(int(model.parents[j]) - 1)
        prismatic.append(kind.startswith("P"))
        axes.append(axis / np.linalg.norm(axis))
        M = model.jointPlacements[j]
        R0.append(np.array(M.rotation, dtype=np.float64))
        p0.append(np.array(M.translation, dtype=np.float64).ravel())
        phi.append(np.array(model.inertias[j].toDynamicParameters(), dtype=np.float64).ravel())
    return Chain(
        names=tuple(names),
        parents=tuple(parents),
        prismatic=tuple(prismatic),
        axes=np.array(axes),
        R0=np.array(R0),
        p0=np.array(p0),
        phi=np.array(phi),
        gravity=np.array(model.gravity.linear, dtype=np.float64).ravel(),
    )


# --- standard regressors ---------------------------------------------------------------


def _blocks(chain: Chain) -> list[tuple[int, int]]:
    """(row i, link k) pairs with k in the subtree of joint i."""
    return [(i, k) for k in range(chain.n) for i in chain.path(k)]


def standard_regressors(
    chain: Chain, q: FloatArray, qd: FloatArray, qdd: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """Y_p (N, n, 10n) and the torque-side regressor (N, n, 10n), standard parameters.

    With ``qdd`` None the second is Y_α without friction (see module docstring);
    otherwise it is the inverse-dynamics regressor Y(q, q̇, q̈) with
    ``τ = M q̈ + c + g = Y φ`` (Pinocchio's joint-torque regressor).
    """
    N, n = q.shape
    R, p, S, v = chain.kinematics(q, qd)
    Yp = np.zeros((N, n, 10 * n))
    Ya = np.zeros((N, n, 10 * n))
    ag_w = np.zeros((N, 6))
    ag_w[:, 3:] = -chain.gravity  # base acceleration −g (gravity as a fictitious lift)
    vxS = [_mcross(v[:, i], S[:, i]) for i in range(n)]  # Ṡ_i = v_i × S_i
    acc: list[FloatArray] = []
    if qdd is not None:
        for k in range(n):
            a = S[:, k] * qdd[:, k, None] + vxS[k] * qd[:, k, None]
            par = chain.parents[k]
            acc.append(a + acc[par] if par >= 0 else a)
    for k in range(n):
        Rk, pk = R[:, k], p[:, k]
        vk = _to_frame(Rk, pk, v[:, k])
        agk = _to_frame(Rk, pk, ag_w)
        cols = slice(10 * k, 10 * k + 10)
        if qdd is not None:
            agk = agk + _to_frame(Rk, pk, acc[k])
        for i in chain.path(k):
            Sik = _to_frame(Rk, pk, S[:, i])
            Yp[:, i, cols] = _K(Sik, vk)
            if qdd is None:
                # (3) α_i = g_i − ∂T/∂q_i, ∂T/∂q_i = (v_i × S_i)ᵀ H_i
                Ya[:, i, cols] = _K(Sik, agk) - _K(_to_frame(Rk, pk, vxS[i]), vk)
            else:
                # RNEA: τ_i = S_iᵀ Σ_k (𝕀_k a_k + v_k ×* 𝕀_k v_k), uᵀ(v×*f) = −(v×u)ᵀf
                vkS = _to_frame(Rk, pk, _mcross(v[:, k], S[:, i]))
                Ya[:, i, cols] = _K(Sik, agk) - _K(vkS, vk)
    return Yp, Ya


def _base_reduction(Y: FloatArray, tol: float = 1e-9) -> tuple[tuple[int, ...], FloatArray]:
    """Kept columns of Y (stacked rows × columns) and the map θ_base = G θ_std.

    Columns are scanned in order; one is kept when it is not zero (up to 1e-10 of
    the largest) and its residual after projection on the kept ones is above
    ``tol`` times its norm. ``G`` (kept, all) holds
    ``θ_b[j] = θ[kept_j] + Σ_d β_jd θ[d]`` with ``Y[:, d] = Σ_j β_jd Y[:, kept_j]``.
    """
    A = Y.reshape(-1, Y.shape[-1])
    scale = np.abs(A).max(axis=0)
    kept: list[int] = []
    Q = np.zeros((A.shape[0], 0))
    floor = 1e-10 * float(scale.max()) if scale.size else 0.0
    for c in range(A.shape[1]):
        if scale[c] <= floor:  # zero up to rounding (e.g. cos(π/2) = 6e-17 in a placement)
            continue
        col = A[:, c] / scale[c]
        res = col - Q @ (Q.T @ col)
        res = res - Q @ (Q.T @ res)
        nr = float(np.linalg.norm(res))
        if nr > tol * float(np.linalg.norm(col)):
            kept.append(c)
            Q = np.concatenate([Q, (res / nr)[:, None]], axis=1)
    G = np.zeros((len(kept), A.shape[1]))
    if kept:
        beta, *_ = np.linalg.lstsq(A[:, kept], A, rcond=None)
        beta[np.abs(beta) < 1e-10] = 0.0  # independent columns: exactly zero
        G[:, :] = beta
        G[:, kept] = np.eye(len(kept))
    return tuple(kept), G


@dataclass(frozen=True)
class _Reduced:
    cols: tuple[int, ...]
    G: FloatArray
    names: tuple[str, ...]
    theta: FloatArray


def _reduce(Y: FloatArray, std_names: Sequence[str], theta_std: FloatArray) -> _Reduced:
    kept, G = _base_reduction(Y)
    names = []
    for j, c in enumerate(kept):
        folded = np.count_nonzero(G[j]) > 1
        names.append(std_names[c] + ("+" if folded else ""))
    return _Reduced(kept, G, tuple(names), G @ theta_std)


def _random_states(chain: Chain, samples: int, seed: int) -> tuple[FloatArray, FloatArray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-math.pi, math.pi, (samples, chain.n))
    qd = rng.uniform(-2.0, 2.0, (samples, chain.n))
    return q, qd


# --- the model -----------------------------------------------------------------------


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
    _p: _Reduced = field(init=False, compare=False, repr=False)
    _a: _Reduced = field(init=False, compare=False, repr=False)
    _rows: tuple[RowColumns, ...] = field(init=False, compare=False, repr=False)
    _dropped: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = field(
        init=False, compare=False, repr=False
    )

    def __post_init__(self) -> None:
        n = self.chain.n
        if not (len(self.log_names) == len(self.actuation) == n == self.fv.size == self.fc.size):
            raise ModelError(f"{self.label}: joint names, actuation and friction need {n} entries")
        q, qd = _random_states(self.chain, 40 * self.chain.n, 7)
        Yp, Ya = self.Y_p_standard(q, qd), self.Y_alpha_standard(q, qd)
        std = self.theta_standard()
        names = self.standard_names
        object.__setattr__(self, "_p", _reduce(Yp, names, std))
        object.__setattr__(self, "_a", _reduce(Ya, names, std))
        Yp_b, Ya_b = Yp[:, :, self._p.cols], Ya[:, :, self._a.cols]
        rows, dropped = [], []
        for i in range(n):
            pc, pd = _row_basis(Yp_b[:, i, :])
            ac, ad = _row_basis(Ya_b[:, i, :])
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

    def _base(self, q: FloatArray, qd: FloatArray, *, alpha: bool) -> FloatArray:
        return self._run(q, qd, want_p=not alpha, want_a=alpha, dot=False)[1 if alpha else 0]

    def _run(
        self, q: FloatArray, qd: FloatArray, *, want_p: bool, want_a: bool, dot: bool
    ) -> tuple[FloatArray, FloatArray]:
        """Compiled kernel over all samples; ``dot``: contract with the nominal θ."""
        from fdi_replay.robots._urdf_kernel import regressor_kernel

        q, qd = self._as2(q), self._as2(qd)
        N, n = q.shape
        c = self.chain
        cp = np.asarray(self._p.cols, dtype=np.int64)
        ca = np.asarray(self._a.cols, dtype=np.int64)
        shape_p = (N, n, 1 if dot else cp.size) if want_p else (0, n, 1)
        shape_a = (N, n, 1 if dot else ca.size) if want_a else (0, n, 1)
        out_p, out_a = np.empty(shape_p), np.empty(shape_a)
        regressor_kernel(
            np.ascontiguousarray(q), np.ascontiguousarray(qd),
            np.asarray(c.parents, dtype=np.int64), np.asarray(c.prismatic, dtype=np.bool_),
            c.axes, c.R0, c.p0, c.gravity, cp, ca, self._p.theta, self._a.theta,
            out_p, out_a, want_p, want_a, dot,
        )  # fmt: skip
        if dot:
            return out_p[:, :, 0], out_a[:, :, 0]
        return out_p, out_a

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
        q = self._as2(q)
        N, n = q.shape
        R, p, S, _ = self.chain.kinematics(q, np.zeros_like(q))
        M = np.zeros((N, n, n))
        for k in range(n):
            path = self.chain.path(k)
            Sk = {i: _to_frame(R[:, k], p[:, k], S[:, i]) for i in path}
            for a, i in enumerate(path):
                for j in path[a:]:
                    m = _K(Sk[i], Sk[j]) @ self.chain.phi[k]
                    M[:, i, j] += m
                    if i != j:
                        M[:, j, i] += m
        return M

    def gravity(self, q: FloatArray) -> FloatArray:
        """g(q), (N, n)."""
        q = self._as2(q)
        _, ya = standard_regressors(self.chain, q, np.zeros_like(q))
        out: FloatArray = ya @ self.chain.phi.ravel()
        return out

    def coriolis(self, q: FloatArray, qd: FloatArray) -> FloatArray:
        """c(q, q̇) = C(q, q̇) q̇ of (1), (N, n)."""
        q, qd = self._as2(q), self._as2(qd)
        _, y = standard_regressors(self.chain, q, qd, np.zeros_like(q))
        out: FloatArray = y @ self.chain.phi.ravel() - self.gravity(q)
        return out

    def inverse_dynamics(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        """τ = M q̈ + c + g + F_v q̇ + F_c sign q̇, (N, n)."""
        q, qd, qdd = self._as2(q), self._as2(qd), self._as2(qdd)
        _, y = standard_regressors(self.chain, q, qd, qdd)
        out: FloatArray = y @ self.chain.phi.ravel() + self.fv * qd + self.fc * np.sign(qd)
        return out

    def _as2(self, x: FloatArray) -> FloatArray:
        a = np.asarray(x, dtype=np.float64)
        a = a.reshape(1, -1) if a.ndim == 1 else a
        if a.ndim != 2 or a.shape[1] != self.chain.n:
            raise ModelError(
                f"{self.label}: expected states with {self.chain.n} joints, got shape {a.shape}"
            )
        return a


def _row_basis(Y: FloatArray, tol: float = 1e-12) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Non-zero columns of one row's regressor (N, P), and those among them that
    depend linearly on earlier ones within this row (unidentifiable from it)."""
    nz = [c for c in range(Y.shape[1]) if np.abs(Y[:, c]).max() > tol]
    kept_local, _ = _base_reduction(Y[:, nz][:, None, :])
    kept = {nz[c] for c in kept_local}
    return tuple(nz), tuple(c for c in nz if c not in kept)


# --- loading -------------------------------------------------------------------------------


PANDA_ARM: dict[str, Any] = {
    "name": "panda",
    "joints": [f"panda_joint{i}" for i in range(1, 8)],
}


def panda_arm() -> UrdfRobot:
    """The Panda of ``example-robot-data``: its 7 arm joints, fingers locked closed."""
    return load_urdf(panda_urdf(), config=PANDA_ARM)


def load_urdf(
    path: str | Path, *, config: str | Path | Mapping[str, Any] | None = None
) -> UrdfRobot:
    """Build a :class:`UrdfRobot` from ``path`` and an optional TOML.

    ``config`` is a TOML path or the same content as a dict; by default the URDF
    path with suffix ``.toml``, when that exists::

        name = "panda"
        joints = ["panda_joint1", ...]  # modelled joints; the others are locked
        passive = []                    # joints without an actuator
        gravity = [0.0, 0.0, -9.81]     # m/s², base frame
        [lock]                          # positions of locked joints (default 0)
        panda_finger_joint1 = 0.0
        [log_names]                     # URDF joint name -> joint name in the log
        panda_joint1 = "joint1"
        [viscous]                       # F_v [N·m·s/rad]; default: URDF <dynamics damping>
        [coulomb]                       # F_c [N·m]; default: URDF <dynamics friction>
    """
    path = Path(path)
    pin = require_pinocchio()
    if not path.is_file():
        raise ModelError(f"{path}: no such URDF file")
    cfg: dict[str, Any] = {}
    if isinstance(config, Mapping):
        cfg_path = Path(f"<config for {path.name}>")
        cfg = dict(config)
        unknown = sorted(set(cfg) - _TOML_KEYS)
        if unknown:
            raise ConfigError(
                f"robot config: unknown key(s) {unknown}; allowed: {sorted(_TOML_KEYS)}"
            )
    else:
        cfg_path = Path(config) if config is not None else path.with_suffix(".toml")
        if config is not None or cfg_path.is_file():
            cfg = _read_toml(cfg_path)
    try:
        with _stderr_captured() as said:
            full = pin.buildModelFromUrdf(str(path))
    except Exception as err:  # Pinocchio raises plain RuntimeError/ValueError
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ModelError(f"{path}: Pinocchio cannot read this URDF: {first}") from err
    complaint = next((ln.strip() for ln in said if "Error:" in ln), "")
    if complaint:  # urdfdom drops what it cannot parse (a NaN mass, say) and carries on
        text = "".join(c if c.isprintable() else " " for c in complaint)[:160]
        raise ModelError(f"{path}: the URDF parser rejected part of it ({text})")
    names = [str(full.names[j]) for j in range(1, full.njoints)]
    where = str(cfg_path)
    wanted = _str_list(where, cfg, "joints", names)
    from fdi_replay import budgets

    try:  # the regressors grow with the cube of the joints: refuse a huge chain up front
        budgets.check("robot-joints", len(wanted), 0, f"{path}: the robot model")
    except budgets.BudgetError as err:
        raise ModelError(str(err)) from None
    _check_inertias(pin, full, path)
    unknown = [j for j in wanted if j not in names]
    if unknown:
        raise ConfigError(f"{where}: joints {unknown} are not in {path.name}; it has {names}")
    lock = _float_map(where, cfg, "lock", names)
    if set(wanted) != set(names):
        q_ref = np.array(pin.neutral(full), dtype=np.float64)
        for locked, val in lock.items():
            jid = full.getJointId(locked)
            if full.nqs[jid] != 1:
                msg = f"{where}: lock.{locked}: only 1-DoF joints can be locked at a value"
                raise ConfigError(msg)
            q_ref[full.idx_qs[jid]] = val
        ids = [full.getJointId(j) for j in names if j not in wanted]
        model = pin.buildReducedModel(full, ids, q_ref)
    else:
        model = full
    if "gravity" in cfg:
        g = cfg["gravity"]
        if not (isinstance(g, list) and len(g) == 3 and all(isinstance(x, int | float) for x in g)):
            raise ConfigError(f"{where}: gravity must be three numbers [m/s²]")
        model.gravity.linear = np.array(g, dtype=np.float64)
    chain = chain_from_pinocchio(model)
    jn = chain.names
    if not jn:
        raise ModelError(f"{path}: the URDF has no movable joints")
    passive = _str_list(where, cfg, "passive", [])
    bad = [j for j in passive if j not in jn]
    if bad:
        raise ConfigError(f"{where}: passive joints {bad} are not modelled joints {list(jn)}")
    log_map = cfg.get("log_names", {})
    if not isinstance(log_map, Mapping) or not all(isinstance(v, str) for v in log_map.values()):
        raise ConfigError(f"{where}: [log_names] maps URDF joint names to log joint names")
    bad = [j for j in log_map if j not in jn]
    if bad:
        raise ConfigError(f"{where}: [log_names] has unknown joints {bad}; joints are {list(jn)}")
    log_names = tuple(str(log_map.get(j, j)) for j in jn)
    if len(set(log_names)) != len(log_names):
        raise ConfigError(f"{where}: [log_names] maps two joints to the same log name")
    fv = np.array([float(v) for v in model.damping], dtype=np.float64)
    fc = np.array([float(v) for v in model.friction], dtype=np.float64)
    for key, arr in (("viscous", fv), ("coulomb", fc)):
        for j, val in _float_map(where, cfg, key, list(jn)).items():
            arr[jn.index(j)] = val
    name = cfg.get("name", path.stem)
    if not isinstance(name, str):
        raise ConfigError(f"{where}: name must be a string")
    robot = UrdfRobot(
        chain=chain,
        label=name,
        log_names=log_names,
        actuation=tuple(j not in passive for j in jn),
        fv=fv,
        fc=fc,
        source=str(path),
        pin_model=model,
    )
    _check_mass_matrix(robot, path)
    return robot


@contextlib.contextmanager
def _stderr_captured() -> Iterator[list[str]]:
    """Collect what C++ code writes to file descriptor 2 (urdfdom prints its errors there)."""
    lines: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all
        yield lines
        return
    with tempfile.TemporaryFile() as tmp:
        sys.stderr.flush()
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read(1 << 16).decode("utf-8", errors="replace").splitlines())


def _check_inertias(pin: ModuleType, model: Any, path: Path) -> None:
    """Every link's mass must be finite and >= 0, its inertia finite and not negative."""
    for j in range(1, model.njoints):
        body = model.inertias[j]
        mass = float(body.mass)
        inertia = np.asarray(body.inertia, dtype=np.float64)
        lever = np.asarray(body.lever, dtype=np.float64)
        joint = str(model.names[j])
        if not (math.isfinite(mass) and mass >= 0):
            raise ModelError(f"{path}: the link moved by joint {joint!r} has mass {mass:g} kg")
        if not (np.isfinite(inertia).all() and np.isfinite(lever).all()):
            raise ModelError(
                f"{path}: the link moved by joint {joint!r} has a non-finite inertia or origin"
            )
        if float(np.linalg.eigvalsh(0.5 * (inertia + inertia.T)).min()) < -1e-9 * max(
            1.0, float(np.abs(inertia).max())
        ):
            raise ModelError(
                f"{path}: the link moved by joint {joint!r} has an inertia tensor that is "
                "not positive semi-definite"
            )


def _check_mass_matrix(robot: UrdfRobot, path: Path) -> None:
    """M(q) must be finite and positive definite (as for a TOML robot), at random q."""
    rng = np.random.default_rng(0)
    n = len(robot.joint_names)
    q = np.vstack([np.zeros(n), rng.uniform(-np.pi, np.pi, (7, n))])
    M = robot.mass_matrix(q)
    if not np.isfinite(M).all():
        raise ModelError(f"{path}: the mass matrix M(q) is not finite; check the link masses")
    low = float(np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, 1, 2))).min())
    if low <= 0:
        raise ModelError(
            f"{path}: the mass matrix M(q) is not positive definite (smallest eigenvalue "
            f"{low:.3g}); check the link masses and inertias"
        )


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ConfigError(f"{path}: cannot read robot config: {err.strerror}") from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from err
    except RecursionError:
        raise ConfigError(f"{path}: the TOML is nested too deeply") from None
    except ValueError as err:  # an integer of thousands of digits
        raise ConfigError(f"{path}: a value cannot be read ({str(err).split(';')[0]})") from None
    unknown = sorted(set(data) - _TOML_KEYS)
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {unknown}; allowed: {sorted(_TOML_KEYS)}")
    return data


def _str_list(where: str, cfg: Mapping[str, Any], key: str, default: list[str]) -> list[str]:
    v = cfg.get(key, default)
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise ConfigError(f"{where}: {key} must be a list of joint names")
    return list(v)


def _float_map(where: str, cfg: Mapping[str, Any], key: str, joints: list[str]) -> dict[str, float]:
    v = cfg.get(key, {})
    if not isinstance(v, Mapping):
        raise ConfigError(f"{where}: [{key}] must be a table of joint = number")
    out: dict[str, float] = {}
    for j, x in v.items():
        if j not in joints:
            raise ConfigError(f"{where}: {key}.{j}: unknown joint; joints are {joints}")
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ConfigError(f"{where}: {key}.{j} must be a finite number")
        out[j] = float(x)
    return out
