"""Study: identify the real DFKI Pendubot from a healthy run, then look for injected pulses.

``python -m fdi_replay.identify.dfki [FOLDER] [--json FILE] [--report DIR]`` with
FOLDER the ``dfki_pendubot`` folder of the shared real logs (found next to the
repository by default). Steps:

1. Identify from ``unperturbed_ilqr_experiment02.csv`` with the lab's own model
   (built-in robot ``dfki_pendubot``) as the prior, for three choices of ``u``:
   ``tau_con`` (the command the controller sent; it already contains the friction
   compensation — ``tau_con2`` equals ``tau_fric2`` sample for sample), ``tau_con +
   tau_fric`` (counts the compensation twice) and ``tau_meas`` (the motor's
   current-based torque reading). ``tau_con`` is the right ``u`` for fault
   detection: the pulses are added after it is logged, so u − applied = −tau_pert
   is the fault the residual must show; ``tau_meas`` would contain the pulse.
2. Run the nominal residual (4) with the identified model on the two perturbed
   runs (u = tau_con, zero-phase Savitzky–Golay velocities) and compare it with
   what (5) predicts for u_f = −tau_pert: a first-order lag with K = 50.
3. Measure what limits it: the lag of the measured motor torque behind the
   command, the time-stamp jitter, the friction compensation level, the residual
   of the healthy run (its 0.1 s moving-average envelope is the smallest threshold
   that raises no false alarm there).
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdi_replay.errors import LogReadError
from fdi_replay.identify import IdentifySettings, identified_model, identify_arrays
from fdi_replay.robots.base import FloatArray
from fdi_replay.robots.planar2r import PlanarTwoR

__all__ = ["UNPERTURBED", "PulseFinding", "command_lag", "find_folder", "study", "summary_text"]

UNPERTURBED = "unperturbed_ilqr_experiment02.csv"
PERTURBED = ("perturbed_experiment01.csv", "perturbed_experiment05.csv")
K = 50.0  # the paper's residual gain
SMOOTH_S = 0.1  # moving average for the visibility check [s]


@dataclass(frozen=True)
class PulseFinding:
    """One injected pulse and what the residual showed while it acted."""

    run: str
    joint: str
    start_s: float
    end_s: float
    peak: float  # max |tau_pert| [N·m]
    expected_mean: float  # mean of the lagged −tau_pert over the pulse (5)
    residual_mean: float  # mean of the 0.1 s moving average of r over the pulse
    residual_max: float  # max |moving average of r| over the pulse
    outside_max: float  # max |moving average of r| elsewhere in the same run
    healthy_envelope: float  # max |moving average of r| in the unperturbed run
    right_sign: bool
    above_envelope: bool  # right sign and above the healthy run's envelope
    detectable: bool  # right sign and above everything else in the same run


def find_folder(start: Path | None = None) -> Path | None:
    """``shared/realdata/dfki_pendubot`` beside the repository (or ``None``)."""
    here = (start or Path(__file__)).resolve()
    for parent in [here, *here.parents]:
        cand = parent / "shared" / "realdata" / "dfki_pendubot"
        if (cand / UNPERTURBED).is_file():
            return cand
        cand = parent.parent / "shared" / "realdata" / "dfki_pendubot"
        if (cand / UNPERTURBED).is_file():
            return cand
    return None


def _columns(path: Path) -> dict[str, FloatArray]:
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (OSError, ValueError) as err:
        raise LogReadError(f"{path}: cannot read the CSV: {err}") from err
    return {str(c): df[c].to_numpy(dtype=np.float64) for c in df.columns}


def _perturbed_run(path: Path) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """t [s from the start], measured q, commanded u and the injected perturbation."""
    cp = _columns(path)
    t = cp["time"] - cp["time"][0]
    q = np.stack([cp["pos_meas1"], cp["pos_meas2"]], axis=1)
    u = np.stack([cp["tau_con1"], cp["tau_con2"]], axis=1)
    pert = np.stack([cp["tau_pert1"], cp["tau_pert2"]], axis=1)
    return t, q, u, pert


def command_lag(cmd: FloatArray, meas: FloatArray, max_lag: int = 20) -> tuple[int, float, float]:
    """Lag (samples) that best aligns ``meas`` behind ``cmd``; RMS gap at 0 and at that lag."""

    def rms(lag: int) -> float:
        a = meas[lag:]
        b = cmd[: cmd.shape[0] - lag]
        return float(np.sqrt(np.mean((a - b) ** 2)))

    best = min(range(max_lag + 1), key=rms)
    return best, rms(0), rms(best)


def _moving_average(x: FloatArray, t: FloatArray, width_s: float) -> FloatArray:
    n = max(1, round(width_s / float(np.median(np.diff(t)))))
    k = np.ones(n) / n
    out: FloatArray = np.stack(
        [np.convolve(x[:, j], k, mode="same") for j in range(x.shape[1])], axis=1
    )
    return out


def _lag(uf: FloatArray, t: FloatArray) -> FloatArray:
    """(5): ṙ = −K r + K u_f with u_f held over each sample."""
    r = np.zeros_like(uf)
    for k in range(1, t.shape[0]):
        a = math.exp(-K * (t[k] - t[k - 1]))
        r[k] = a * r[k - 1] + (1.0 - a) * uf[k - 1]
    return r


def _residual(
    model: PlanarTwoR, t: FloatArray, q: FloatArray, u: FloatArray, latency_s: float = 0.0
) -> FloatArray:
    """Nominal residual (4); ``latency_s`` < 0 takes the command as acting that much earlier."""
    from fdi_replay.differentiate import differentiate
    from fdi_replay.observers import run_observer

    if latency_s:
        u = np.stack([np.interp(t - latency_s, t, u[:, j]) for j in range(u.shape[1])], axis=1)
    qd = differentiate(t, q, "savgol", window=9, order=2)
    res = run_observer(model, t, q, qd, u, scheme="nominal")
    r: FloatArray = np.asarray(res.r, dtype=np.float64)
    return r


def study(folder: Path, *, window_s: float = 0.2) -> dict[str, Any]:
    """Run the study (see the module docstring); returns a JSON-ready dict."""
    from fdi_replay.robots.loader import load_robot

    prior = load_robot("dfki_pendubot")
    out: dict[str, Any] = {"folder": str(folder), "window_s": window_s, "K": K}
    c = _columns(folder / UNPERTURBED)
    t = c["time"] - c["time"][0]
    q = np.stack([c["pos_meas1"], c["pos_meas2"]], axis=1)
    choices = {
        "tau_con": np.stack([c["tau_con1"], c["tau_con2"]], axis=1),
        "tau_con+tau_fric": np.stack(
            [c["tau_con1"] + c["tau_fric1"], c["tau_con2"] + c["tau_fric2"]], axis=1
        ),
        "tau_meas": np.stack([c["tau_meas1"], c["tau_meas2"]], axis=1),
    }
    settings = IdentifySettings(window_s=window_s)
    fits: dict[str, Any] = {}
    best = None
    for name, u in choices.items():
        res = identify_arrays(prior, t, q, u, settings=settings)
        fits[name] = {
            "rms_Nm": [float(x) for x in res.rms],
            "rms_prior_Nm": [float(x) for x in res.rms_prior],
            "rms_measured_Nm": [float(x) for x in np.sqrt(np.mean(res.measured**2, axis=0))],
            "identified": {
                n: [float(v), float(s)]
                for n, v, s, ok in zip(res.names, res.theta, res.se, res.identified, strict=True)
                if ok
            },
            "prior": {n: float(v) for n, v in zip(res.names, res.prior, strict=True)},
        }
        if name == "tau_con":
            best = res
    assert best is not None
    out["fit"] = fits
    out["tau_con2_equals_tau_fric2"] = bool(np.array_equal(c["tau_con2"], c["tau_fric2"]))
    model = identified_model(prior, best, label="dfki_pendubot-identified")
    out["identified_model"] = model.coefficients()

    # latency with different identification latencies (u = tau_con)
    out["latency_scan"] = {
        f"{1e3 * L:.1f} ms": [
            float(x)
            for x in identify_arrays(
                prior, t, q, choices["tau_con"],
                settings=IdentifySettings(window_s=window_s, latency_s=L),
            ).rms
        ]
        for L in (-0.015, -0.01, -0.0075, -0.005, -0.0025, 0.0, 0.0025, 0.005, 0.0075, 0.01)
    }  # fmt: skip
    lags = {}
    for j in (1, 2):
        lag, r0, rb = command_lag(c[f"tau_con{j}"], c[f"tau_meas{j}"])
        dt = float(np.median(np.diff(t)))
        lags[f"joint{j}"] = {"lag_samples": lag, "lag_ms": 1e3 * lag * dt,
                             "rms_gap_at_0_Nm": r0, "rms_gap_at_lag_Nm": rb}  # fmt: skip
    out["motor_lag"] = lags
    dt = np.diff(t)
    out["timing"] = {
        "median_period_ms": 1e3 * float(np.median(dt)),
        "std_period_ms": 1e3 * float(np.std(dt)),
        "max_period_ms": 1e3 * float(np.max(dt)),
        "periods_over_1.5x": int(np.sum(dt > 1.5 * np.median(dt))),
    }
    out["friction_compensation_Nm"] = {
        f"joint{j}": float(np.median(np.abs(c[f"tau_fric{j}"]))) for j in (1, 2)
    }
    out["saturated_fraction_joint1"] = float(np.mean(np.abs(c["tau_con1"]) >= 4.99))

    # the healthy run's residual: the noise floor any threshold must clear
    r = _residual(model, t, q, choices["tau_con"])
    rm = _moving_average(r, t, SMOOTH_S)
    late = t > 0.2
    swing = late & (t < 4.0)
    top = t >= 4.5
    du = np.abs(np.diff(choices["tau_con"], axis=0, prepend=choices["tau_con"][:1]))
    envelope = np.abs(rm[late]).max(axis=0)
    out["healthy_residual"] = {
        f"joint{j + 1}": {
            "rms_swing_Nm": float(np.sqrt(np.mean(r[swing, j] ** 2))),
            "rms_top_Nm": float(np.sqrt(np.mean(r[top, j] ** 2))),
            "envelope_ma_Nm": float(envelope[j]),
            "corr_abs_r_with_command_steps": float(
                np.corrcoef(np.abs(r[late, j]), _moving_average(du, t, 0.02)[late, j])[0, 1]
            ),
        }
        for j in range(2)
    }

    pulses: list[PulseFinding] = []
    for run in PERTURBED:
        tp, qp, up, pert = _perturbed_run(folder / run)
        rp = _moving_average(_residual(model, tp, qp, up), tp, SMOOTH_S)
        expected = _moving_average(_lag(-pert, tp), tp, SMOOTH_S)  # u_f = −tau_pert
        for j in range(2):
            on = np.abs(pert[:, j]) > 0.05
            edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                em = float(expected[a:b, j].mean())
                rmean = float(rp[a:b, j].mean())
                rmax = float(np.abs(rp[a:b, j]).max())
                outside = float(np.abs(rp[(~on) & (tp > 0.2), j]).max())
                right = bool(np.sign(rmean) == np.sign(em))
                pulses.append(
                    PulseFinding(
                        run=run,
                        joint=f"joint{j + 1}",
                        start_s=float(tp[a]),
                        end_s=float(tp[b - 1]),
                        peak=float(np.abs(pert[a:b, j]).max()),
                        expected_mean=em,
                        residual_mean=rmean,
                        residual_max=rmax,
                        outside_max=outside,
                        healthy_envelope=float(envelope[j]),
                        right_sign=right,
                        above_envelope=right and rmax > float(envelope[j]),
                        detectable=right and rmax > max(float(envelope[j]), outside),
                    )
                )
    out["pulses"] = [asdict(p) for p in pulses]

    # the same with the command taken 10 ms earlier (the best latency of the fit)
    L = -0.01
    res_l = identify_arrays(
        prior, t, q, choices["tau_con"], settings=IdentifySettings(window_s=window_s, latency_s=L)
    )
    model_l = identified_model(prior, res_l)
    r_l = _residual(model_l, t, q, choices["tau_con"], L)
    env_l = np.abs(_moving_average(r_l, t, SMOOTH_S)[late]).max(axis=0)
    separable = 0
    for run in PERTURBED:
        tp, qp, up, pert = _perturbed_run(folder / run)
        rp = _moving_average(_residual(model_l, tp, qp, up, L), tp, SMOOTH_S)
        expected = _moving_average(_lag(-pert, tp), tp, SMOOTH_S)
        for j in range(2):
            on = np.abs(pert[:, j]) > 0.05
            edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                right = np.sign(rp[a:b, j].mean()) == np.sign(expected[a:b, j].mean())
                top = np.abs(rp[a:b, j]).max()
                rest = np.abs(rp[(~on) & (tp > 0.2), j]).max()
                separable += int(bool(right) and top > max(rest, env_l[j]))
    out["latency_compensated"] = {
        "latency_s": L,
        "rms_Nm": [float(x) for x in res_l.rms],
        "healthy_residual_rms_Nm": [float(x) for x in np.sqrt(np.mean(r_l[late] ** 2, axis=0))],
        "healthy_residual_rms_uncompensated_Nm": [
            float(x) for x in np.sqrt(np.mean(r[late] ** 2, axis=0))
        ],
        "envelope_ma_Nm": [float(x) for x in env_l],
        "detectable_pulses": separable,
        "pulses": len(pulses),
    }
    return out


def _fl(v: Any) -> str:
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_fl(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_fl(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def summary_text(s: dict[str, Any]) -> str:
    lines = [f"DFKI Pendubot study ({s['folder']}), windows of {s['window_s']} s"]
    for name, f in s["fit"].items():
        rms = ", ".join(f"{x:.3f}" for x in f["rms_Nm"])
        pri = ", ".join(f"{x:.3f}" for x in f["rms_prior_Nm"])
        mea = ", ".join(f"{x:.3f}" for x in f["rms_measured_Nm"])
        ids = ", ".join(
            f"{n}={v:.4g}±{100 * e / abs(v):.1f}% (lab {f['prior'][n]:.4g})"
            for n, (v, e) in f["identified"].items()
        )
        lines.append(f"  u = {name}: RMS error {rms} N·m (lab model {pri}; torque RMS {mea})")
        lines.append(f"      identified: {ids or 'nothing'}")
    lines.append(f"  tau_con2 == tau_fric2: {s['tau_con2_equals_tau_fric2']}")
    lines.append(f"  identification RMS vs assumed latency: {_fl(s['latency_scan'])}")
    for j, v in s["motor_lag"].items():
        lines.append(
            f"  {j}: tau_meas lags tau_con by {v['lag_samples']} samples ({v['lag_ms']:.1f} ms);"
            f" RMS gap {v['rms_gap_at_0_Nm']:.3f} N·m at 0, {v['rms_gap_at_lag_Nm']:.3f} at lag"
        )
    lines.append(f"  timing: {_fl(s['timing'])}")
    lines.append(f"  friction compensation |tau_fric| median: {_fl(s['friction_compensation_Nm'])}")
    for j, v in s["healthy_residual"].items():
        lines.append(
            f"  healthy residual {j}: RMS {v['rms_swing_Nm']:.3f} N·m swinging, "
            f"{v['rms_top_Nm']:.3f} balancing; 0.1 s envelope {v['envelope_ma_Nm']:.3f}; "
            f"corr(|r|, |Δu|) {v['corr_abs_r_with_command_steps']:.2f}"
        )
    lc = s["latency_compensated"]
    lines.append(
        f"  command taken {-1e3 * lc['latency_s']:.0f} ms earlier: fit RMS {_fl(lc['rms_Nm'])},"
        f" healthy residual RMS {_fl(lc['healthy_residual_rms_Nm'])} (was"
        f" {_fl(lc['healthy_residual_rms_uncompensated_Nm'])}), envelope"
        f" {_fl(lc['envelope_ma_Nm'])},"
        f" detectable pulses {lc['detectable_pulses']} of {lc['pulses']}"
    )
    for p in s["pulses"]:
        lines.append(
            f"  {p['run']} {p['joint']} pulse {p['start_s']:.2f}–{p['end_s']:.2f} s, peak "
            f"{p['peak']:.3f}: residual mean {p['residual_mean']:+.3f} (expected "
            f"{p['expected_mean']:+.3f}), max {p['residual_max']:.3f} vs healthy envelope "
            f"{p['healthy_envelope']:.3f}, elsewhere {p['outside_max']:.3f} -> "
            f"{'above' if p['above_envelope'] else 'below'} the envelope, "
            f"{'detectable' if p['detectable'] else 'not detectable'}"
        )
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - the command line is fdi_replay.cli.dfki
    from fdi_replay.cli.dfki import main

    sys.exit(main())
