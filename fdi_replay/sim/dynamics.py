"""Forward dynamics of the planar 2R arm and the fixed-step RK4 simulation kernel.

Robot (1): ``M(q) q̈ + c(q, q̇) + g(q) + F_v q̇ + F_c tanh(q̇ / v_s) = τ`` where
``τ = u − u_f + d`` is the torque that reaches the links (command minus fault,
plus the drive's ripple/noise ``d``).

Coulomb friction ``F_c sign(q̇)`` is smoothed to ``F_c tanh(q̇/v_s)``. The default
``v_s = 1e-3 rad/s`` sits three decades below the velocity resolution of a
2^13-count encoder differenced at 1 kHz (0.77 rad/s), so no log can tell it from
sign(). Its stiffness is the Jacobian ``M⁻¹ diag(F_c / v_s)``: with F_c1/v_s =
5.2 N·m·s/rad on the Pendubot's inertia its largest eigenvalue is λ ≈ 1.5e3 1/s,
so ``h·λ ≈ 0.15`` at the 10 kHz step, far inside RK4's real-axis stability bound
``h·λ < 2.78``. A true sign() would make the right-hand side discontinuous and
RK4 would chatter around q̇ = 0.

The kernel is written once in scalar Python and compiled with numba; the
uncompiled ``.py_func`` is the reference the tests hold it against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fdi_replay.robots.base import DynamicsModel, FloatArray
from fdi_replay.robots.planar2r import PlanarTwoR

__all__ = [
    "FAULT_CODES",
    "alpha_smooth",
    "applied_torque",
    "coefficient_vector",
    "forward_dynamics",
    "run_kernel",
]

#: fault kind -> integer code used inside the kernel
FAULT_CODES = {"bias": 0, "partial": 1, "total": 2, "saturation": 3}


def coefficient_vector(model: PlanarTwoR) -> FloatArray:
    """``[a1, a2, a3, a4, a5, a6, Fv1, Fv2, Fc1, Fc2]`` for the kernel."""
    return np.array(
        [model.a1, model.a2, model.a3, model.a4, model.a5, model.a6,
         model.fv[0], model.fv[1], model.fc[0], model.fc[1]],
        dtype=np.float64,
    )  # fmt: skip


def forward_dynamics(
    model: DynamicsModel, q: FloatArray, qd: FloatArray, tau: FloatArray, v_s: float
) -> FloatArray:
    """q̈ = M⁻¹ (τ − c − g − F_v q̇ − F_c tanh(q̇/v_s)) for any DynamicsModel, (N, n)."""
    rhs = (
        tau
        - model.coriolis(q, qd)
        - model.gravity(q)
        - model.viscous * qd
        - model.coulomb * np.tanh(qd / v_s)
    )
    out = np.linalg.solve(model.mass_matrix(q), rhs[..., None])[..., 0]
    return np.asarray(out, dtype=np.float64)


def alpha_smooth(model: DynamicsModel, q: FloatArray, qd: FloatArray, v_s: float) -> FloatArray:
    """α of (3) with the simulator's smoothed Coulomb term (ṗ = τ − α exactly)."""
    out: FloatArray = model.alpha(q, qd) - model.coulomb * (np.sign(qd) - np.tanh(qd / v_s))
    return out


@njit(cache=True)
def _accel(  # noqa: PLR0917 - scalar arguments keep the compiled call cheap
    c: FloatArray, vs: float, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float
) -> tuple[float, float]:
    a1, a2, a3, a4, a5, a6 = c[0], c[1], c[2], c[3], c[4], c[5]
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    s12 = math.sin(q1 + q2)
    m11 = a1 + 2.0 * a2 * c2
    m12 = a3 + a6 + a2 * c2
    m22 = a3
    # (1): M q̈ = τ − c(q, q̇) − g(q) − F_v q̇ − F_c tanh(q̇/v_s)
    r1 = (
        t1
        + a2 * w2 * (w2 + 2.0 * w1) * s2
        - a4 * math.sin(q1)
        - a5 * s12
        - c[6] * w1
        - c[8] * math.tanh(w1 / vs)
    )
    r2 = t2 - a2 * w1 * w1 * s2 - a5 * s12 - c[7] * w2 - c[9] * math.tanh(w2 / vs)
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@njit(cache=True)
def applied_torque(  # noqa: PLR0917
    k: int,
    j: int,
    u: float,
    f_kind: np.ndarray,
    f_joint: np.ndarray,
    f_k0: np.ndarray,
    f_k1: np.ndarray,
    f_par: FloatArray,
) -> float:
    """The torque joint ``j`` delivers at sample ``k`` for command ``u``: the fault models,
    once for every simulator (faults active at ``f_k0 <= k < f_k1``, in scenario order)."""
    v = u
    for i in range(f_kind.shape[0]):
        if f_joint[i] != j or k < f_k0[i] or k >= f_k1[i]:
            continue
        kind = f_kind[i]
        if kind == 0:  # bias: u_f = b
            v = v - f_par[i]
        elif kind == 1:  # partial loss: u_f = c·u
            v = (1.0 - f_par[i]) * v
        elif kind == 2:  # total failure: u_f = u
            v = 0.0
        else:  # saturation: applied = clip(u, ±limit)
            lim = f_par[i]
            v = min(max(v, -lim), lim)
    return v


