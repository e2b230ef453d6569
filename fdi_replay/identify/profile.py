"""Identify a robot profile from one or several healthy logs: dynamics, actuator, noise.

The objective is the residual itself. For a fault-free log the nominal residual (4)
is, from (5), the first-order lag L_K = K/(s + K) of the torque the model does not
explain::

    r = L_K[u_a − α̂] − K (p̂ − L_K[p̂])            (4), with p̂ − p̂(0), r(0) = 0

with u_a the torque the joint receives (discretised as the observers do: u held over
each sample, α̂ by the trapezoid rule, dp̂/dt = Δp̂/h over the sample). Both
p̂ = Y_p θ_p and α̂ = Y_α θ_α are linear in the coefficients, so r is linear in
θ = (a1 … a6, Fv_i, Fc_i, offsets o_i): each
coefficient's column is its regressor passed through the same filters, and least
squares over all healthy samples of all logs and joints (one shared θ, so a passive
joint is fixed in scale by the driven one) minimises exactly the residual the
detector will see, at the gain ``K`` it will run with. Coulomb friction is smooth,
F_c tanh(q̇/v_s). Each joint has a static torque offset o_i (a column of ones).

*Actuator.* u_a = k·L_τ[u](t − d) − o: a dead time d and a first-order lag τ between
the logged command and the joint's torque, per joint, chosen on a grid by the
residual they leave at K ≥ 50 s⁻¹ (a 0.2 s lag would not resolve milliseconds; the
columns do not depend on them, so each candidate is one more least-squares solve);
the simplest candidate whose residual is within
:data:`SIGNIFICANT` noise variances of one effective sample of the best is kept,
so a delay the logs cannot resolve stays 0. Joint 2's gain k₂ relative to joint 1's
is one more column (its own filtered torque), since one shared θ fixes the scale
by joint 1.

*Prior.* A weak ridge pulls each coefficient toward the prior model's value, scaled by
the prior's own size, so coefficients the logs do not excite stay near the prior
instead of wandering; its weight is small against well-excited columns, so a prior
far from the data (another lab's robot) does not hold the fit back.

*Uncertainty.* The filtered residual is a first-order lag of bandwidth K, so it holds
about one independent sample per 2/K seconds (n_eff = T·K/2); standard errors are
s²(AᵀA)⁻¹ with s² and AᵀA counted per effective sample, not per logged one.

*Fit quality.* Per joint R² = 1 − Σr²/Σ(L_K[u_a])² (uncentred): the share of the
filtered torque the model explains. Below 0.5 the profile is written with a warning.

*Threshold model.* With the identified model, the analysis's own residual (nominal
scheme, the same K, velocity method and detection filter) is computed on every
healthy log; per joint, non-negative least squares fits |r̄| with
c0 + c_qd|q̇| + c_qdd|q̈| + c_u|u| + c_du|Δu| + c_qddh|q̈|h (the smoothed signals of
:func:`fdi_replay.detect.thresholds.threshold_features`), and the coefficients are scaled so
that the fault threshold clears the healthy residual with a margin: ``margin`` ×
the 99.9th percentile of |r̄|/h over all healthy samples, and at least the largest
|r̄|/h of any one log (the documented false-alarm target: no healthy sample of any
log above the fault threshold; one in a thousand within the margin).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fdi_replay.detect.filters import lowpass
from fdi_replay.errors import ModelError, UsageError
from fdi_replay.identify.profile_thresholds import healthy_residuals, threshold_model
from fdi_replay.identify.profile_toml import profile_toml
from fdi_replay.robots.base import FloatArray
from fdi_replay.robots.planar2r import PlanarTwoR
from fdi_replay.robots.profile import ActuatorModel, RobotProfile, delayed, lagged

__all__ = [
    "LogData",
    "Profile",
    "ProfileSettings",
    "healthy_residuals",
    "identify_profile",
    "lag_K",
    "profile_toml",
]

#: observer gains [1/s] tried when none is given (time constants 0.2 s to 20 ms)
K_GRID = (5.0, 10.0, 20.0, 50.0)
#: the detection delay the choice of K optimises the smallest detectable fault for [s]
DETECT_WITHIN_S = 0.15

#: the observer gain the actuator's delay and lag are chosen at (or the profile's, if
#: higher) [1/s]: the paper's K, a 20 ms time constant
ACTUATOR_K = 50.0

#: an actuator candidate must beat the simpler one by this many noise variances of one
#: effective (independent) sample of the filtered residual (one per 2/K s) to be chosen
SIGNIFICANT = 10.0

#: coefficient order of θ (offsets o1, o2 last)
NAMES = ("a1", "a2", "a3", "a4", "a5", "a6", "Fv1", "Fc1", "Fv2", "Fc2", "o1", "o2", "beta2")


@dataclass(frozen=True)
class ProfileSettings:
    """Settings of :func:`identify_profile` (times in seconds)."""

    K: float | None = None
    velocity: str = "savgol"
    window_s: float = 0.04
    coulomb_velocity: float = 0.05
    delays_s: tuple[float, ...] = (0.0, 0.0025, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.03)
    lags_s: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02, 0.04)
    prior_weight: float = 1e-3
    margin: float = 1.25
    skip_s: float = 0.3
    fit_gain: bool = True

    def check(self) -> None:
        """Raise :class:`UsageError` for out-of-range settings."""
        if self.K is not None and not (math.isfinite(self.K) and self.K > 0):
            raise UsageError(f"identify: --K must be a positive gain [1/s], not {self.K}")
        if not (math.isfinite(self.coulomb_velocity) and self.coulomb_velocity > 0):
            raise UsageError("identify: the Coulomb smoothing velocity must be > 0 rad/s")
        if not (math.isfinite(self.margin) and self.margin >= 1):
            raise UsageError(f"identify: --margin must be >= 1, not {self.margin}")


@dataclass
class LogData:
    """One healthy log's aligned samples (joints in model order)."""

    name: str
    t_s: FloatArray
    q: FloatArray
    qd: FloatArray
    u: FloatArray
    segments: list[tuple[int, int]]


