"""Compiled per-sample regressors of a URDF arm (see :mod:`fdi_replay.robots.urdf`).

The same algebra as :func:`fdi_replay.robots.urdf.standard_regressors`, written
as scalar loops and compiled with numba; that NumPy function is the reference
the tests hold this kernel to. For each sample: world poses, joint axes S_i and
twists v_k; then for every link k and joint i on its path to the base

    Y_p[i, φ_k] = K(S_i, v_k)                        (2) p = M q̇
    Y_α[i, φ_k] = K(S_i, a_g) − K(v_i × S_i, v_k)    (3) α = g − ∂T/∂q

with K(u, w) the coefficients of uᵀ𝕀(φ)w, all vectors in link k's frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["entry_maps", "regressor_kernel"]


@njit(cache=True, inline="always")
def _to_frame(R: np.ndarray, p: np.ndarray, m: np.ndarray, out: np.ndarray) -> None:
    # world motion vector (ω, ν at the origin) -> frame (R, p): (Rᵀω, Rᵀ(ν + ω × p))
    wx, wy, wz = m[0], m[1], m[2]
    nx = m[3] + wy * p[2] - wz * p[1]
    ny = m[4] + wz * p[0] - wx * p[2]
    nz = m[5] + wx * p[1] - wy * p[0]
    for a in range(3):
        out[a] = R[0, a] * wx + R[1, a] * wy + R[2, a] * wz
        out[3 + a] = R[0, a] * nx + R[1, a] * ny + R[2, a] * nz


@njit(cache=True, inline="always")
def _coefficients(u: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    # out[0:10] = the coefficients of uᵀ𝕀(φ)w (φ = m, mc, I_o upper triangle)
    ux, uy, uz, nux, nuy, nuz = u[0], u[1], u[2], u[3], u[4], u[5]
    vx, vy, vz, nwx, nwy, nwz = w[0], w[1], w[2], w[3], w[4], w[5]
    out[0] = nux * nwx + nuy * nwy + nuz * nwz
    # mc · (ν_w × ω_u + ν_u × ω_w)
    out[1] = (nwy * uz - nwz * uy) + (nuy * vz - nuz * vy)
    out[2] = (nwz * ux - nwx * uz) + (nuz * vx - nux * vz)
    out[3] = (nwx * uy - nwy * ux) + (nux * vy - nuy * vx)
    out[4] = ux * vx
    out[5] = ux * vy + uy * vx
    out[6] = uy * vy
    out[7] = ux * vz + uz * vx
    out[8] = uy * vz + uz * vy
    out[9] = uz * vz


@njit(cache=True, inline="always")
def _K(u: np.ndarray, w: np.ndarray, sign: float, out: np.ndarray, o: int, c: np.ndarray) -> None:  # noqa: PLR0917
    # out[o:o+10] += sign · coefficients of uᵀ𝕀(φ)w (c: scratch of 10)
    _coefficients(u, w, c)
    for j in range(10):
        out[o + j] += sign * c[j]


@njit(cache=True, nogil=True)
def regressor_kernel(  # noqa: PLR0917
    q: np.ndarray,
    qd: np.ndarray,
    parents: np.ndarray,
    prismatic: np.ndarray,
    axes: np.ndarray,
    R0: np.ndarray,
    p0: np.ndarray,
    gravity: np.ndarray,
    cols_p: np.ndarray,
    cols_a: np.ndarray,
    theta_p: np.ndarray,
    theta_a: np.ndarray,
    at_p: np.ndarray,
    at_a: np.ndarray,
    zero_p: np.ndarray,
    zero_a: np.ndarray,
    out_p: np.ndarray,
    out_a: np.ndarray,
    want_p: bool,
    want_a: bool,
    dot: bool,
) -> None:
    """Fill ``out_p``/``out_a`` (N, ·) for all samples of ``q``, ``qd`` (N, n).

    Columns are of the standard vector (10 per link, then F_v, then F_c per
    joint). With ``dot`` true, ``out_*[s, i] = Σ_c Y_std[s, i, cols_*[c]] θ_*[c]``.
    With ``dot`` false, ``out_*[s, at_*[i, c]] = Y_std[s, i, c]`` where ``at_*[i, c] ≥ 0``
    (every row and base column in order, or only the entries an observer reads; see
    :func:`entry_maps`), each computed entry written where it goes, and the entries
    ``zero_*`` (no link or friction term reaches them) set to 0; the link terms of a
    joint and link whose entries are all unread are not computed.
    """
    N, n = q.shape
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    S = np.empty((n, 6))
    v = np.empty((n, 6))
    vxS = np.empty((n, 6))
    Bp = np.zeros((n, 12 * n))
    Ba = np.zeros((n, 12 * n))
    ag = np.zeros(6)
    ag[3] = -gravity[0]
    ag[4] = -gravity[1]
    ag[5] = -gravity[2]
    vk = np.empty(6)
    agk = np.empty(6)
    Sik = np.empty(6)
    wik = np.empty(6)
    Rp = np.empty((3, 3))
    pp = np.empty(3)
    c1 = np.empty(10)
    c2 = np.empty(10)
    # which (joint, link) blocks of 10 entries are read, and which links at all
    read_p = np.zeros((n, n), dtype=np.bool_)
    read_a = np.zeros((n, n), dtype=np.bool_)
    link_read = np.zeros(n, dtype=np.bool_)
    if not dot:
        for k in range(n):
            i = k
            while i >= 0:
                for c in range(10):
                    read_p[i, k] |= want_p and at_p[i, 10 * k + c] >= 0
                    read_a[i, k] |= want_a and at_a[i, 10 * k + c] >= 0
                link_read[k] |= read_p[i, k] or read_a[i, k]
                i = parents[i]
    for s in range(N):
        # --- kinematics: poses, axes S_i, twists v_i = v_parent + S_i q̇_i
        for i in range(n):
            par = parents[i]
            if par < 0:
                for a in range(3):
                    pp[a] = p0[i, a]
                    for b in range(3):
                        Rp[a, b] = R0[i, a, b]
            else:
                for a in range(3):
                    pp[a] = p[par, a]
                    for b in range(3):
                        pp[a] += R[par, a, b] * p0[i, b]
                        acc = 0.0
                        for c in range(3):
                            acc += R[par, a, c] * R0[i, c, b]
                        Rp[a, b] = acc
            ax, ay, az = axes[i, 0], axes[i, 1], axes[i, 2]
            if prismatic[i]:
                for a in range(3):
                    d = Rp[a, 0] * ax + Rp[a, 1] * ay + Rp[a, 2] * az
                    p[i, a] = pp[a] + d * q[s, i]
                    for b in range(3):
                        R[i, a, b] = Rp[a, b]
                    S[i, a] = 0.0
                    S[i, 3 + a] = d
            else:
                c_, s_ = math.cos(q[s, i]), math.sin(q[s, i])
                C = 1.0 - c_
                r00 = c_ + ax * ax * C
                r01 = ax * ay * C - az * s_
                r02 = ax * az * C + ay * s_
                r10 = ay * ax * C + az * s_
                r11 = c_ + ay * ay * C
                r12 = ay * az * C - ax * s_
                r20 = az * ax * C - ay * s_
                r21 = az * ay * C + ax * s_
                r22 = c_ + az * az * C
                for a in range(3):
                    R[i, a, 0] = Rp[a, 0] * r00 + Rp[a, 1] * r10 + Rp[a, 2] * r20
                    R[i, a, 1] = Rp[a, 0] * r01 + Rp[a, 1] * r11 + Rp[a, 2] * r21
                    R[i, a, 2] = Rp[a, 0] * r02 + Rp[a, 1] * r12 + Rp[a, 2] * r22
                    p[i, a] = pp[a]
                    S[i, a] = Rp[a, 0] * ax + Rp[a, 1] * ay + Rp[a, 2] * az
                # linear part: velocity at the world origin, p × ω
                S[i, 3] = p[i, 1] * S[i, 2] - p[i, 2] * S[i, 1]
                S[i, 4] = p[i, 2] * S[i, 0] - p[i, 0] * S[i, 2]
                S[i, 5] = p[i, 0] * S[i, 1] - p[i, 1] * S[i, 0]
            for a in range(6):
                v[i, a] = S[i, a] * qd[s, i] + (v[par, a] if par >= 0 else 0.0)
            # Ṡ_i = v_i × S_i (motion cross product)
            w0, w1, w2, n0, n1, n2 = v[i, 0], v[i, 1], v[i, 2], v[i, 3], v[i, 4], v[i, 5]
            s0, s1, s2, t0, t1, t2 = S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5]
            vxS[i, 0] = w1 * s2 - w2 * s1
            vxS[i, 1] = w2 * s0 - w0 * s2
            vxS[i, 2] = w0 * s1 - w1 * s0
            vxS[i, 3] = (w1 * t2 - w2 * t1) + (n1 * s2 - n2 * s1)
            vxS[i, 4] = (w2 * t0 - w0 * t2) + (n2 * s0 - n0 * s2)
            vxS[i, 5] = (w0 * t1 - w1 * t0) + (n0 * s1 - n1 * s0)
        if dot:  # --- regressor blocks, contracted with θ
            Bp[:, :] = 0.0
            Ba[:, :] = 0.0
            for k in range(n):
                _to_frame(R[k], p[k], v[k], vk)
                _to_frame(R[k], p[k], ag, agk)
                o = 10 * k
                i = k
                while i >= 0:
                    _to_frame(R[k], p[k], S[i], Sik)
                    if want_p:
                        _K(Sik, vk, 1.0, Bp[i], o, c1)
                    if want_a:
                        _K(Sik, agk, 1.0, Ba[i], o, c1)
                        _to_frame(R[k], p[k], vxS[i], wik)
                        _K(wik, vk, -1.0, Ba[i], o, c1)
                    i = parents[i]
            if want_a:
                for i in range(n):
                    Ba[i, 10 * n + i] = qd[s, i]  # F_v q̇_i
                    x = qd[s, i]
                    Ba[i, 11 * n + i] = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)  # F_c
            for i in range(n):
                if want_p:
                    acc = 0.0
                    for c in range(cols_p.shape[0]):
                        acc += Bp[i, cols_p[c]] * theta_p[c]
                    out_p[s, i] = acc
                if want_a:
                    acc = 0.0
                    for c in range(cols_a.shape[0]):
                        acc += Ba[i, cols_a[c]] * theta_a[c]
                    out_a[s, i] = acc
            continue
        # --- the entries read, each written where it goes (the sums the blocks above
        # make, 0 + K(S_i, v_k) and 0 + K(S_i, a_g) − K(v_i × S_i, v_k), to the bit)
        if want_p:
            for m in range(zero_p.shape[0]):
                out_p[s, zero_p[m]] = 0.0
        if want_a:
            for m in range(zero_a.shape[0]):
                out_a[s, zero_a[m]] = 0.0
        for k in range(n):
            if not link_read[k]:
                continue
            _to_frame(R[k], p[k], v[k], vk)
            _to_frame(R[k], p[k], ag, agk)
            o = 10 * k
            i = k
            while i >= 0:
                if read_p[i, k] or read_a[i, k]:
                    _to_frame(R[k], p[k], S[i], Sik)
                if read_p[i, k]:  # (2) Y_p[i, φ_k] = K(S_i, v_k)
                    _coefficients(Sik, vk, c1)
                    for c in range(10):
                        m = at_p[i, o + c]
                        if m >= 0:
                            out_p[s, m] = 0.0 + c1[c]
                if read_a[i, k]:  # (3) Y_α[i, φ_k] = K(S_i, a_g) − K(v_i × S_i, v_k)
                    _coefficients(Sik, agk, c1)
                    _to_frame(R[k], p[k], vxS[i], wik)
                    _coefficients(wik, vk, c2)
                    for c in range(10):
                        m = at_a[i, o + c]
                        if m >= 0:
                            out_a[s, m] = (0.0 + c1[c]) - c2[c]
                i = parents[i]
        if want_a:
            for i in range(n):
                x = qd[s, i]
                m = at_a[i, 10 * n + i]
                if m >= 0:
                    out_a[s, m] = x  # F_v q̇_i
                m = at_a[i, 11 * n + i]
                if m >= 0:
                    out_a[s, m] = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)  # F_c sign q̇_i


def entry_maps(
    n: int, parents: np.ndarray, rows: np.ndarray, std: np.ndarray, alpha: bool
) -> tuple[np.ndarray, np.ndarray]:
    """``(at, zero)`` for :func:`regressor_kernel`: ``at[i, c]`` the output column of
    standard entry (row i, column c) of Y_p (or Y_α with ``alpha``), −1 where unread or
    never reached; ``zero`` the output columns no term reaches (a link that joint ``i``
    does not carry, another joint's friction). Output column ``m`` is the entry
    (``rows[m]``, ``std[m]``)."""
    at = np.full((n, 12 * n), -1, dtype=np.int64)
    reached = np.zeros((n, 12 * n), dtype=np.bool_)
    for k in range(n):
        i = k
        while i >= 0:
            reached[i, 10 * k : 10 * k + 10] = True
            i = int(parents[i])
    if alpha:
        idx = np.arange(n)
        reached[idx, 10 * n + idx] = True
        reached[idx, 11 * n + idx] = True
    rows = np.asarray(rows, dtype=np.int64)
    std = np.asarray(std, dtype=np.int64)
    flat = rows * 12 * n + std
    if np.unique(flat).size != flat.size:
        raise ValueError("regressor entries must be distinct (row, column) pairs")
    at.reshape(-1)[flat] = np.arange(flat.size)
    zero = np.flatnonzero(~reached.reshape(-1)[flat]).astype(np.int64)
    at.reshape(-1)[flat[zero]] = -1  # never computed: set to 0 instead
    return at, zero
