"""Plain Python/NumPy reference of the three schemes, sample by sample.

Written independently of the compiled core (matrix products on whole regressor
rows, the model's own ``momentum``/``alpha`` for the nominal scheme, a bisection
for the finite-difference look-back) but with the same discretisation, written in
the other exact form — ``r_k = e^{−Kh} r_{k−1} + (1 − e^{−Kh}) d_k`` from the
previous p̂ where the core carries the integral I — and the coupled update of
(9)/(12)/(15) built column by column from the update map and solved with
``numpy.linalg.solve`` where the core eliminates by hand, so tests can hold the
compiled core to it within 1e-9. Slow: for tests and benchmarks.
"""

from __future__ import annotations

import bisect

import numpy as np

from fdi_replay.observers.layout import Layout
from fdi_replay.robots.base import FloatArray, RobotModel

__all__ = ["reference_run"]


def reference_run(
    model: RobotModel,
    *,
    t: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    u: FloatArray,
    layout: Layout,
    K: FloatArray,
    T: float,
    segments: list[tuple[int, int]],
) -> tuple[FloatArray, FloatArray]:
    """Residuals (N, n) and estimates (P, N) (P = 0 columns for nominal)."""
    N, n = q.shape
    P = layout.theta0.shape[0]
    adapt = layout.scheme != "nominal"
    r_out = np.full((N, n), np.nan)
    th_out = np.empty((P, N)) if adapt else np.empty((P, 0))
    theta = layout.theta0.copy()
    tl = [float(x) for x in t]

    if layout.scheme == "nominal":
        p_all = model.momentum(q, qd)
        a_all = model.alpha(q, qd)

        def estimates(k: int, th: FloatArray) -> tuple[FloatArray, FloatArray]:
            return p_all[k], a_all[k]

    else:
        Yp_all = model.Y_p(q, qd)
        Ya_all = model.Y_alpha(q, qd)
        rows = [model.row_columns(i) for i in range(n)]
        nP = len(model.theta_p_names)
        # adapt-and-detect: joint i's copies [θ_p^i, θ_α^i] follow each other
        offsets = np.cumsum([0] + [len(rc.p) + len(rc.alpha) for rc in rows])
        # row i of Y_p and Y_α on its own columns, gathered once: (N, columns) each
        Yp_row = [Yp_all[:, i, list(rc.p)] for i, rc in enumerate(rows)]
        Ya_row = [Ya_all[:, i, list(rc.alpha)] for i, rc in enumerate(rows)]
        p_cols = [np.array(rc.p, dtype=np.intp) for rc in rows]

        def estimates(k: int, th: FloatArray) -> tuple[FloatArray, FloatArray]:
            if layout.scheme == "adaptive":
                return Yp_all[k] @ th[:nP], Ya_all[k] @ th[nP:]
            ph = np.empty(n)
            ah = np.empty(n)
            for i, rc in enumerate(rows):
                o = offsets[i]
                ph[i] = Yp_row[i][k] @ th[o : o + len(rc.p)]
                ah[i] = Ya_row[i][k] @ th[o + len(rc.p) : offsets[i + 1]]
            return ph, ah

        def update(k: int, th: FloatArray, Kr: FloatArray, h: float, s0: int) -> FloatArray:
            j = _lag(tl, T, s0, k)
            dt = tl[k] - tl[j]
            Dk = (Yp_all[k] - Yp_all[j]) / dt if dt > 0 else np.zeros_like(Yp_all[k])
            dth = np.zeros_like(th)
            if layout.scheme == "adaptive":
                dth[:nP] = Dk.T @ Kr  # (12) Γ_p (Y_p(t) − Y_p(t−T))ᵀ/T K r
                dth[nP:] = Ya_all[k].T @ Kr  # (9) Γ_α Y_αᵀ K r
            else:
                for i, rc in enumerate(rows):  # (15), row i only
                    o = offsets[i]
                    dth[o : o + len(rc.p)] = Dk[i, p_cols[i]] * Kr[i]
                    dth[o + len(rc.p) : offsets[i + 1]] = Ya_row[i][k] * Kr[i]
            out: FloatArray = np.clip(th + h * layout.gamma * dth, layout.lo, layout.hi)
            return out

        def coupled(
            k: int, th: FloatArray, r0: FloatArray, ah: FloatArray, *, h: float, s0: int
        ) -> tuple[FloatArray, FloatArray]:
            # r_k = r⁰_k − (1 − e^{−Kh}) Y_α,k Δθ̂_α with Δθ̂ = h Γ (Y_αᵀ; Dᵀ) K r_k:
            # the linear map of Δθ̂_α onto Y_α,k Δθ̂_α, one column per joint's r
            c = -np.expm1(-K * h)
            G = np.empty((n, n))
            for m in range(n):
                e_m = np.zeros(n)
                e_m[m] = 1.0
                d_alpha = update_alpha(k, th, h * K * e_m)
                G[:, m] = estimates(k, d_alpha)[1]
            r = np.linalg.solve(np.eye(n) + c[:, None] * G, r0)
            new = update(k, th, K * r, h, s0)
            # the residual of the projected θ̂_k (the solved r_k if no bound was hit)
            r = r0 - c * (estimates(k, new)[1] - ah)
            return r, new

        def update_alpha(k: int, th: FloatArray, Kr_h: FloatArray) -> FloatArray:
            # h Γ_α Y_αᵀ K r on the θ̂_α entries only (zero on θ̂_p), no projection
            dth = np.zeros_like(th)
            if layout.scheme == "adaptive":
                dth[nP:] = Ya_all[k].T @ Kr_h
            else:
                for i, rc in enumerate(rows):
                    o = offsets[i]
                    dth[o + len(rc.p) : offsets[i + 1]] = Ya_row[i][k] * Kr_h[i]
            out: FloatArray = layout.gamma * dth
            return out

    held = 0
    for s0, s1 in segments:
        if adapt:
            th_out[:, held:s0] = theta[:, None]
        r = np.zeros(n)
        a_prev = np.zeros(n)
        p_prev = np.zeros(n)
        for k in range(s0, s1):
            ph, ah = estimates(k, theta)
            if k == s0:
                r = np.zeros(n)  # r(0) = 0: the integral I of (4) starts at p̂(0)
            else:
                h = tl[k] - tl[k - 1]
                # (5) ṙ = −K r + K (w − dp̂/dt) over [t_{k−1}, t_k): u held, α̂ at
                # its trapezoid mean, p̂ linear; solved exactly for the period h
                w_bar = u[k - 1] - 0.5 * (a_prev + ah)
                if h > 0:
                    d = w_bar - (ph - p_prev) / h
                    r = np.exp(-K * h) * r - np.expm1(-K * h) * d
                else:  # repeated time stamp: no time passes, p̂ jumps
                    r = r - K * (ph - p_prev)
                # (the integral of (4) is then I = p̂ + r/K; r needs only p̂_{k−1})
                if adapt:
                    r, theta = coupled(k, theta, r, ah, h=h, s0=s0)
            r_out[k] = r
            p_prev = ph
            if adapt:
                th_out[:, k] = theta
                a_prev = estimates(k, theta)[1]  # α̂_k with the updated θ̂_k
            else:
                a_prev = ah
        held = s1
    if adapt:
        th_out[:, held:] = theta[:, None]
    return r_out, th_out


def _lag(t: list[float], T: float, s0: int, k: int) -> int:
    """Sample nearest to t_k − T among s0..k−1 (k itself at the segment start)."""
    if k == s0:
        return k
    target = t[k] - T
    c1 = min(bisect.bisect_left(t, target, s0, k), k - 1)
    c0 = max(c1 - 1, s0)
    return c0 if abs(target - t[c0]) < abs(t[c1] - target) else c1