@dataclass
class Profile:
    """The identified profile and how well it fits."""

    model: PlanarTwoR
    theta: FloatArray
    se: FloatArray
    prior: FloatArray
    r2: dict[str, float]
    rms: dict[str, float]
    per_log: list[dict[str, float | str]]
    actuator: ActuatorModel
    threshold_model: dict[str, dict[str, float]]
    settings: ProfileSettings
    warnings: list[str] = field(default_factory=list)
    curves: dict[str, dict[str, FloatArray]] = field(default_factory=dict)
    #: per joint the smallest step fault detected within DETECT_WITHIN_S [N·m]
    sensitivity: dict[str, float] = field(default_factory=dict)

    @property
    def names(self) -> tuple[str, ...]:
        """Coefficient names in θ order."""
        return NAMES


def lag_K(t: FloatArray, x: FloatArray, K: float, hold: str = "zoh") -> FloatArray:
    """L_K[x] from rest, ẏ = K(x − y), y(0) = 0 (the residual's own lag, (5)), exact
    over each sample interval for the value held there, as the observers hold it:
    ``"zoh"`` x_{k−1} (the command), ``"trapezoid"`` (x_{k−1} + x_k)/2 (α̂), or
    ``"given"`` (x_k is already the interval's value)."""
    xin = np.zeros_like(x, dtype=np.float64)
    if hold == "zoh":
        xin[1:] = x[:-1]
    elif hold == "trapezoid":
        xin[1:] = 0.5 * (x[:-1] + x[1:])
    else:
        xin[1:] = x[1:]
    y = lowpass(t, xin, 1.0 / K)  # y_k = y_{k−1} + (1 − e^{−K h})(xin_k − y_{k−1}), y_0 = 0
    return y


def _columns(log: LogData, K: float, vs: float) -> FloatArray:
    """A (N_used, 2, P): the filtered regressor of each coefficient, per joint."""
    shape = PlanarTwoR(1.0, 1.0, 1.0, 1.0, 1.0, (1.0, 1.0), (1.0, 1.0), a6=1.0,
                       coulomb_velocity=vs)  # fmt: skip
    Yp = shape.Y_p(log.q, log.qd)  # columns a1 a2 a3 a6
    Ya = shape.Y_alpha(log.q, log.qd)  # columns a2 a4 a5 Fv1 Fc1 Fv2 Fc2
    N = log.t_s.shape[0]
    P = len(NAMES) - 1  # the gain column is added per actuator candidate
    A = np.zeros((N, 2, P))
    p_idx = {0: 0, 1: 1, 2: 2, 3: 5}
    a_idx = {0: 1, 1: 3, 2: 4, 3: 6, 4: 7, 5: 8, 6: 9}
    for a, b in log.segments:
        t = log.t_s[a:b]
        for i in range(2):
            colp = np.zeros((b - a, P))
            cola = np.zeros((b - a, P))
            for src, dst in p_idx.items():
                colp[:, dst] += Yp[a:b, i, src]
            for src, dst in a_idx.items():
                cola[:, dst] += Ya[a:b, i, src]
            cola[:, 10 + i] = 1.0
            h = np.diff(t)
            for j in range(P):
                # (4) over a sample as the observers discretise it: r = L_K[u − α̂ − dp̂/dt]
                # with u held, α̂ by the trapezoid and dp̂/dt = Δp̂/h over the interval
                dp = np.zeros(b - a)
                dp[1:] = np.diff(colp[:, j]) / np.where(h > 0, h, np.inf)
                A[a:b, i, j] = lag_K(t, cola[:, j], K, "trapezoid") + lag_K(t, dp, K, "given")
    return A


