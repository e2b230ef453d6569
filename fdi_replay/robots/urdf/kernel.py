"""Compiled per-sample regressors of a URDF arm (see :mod:`fdi_replay.robots.urdf`).

The same algebra as :func:`fdi_replay.robots.urdf.standard_regressors`, written
as scalar loops and compiled with numba; that NumPy function is the reference
the tests hold this kernel to. For each sample: world poses, joint axes S_i and
twists v_k; then for every link k and joint i on its path to the base

    Y_p[i, φ_k] = K(S_i, v_k)                        (2) p = M q̇
    Y_α[i, φ_k] = K(S_i, a_g) − K(v_i × S_i, v_k)    (3) α = g − ∂T/∂q

with K(u, w) the coefficients of uᵀ𝕀(φ)w, all vectors in link k's frame.

The samples go through these steps side by side, :data:`_LANES` at a time: every
quantity is held as (…, lane) and each formula's innermost loop runs over the lanes,
which the compiler turns into vector instructions. Each sample meets the same
operations in the same order as alone, so the values are the same to the bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["entry_maps", "regressor_kernel"]


#: samples computed side by side: each formula runs over this many samples in its inner
#: loop (the same operations per sample, so the same numbers), which vectorises
_LANES = 32


@njit(cache=True, inline="always")
def _to_frame(  # noqa: PLR0917
    R: np.ndarray, p: np.ndarray, k: int, m: np.ndarray, out: np.ndarray, nb: int
) -> None:
    # world motion vectors m (6, lanes) -> frame k (R, p): (Rᵀω, Rᵀ(ν + ω × p))
    for j in range(nb):
        wx, wy, wz = m[0, j], m[1, j], m[2, j]
        nx = m[3, j] + wy * p[k, 2, j] - wz * p[k, 1, j]
        ny = m[4, j] + wz * p[k, 0, j] - wx * p[k, 2, j]
        nz = m[5, j] + wx * p[k, 1, j] - wy * p[k, 0, j]
        for a in range(3):
            out[a, j] = R[k, 0, a, j] * wx + R[k, 1, a, j] * wy + R[k, 2, a, j] * wz
            out[3 + a, j] = R[k, 0, a, j] * nx + R[k, 1, a, j] * ny + R[k, 2, a, j] * nz


@njit(cache=True, inline="always")
def _coefficients(u: np.ndarray, w: np.ndarray, out: np.ndarray, nb: int) -> None:
    # out[0:10, j] = the coefficients of uᵀ𝕀(φ)w of sample j (φ = m, mc, I_o upper triangle)
    for j in range(nb):
        ux, uy, uz, nux, nuy, nuz = u[0, j], u[1, j], u[2, j], u[3, j], u[4, j], u[5, j]
        vx, vy, vz, nwx, nwy, nwz = w[0, j], w[1, j], w[2, j], w[3, j], w[4, j], w[5, j]
        out[0, j] = nux * nwx + nuy * nwy + nuz * nwz
        # mc · (ν_w × ω_u + ν_u × ω_w)
        out[1, j] = (nwy * uz - nwz * uy) + (nuy * vz - nuz * vy)
        out[2, j] = (nwz * ux - nwx * uz) + (nuz * vx - nux * vz)
        out[3, j] = (nwx * uy - nwy * ux) + (nux * vy - nuy * vx)
        out[4, j] = ux * vx
        out[5, j] = ux * vy + uy * vx
        out[6, j] = uy * vy
        out[7, j] = ux * vz + uz * vx
        out[8, j] = uy * vz + uz * vy
        out[9, j] = uz * vz


@njit(cache=True, inline="always")
def _K(  # noqa: PLR0917
    u: np.ndarray, w: np.ndarray, sign: float, B: np.ndarray, o: int, c: np.ndarray, nb: int
) -> None:
    # B[o:o+10, j] += sign · coefficients of uᵀ𝕀(φ)w (c: scratch of (10, lanes))
    _coefficients(u, w, c, nb)
    for r in range(10):
        for j in range(nb):
            B[o + r, j] += sign * c[r, j]


@njit(cache=True, inline="always")
def _kinematics(  # noqa: PLR0917
    qb: np.ndarray,
    qdb: np.ndarray,
    nb: int,
    parents: np.ndarray,
    prismatic: np.ndarray,
    axes: np.ndarray,
    R0: np.ndarray,
    p0: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    S: np.ndarray,
    v: np.ndarray,
    vxS: np.ndarray,
    Rp: np.ndarray,
    pp: np.ndarray,
    cs: np.ndarray,
) -> None:
    # poses R, p, axes S_i, twists v_i = v_parent + S_i q̇_i and Ṡ_i = v_i × S_i of the
    # nb samples in qb, qdb (joint, lane)
    n = qb.shape[0]
    for i in range(n):
        par = parents[i]
        if par < 0:
            for a in range(3):
                for j in range(nb):
                    pp[a, j] = p0[i, a]
                for b in range(3):
                    for j in range(nb):
                        Rp[a, b, j] = R0[i, a, b]
        else:
            for a in range(3):
                for j in range(nb):
                    pp[a, j] = p[par, a, j]
                for b in range(3):
                    pb, r0b, r1b, r2b = p0[i, b], R0[i, 0, b], R0[i, 1, b], R0[i, 2, b]
                    for j in range(nb):
                        pp[a, j] += R[par, a, b, j] * pb
                        acc = 0.0
                        acc += R[par, a, 0, j] * r0b
                        acc += R[par, a, 1, j] * r1b
                        acc += R[par, a, 2, j] * r2b
                        Rp[a, b, j] = acc
        ax, ay, az = axes[i, 0], axes[i, 1], axes[i, 2]
        if prismatic[i]:
            for j in range(nb):
                for a in range(3):
                    d = Rp[a, 0, j] * ax + Rp[a, 1, j] * ay + Rp[a, 2, j] * az
                    p[i, a, j] = pp[a, j] + d * qb[i, j]
                    for b in range(3):
                        R[i, a, b, j] = Rp[a, b, j]
                    S[i, a, j] = 0.0
                    S[i, 3 + a, j] = d
        else:
            for j in range(nb):  # the library calls apart, so the loop below vectorises
                cs[0, j] = math.cos(qb[i, j])
                cs[1, j] = math.sin(qb[i, j])
            for j in range(nb):
                c_, s_ = cs[0, j], cs[1, j]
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
                    R[i, a, 0, j] = Rp[a, 0, j] * r00 + Rp[a, 1, j] * r10 + Rp[a, 2, j] * r20
                    R[i, a, 1, j] = Rp[a, 0, j] * r01 + Rp[a, 1, j] * r11 + Rp[a, 2, j] * r21
                    R[i, a, 2, j] = Rp[a, 0, j] * r02 + Rp[a, 1, j] * r12 + Rp[a, 2, j] * r22
                    p[i, a, j] = pp[a, j]
                    S[i, a, j] = Rp[a, 0, j] * ax + Rp[a, 1, j] * ay + Rp[a, 2, j] * az
                # linear part: velocity at the world origin, p × ω
                S[i, 3, j] = p[i, 1, j] * S[i, 2, j] - p[i, 2, j] * S[i, 1, j]
                S[i, 4, j] = p[i, 2, j] * S[i, 0, j] - p[i, 0, j] * S[i, 2, j]
                S[i, 5, j] = p[i, 0, j] * S[i, 1, j] - p[i, 1, j] * S[i, 0, j]
        for j in range(nb):
            x = qdb[i, j]
            for a in range(6):
                v[i, a, j] = S[i, a, j] * x + (v[par, a, j] if par >= 0 else 0.0)
            # Ṡ_i = v_i × S_i (motion cross product)
            w0, w1, w2 = v[i, 0, j], v[i, 1, j], v[i, 2, j]
            n0, n1, n2 = v[i, 3, j], v[i, 4, j], v[i, 5, j]
            s0, s1, s2 = S[i, 0, j], S[i, 1, j], S[i, 2, j]
            t0, t1, t2 = S[i, 3, j], S[i, 4, j], S[i, 5, j]
            vxS[i, 0, j] = w1 * s2 - w2 * s1
            vxS[i, 1, j] = w2 * s0 - w0 * s2
            vxS[i, 2, j] = w0 * s1 - w1 * s0
            vxS[i, 3, j] = (w1 * t2 - w2 * t1) + (n1 * s2 - n2 * s1)
            vxS[i, 4, j] = (w2 * t0 - w0 * t2) + (n2 * s0 - n0 * s2)
            vxS[i, 5, j] = (w0 * t1 - w1 * t0) + (n0 * s1 - n1 * s0)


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
    joint and link whose entries are all unread are not computed. The samples go
    :data:`_LANES` at a time, each through the same operations as alone.
    """
    N, n = q.shape
    L = _LANES
    R = np.empty((n, 3, 3, L))
    p = np.empty((n, 3, L))
    S = np.empty((n, 6, L))
    v = np.empty((n, 6, L))
    vxS = np.empty((n, 6, L))
    Rp = np.empty((3, 3, L))
    pp = np.empty((3, L))
    cs = np.empty((2, L))
    qb = np.empty((n, L))
    qdb = np.empty((n, L))
    Bp = np.zeros((n, 12 * n, L) if dot else (0, 0, L))
    Ba = np.zeros((n, 12 * n, L) if dot else (0, 0, L))
    acc = np.empty(L)
    ag = np.zeros((6, L))  # the base's acceleration −g, the same in every lane
    for j in range(L):
        ag[3, j] = -gravity[0]
        ag[4, j] = -gravity[1]
        ag[5, j] = -gravity[2]
    vk = np.empty((6, L))
    agk = np.empty((6, L))
    Sik = np.empty((6, L))
    wik = np.empty((6, L))
    c1 = np.empty((10, L))
    c2 = np.empty((10, L))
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
    for s0 in range(0, N, L):
        nb = min(L, N - s0)
        for j in range(nb):
            for i in range(n):
                qb[i, j] = q[s0 + j, i]
                qdb[i, j] = qd[s0 + j, i]
        _kinematics(qb, qdb, nb, parents, prismatic, axes, R0, p0, R, p, S, v, vxS, Rp, pp, cs)
        if dot:  # --- regressor blocks, contracted with θ
            Bp[:, :, :] = 0.0
            Ba[:, :, :] = 0.0
            for k in range(n):
                _to_frame(R, p, k, v[k], vk, nb)
                _to_frame(R, p, k, ag, agk, nb)
                o = 10 * k
                i = k
                while i >= 0:
                    _to_frame(R, p, k, S[i], Sik, nb)
                    if want_p:
                        _K(Sik, vk, 1.0, Bp[i], o, c1, nb)
                    if want_a:
                        _K(Sik, agk, 1.0, Ba[i], o, c1, nb)
                        _to_frame(R, p, k, vxS[i], wik, nb)
                        _K(wik, vk, -1.0, Ba[i], o, c1, nb)
                    i = parents[i]
            if want_a:
                for i in range(n):
                    for j in range(nb):
                        x = qdb[i, j]
                        Ba[i, 10 * n + i, j] = x  # F_v q̇_i
                        Ba[i, 11 * n + i, j] = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)  # F_c
            for i in range(n):
                if want_p:
                    acc[:] = 0.0
                    for c in range(cols_p.shape[0]):
                        for j in range(nb):
                            acc[j] += Bp[i, cols_p[c], j] * theta_p[c]
                    for j in range(nb):
                        out_p[s0 + j, i] = acc[j]
                if want_a:
                    acc[:] = 0.0
                    for c in range(cols_a.shape[0]):
                        for j in range(nb):
                            acc[j] += Ba[i, cols_a[c], j] * theta_a[c]
                    for j in range(nb):
                        out_a[s0 + j, i] = acc[j]
            continue
        # --- the entries read, each written where it goes (the sums the blocks above
        # make, 0 + K(S_i, v_k) and 0 + K(S_i, a_g) − K(v_i × S_i, v_k), to the bit)
        if want_p:
            for m in range(zero_p.shape[0]):
                for j in range(nb):
                    out_p[s0 + j, zero_p[m]] = 0.0
        if want_a:
            for m in range(zero_a.shape[0]):
                for j in range(nb):
                    out_a[s0 + j, zero_a[m]] = 0.0
        for k in range(n):
            if not link_read[k]:
                continue
            _to_frame(R, p, k, v[k], vk, nb)
            _to_frame(R, p, k, ag, agk, nb)
            o = 10 * k
            i = k
            while i >= 0:
                if read_p[i, k] or read_a[i, k]:
                    _to_frame(R, p, k, S[i], Sik, nb)
                if read_p[i, k]:  # (2) Y_p[i, φ_k] = K(S_i, v_k)
                    _coefficients(Sik, vk, c1, nb)
                    for c in range(10):
                        m = at_p[i, o + c]
                        if m >= 0:
                            for j in range(nb):
                                out_p[s0 + j, m] = 0.0 + c1[c, j]
                if read_a[i, k]:  # (3) Y_α[i, φ_k] = K(S_i, a_g) − K(v_i × S_i, v_k)
                    _coefficients(Sik, agk, c1, nb)
                    _to_frame(R, p, k, vxS[i], wik, nb)
                    _coefficients(wik, vk, c2, nb)
                    for c in range(10):
                        m = at_a[i, o + c]
                        if m >= 0:
                            for j in range(nb):
                                out_a[s0 + j, m] = (0.0 + c1[c, j]) - c2[c, j]
                i = parents[i]
        if want_a:
            for i in range(n):
                mv, mc = at_a[i, 10 * n + i], at_a[i, 11 * n + i]
                for j in range(nb):
                    x = qdb[i, j]
                    if mv >= 0:
                        out_a[s0 + j, mv] = x  # F_v q̇_i
                    if mc >= 0:
                        out_a[s0 + j, mc] = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)  # F_c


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
