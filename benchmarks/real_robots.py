"""Real robots: the DFKI Pendubot logs of shared/realdata, identified and analysed.

``python benchmarks/real_robots.py [FOLDER] [--K K] [--figure PNG]`` (FOLDER:
``shared/realdata/dfki_pendubot``, found beside the repository by default; ``--K``
fixes the observer gain instead of letting ``identify`` choose it; ``--figure``
writes the spectrum of the healthy residual against the pulses'). Prints three tables:

* each healthy run left out of the identification (leave one out: the profile is
  identified from the other healthy runs, then the left-out run is analysed): fault
  events, false alarms per minute and % of time in false alarm per joint;
* why: per joint, the healthy residual's 99.9th percentile (left out, as detected)
  against each pulse's peak as the residual would show it, L_K[−tau_pert] (5);
* each perturbed run, analysed with the profile identified from all healthy runs:
  the pulses found (a fault-level alarm that starts inside the pulse window — where
  |tau_pert| exceeds 10 % of its peak, plus 0.1 s — on the pulse's joint), the
  delay from the window's start, the false alarms (fault events that overlap no
  pulse) and the % of time in false alarm.

Everything goes through the tool's own commands' code: ``identify`` (profile) and
the analysis of ``fdi-replay LOG --robot PROFILE``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fdi_replay.config import Settings
from fdi_replay.detect.filters import filter_signal
from fdi_replay.differentiate import differentiate_signals
from fdi_replay.identify.profile import (
    LogData,
    Profile,
    ProfileSettings,
    healthy_residuals,
    identify_profile,
    lag_K,
    profile_toml,
)
from fdi_replay.io import SignalOptions, load_signals
from fdi_replay.pipeline import analyze_log
from fdi_replay.robots.loader import load_robot

SCHEMES = ("nominal", "adapt-detect")


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(__file__).resolve().parents[1].parent / "shared" / "realdata" / "dfki_pendubot"
    ap.add_argument("folder", nargs="?", type=Path, default=default)
    ap.add_argument("--K", type=float, default=None, help="observer gain (default: chosen)")
    ap.add_argument("--figure", type=Path, help="write the residual/pulse spectrum here")
    return ap.parse_args()


def _logdata(path: Path, joints: tuple[str, ...], velocity: str) -> LogData:
    sig = load_signals(path, SignalOptions(joints=joints))
    differentiate_signals(sig, velocity)
    assert sig.qd is not None
    return LogData(path.name, sig.t_s, sig.q, sig.qd, sig.u, sig.segments)


PROFILES: dict[Path, Profile] = {}


def _profile(paths: list[Path], out: Path, K: float | None) -> Path:
    prior = load_robot("dfki_pendubot")
    s = ProfileSettings(K=K)
    logs = [_logdata(p, prior.joint_names, s.velocity) for p in paths]
    p = identify_profile(logs, prior, s)  # type: ignore[arg-type]
    out.write_text(profile_toml(p, name="dfki_profile"), encoding="utf-8")
    PROFILES[out] = p
    return out


def _pulse_peaks(path: Path, K: float, window_s: float) -> list[tuple[int, float]]:
    """Each pulse's peak as the filtered residual would show it: L_K[−tau_pert] (5)."""
    cols = np.genfromtxt(path, delimiter=",", names=True)
    t = cols["time"] - cols["time"][0]
    out = []
    for i, a, b in _pulses(path):
        x = -cols[f"tau_pert{i + 1}"]
        y = filter_signal(t, lag_K(t, x, K)[:, None], window_s=window_s, lowpass_tau_s=0.0,
                          segments=[(0, t.size)])[:, 0]  # fmt: skip
        sel = (t >= a) & (t <= b + 0.2)
        out.append((i, float(np.abs(y[sel]).max())))
    return out