def _used(log: LogData, skip_s: float) -> FloatArray:
    """Samples after each segment's start-up (the lag's transient from r(0) = 0)."""
    m = np.zeros(log.t_s.shape[0], dtype=bool)
    for a, b in log.segments:
        m[a:b] = log.t_s[a:b] >= log.t_s[a] + skip_s
    return m


def _applied(log: LogData, i: int, d: float, tau: float) -> FloatArray:
    out = np.zeros(log.t_s.shape[0])
    for a, b in log.segments:
        t = log.t_s[a:b]
        out[a:b] = lagged(t, delayed(t, log.u[a:b, i], d), tau)
    return out


def _target(log: LogData, i: int, d: float, tau: float, K: float) -> FloatArray:
    x = _applied(log, i, d, tau)
    out = np.zeros_like(x)
    for a, b in log.segments:
        out[a:b] = lag_K(log.t_s[a:b], x[a:b], K)
    return out


def _scale(prior: FloatArray, A: FloatArray, y: FloatArray) -> FloatArray:
    """Each coefficient's own size: the larger of |θ₀| and the value that would explain
    a tenth of the torque through its column alone (so a coefficient whose prior is 0 —
    an offset, a6 — has a size too); the gain term β₂ = 1 − k₂ (last) is of size 1."""
    y_rms = float(np.sqrt(np.mean(y * y))) if y.size else 0.0
    col_rms = np.sqrt(np.mean(A * A, axis=0)) if A.size else np.zeros(prior.shape)
    natural = np.where(col_rms > 0, 0.1 * y_rms / np.where(col_rms > 0, col_rms, 1.0), 0.0)
    out = np.maximum(np.abs(prior), natural)
    out = np.where(out > 0, out, 1.0)
    out[-1] = 1.0
    return out


