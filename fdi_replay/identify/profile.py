"""Identify a robot profile from one or several healthy logs: dynamics, actuator, noise.

The objective is the residual itself. For a fault-free log the nominal residual (4)
is, from (5), the first-order lag L_K = K/(s + K) of the torque the model does not
explain::

    r = L_K[u_a − α̂] − K (p̂ − L_K[p̂])            (4), with p̂ − p̂(0), r(0) = 0

with u_a the torque the joint receives. Both p̂ = Y_p θ_p and α̂ = Y_α θ_α are linear
in the coefficients, so r is linear in θ = (a1 … a6, Fv_i, Fc_i, offsets o_i): each
coefficient's column is its regressor passed through the same filters, and least
squares over all healthy samples of all logs and joints (one shared θ, so a passive
joint is fixed in scale by the driven one) minimises exactly the residual the
detector will see, at the gain ``K`` it will run with. Coulomb friction is smooth,
F_c tanh(q̇/v_s). Each joint has a static torque offset o_i (a column of ones).

*Actuator.* u_a = L_τ[u](t − d) − o: a dead time d and a first-order lag τ between
the logged command and the joint's torque, per joint, chosen on a grid by the
residual they leave (the columns do not depend on them, so each candidate is one
more least-squares solve).

*Prior.* A weak ridge pulls each coefficient toward the prior model's value, scaled by
the prior's own size, so coefficients the logs do not excite stay near the prior
instead of wandering; its weight is small against well-excited columns, so a prior
far from the data (another lab's robot) does not hold the fit back.

*Uncertainty.* Standard errors from s²(AᵀA)⁻¹, inflated for the residual's serial
correlation by (1 + ρ)/(1 − ρ) (ρ its lag-1 autocorrelation): the filtered samples
are far from independent.

*Fit quality.* Per joint R² = 1 − Σr²/Σ(L_K[u_a])² (uncentred): the share of the
filtered torque the model explains. Below 0.5 the profile is written with a warning.

*Threshold model.* With the identified model, the analysis's own residual (nominal
scheme, the same K, velocity method and detection filter) is computed on every
healthy log; per joint, non-negative least squares fits |r̄| with
c0 + c_qd|q̇| + c_qdd|q̈| + c_u|u| + c_du|Δu| (the smoothed signals of
:func:`fdi_replay.detect.core.threshold_features`), and the coefficients are scaled so
that the fault threshold clears the healthy residual with a margin: ``margin`` ×
the 99.9th percentile of |r̄|/h over all healthy samples (the documented
false-alarm target: no healthy sample above the fault threshold once the margin
is taken, one in a thousand within it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fdi_replay.detect.filters import filter_signal, lowpass
from fdi_replay.errors import ModelError, UsageError
from fdi_replay.robots.base import FloatArray
from fdi_replay.robots.planar2r import PlanarTwoR
from fdi_replay.robots.profile import ActuatorModel, RobotProfile, delayed, lagged

__all__ = ["LogData", "Profile", "ProfileSettings", "identify_profile"]

#: coefficient order of θ (offsets o1, o2 last)
NAMES = ("a1", "a2", "a3", "a4", "a5", "a6", "Fv1", "Fc1", "Fv2", "Fc2", "o1", "o2")
_TERMS = ("c0", "c_qd", "c_qdd", "c_u", "c_du")


@dataclass(frozen=True)
class ProfileSettings:
    """Settings of :func:`identify_profile` (times in seconds)."""

    K: float = 10.0
    velocity: str = "savgol"
    window_s: float = 0.04
    coulomb_velocity: float = 0.05
    delays_s: tuple[float, ...] = (0.0, 0.0025, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.03)
    lags_s: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02)
    prior_weight: float = 1e-3
    margin: float = 1.25
    skip_s: float = 0.3

    def check(self) -> None:
        """Raise :class:`UsageError` for out-of-range settings."""
        if not (math.isfinite(self.K) and self.K > 0):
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

    @property
    def names(self) -> tuple[str, ...]:
        """Coefficient names in θ order."""
        return NAMES


def _lag_K(t: FloatArray, x: FloatArray, K: float) -> FloatArray:
    """L_K[x] from rest: ẏ = K(x − y), y(0) = 0 (the residual's own lag, (5))."""
    y = lowpass(np.concatenate(([t[0]], t)), np.concatenate(([0.0], x)), 1.0 / K)
    out: FloatArray = y[1:]
    return out


def _columns(log: LogData, K: float, vs: float) -> tuple[FloatArray, list[slice]]:
    """A (N_used, 2, P): the filtered regressor of each coefficient, per joint."""
    shape = PlanarTwoR(1.0, 1.0, 1.0, 1.0, 1.0, (1.0, 1.0), (1.0, 1.0), a6=1.0,
                       coulomb_velocity=vs)  # fmt: skip
    Yp = shape.Y_p(log.q, log.qd)  # columns a1 a2 a3 a6
    Ya = shape.Y_alpha(log.q, log.qd)  # columns a2 a4 a5 Fv1 Fc1 Fv2 Fc2
    N = log.t_s.shape[0]
    P = len(NAMES)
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
            for j in range(P):
                pj = colp[:, j] - colp[0, j]
                # (4): r = L_K[u − α̂] − K(p̂ − L_K[p̂]); the α̂ and p̂ parts of θ_j
                A[a:b, i, j] = _lag_K(t, cola[:, j], K) + K * (pj - _lag_K(t, pj, K))
    return A, []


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
        out[a:b] = _lag_K(log.t_s[a:b], x[a:b], K)
    return out


def _scale(prior: FloatArray) -> FloatArray:
    """Each coefficient's own size: |θ₀| (a small fraction of the largest if θ₀ = 0)."""
    return np.abs(prior) + 1e-3 * max(float(np.abs(prior).max()), 1e-9)


def _solve(
    A: FloatArray, y: FloatArray, prior: FloatArray, weight: float
) -> tuple[FloatArray, FloatArray]:
    """Ridge toward the prior in scaled coefficients z = θ/s (s = :func:`_scale`):
    min |A s z − y|² + λ |z − θ₀/s|², λ = ``weight`` × the median squared column norm.
    Returns θ and the stacked scaled design (for the covariance)."""
    scale = _scale(prior)
    As = A * scale
    col = np.sqrt(np.sum(As * As, axis=0))
    lam = weight * float(np.median(col)) ** 2
    Am = np.vstack([As, np.sqrt(lam) * np.eye(A.shape[1])])
    ym = np.concatenate([y, np.sqrt(lam) * prior / scale])
    z, *_ = np.linalg.lstsq(Am, ym, rcond=None)
    return z * scale, Am


def identify_profile(
    logs: Sequence[LogData],
    prior: PlanarTwoR,
    settings: ProfileSettings | None = None,
) -> Profile:
    """Identify dynamics, actuator and threshold model from healthy ``logs``."""
    s = settings or ProfileSettings()
    s.check()
    if not logs:
        raise UsageError("identify: give at least one healthy log")
    prior_theta = np.array(
        [prior.a1, prior.a2, prior.a3, prior.a4, prior.a5, prior.a6,
         prior.fv[0], prior.fc[0], prior.fv[1], prior.fc[1], 0.0, 0.0]
    )  # fmt: skip
    cols = [_columns(log, s.K, s.coulomb_velocity)[0] for log in logs]
    used = [_used(log, s.skip_s) for log in logs]
    if sum(int(m.sum()) for m in used) < 50:
        raise UsageError(
            "identify: the healthy logs hold fewer than 50 samples after start-up; give longer logs"
        )

    def stack(
        ys: list[FloatArray], joints: Sequence[int] = (0, 1)
    ) -> tuple[FloatArray, FloatArray]:
        A = np.concatenate([c[m][:, i, :] for c, m in zip(cols, used, strict=True) for i in joints])
        y = np.concatenate([yy[m][:, i] for yy, m in zip(ys, used, strict=True) for i in joints])
        return A, y

    # actuator per joint on the grid; θ refitted for every candidate of one joint
    grid = [(float(d), float(tau)) for d in s.delays_s for tau in s.lags_s]
    targets = {(i, k): [_target(log, i, *k, s.K) for log in logs] for i in range(2) for k in grid}
    best = [(0.0, 0.0), (0.0, 0.0)]
    for _sweep in range(1):
        for i in range(2):
            scores: dict[tuple[float, float], float] = {}
            for k in grid:
                trial = list(best)
                trial[i] = k
                ys = [
                    np.column_stack([targets[(j, trial[j])][n] for j in range(2)])
                    for n in range(len(logs))
                ]
                A, y = stack(ys)
                theta, _ = _solve(A, y, prior_theta, s.prior_weight)
                Ai, yi = stack(ys, (i,))
                e = yi - Ai @ theta
                scores[k] = float(e @ e)
            # prefer the simplest model within 0.5 % of the best residual
            top = min(scores.values())
            simple = sorted(scores, key=lambda k: (k[1] > 0, k[0] + k[1]))
            best[i] = next(k for k in simple if scores[k] <= 1.005 * top)
    ys = [np.column_stack([_target(log, j, *best[j], s.K) for j in range(2)]) for log in logs]
    A, y = stack(ys)
    theta, Am = _solve(A, y, prior_theta, s.prior_weight)
    e = y - A @ theta
    rho = float(np.corrcoef(e[:-1], e[1:])[0, 1]) if e.size > 3 else 0.0
    rho = min(max(rho, 0.0), 0.999)
    dof = max(e.size - A.shape[1], 1)
    s2 = float(e @ e) / dof * (1 + rho) / (1 - rho)
    try:
        cov = s2 * np.linalg.pinv(Am.T @ Am)
    except np.linalg.LinAlgError:  # pragma: no cover - pinv does not fail on finite data
        cov = np.full((A.shape[1], A.shape[1]), np.inf)
    se = np.sqrt(np.clip(np.diag(cov), 0, None)) * _scale(prior_theta)

    model = _model_of(prior, theta, s)
    warnings: list[str] = []
    r2: dict[str, float] = {}
    rms: dict[str, float] = {}
    for i, joint in enumerate(prior.joint_names):
        Ai, yi = stack(ys, (i,))
        ei = yi - Ai @ theta
        energy = float(yi @ yi)
        r2[joint] = 1.0 - float(ei @ ei) / energy if energy > 0 else 0.0
        rms[joint] = float(np.sqrt(np.mean(ei * ei)))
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
        fitted = np.einsum("njp,p->nj", c, theta)
        for i, joint in enumerate(prior.joint_names):
            ee = yy[m, i] - fitted[m, i]
            row[f"rms_{joint}"] = float(np.sqrt(np.mean(ee * ee))) if ee.size else 0.0
        per_log.append(row)
        curves[log.name] = {"t_s": log.t_s, "torque": yy, "model": fitted}
    actuator = ActuatorModel(
        delay_s=(best[0][0], best[1][0]),
        lag_s=(best[0][1], best[1][1]),
        offset=(float(theta[10]), float(theta[11])),
    )
    thresholds = _threshold_model(logs, model, actuator, s)
    profile = RobotProfile(
        actuator=actuator,
        threshold_model=thresholds,
        analysis={"K": s.K, "velocity": s.velocity, "window_s": s.window_s},
    )
    import dataclasses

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
    )


