"""Least-squares identification of the dynamic coefficients from a healthy log.

Method (no accelerations)
-------------------------
For a fault-free log (2) integrates over any window ``[t_a, t_b]`` to::

    p(t_b) − p(t_a) = ∫_{t_a}^{t_b} (u − α) dt,     p = Y_p θ_p,  α = Y_α θ_α  (2)–(3)

which is linear in the parameters (the integral form of (6))::

    [Y_p(t_b) − Y_p(t_a) + ∫ Y_α dt] θ = ∫ u dt.

θ is the union of θ_p and θ_α: a coefficient appearing in both (``a2`` of the
planar 2R) is one unknown, its two columns are added. Each window and joint gives
one row; all joints' rows are stacked with one shared θ.

*Passive joint.* Its row reads ``W_2 θ = 0`` (u_2 = 0): alone it fixes θ only up
to scale. Stacked with the driven joint's rows, whose right-hand side ``∫u_1 dt``
is not zero, the scale is fixed and the passive joint's rows still sharpen the
coefficients it shares (a2, a3, a5).

*Window.* Non-overlapping windows of ``window_s`` (default 0.1 s, about a tenth of
the Pendubot's swing period). The ∫ terms average the velocity noise, and the
momentum difference carries only the noise of two instants, however long the
window (the noise in p̂ telescopes), so the window sets a trade-off: longer windows
raise ∫u against that endpoint noise, shorter ones keep the inertia terms (which
live in Δp) large against the integrated gravity and friction. ``u`` is integrated
as a zero-order hold (a digital controller holds its command until the next
sample), ``Y_α`` with the trapezoid rule on the sample times (jitter-safe). On a
simulated chirp any window from 0.05 to 0.4 s recovers a1…a5 within 1 %; on the
real DFKI Pendubot the window-mean error falls as 1/T (endpoint-dominated), so
0.2 s suits it better (``--window``).

*Velocity.* Offline, so zero-phase: a local quadratic fit of q over ± ``smooth_s``
(default 10 ms) around each sample, on the actual time stamps, and its slope.
Backward differences of a quantized encoder (the observers' online choice) give
velocity steps of Δq/dt — 0.77 rad/s for an 8192-count encoder at 1 kHz — which
are harmless in the telescoping Δp and ∫q̇ terms but bias the quadratic Coriolis
column (E[(q̇+n)²] = q̇² + σ²), scramble sign(q̇) and, as errors in the regressor,
shrink the estimates: on a simulated chirp with realistic sensors backward
differences put a1…a5 16–18 % low with 0.1 s windows (42–46 % with 0.05 s). The
fit brings σ down to ≈ Δq/√12 / √(Σ τ²) ≈ 0.008 rad/s there and the bias below
1 %. Windows within ``smooth_s`` of a segment edge are skipped.

*Weighting.* Two passes: ordinary least squares, then each joint's rows divided
by that joint's residual RMS (feasible weighted least squares), so a joint with
small torques is not drowned by the other.

*Identifiability.* Columns are scaled to unit norm. A coefficient is kept only if
its column is excited (non-zero) and its relative standard error (against the
larger of |prior| and |estimate|) is at most ``max_rel_se`` (default 5 %); the
worst offender is fixed at its prior, its contribution moved to the right-hand
side, and the fit repeated until all kept coefficients pass. Collinear columns
(small singular values of the scaled regressor; the condition number is
reported) show up as large standard errors and fall out the same way. Then, with
``bounds`` (default on), a kept friction coefficient that comes out negative is
held at 0 and a kept inertia (a1, a3) that comes out ≤ 0 at its prior, and the fit
is repeated.

*Latency.* ``latency_s`` > 0 says the torque acting at t is the command logged at
t − latency (a drive's delay); < 0 that the positions are stamped late. The ∫u of
each window is then taken over the shifted interval, exactly (the ZOH integral is
piecewise linear in t).

*Standard errors.* From the weighted residuals: ``s² (AᵀA)⁻¹`` and a lag-1
Newey–West sandwich (adjacent windows share an endpoint), the larger of the two.

*Fit quality.* Torque-equivalent RMS error per joint: the window residual divided
by the window length, i.e. the error of the window-mean torque [N·m].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fdi_replay.errors import ModelError, SignalError, UsageError
from fdi_replay.identify.velocity import backward_velocity, smooth_velocity
from fdi_replay.robots.base import FloatArray, RobotModel

__all__ = [
    "Identification",
    "IdentifySettings",
    "WindowEquations",
    "build_equations",
    "identify_arrays",
    "parameter_names",
    "smooth_velocity",
]

#: coefficients that are physically non-negative (friction) or positive (inertia)
_POSITIVE = ("a1", "a3")
_NONNEGATIVE_PREFIXES = ("Fv", "Fc")


@dataclass(frozen=True)
class IdentifySettings:
    """Settings of the identification (all times in seconds)."""

    window_s: float = 0.1
    smooth_s: float = 0.01
    velocity: str = "fit"  # "fit" (zero-phase local quadratic), "backward", "given"
    max_rel_se: float = 0.05
    bounds: bool = True
    latency_s: float = 0.0
    t_start_s: float | None = None
    t_stop_s: float | None = None

    def check(self) -> None:
        """Raise :class:`UsageError` for out-of-range settings."""
        if not (self.window_s > 0 and np.isfinite(self.window_s)):
            raise UsageError(f"--window must be a positive number of seconds, not {self.window_s}")
        if not (self.smooth_s >= 0 and np.isfinite(self.smooth_s)):
            raise UsageError(f"--smooth must be ≥ 0 seconds, not {self.smooth_s}")
        if self.velocity not in ("fit", "backward", "given"):
            raise UsageError(
                f"--velocity must be 'fit', 'backward' or 'given', not {self.velocity!r}"
            )
        if not (np.isfinite(self.latency_s) and abs(self.latency_s) < self.window_s):
            raise UsageError(f"--latency must be shorter than the window, not {self.latency_s}")
        if not self.max_rel_se > 0:
            raise UsageError(f"--max-rel-se must be positive, not {self.max_rel_se}")


@dataclass(frozen=True)
class WindowEquations:
    """Stacked window equations A θ = b, one row per (window, joint).

    ``A``: (W·n, P); ``b``: (W·n,); ``joint``: (W·n,) joint index of each row;
    ``t_a``/``t_b``: (W,) window bounds [s]; rows are ordered window-major.
    """

    A: FloatArray
    b: FloatArray
    joint: np.ndarray
    t_a: FloatArray
    t_b: FloatArray
    names: tuple[str, ...]


@dataclass
class Identification:
    """Result of :func:`identify_arrays`.

    ``theta``/``prior``/``se`` are indexed by ``names``; ``se`` is NaN for a
    coefficient kept at its prior (``identified`` False, reason in ``status``).
    ``measured``/``predicted`` are window-mean torques (W, n) at ``t_mid``.
    """

    names: tuple[str, ...]
    theta: FloatArray
    prior: FloatArray
    se: FloatArray
    identified: np.ndarray
    status: dict[str, str]
    joint_names: tuple[str, ...]
    rms: FloatArray
    rms_prior: FloatArray
    t_mid: FloatArray
    measured: FloatArray
    predicted: FloatArray
    predicted_prior: FloatArray
    condition: float
    n_windows: int
    settings: IdentifySettings
    provenance: dict[str, object] = field(default_factory=dict)

    def value(self, name: str) -> float:
        """Identified (or kept prior) value of one coefficient."""
        return float(self.theta[self.names.index(name)])

    def rel_se(self) -> FloatArray:
        """Standard error relative to max(|prior|, |estimate|)."""
        scale = np.maximum(np.abs(self.prior), np.abs(self.theta))
        with np.errstate(divide="ignore", invalid="ignore"):
            out: FloatArray = np.where(scale > 0, self.se / scale, np.nan)
        return out


def parameter_names(model: RobotModel) -> tuple[str, ...]:
    """θ = θ_p ∪ θ_α, in that order; a name in both is one coefficient."""
    names = list(model.theta_p_names)
    names += [n for n in model.theta_alpha_names if n not in names]
    return tuple(names)


def _prior(model: RobotModel, names: Sequence[str]) -> FloatArray:
    values: dict[str, float] = {}
    for n, v in zip(model.theta_alpha_names, model.theta_alpha(), strict=True):
        values[n] = float(v)
    for n, v in zip(model.theta_p_names, model.theta_p(), strict=True):
        if n in values and not np.isclose(values[n], float(v), rtol=1e-9, atol=0.0):
            msg = f"robot model {model.name}: {n} differs between θ_p and θ_α"
            raise ModelError(msg)
        values[n] = float(v)
    return np.array([values[n] for n in names], dtype=np.float64)


def _segment_equations(
    model: RobotModel,
    names: tuple[str, ...],
    *,
    t: FloatArray,
    q: FloatArray,
    u: FloatArray,
    qd: FloatArray,
    settings: IdentifySettings,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None:
    """Window equations of one gap-free segment: A (W, n, P), b (W, n), t_a, t_b."""
    n = q.shape[1]
    P = len(names)
    Yp = model.Y_p(q, qd)  # (N, n, P_p), p = Y_p θ_p (2)
    Ya = model.Y_alpha(q, qd)  # (N, n, A), α = Y_α θ_α (3)
    col_p = [names.index(nm) for nm in model.theta_p_names]
    col_a = [names.index(nm) for nm in model.theta_alpha_names]
    dt = np.diff(t)
    # cumulative integrals from the segment start: trapezoid for Y_α, ZOH for u
    Ia = np.zeros((t.shape[0], n, Ya.shape[2]))
    Ia[1:] = np.cumsum(0.5 * (Ya[1:] + Ya[:-1]) * dt[:, None, None], axis=0)
    Iu = np.zeros((t.shape[0], n))
    Iu[1:] = np.cumsum(u[:-1] * dt[:, None], axis=0)
    # window bounds: skip the edges where the velocity fit is one-sided
    edge = settings.smooth_s if settings.velocity == "fit" else 0.0
    lo = t[0] + edge
    hi = t[-1] - edge
    if settings.t_start_s is not None:
        lo = max(lo, settings.t_start_s)
    if settings.t_stop_s is not None:
        hi = min(hi, settings.t_stop_s)
    n_win = int(np.floor((hi - lo) / settings.window_s + 1e-9))
    if n_win < 1:
        return None
    ta_req = lo + settings.window_s * np.arange(n_win)
    ia = np.searchsorted(t, ta_req)
    ib = np.searchsorted(t, ta_req + settings.window_s)
    ib = np.minimum(ib, t.shape[0] - 1)
    keep = ib > ia
    ia, ib = ia[keep], ib[keep]
    if ia.size == 0:
        return None
    A = np.zeros((ia.size, n, P))
    # Y_p(t_b) − Y_p(t_a) + ∫ Y_α dt   (integral form of (6))
    A[:, :, col_p] += Yp[ib] - Yp[ia]
    A[:, :, col_a] += Ia[ib] - Ia[ia]
    if settings.latency_s:
        # the torque acting at t is the command logged at t − latency: ∫_{t_a−L}^{t_b−L} u dt
        # (the ZOH integral is piecewise linear in t, so interpolating it is exact)
        L = settings.latency_s
        b = np.stack(
            [
                np.interp(t[ib] - L, t, Iu[:, j]) - np.interp(t[ia] - L, t, Iu[:, j])
                for j in range(n)
            ],
            axis=1,
        )
    else:
        b = Iu[ib] - Iu[ia]  # ∫ u dt
    return A, b, t[ia], t[ib]


def build_equations(
    model: RobotModel,
    t_s: FloatArray,
    q: FloatArray,
    u: FloatArray,
    *,
    qd: FloatArray | None = None,
    segments: Sequence[tuple[int, int]] | None = None,
    settings: IdentifySettings | None = None,
) -> tuple[WindowEquations, FloatArray]:
    """Window equations of a log, and the velocities used (N, n).

    ``t_s``: (N,) seconds; ``q``, ``u``: (N, n) in the model's joint order;
    ``qd`` is required for ``velocity="given"``.
    """
    s = settings or IdentifySettings()
    s.check()
    t = np.asarray(t_s, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    n = len(model.joint_names)
    if q.ndim != 2 or q.shape[1] != n or u.shape != q.shape or t.shape[0] != q.shape[0]:
        msg = f"identify: q, u must be (N, {n}) and t (N,), got {q.shape}, {u.shape}, {t.shape}"
        raise SignalError(msg)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(u)) and np.all(np.isfinite(t))):
        raise SignalError("identify: the log has NaN or infinite positions/torques/times")
    if np.any(np.diff(t) <= 0):
        raise SignalError("identify: time stamps must increase strictly")
    segs = list(segments) if segments else [(0, t.shape[0])]
    names = parameter_names(model)
    qd_all = np.zeros_like(q)
    As, bs, tas, tbs = [], [], [], []
    for a, z in segs:
        if z - a < 3:
            continue
        ts, qs, us = t[a:z], q[a:z], u[a:z]
        if s.velocity == "given":
            if qd is None:
                raise UsageError("--velocity given needs velocities in the log")
            qds = np.asarray(qd, dtype=np.float64)[a:z]
        elif s.velocity == "fit":
            qds = smooth_velocity(ts, qs, s.smooth_s)
        else:
            qds = backward_velocity(ts, qs)
        qd_all[a:z] = qds
        eq = _segment_equations(model, names, t=ts, q=qs, u=us, qd=qds, settings=s)
        if eq is None:
            continue
        As.append(eq[0])
        bs.append(eq[1])
        tas.append(eq[2])
        tbs.append(eq[3])
    if not As:
        msg = (
            f"identify: the log is shorter than one {s.window_s} s window"
            " (after removing gaps and edges); record longer or use a shorter --window"
        )
        raise SignalError(msg)
    A3 = np.concatenate(As)
    b2 = np.concatenate(bs)
    W = A3.shape[0]
    eqs = WindowEquations(
        A=A3.reshape(W * n, len(names)),
        b=b2.reshape(W * n),
        joint=np.tile(np.arange(n), W),
        t_a=np.concatenate(tas),
        t_b=np.concatenate(tbs),
        names=names,
    )
    return eqs, qd_all


def _lstsq_cov(
    A: FloatArray, b: FloatArray, order: np.ndarray, n_joints: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """LS solution, covariance (max of iid and lag-1 Newey–West) and residuals."""
    m, k = A.shape
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    e = b - A @ x
    dof = max(m - k, 1)
    AtA_inv = np.linalg.pinv(A.T @ A)
    cov_iid = AtA_inv * float(e @ e) / dof
    # Newey–West, lag 1 along time within each joint (rows are window-major)
    g = A * e[:, None]
    S = g.T @ g
    for j in range(n_joints):
        gj = g[order == j]
        if gj.shape[0] > 1:
            c = gj[1:].T @ gj[:-1]
            S += 0.5 * (c + c.T)
    cov_nw = AtA_inv @ S @ AtA_inv * m / dof
    var: FloatArray = np.maximum(np.diag(cov_iid), np.diag(cov_nw))
    xs: FloatArray = np.asarray(x, dtype=np.float64)
    return xs, var, e


def identify_arrays(
    model: RobotModel,
    t_s: FloatArray,
    q: FloatArray,
    u: FloatArray,
    *,
    qd: FloatArray | None = None,
    segments: Sequence[tuple[int, int]] | None = None,
    settings: IdentifySettings | None = None,
) -> Identification:
    """Identify θ from a healthy log given as arrays (see module docstring).

    ``model`` supplies the regressors and the prior (kept for coefficients the log
    does not excite). Joint columns of ``q``/``u`` are in ``model.joint_names``
    order; map them by name before calling.
    """
    s = settings or IdentifySettings()
    eqs, _ = build_equations(model, t_s, q, u, qd=qd, segments=segments, settings=s)
    names = eqs.names
    n = len(model.joint_names)
    prior = _prior(model, names)
    A, b, joint = eqs.A, eqs.b, eqs.joint
    P = len(names)
    norms = np.linalg.norm(A, axis=0)
    status: dict[str, str] = {}
    free = np.ones(P, dtype=bool)
    tiny = 1e-12 * max(float(norms.max()), 1e-300)
    for k in range(P):
        if norms[k] <= tiny:
            free[k] = False
            status[names[k]] = "not excited by the log (zero regressor column)"
    if not np.any(np.abs(b) > 0):
        raise SignalError("identify: all torques are zero: the log does not excite the robot")
    fixed_val = prior.copy()
    theta = prior.copy()
    se = np.full(P, np.nan)
    w_row = np.ones(A.shape[0])
    condition = float("nan")
    # iterate: solve, check bounds and relative standard errors, fix the worst
    for _ in range(2 * P + 2):
        idx = np.flatnonzero(free)
        if idx.size == 0:
            break
        rhs = b - A[:, ~free] @ fixed_val[~free]
        Af = A[:, idx] / norms[idx]
        # pass 1: OLS to estimate per-joint noise; pass 2: weighted
        x, _, e = _lstsq_cov(Af, rhs, joint, n)
        sig = np.array([np.sqrt(np.mean(e[joint == j] ** 2)) for j in range(n)])
        floor = max(float(sig.max()) * 1e-3, 1e-300)
        w_row = 1.0 / np.maximum(sig, floor)[joint]
        x, var, _ = _lstsq_cov(Af * w_row[:, None], rhs * w_row, joint, n)
        sv = np.linalg.svd(Af * w_row[:, None], compute_uv=False)
        condition = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
        est = x / norms[idx]
        sd = np.sqrt(var) / norms[idx]
        theta[idx] = est
        se[idx] = sd
        scale = np.maximum(np.abs(prior[idx]), np.abs(est))
        rel = np.where(scale > 0, sd / np.maximum(scale, 1e-300), np.inf)
        worst = int(np.argmax(rel))
        if rel[worst] > s.max_rel_se:
            k = int(idx[worst])
            free[k] = False
            fixed_val[k] = prior[k]
            status[names[k]] = (
                f"not identifiable from this log (relative standard error {rel[worst]:.0%}"
                f" > {s.max_rel_se:.0%}); prior kept"
            )
            continue
        # physical bounds
        if s.bounds:
            viol = [
                int(k)
                for k in idx
                if (names[k] in _POSITIVE and theta[k] <= 0)
                or (names[k].startswith(_NONNEGATIVE_PREFIXES) and theta[k] < 0)
            ]
            if viol:
                kb = max(viol, key=lambda kk: float(abs(theta[kk])) / max(float(se[kk]), 1e-300))
                free[kb] = False
                friction = names[kb].startswith(_NONNEGATIVE_PREFIXES)
                fixed_val[kb] = 0.0 if friction else prior[kb]
                status[names[kb]] = (
                    f"out of physical range (estimate {theta[kb]:.3g} ± {se[kb]:.2g});"
                    + (" held at 0" if friction else " prior kept")
                )
                continue
        break
    theta = np.where(free, theta, fixed_val)
    se = np.where(free, se, np.nan)
    for kf in np.flatnonzero(free):
        status[names[int(kf)]] = "identified"
    W = eqs.t_a.shape[0]
    T = (eqs.t_b - eqs.t_a)[:, None]
    measured = b.reshape(W, n) / T
    predicted = (A @ theta).reshape(W, n) / T
    predicted_prior = (A @ prior).reshape(W, n) / T
    rms = np.sqrt(np.mean((predicted - measured) ** 2, axis=0))
    rms_prior = np.sqrt(np.mean((predicted_prior - measured) ** 2, axis=0))
    return Identification(
        names=names,
        theta=theta,
        prior=prior,
        se=se,
        identified=free.copy(),
        status={nm: status[nm] for nm in names},
        joint_names=tuple(model.joint_names),
        rms=rms,
        rms_prior=rms_prior,
        t_mid=0.5 * (eqs.t_a + eqs.t_b),
        measured=measured,
        predicted=predicted,
        predicted_prior=predicted_prior,
        condition=condition,
        n_windows=W,
        settings=s,
    )