def _solve(
    A: FloatArray, y: FloatArray, prior: FloatArray, weight: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Ridge toward the prior in scaled coefficients z = θ/s (s = :func:`_scale`):
    min |A s z − y|² + λ |z − θ₀/s|², λ = ``weight`` × the median squared column norm.
    Returns θ, the stacked scaled design (for the covariance) and s."""
    scale = _scale(prior, A, y)
    As = A * scale
    col = np.sqrt(np.sum(As * As, axis=0))
    lam = weight * float(np.median(col)) ** 2
    Am = np.vstack([As, np.sqrt(lam) * np.eye(A.shape[1])])
    ym = np.concatenate([y, np.sqrt(lam) * prior / scale])
    z, *_ = np.linalg.lstsq(Am, ym, rcond=None)
    return z * scale, Am, scale


def identify_profile(
    logs: Sequence[LogData],
    prior: PlanarTwoR,
    settings: ProfileSettings | None = None,
) -> Profile:
    """Identify dynamics, actuator and threshold model from healthy ``logs``.

    With ``settings.K = None`` the observer gain is chosen from :data:`K_GRID`: the one
    whose profile detects the smallest step fault within :data:`DETECT_WITHIN_S` (its
    threshold, at the healthy logs' median, over 1 − e^{−K(t − w/2)} of (5), summed
    over the joints relative to their torque scale).
    """
    s = settings or ProfileSettings()
    s.check()
    if not logs:
        raise UsageError("identify: give at least one healthy log")
    if s.K is not None:
        return _identify_at(logs, prior, s)
    tries = [_identify_at(logs, prior, dataclasses.replace(s, K=K)) for K in K_GRID]
    u_all = np.concatenate([log.u for log in logs])
    scale = np.sqrt(np.mean(u_all * u_all, axis=0))
    scale = np.where(scale > 0, scale, max(float(scale.max()), 1e-9))
    scores = [sum(p.sensitivity[j] / scale[i] for i, j in enumerate(prior.joint_names))
              for p in tries]  # fmt: skip
    return tries[int(np.argmin(scores))]


def _identify_at(logs: Sequence[LogData], prior: PlanarTwoR, s: ProfileSettings) -> Profile:
    """:func:`identify_profile` at one observer gain ``s.K``."""
    assert s.K is not None
    prior_theta = np.array(
        [prior.a1, prior.a2, prior.a3, prior.a4, prior.a5, prior.a6,
         prior.fv[0], prior.fc[0], prior.fv[1], prior.fc[1], 0.0, 0.0, 0.0]
    )  # fmt: skip
    cols = [_columns(log, s.K, s.coulomb_velocity) for log in logs]
    used = [_used(log, s.skip_s) for log in logs]
    if sum(int(m.sum()) for m in used) < 50:
        raise UsageError(
            "identify: the healthy logs hold fewer than 50 samples after start-up; give longer logs"
        )

    def stack(
        ys: list[FloatArray], joints: Sequence[int] = (0, 1), cols: list[FloatArray] = cols
    ) -> tuple[FloatArray, FloatArray]:
        # the last column is joint 2's actuator gain relative to joint 1's (its own
        # filtered torque on its rows: L[k u] = Aθ ⇔ L[u] = Aθ + (1 − k) L[u])
        blocks = []
        for c, m, yy in zip(cols, used, ys, strict=True):
            for i in joints:
                g = yy[m][:, i : i + 1] if (i == 1 and s.fit_gain) else np.zeros((int(m.sum()), 1))
                blocks.append(np.hstack([c[m][:, i, :], g]))
        A = np.concatenate(blocks)
        y = np.concatenate([yy[m][:, i] for yy, m in zip(ys, used, strict=True) for i in joints])
        return A, y

    # independent samples of the filtered residual: it is a first-order lag of
    # bandwidth K, so about one per 2/K seconds of log
    used_s = sum(float(np.sum(np.diff(log.t_s)[m[1:]])) for log, m in zip(logs, used, strict=True))
    # actuator per joint on the grid, θ refitted for every candidate of one joint; at
    # ACTUATOR_K at least, where the residual resolves a few milliseconds (a heavily
    # filtered residual barely tells a 10 ms delay from none)
    k_act = max(float(s.K), ACTUATOR_K)
    cols_act = cols if k_act == s.K else [_columns(log, k_act, s.coulomb_velocity) for log in logs]
    n_eff = max(used_s * k_act / 2.0, 2.0)
    grid = [(float(d), float(tau)) for d in s.delays_s for tau in s.lags_s]
    targets = {(i, k): [_target(log, i, *k, k_act) for log in logs] for i in range(2) for k in grid}
    best = [(0.0, 0.0), (0.0, 0.0)]
    for i in range(2):
        scores: dict[tuple[float, float], float] = {}
        for k in grid:
            trial = list(best)
            trial[i] = k
            ys = [
                np.column_stack([targets[(j, trial[j])][n] for j in range(2)])
                for n in range(len(logs))
            ]
            A, y = stack(ys, cols=cols_act)
            theta, _, _ = _solve(A, y, prior_theta, s.prior_weight)
            Ai, yi = stack(ys, (i,), cols=cols_act)
            e = yi - Ai @ theta
            scores[k] = float(e @ e)
        # the simplest actuator whose residual is not significantly worse than the
        # best one: within SIGNIFICANT noise variances of one effective sample
        top = min(scores, key=lambda k: scores[k])
        tol = SIGNIFICANT * scores[top] / n_eff
        simple = sorted(scores, key=lambda k: (k[1] > 0, k[0] + k[1]))
        best[i] = next(k for k in simple if scores[k] <= scores[top] + tol)
    ys = [np.column_stack([_target(log, j, *best[j], s.K) for j in range(2)]) for log in logs]
    A, y = stack(ys)
    # the data decide; where they do not determine a physical inertia matrix (a weakly
    # excited, collinear set), lean on the prior ten times harder until they do
    weight = s.prior_weight
    leaned = False
    while True:
        theta, Am, zscale = _solve(A, y, prior_theta, weight)
        try:
            model = _model_of(prior, theta, s)
            break
        except ModelError:
            if weight >= 1e3:
                raise
            weight *= 10.0
            leaned = True
    e = y - A @ theta
    # s² per effective sample (both joints' rows: 2·n_eff of them), less the parameters
    s2 = float(e @ e) / max(2.0 * n_eff - A.shape[1], 1.0)
    try:
        # (AᵀA) sums all N rows; scaled to the effective samples
        cov = s2 * (e.size / (2.0 * n_eff)) * np.linalg.pinv(Am.T @ Am)
    except np.linalg.LinAlgError:  # pragma: no cover - pinv does not fail on finite data
        cov = np.full((A.shape[1], A.shape[1]), np.inf)
    se = np.sqrt(np.clip(np.diag(cov), 0, None)) * zscale

    warnings: list[str] = []
    if leaned:
        warnings.append(
            "the healthy logs alone did not determine a physical inertia matrix; the fit"
            f" was pulled toward the prior model (ridge weight {weight:g} instead of"
            f" {s.prior_weight:g}): give logs that move both joints through a wider range"
        )
    r2: dict[str, float] = {}
    rms: dict[str, float] = {}
    for i, joint in enumerate(prior.joint_names):
        Ai, yi = stack(ys, (i,))
        ei = yi - Ai @ theta
        energy = float(yi @ yi)
        r2[joint] = 1.0 - float(ei @ ei) / energy if energy > 0 else 0.0
        rms[joint] = float(np.sqrt(np.mean(ei * ei)))
        if energy <= 0:
            r2[joint] = 0.0
        if energy > 0 and r2[joint] < 0.5:
            warnings.append(
                f"the model explains only {100 * r2[joint]:.0f} % of joint {joint}'s filtered"
                f" torque (R² = {r2[joint]:.2f}, residual RMS {rms[joint]:.3g} N·m): the fault"
                " thresholds there will be wide; see the identification report"
            )
    per_log: list[dict[str, float | str]] = []
    curves: dict[str, dict[str, FloatArray]] = {}
    for log, c, m, yy in zip(logs, cols, used, ys, strict=True):
        row: dict[str, float | str] = {"log": log.name, "duration_s": float(log.t_s[-1])}
        fitted = np.einsum("njp,p->nj", c, theta[:-1])
        fitted[:, 1] += theta[-1] * yy[:, 1]
        for i, joint in enumerate(prior.joint_names):
            ee = yy[m, i] - fitted[m, i]
            row[f"rms_{joint}"] = float(np.sqrt(np.mean(ee * ee))) if ee.size else 0.0
        per_log.append(row)
        curves[log.name] = {"t_s": log.t_s, "torque": yy, "model": fitted}
    actuator = ActuatorModel(
        delay_s=(best[0][0], best[1][0]),
        lag_s=(best[0][1], best[1][1]),
        offset=(float(theta[10]), float(theta[11])),
        gain=(1.0, 1.0 - float(theta[12])),
    )
    thresholds, h_median = threshold_model(logs, model, actuator, s)
    # the smallest step fault (5) brings over the median threshold within DETECT_WITHIN_S
    reach = 1.0 - math.exp(-float(s.K) * max(DETECT_WITHIN_S - s.window_s / 2, 1e-3))
    sensitivity = {j: h / reach for j, h in h_median.items()}
    profile = RobotProfile(
        actuator=actuator,
        threshold_model=thresholds,
        analysis={"K": s.K, "velocity": s.velocity, "window_s": s.window_s},
    )
    model = dataclasses.replace(model, profile=profile)
    model.extras["theta0_scale"] = 1.0
    return Profile(
        model=model,
        theta=theta,
        se=se,
        prior=prior_theta,
        r2=r2,
        rms=rms,
        per_log=per_log,
        actuator=actuator,
        threshold_model=thresholds,
        settings=s,
        warnings=warnings,
        curves=curves,
        sensitivity=sensitivity,
    )


def _model_of(prior: PlanarTwoR, theta: FloatArray, s: ProfileSettings) -> PlanarTwoR:
    v = dict(zip(NAMES, (float(x) for x in theta), strict=True))
    model = dataclasses.replace(
        prior,
        a1=v["a1"], a2=v["a2"], a3=v["a3"], a4=v["a4"], a5=v["a5"], a6=v["a6"],
        fv=(max(v["Fv1"], 0.0), max(v["Fv2"], 0.0)),
        fc=(max(v["Fc1"], 0.0), max(v["Fc2"], 0.0)),
        coulomb_velocity=s.coulomb_velocity,
        profile=None,
    )  # fmt: skip
    c2 = np.linspace(-1.0, 1.0, 201)
    m11 = model.a1 + 2 * model.a2 * c2
    m12 = model.a3 + model.a6 + model.a2 * c2
    if not (model.a3 > 0 and (m11 > 0).all() and (m11 * model.a3 - m12**2 > 0).all()):
        msg = (
            "identify: the healthy logs do not determine a physical inertia matrix "
            f"(a1={model.a1:.4g}, a2={model.a2:.4g}, a3={model.a3:.4g}, a6={model.a6:.4g} give"
            " an M(q) that is not positive definite); give logs that move both joints"
            " through a wider range, or a closer prior (--robot)"
        )
        raise ModelError(msg)
    return model