def _model_of(prior: PlanarTwoR, theta: FloatArray, s: ProfileSettings) -> PlanarTwoR:
    import dataclasses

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


def healthy_residuals(
    log: LogData, model: PlanarTwoR, actuator: ActuatorModel, s: ProfileSettings
) -> tuple[FloatArray, NDArray[np.bool_], FloatArray]:
    """(r̄, blanked mask, u_a) of the analysis's nominal residual on one healthy log."""
    from fdi_replay.detect.thresholds import blank_mask
    from fdi_replay.observers import ObserverSettings, run_observer
    from fdi_replay.robots.profile import apply_actuator

    ua = apply_actuator(log.t_s, log.u, actuator, log.segments)
    res = run_observer(
        model, log.t_s, log.q, log.qd, ua, scheme="nominal",
        settings=ObserverSettings(K=s.K), segments=log.segments,
    )  # fmt: skip
    rf = filter_signal(
        log.t_s, res.r, window_s=s.window_s, lowpass_tau_s=0.0, segments=log.segments
    )
    blanked = blank_mask(log.t_s, log.segments, max(0.1, 3.0 / s.K))
    return rf, blanked, ua


def _threshold_model(
    logs: Sequence[LogData], model: PlanarTwoR, actuator: ActuatorModel, s: ProfileSettings
) -> dict[str, dict[str, float]]:
    from fdi_replay.detect.core import threshold_features

    feats: list[list[FloatArray]] = [[], []]
    target: list[list[FloatArray]] = [[], []]
    for log in logs:
        rf, blanked, ua = healthy_residuals(log, model, actuator, s)
        fx = threshold_features(log.t_s, log.qd, ua, s.window_s, log.segments)
        live = ~blanked
        for i in range(2):
            X = np.column_stack(
                [np.ones(int(live.sum()))]
                + [np.abs(fx[i][k][live]) for k in ("qd", "qdd", "u", "du")]
            )
            feats[i].append(X)
            target[i].append(np.abs(rf[live, i]))
    out: dict[str, dict[str, float]] = {}
    for i, joint in enumerate(model.joint_names):
        X = np.concatenate(feats[i])
        y = np.concatenate(target[i])
        c = _nnls(X, y)
        if c[0] <= 0:
            c[0] = max(float(np.median(y)), 1e-6)
        h = X @ c
        ratio = np.quantile(y / np.maximum(h, 1e-12), 0.999)
        c *= s.margin * max(float(ratio), 1e-6)
        out[joint] = {k: float(v) for k, v in zip(_TERMS, c, strict=True) if v > 0 or k == "c0"}
    return out


