"""A URDF arm's kinematic chain and its standard regressors in NumPy (the reference).

See :mod:`fdi_replay.robots.urdf` for the algebra; the compiled kernel
(:mod:`fdi_replay.robots.urdf.kernel`) is held to :func:`standard_regressors`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fdi_replay.errors import ModelError
from fdi_replay.robots.base import FloatArray

#: Pinocchio's order of the standard inertial parameters (about the joint frame origin).
PHI_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


_CHUNK = 16384


def _cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def _mcross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Motion cross product a × b = (ω_a × ω_b, ω_a × ν_b + ν_a × ω_b)."""
    wa, na, wb, nb = a[:, :3], a[:, 3:], b[:, :3], b[:, 3:]
    return np.concatenate([_cross3(wa, wb), _cross3(wa, nb) + _cross3(na, wb)], axis=1)


def to_frame(R: FloatArray, p: FloatArray, m: FloatArray) -> FloatArray:
    """World motion vector → coordinates of the frame at (R, p): (Rᵀω, Rᵀ(ν + ω × p))."""
    w, nu = m[:, :3], m[:, 3:]
    wl = np.einsum("nji,nj->ni", R, w)
    nl = np.einsum("nji,nj->ni", R, nu + _cross3(w, p))
    return np.concatenate([wl, nl], axis=1)


def inertia_coefficients(u: FloatArray, w: FloatArray) -> FloatArray:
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
        vk = to_frame(Rk, pk, v[:, k])
        agk = to_frame(Rk, pk, ag_w)
        cols = slice(10 * k, 10 * k + 10)
        if qdd is not None:
            agk = agk + to_frame(Rk, pk, acc[k])
        for i in chain.path(k):
            Sik = to_frame(Rk, pk, S[:, i])
            Yp[:, i, cols] = inertia_coefficients(Sik, vk)
            if qdd is None:
                # (3) α_i = g_i − ∂T/∂q_i, ∂T/∂q_i = (v_i × S_i)ᵀ H_i
                Ya[:, i, cols] = inertia_coefficients(Sik, agk) - inertia_coefficients(
                    to_frame(Rk, pk, vxS[i]), vk
                )
            else:
                # RNEA: τ_i = S_iᵀ Σ_k (𝕀_k a_k + v_k ×* 𝕀_k v_k), uᵀ(v×*f) = −(v×u)ᵀf
                vkS = to_frame(Rk, pk, _mcross(v[:, k], S[:, i]))
                Ya[:, i, cols] = inertia_coefficients(Sik, agk) - inertia_coefficients(vkS, vk)
    return Yp, Ya
