"""The compiled recursive core shared by all three residual generators.

One loop serves the nominal (4), adaptive (7), (9), (12) and adapt-and-detect
(14)–(15) schemes: a flat parameter vector ``theta`` and, per joint ``i``, the
entries ``m ∈ [a_ptr[i], a_ptr[i+1])`` of Y_α that its row reads, packed: ``Ya[k, m]``
is Y_α's entry (row i, column ``Layout.a_col[m]``) at sample k and multiplies
``theta[a_par[m]]``; likewise ``Yp``, ``D`` with ``p_ptr``, ``p_par`` for Y_p (the zero
entries of the rows are never stored or read). The adaptive scheme maps every joint's
row onto one shared θ̂; adapt-and-detect gives each joint its own copies.

Discretisation, sample k with h = t_k − t_{k−1} (see :mod:`fdi_replay.observers`):

    α̂_k  = Y_α,k θ̂_{k−1}                  g_{k−1} = u_{k−1} − ½ Y_α,{k−1} θ̂_{k−1}
    p̂_k  = Y_p,k θ̂_{k−1}                  e_{k−1} = r_{k−1}/K,  p̂_{k−1} = I_{k−1} − e_{k−1}
    S    = I_{k−1} + h (g_{k−1} − ½ α̂_k)        (u held, α̂ its trapezoid mean w̄)
    e_k  = a e_{k−1} + c (S − p̂_k − e_{k−1})   a = e^{−Kh}, c = (1 − e^{−Kh})/(Kh)
    r_k  = K e_k,   I_k = p̂_k + e_k            (so r = K (I − p̂) of (4) holds exactly)
    r⁰_k = K e_k                              (the residual from θ̂_{k−1})
    (I + C Y_α,k hΓ_α Y_α,kᵀ K) r_k = r⁰_k     C = diag(1 − e^{−K_i h})
    θ̂_k  = Π(θ̂_{k−1} + h Γ (Y_α,kᵀ; D_kᵀ) K r_k)   D_k = finite difference of Y_p
    r_k  = r⁰_k − C Y_α,k (θ̂_k − θ̂_{k−1}),   I_k = p̂_k + r_k/K   (r = K (I − p̂) of (4))

a, c and 1 − e^{−K_i h} are computed once per distinct h among the last :data:`_HS`
(a clock of integer nanoseconds gives a handful of h values in seconds), the same
numbers as computed afresh. The e_k line is (5) ṙ = −K r + K (w̄ − dp̂/dt) solved
exactly over the sample with w̄ held and p̂ linear: S − p̂_k − e_{k−1} = h w̄ −
(p̂_k − p̂_{k−1}). The linear system is (9)/(15) solved jointly with (5), implicit in
θ̂_α (α̂ over the sample with θ̂_k); it is diagonal when no θ̂_α entry is in two joints'
rows (adapt-and-detect), and is then divided out joint by joint. The last line
re-evaluates r_k with the projected θ̂_k.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["observer_kernel"]

#: distinct sample periods whose e^{−K h} terms are kept
_HS = 8


@njit(cache=True, nogil=True)
def observer_kernel(  # noqa: PLR0917
    t: np.ndarray,
    u: np.ndarray,
    Ya: np.ndarray,
    Yp: np.ndarray,
    D: np.ndarray,
    K: np.ndarray,
    gamma: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    a_ptr: np.ndarray,
    a_par: np.ndarray,
    p_ptr: np.ndarray,
    p_par: np.ndarray,
    adapt: bool,
    adapt_p: bool,
    coupled: bool,
    restart: bool,
    integ: np.ndarray,
    r: np.ndarray,
    g: np.ndarray,
    theta: np.ndarray,
    tprev: np.ndarray,
    r_out: np.ndarray,
    th_out: np.ndarray,
    store_theta: bool,
    k0: int,
    stride: int,
    separate: bool = False,
) -> None:
    """Run samples ``0..L-1`` of one piece, updating the state arrays in place.

    State: ``integ`` (n,) the integral I, ``r`` (n,) residual, ``g`` (n,) = u − ½ α̂ at the
    previous sample with the current θ̂, ``theta`` (P,), ``tprev`` (1,) last time.
    ``restart`` starts a segment at sample 0: r = 0 and integ = p̂ = Y_p θ̂_p.
    ``adapt_p``: some Γ_p entry is non-zero; when none is, θ̂_p stays put and its update
    (12)/(15) is skipped (on a 7-joint arm about a sixth of each sample's work).
    ``coupled``: some θ̂_α entry is in two joints' rows (:attr:`Layout.coupled`); when not,
    the coupled step's matrix is diagonal and each joint's r_k is solved on its own.
    ``th_out`` (P, ⌈N/stride⌉) gets θ̂ at every global sample index ``k0 + k`` that is
    a multiple of ``stride``.
    ``separate``: nothing adapts (nominal), or every θ̂ entry is read by one packed entry
    of one joint's rows and θ̂ lies within [lo, hi] (:attr:`Layout.separate`,
    adapt-and-detect). Each joint's sample is then two passes over its entries, with
    the same operations in the same order as the coupled loop, so the same numbers.
    """
    L = t.shape[0]
    n = u.shape[1]
    P = theta.shape[0]
    om = np.empty(n)  # 1 − e^{−K h} per joint
    A = np.empty((n, n))  # the coupled step's matrix
    r0 = np.empty(n)  # r_k with θ̂_{k−1}
    wk = np.zeros(n)  # h K_i r_k of each joint (the separate loop's θ̂_p step)
    W = np.zeros((n, P))  # row i of Y_α,k on θ̂'s indices (zero elsewhere)
    th_old = np.empty(P)
    # a, 1 − a and c per joint for the last _HS distinct sample periods hs
    hs = np.full(_HS, np.nan)
    ta = np.empty((_HS, n))
    tom = np.empty((_HS, n))
    tc = np.empty((_HS, n))
    slot_next = 0
    start = 0
    if restart and L > 0:
        for i in range(n):
            ph = 0.0
            for m in range(p_ptr[i], p_ptr[i + 1]):
                ph += Yp[0, m] * theta[p_par[m]]
            ah = 0.0
            for m in range(a_ptr[i], a_ptr[i + 1]):
                ah += Ya[0, m] * theta[a_par[m]]
            integ[i] = ph  # r(0) = 0: the integral starts at p̂(0)
            r[i] = 0.0
            g[i] = u[0, i] - 0.5 * ah
            r_out[0, i] = 0.0
        if store_theta and k0 % stride == 0:
            for j in range(P):
                th_out[j, k0 // stride] = theta[j]
        tprev[0] = t[0]
        start = 1
    until = (stride - (k0 + start) % stride) % stride  # samples before the next stored θ̂
    for k in range(start, L):
        h = t[k] - tprev[0]
        s = -1
        for slot in range(_HS):
            if hs[slot] == h:
                s = slot
                break
        if s < 0:
            s = slot_next
            slot_next = (slot_next + 1) % _HS
            hs[s] = h
            for i in range(n):
                x = K[i] * h
                ta[s, i] = math.exp(-x)
                tom[s, i] = -math.expm1(-x)
                tc[s, i] = 1.0 if x == 0.0 else tom[s, i] / x  # (1 − e^{−Kh})/(Kh)
        if separate:  # each joint on its own: two passes over its entries
            for i in range(n):
                ah = 0.0
                acc = 0.0  # Y_α,k Γ_α Y_α,kᵀ of row i, the implicit step's diagonal
                for m in range(a_ptr[i], a_ptr[i + 1]):
                    y = Ya[k, m]
                    j = a_par[m]
                    ah += y * theta[j]
                    acc += y * gamma[j] * y
                ph = 0.0
                for m in range(p_ptr[i], p_ptr[i + 1]):
                    ph += Yp[k, m] * theta[p_par[m]]
                # (5) over the sample, as in the coupled loop below
                S = integ[i] + h * (g[i] - 0.5 * ah)
                e = r[i] / K[i]
                ek = ta[s, i] * e + tc[s, i] * (S - ph - e)
                integ[i] = ph + ek
                rk = K[i] * ek
                if adapt:
                    r0i = rk
                    omi = tom[s, i]
                    rk = rk / (omi * h * acc * K[i] + 1.0)  # (9)/(15) implicit in θ̂_α
                    w = h * K[i] * rk
                    wk[i] = w
                    ad = 0.0
                    ah = 0.0
                    for m in range(a_ptr[i], a_ptr[i + 1]):
                        y = Ya[k, m]
                        j = a_par[m]
                        old = theta[j]
                        x = old + gamma[j] * y * w  # (9)/(15) θ̇_α = Γ_α Y_αᵀ K r
                        x = lo[j] if x < lo[j] else x  # projection onto [lo, hi], as
                        x = hi[j] if x > hi[j] else x  # selects (no branch to mispredict)
                        theta[j] = x
                        ad += y * (x - old)
                        ah += y * x  # α̂ with θ̂_k, for g_k
                    rk = r0i - omi * ad  # r_k of the projected θ̂_k
                    integ[i] += (rk - r0i) / K[i]
                r[i] = rk
                r_out[k, i] = rk
                g[i] = u[k, i] - 0.5 * ah
            if adapt_p:  # (12)/(15) θ̇_p = Γ_p (Y_p(t) − Y_p(t−T))ᵀ/T K r, projected
                for i in range(n):
                    w = wk[i]
                    for m in range(p_ptr[i], p_ptr[i + 1]):
                        j = p_par[m]
                        x = theta[j] + gamma[j] * D[k, m] * w
                        x = lo[j] if x < lo[j] else x
                        x = hi[j] if x > hi[j] else x
                        theta[j] = x
        else:
            for i in range(n):
                ah = 0.0
                for m in range(a_ptr[i], a_ptr[i + 1]):
                    ah += Ya[k, m] * theta[a_par[m]]
                ph = 0.0
                for m in range(p_ptr[i], p_ptr[i + 1]):
                    ph += Yp[k, m] * theta[p_par[m]]
                # (4)/(7)/(14) r = K[∫(u − Y_α θ̂_α − r)dt − Y_p θ̂_p], i.e. (5)
                # ṙ = −K r + K (u − α̂ − dp̂/dt), exact over the sample for u held,
                # α̂ at its trapezoid mean and p̂ linear in time
                a = ta[s, i]
                om[i] = tom[s, i]
                c = tc[s, i]
                S = integ[i] + h * (g[i] - 0.5 * ah)  # I_{k−1} + ∫(u − α̂)dt
                e = r[i] / K[i]  # = I_{k−1} − p̂_{k−1}
                ek = a * e + c * (S - ph - e)  # S − p̂_k − e = h w̄ − (p̂_k − p̂_{k−1})
                integ[i] = ph + ek  # I_k = p̂_k + r_k/K
                rk = K[i] * ek
                r[i] = rk
                r_out[k, i] = rk
            if adapt:
                # (9)/(15) implicit in θ̂_α: r_k = r⁰_k − (1 − e^{−Kh}) Y_α,k (θ̂_k − θ̂_{k−1})_α
                # with θ̂_k − θ̂_{k−1} = h Γ (Y_α,kᵀ; D_kᵀ) K r_k,
                # i.e. (I + C Y_α hΓ_α Y_αᵀ K) r_k = r⁰_k
                for i in range(n):
                    r0[i] = r[i]
                    for m in range(a_ptr[i], a_ptr[i + 1]):
                        W[i, a_par[m]] = Ya[k, m]
                if coupled:
                    for i in range(n):
                        for c in range(n):
                            acc = 0.0
                            for m in range(a_ptr[i], a_ptr[i + 1]):
                                j = a_par[m]
                                acc += W[i, j] * gamma[j] * W[c, j]
                            A[i, c] = om[i] * h * acc * K[c]
                        A[i, i] += 1.0
                    _solve(A, r, n)
                else:  # A is diagonal: the same sums, its off-diagonal entries are zero
                    for i in range(n):
                        acc = 0.0
                        for m in range(a_ptr[i], a_ptr[i + 1]):
                            j = a_par[m]
                            acc += W[i, j] * gamma[j] * W[i, j]
                        r[i] = r[i] / (om[i] * h * acc * K[i] + 1.0)
                for j in range(P):
                    th_old[j] = theta[j]
                for i in range(n):
                    w = h * K[i] * r[i]
                    # (9)/(15) θ̇_α = Γ_α Y_αᵀ K r
                    for m in range(a_ptr[i], a_ptr[i + 1]):
                        j = a_par[m]
                        theta[j] += gamma[j] * Ya[k, m] * w
                    if adapt_p:  # (12)/(15) θ̇_p = Γ_p (Y_p(t) − Y_p(t−T))ᵀ/T K r
                        for m in range(p_ptr[i], p_ptr[i + 1]):
                            j = p_par[m]
                            theta[j] += gamma[j] * D[k, m] * w
                for j in range(P):  # projection onto [lo, hi]
                    if theta[j] < lo[j]:
                        theta[j] = lo[j]
                    elif theta[j] > hi[j]:
                        theta[j] = hi[j]
                for i in range(n):  # r_k of the projected θ̂_k (the same r_k if none was hit)
                    ad = 0.0
                    for m in range(a_ptr[i], a_ptr[i + 1]):
                        j = a_par[m]
                        ad += W[i, j] * (theta[j] - th_old[j])
                        W[i, j] = 0.0
                    rk = r0[i] - om[i] * ad
                    integ[i] += (rk - r0[i]) / K[i]
                    r[i] = rk
                    r_out[k, i] = rk
            for i in range(n):
                ah = 0.0
                for m in range(a_ptr[i], a_ptr[i + 1]):
                    ah += Ya[k, m] * theta[a_par[m]]
                g[i] = u[k, i] - 0.5 * ah
        if store_theta:
            if until == 0:
                for j in range(P):
                    th_out[j, (k0 + k) // stride] = theta[j]
                until = stride
            until -= 1
        tprev[0] = t[k]


@njit(cache=True, nogil=True)
def _solve(A: np.ndarray, b: np.ndarray, n: int) -> None:
    """Solve ``A x = b`` in place (``b`` becomes x; ``A`` is overwritten): Gaussian
    elimination with partial pivoting. A = I + C G K with G ⪰ 0 and C, K diagonal
    positive has eigenvalues ≥ 1, so it is never singular."""
    for c in range(n):
        piv = c
        for i in range(c + 1, n):
            if abs(A[i, c]) > abs(A[piv, c]):
                piv = i
        if piv != c:
            for j in range(n):
                A[c, j], A[piv, j] = A[piv, j], A[c, j]
            b[c], b[piv] = b[piv], b[c]
        for i in range(c + 1, n):
            f = A[i, c] / A[c, c]
            if f != 0.0:
                for j in range(c, n):
                    A[i, j] -= f * A[c, j]
                b[i] -= f * b[c]
    for c in range(n - 1, -1, -1):
        x = b[c]
        for j in range(c + 1, n):
            x -= A[c, j] * b[j]
        b[c] = x / A[c, c]