def _nnls(X: FloatArray, y: FloatArray, iters: int = 200) -> FloatArray:
    """Non-negative least squares by projected coordinate descent on scaled columns."""
    scale = np.sqrt(np.sum(X * X, axis=0)) + 1e-300
    Xs = X / scale
    c = np.zeros(X.shape[1])
    G = Xs.T @ Xs
    b = Xs.T @ y
    for _ in range(iters):
        for j in range(X.shape[1]):
            c[j] = max(0.0, c[j] + (b[j] - G[j] @ c) / G[j, j])
    out: FloatArray = c / scale
    return out


def profile_toml(p: Profile, *, name: str, provenance: dict[str, str] | None = None) -> str:
    """The robot file of an identified profile (loaded by ``--robot FILE``)."""
    from fdi_replay import __version__
    from fdi_replay.tomlw import toml_key, toml_string, toml_value

    m = p.model
    c = m.coefficients()
    lines = [
        f"# Robot profile identified by fdi-replay {__version__} from healthy logs",
        "# (`fdi-replay identify`). Use it with: fdi-replay LOG --robot THIS_FILE",
        "",
        "[robot]",
        'kind = "planar2r"',
        f"name = {toml_string(name)}",
        f"joints = {toml_value(list(m.joint_names))}",
        f"actuated = {toml_value(list(m.actuated))}",
        "",
        "[coefficients]",
        *(f"{k} = {toml_value(float(c[k]))}" for k in ("a1", "a2", "a3", "a4", "a5", "a6")),
        "",
        "[friction]",
        f"viscous = {toml_value([float(c['Fv1']), float(c['Fv2'])])}",
        f"coulomb = {toml_value([float(c['Fc1']), float(c['Fc2'])])}",
        f"coulomb_velocity = {toml_value(float(m.coulomb_velocity))}",
        "",
        "# the torque each joint receives: lag(command(t − delay)) − offset",
        "[actuator]",
        f"delay_s = {toml_value([float(x) for x in p.actuator.delay_s])}",
        f"lag_s = {toml_value([float(x) for x in p.actuator.lag_s])}",
        f"offset_Nm = {toml_value([float(x) for x in p.actuator.offset])}",
        "",
        "# what the threshold model was fitted with; the analysis uses it by default",
        "[analysis]",
        f"K = {toml_value(float(p.settings.K))}",
        f"velocity = {toml_string(p.settings.velocity)}",
        f"window_s = {toml_value(float(p.settings.window_s))}",
    ]
    for joint, coeffs in p.threshold_model.items():
        lines += ["", f"[threshold_model.{toml_key(joint)}]"]
        lines += [f"{k} = {toml_value(float(v))}" for k, v in coeffs.items()]
    lines += [
        "",
        "[meta]",
        f"written_by = {toml_string(f'fdi-replay {__version__} identify')}",
        f"method = {toml_string('least squares on the filtered residual (4)-(5)')}",
        "suggested_theta0_scale = 1.0",
        f"margin = {toml_value(float(p.settings.margin))}",
        f"warnings = {toml_value(list(p.warnings))}",
        "",
        "[meta.standard_error]",
        *(f"{toml_key(n)} = {toml_value(float(v))}" for n, v in zip(NAMES, p.se, strict=True)),
        "",
        "[meta.prior]",
        *(f"{toml_key(n)} = {toml_value(float(v))}" for n, v in zip(NAMES, p.prior, strict=True)),
        "",
        "[meta.fit]",
        "# share of each joint's filtered torque the model explains (uncentred R²)",
        *(f"r2.{toml_key(j)} = {toml_value(float(v))}" for j, v in p.r2.items()),
        *(f"rms_Nm.{toml_key(j)} = {toml_value(float(v))}" for j, v in p.rms.items()),
    ]
    for k, v in (provenance or {}).items():
        if k == "logs":
            continue
        lines.append(f"provenance.{toml_key(k)} = {toml_string(str(v))}")
    lines.append(f"logs = {toml_value([str(r['log']) for r in p.per_log])}")
    return "\n".join(lines) + "\n"