def _spectrum(t: np.ndarray, x: np.ndarray, rate: float = 400.0) -> tuple[np.ndarray, ...]:
    """Averaged periodogram of x(t) resampled to ``rate`` (2 s Hann segments)."""
    tu = np.arange(t[0], t[-1], 1.0 / rate)
    xu = np.interp(tu, t, x)
    n = int(2 * rate)
    segs = [xu[k : k + n] for k in range(0, xu.size - n + 1, n // 2)] or [xu]
    w = np.hanning(len(segs[0]))
    p = np.mean([np.abs(np.fft.rfft((s - s.mean()) * w)) ** 2 for s in segs], axis=0)
    f = np.fft.rfftfreq(len(segs[0]), 1.0 / rate)
    return f, p / (rate * np.sum(w * w))


def _figure(path: Path, healthy: list[Path], perturbed: list[Path], prof: Profile) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prior = load_robot("dfki_pendubot")
    s = prof.settings
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for i, ax in enumerate(axes):
        for k, h in enumerate(healthy):
            log = _logdata(h, prior.joint_names, s.velocity)
            rf, blanked, _ = healthy_residuals(log, prof.model, prof.actuator, s)
            f, p = _spectrum(log.t_s[~blanked], rf[~blanked, i])
            ax.semilogy(f, p, color="#0072B2", alpha=0.5, lw=1,
                        label="healthy residual r̄ (6 runs)" if k == 0 else None)  # fmt: skip
        for k, pth in enumerate(perturbed):
            cols = np.genfromtxt(pth, delimiter=",", names=True)
            t = cols["time"] - cols["time"][0]
            x = lag_K(t, -cols[f"tau_pert{i + 1}"], float(s.K or 5.0))
            if np.abs(x).max() == 0:
                continue
            f, p = _spectrum(t, x)
            ax.semilogy(f, p, color="#D55E00", lw=1.5,
                        label="pulses as the residual shows them" if k == 0 else None)  # fmt: skip
        ax.set_xlim(0, 25)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("power spectral density [(N·m)²/Hz]")
        ax.set_title(f"joint {i + 1} (K = {s.K:g} 1/s)")
        ax.legend()
    fig.suptitle("DFKI Pendubot: healthy residual vs injected pulses, by frequency")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pulses(path: Path) -> list[tuple[int, float, float]]:
    cols = np.genfromtxt(path, delimiter=",", names=True)
    t = cols["time"] - cols["time"][0]
    out = []
    for i in (0, 1):
        name = f"tau_pert{i + 1}"
        if name not in (cols.dtype.names or ()):
            continue
        p = np.abs(cols[name])
        if p.max() <= 0:
            continue
        on = p > 0.1 * p.max()
        d = np.diff(np.concatenate(([0], on.astype(np.int8), [0])))
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
            if p[a:b].max() > 0.1:
                out.append((i, float(t[a]), float(t[b - 1])))
    return out


def _analyse(log: Path, robot: Path, scheme: str) -> tuple[list, float, dict[str, str]]:
    res = analyze_log(log, Settings(robot=str(robot), scheme=(scheme,), quiet=True))
    events = [e for e in res.events if e.level == "fault"]
    dur = float(res.signals.t_s[-1])
    mism = {m.joint: f"{m.size:+.2f}" for o in res.outcomes for m in o.detection.mismatch}
    return events, dur, mism


def _alarm_time(events: list, joint: str, dur: float) -> float:
    return 100.0 * sum(e.end_s - e.start_s for e in events if e.joint == joint) / max(dur, 1e-9)


def main() -> int:
    args = _args()
    folder = args.folder
    if not folder.is_dir():
        print(f"no DFKI folder at {folder}; pass it as the first argument", file=sys.stderr)
        return 2
    healthy = sorted(folder.glob("unperturbed_*.csv"))
    perturbed = sorted(folder.glob("perturbed_*.csv"))
    joints = ("joint1", "joint2")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        print("Healthy runs, each left out of the identification:")
        print(f"{'run':<38} {'scheme':<13} {'min':>5} {'FA':>3} {'FA/min':>7}"
              f" {'% alarm j1':>10} {'% alarm j2':>10}  mismatch")  # fmt: skip
        tot = {s: [0, 0.0] for s in SCHEMES}
        q999: list[np.ndarray] = []
        for k, left in enumerate(healthy):
            prof = _profile([p for p in healthy if p != left], Path(tmp) / f"loo{k}.toml", args.K)
            p = PROFILES[prof]
            log = _logdata(left, p.model.joint_names, p.settings.velocity)
            rf, blanked, _ = healthy_residuals(log, p.model, p.actuator, p.settings)
            q999.append(np.abs(rf[~blanked]))
            for scheme in SCHEMES:
                ev, dur, mism = _analyse(left, prof, scheme)
                tot[scheme][0] += len(ev)
                tot[scheme][1] += dur
                print(
                    f"{left.stem:<38} {scheme:<13} {dur / 60:5.2f} {len(ev):3d}"
                    f" {len(ev) / (dur / 60):7.2f}"
                    + "".join(f" {_alarm_time(ev, j, dur):10.1f}" for j in joints)
                    + f"  {mism or '-'}"
                )
        for scheme in SCHEMES:
            n, d = tot[scheme]
            print(f"{'all healthy (left out)':<38} {scheme:<13} {d / 60:5.2f} {n:3d}"
                  f" {n / (d / 60):7.2f}")  # fmt: skip
        prof = _profile(healthy, Path(tmp) / "all.toml", args.K)
        p_all = PROFILES[prof]
        level = np.quantile(np.concatenate(q999), 0.999, axis=0)
        print()
        print(f"Why (K = {p_all.settings.K:g} 1/s, window {p_all.settings.window_s:g} s): the"
              " healthy residual left out against each pulse as the residual shows it")  # fmt: skip
        for i, j in enumerate(joints):
            peaks = [v for log in perturbed
                     for k, v in _pulse_peaks(log, float(p_all.settings.K or 5.0),
                                              p_all.settings.window_s) if k == i]  # fmt: skip
            print(f"  {j}: healthy |r̄| 99.9 % {level[i]:.3f} N·m; pulse peaks "
                  + ", ".join(f"{v:.3f}" for v in peaks) + " N·m")  # fmt: skip
        if args.figure:
            _figure(args.figure, healthy, perturbed, p_all)
            print(f"  figure: {args.figure}")
        print()
        print("Perturbed runs, profile from all healthy runs:")
        print(f"{'run':<26} {'scheme':<13} {'pulses found':>12} {'delays [ms]':>16}"
              f" {'FA':>3} {'FA/min':>7} {'% FA time':>9}")  # fmt: skip
        found_all = {s: [0, 0] for s in SCHEMES}
        for log in perturbed:
            pulses = _pulses(log)
            for scheme in SCHEMES:
                ev, dur, _ = _analyse(log, prof, scheme)
                found, delays = 0, []
                for i, a, b in pulses:
                    hits = [e for e in ev if e.joint == joints[i] and a <= e.start_s <= b + 0.1]
                    if hits:
                        found += 1
                        delays.append(f"{1e3 * (hits[0].start_s - a):.0f}")
                fa = [
                    e for e in ev
                    if not any(e.start_s <= b + 0.1 and e.end_s >= a for _, a, b in pulses)
                ]  # fmt: skip
                fa_time = sum(_alarm_time(fa, j, dur) for j in joints) / len(joints)
                found_all[scheme][0] += found
                found_all[scheme][1] += len(pulses)
                print(
                    f"{log.stem:<26} {scheme:<13} {found:>5} of {len(pulses):<4}"
                    f" {','.join(delays) or '-':>16} {len(fa):3d}"
                    f" {len(fa) / (dur / 60):7.2f} {fa_time:9.1f}"
                )
        for scheme in SCHEMES:
            f, n = found_all[scheme]
            print(f"{'all perturbed':<26} {scheme:<13} {f:>5} of {n:<4}")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