@njit(cache=True)
def run_kernel(  # noqa: PLR0917 - numba kernels take positional arrays
    coef: FloatArray,
    vs: float,
    x0: FloatArray,
    n_sub: int,
    T: float,
    ff: FloatArray,
    pid: FloatArray,
    step: FloatArray,
    q_noise: FloatArray,
    dist: FloatArray,
    actuated: np.ndarray,
    f_kind: np.ndarray,
    f_joint: np.ndarray,
    f_k0: np.ndarray,
    f_k1: np.ndarray,
    f_par: FloatArray,
    q_true: FloatArray,
    qd_true: FloatArray,
    q_meas: FloatArray,
    u_cmd: FloatArray,
    u_app: FloatArray,
) -> None:
    """Simulate ``N = ff.shape[0]`` log periods; fills the five output arrays.

    At each log sample k: measure (noise, then quantize to ``step``), compute the
    command (feed-forward ``ff`` plus PID rows ``pid[j] = [on, kp, ki, kd, ref,
    limit]`` from the measured position, backward-difference derivative), apply
    the faults, then hold ``τ = u_app + dist`` over ``n_sub`` RK4 steps.
    """
    N = ff.shape[0]
    h = T / n_sub
    q1, q2, w1, w2 = x0[0], x0[1], x0[2], x0[3]
    integ = np.zeros(2)
    e_prev = np.zeros(2)
    for k in range(N):
        q_true[k, 0] = q1
        q_true[k, 1] = q2
        qd_true[k, 0] = w1
        qd_true[k, 1] = w2
        tau = np.zeros(2)
        for j in range(2):
            z = (q1 if j == 0 else q2) + q_noise[k, j]
            if step[j] > 0.0:
                z = step[j] * math.floor(z / step[j] + 0.5)
            q_meas[k, j] = z
            u = ff[k, j]
            if pid[j, 0] > 0.0:
                e = pid[j, 4] - z
                if k == 0:
                    e_prev[j] = e
                integ[j] += e * T
                v = pid[j, 1] * e + pid[j, 2] * integ[j] + pid[j, 3] * (e - e_prev[j]) / T
                e_prev[j] = e
                lim = pid[j, 5]
                u += min(max(v, -lim), lim)
            u_cmd[k, j] = u
            if actuated[j]:
                ua = applied_torque(k, j, u, f_kind, f_joint, f_k0, f_k1, f_par)
                u_app[k, j] = ua
                tau[j] = ua + dist[k, j]
            else:
                u_app[k, j] = 0.0  # passive joint: u_f = u always (paper Sec. VI)
                tau[j] = 0.0
        t1, t2 = tau[0], tau[1]
        for _ in range(n_sub):
            k1a, k1b = _accel(coef, vs, q1, q2, w1, w2, t1, t2)
            k2a, k2b = _accel(
                coef, vs, q1 + 0.5 * h * w1, q2 + 0.5 * h * w2,
                w1 + 0.5 * h * k1a, w2 + 0.5 * h * k1b, t1, t2,
            )  # fmt: skip
            v2a, v2b = w1 + 0.5 * h * k1a, w2 + 0.5 * h * k1b
            k3a, k3b = _accel(
                coef, vs, q1 + 0.5 * h * v2a, q2 + 0.5 * h * v2b,
                w1 + 0.5 * h * k2a, w2 + 0.5 * h * k2b, t1, t2,
            )  # fmt: skip
            v3a, v3b = w1 + 0.5 * h * k2a, w2 + 0.5 * h * k2b
            k4a, k4b = _accel(
                coef, vs, q1 + h * v3a, q2 + h * v3b, w1 + h * k3a, w2 + h * k3b, t1, t2
            )
            v4a, v4b = w1 + h * k3a, w2 + h * k3b
            q1 += h / 6.0 * (w1 + 2.0 * v2a + 2.0 * v3a + v4a)
            q2 += h / 6.0 * (w2 + 2.0 * v2b + 2.0 * v3b + v4b)
            w1 += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
            w2 += h / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
