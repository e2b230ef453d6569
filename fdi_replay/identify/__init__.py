"""``fdi-replay identify HEALTHY_LOG -o my_robot.toml``: identify the robot from a healthy log.

Least squares on the momentum form of the dynamics, no accelerations (the method
is documented in :mod:`fdi_replay.identify.core`). The output is a robot file the
other commands take (``fdi-replay LOG --robot my_robot.toml``); ``--report DIR``
adds an HTML page with the fit and the coefficients against the prior.
"""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

from fdi_replay.errors import ModelError, UsageError
from fdi_replay.identify.core import (
    Identification,
    IdentifySettings,
    build_equations,
    identify_arrays,
    parameter_names,
    smooth_velocity,
)
from fdi_replay.identify.robotfile import identified_model, robot_toml, write_robot_file
from fdi_replay.robots.base import RobotModel
from fdi_replay.signals import Signals

if TYPE_CHECKING:
    from fdi_replay.io import SignalOptions

__all__ = [
    "Identification",
    "IdentifySettings",
    "add_arguments",
    "build_equations",
    "identified_model",
    "identify_arrays",
    "identify_signals",
    "load_prior",
    "parameter_names",
    "robot_toml",
    "run",
    "smooth_velocity",
    "write_robot_file",
]


def load_prior(spec: str) -> RobotModel:
    """The prior model: a built-in robot name (``pendubot``) or a robot TOML file."""
    from fdi_replay.robots.loader import load_robot

    model: RobotModel = load_robot(spec)
    return model


def _joint_index(model: RobotModel, signals: Signals) -> list[int]:
    idx = []
    for name in model.joint_names:
        if name not in signals.joint_names:
            msg = (
                f"identify: joint {name!r} of robot {model.name} is not in the log"
                f" (log joints: {', '.join(signals.joint_names)}); map the joints or pick"
                " another --robot"
            )
            raise ModelError(msg)
        idx.append(signals.joint_names.index(name))
    return idx


def identify_signals(
    model: RobotModel, signals: Signals, settings: IdentifySettings | None = None
) -> Identification:
    """Identify from aligned :class:`Signals`, joints matched to the model by name."""
    idx = _joint_index(model, signals)
    s = settings or IdentifySettings()
    qd = signals.qd[:, idx] if signals.qd is not None else None
    result = identify_arrays(
        model,
        signals.t_s,
        signals.q[:, idx],
        signals.u[:, idx],
        qd=qd,
        segments=signals.segments,
        settings=s,
    )
    t = signals.t_s
    result.provenance.update(
        {
            "samples": int(signals.n_samples),
            "log_duration_s": float(t[-1] - t[0]) if t.size else 0.0,
            "rate_hz": float((t.size - 1) / (t[-1] - t[0])) if t.size > 1 else 0.0,
            "segments": len(signals.segments),
            "joints": list(model.joint_names),
            "prior_model": model.name,
            "format": str(signals.meta.get("format", "")),
            "position_topic": str(signals.meta.get("position_topic", "")),
            "command_topic": str(signals.meta.get("command_topic", "")),
            "quality_findings": len(signals.quality),
        }
    )
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fdi-replay identify``."""
    from fdi_replay.cliopts import (
        add_out_argument,
        add_quiet_argument,
        add_reading_arguments,
        robot_help,
    )

    parser.add_argument(
        "log",
        nargs="+",
        metavar="LOG",
        help="one or several fault-free logs of the robot (MCAP, ROS 1 .bag, ROS 2 bag folder,"
        " CSV/Parquet); several give one profile",
    )
    parser.add_argument(
        "--method",
        choices=("profile", "window"),
        default="profile",
        help="profile (default): dynamics, actuator delay/lag/offset and a threshold model"
        " fitted on the filtered residual of all logs; window: the older single-log window"
        " least squares of the momentum form (coefficients only)",
    )
    parser.add_argument(
        "--K",
        type=float,
        metavar="K",
        default=None,
        help="observer gain the profile is fitted for and the analysis then uses [1/s]"
        " (default: chosen from 5, 10, 20, 50 — the one that detects the smallest fault"
        " within 0.15 s on these logs)",
    )
    parser.add_argument(
        "--margin",
        type=float,
        metavar="F",
        default=1.25,
        help="fault threshold over the healthy residual's 99.9th percentile (default: 1.25)",
    )
    parser.add_argument("--robot", metavar="NAME|FILE", default="pendubot", help=robot_help())
    add_out_argument(
        parser, metavar="FILE", required=True, help="robot TOML file to write (identified model)"
    )
    parser.add_argument(
        "--report", metavar="DIR", help="also write an HTML/PNG report into DIR (default: none)"
    )
    add_quiet_argument(parser, "no summary on stdout")
    d = IdentifySettings()
    parser.add_argument(
        "--window",
        type=float,
        metavar="S",
        default=d.window_s,
        help="window length of the equations [s]",
    )
    parser.add_argument(
        "--velocity",
        choices=("fit", "backward", "given"),
        default=d.velocity,
        help="velocities: zero-phase local quadratic fit, backward differences, or the log's",
    )
    parser.add_argument(
        "--smooth",
        type=float,
        metavar="S",
        default=d.smooth_s,
        help="half-width of the velocity fit [s]",
    )
    parser.add_argument(
        "--max-rel-se",
        type=float,
        metavar="F",
        default=d.max_rel_se,
        help="keep a coefficient only if its relative standard error is at most F",
    )
    parser.add_argument(
        "--latency",
        type=float,
        metavar="S",
        default=d.latency_s,
        help="delay between a logged command and the torque it produces [s]",
    )
    parser.add_argument(
        "--no-bounds",
        action="store_true",
        help="do not hold inertias > 0 and friction ≥ 0",
    )
    add_reading_arguments(parser)


def _signal_options(args: argparse.Namespace, model: RobotModel) -> SignalOptions:
    from fdi_replay.cliopts import reading_values
    from fdi_replay.config import Settings
    from fdi_replay.io import SignalOptions
    from fdi_replay.pipeline import _joint_map

    given = reading_values(args)
    joints = tuple(model.joint_names)
    names = Settings(
        joints=given.get("joints"), joint_map=given.get("joint_map", {})
    )  # the analysis's own --joints/--joint-map rules
    return SignalOptions(
        position_topic=given.get("position_topic"),
        command_topic=given.get("command_topic"),
        joints=joints,
        joint_map=_joint_map(names, joints),
        time_base=given.get("time") or "header",
        start_s=given.get("start"),
        end_s=given.get("end"),
        msg_dir=given.get("msg_dir"),
        strict=bool(given.get("strict", False)),
    )


def _sha256(path: Path) -> str:
    if not path.is_file():
        return ""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def run(args: argparse.Namespace) -> int:
    """Run ``fdi-replay identify``."""
    settings = IdentifySettings(
        window_s=args.window,
        smooth_s=args.smooth,
        velocity=args.velocity,
        max_rel_se=args.max_rel_se,
        bounds=not args.no_bounds,
        latency_s=args.latency,
    )
    settings.check()
    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"-o {out}: is a folder; give a file name such as my_robot.toml")
    prior = load_prior(args.robot)
    from fdi_replay.io import load_signals

    quiet = bool(getattr(args, "quiet", False))
    if args.method == "profile":
        return _run_profile(args, prior, out)
    if len(args.log) != 1:
        raise UsageError("identify --method window takes one log; use --method profile for several")
    args.log = args.log[0]
    signals = load_signals(args.log, _signal_options(args, prior), on_note=None if quiet else _say)
    result = identify_signals(prior, signals, settings)
    result.provenance = {
        "log": str(args.log),
        "log_sha256": _sha256(Path(args.log)),
        "prior": str(args.robot),
        **result.provenance,
    }
    model = identified_model(prior, result, label=out.stem or f"{prior.name}-identified")
    write_robot_file(out, model, result)
    if not quiet:
        _print_summary(result, out)
    if args.report:
        from fdi_replay.identify.report import write_report

        page = write_report(result, args.report)
        if not quiet:
            print(f"report: {page}")
    return 0


def _run_profile(args: argparse.Namespace, prior: RobotModel, out: Path) -> int:
    """``identify --method profile``: one profile from every log given."""
    import sys

    from fdi_replay.atomic import atomic_write_text
    from fdi_replay.differentiate import differentiate_signals
    from fdi_replay.identify.profile import (
        LogData,
        ProfileSettings,
        identify_profile,
        profile_toml,
    )
    from fdi_replay.io import load_signals
    from fdi_replay.robots.loader import parse_robot
    from fdi_replay.robots.planar2r import PlanarTwoR

    if not isinstance(prior, PlanarTwoR):
        raise ModelError(f"identify: a profile needs a planar 2R prior, not {prior.name}")
    s = ProfileSettings(K=args.K, margin=args.margin)
    s.check()
    opts = _signal_options(args, prior)
    logs = []
    for path in args.log:
        sig = load_signals(path, opts, on_note=None if getattr(args, "quiet", False) else _say)
        differentiate_signals(sig, s.velocity)
        if sig.qd is None:  # pragma: no cover - differentiate_signals fills it
            raise ModelError(f"{path}: no velocities could be estimated")
        logs.append(LogData(Path(path).name, sig.t_s, sig.q, sig.qd, sig.u, sig.segments))
    p = identify_profile(logs, prior, s)
    prov = {"prior": str(args.robot)}
    for k, path in enumerate(args.log):
        prov[f"log{k + 1}_sha256"] = _sha256(Path(path))
    text = profile_toml(p, name=out.stem or "robot", provenance=prov)
    parse_robot(text, source=str(out))  # what is written loads back
    atomic_write_text(out, text)
    lines = [f"identified from {len(logs)} healthy log(s):"]
    for k, name in enumerate(p.names):
        lines.append(f"  {name:<4} {p.theta[k]: .5g} ± {p.se[k]:.2g}  (prior {p.prior[k]:.5g})")
    for i, joint in enumerate(prior.joint_names):
        a = p.actuator
        r2 = f"{p.r2[joint]:.2f}" if p.r2[joint] != 0 else "— (no torque)"
        lines.append(
            f"  {joint}: R² {r2}, residual RMS {p.rms[joint]:.3g} N·m;"
            f" delay {1e3 * a.delay_s[i]:.1f} ms, lag {1e3 * a.lag_s[i]:.1f} ms,"
            f" offset {a.offset[i]:+.3g} N·m; threshold model {p.threshold_model[joint]}"
        )
    sens = ", ".join(f"{j} {v:.3g} N·m" for j, v in p.sensitivity.items())
    lines.append(f"  observer gain K = {p.settings.K:g} 1/s; smallest step fault seen within"
                 f" 0.15 s: {sens}")  # fmt: skip
    lines.append(f"wrote {out}")
    quiet = bool(getattr(args, "quiet", False))
    if not quiet:
        print("\n".join(lines))
    if args.report:
        from fdi_replay.identify.profile_report import write_profile_report

        page = write_profile_report(p, logs, args.report)
        if not quiet:
            print(f"report: {page}")
    for w in p.warnings:
        print(f"fdi-replay: warning: identify: {w}", file=sys.stderr)
    return 0


def _say(note: str) -> None:
    import sys

    print(f"fdi-replay: {note}", file=sys.stderr)


def _print_summary(result: Identification, out: Path) -> None:
    rel = result.rel_se()
    lines = [f"identified from {result.n_windows} windows of {result.settings.window_s} s:"]
    for k, name in enumerate(result.names):
        if result.identified[k]:
            lines.append(
                f"  {name:<5} {result.theta[k]: .5g}  ± {100 * rel[k]:.2g} %"
                f"  (prior {result.prior[k]:.5g})"
            )
        else:
            lines.append(f"  {name:<5} {result.theta[k]: .5g}  {result.status[name]}")
    for j, name in enumerate(result.joint_names):
        lines.append(
            f"  fit {name}: RMS {result.rms[j]:.3g} N·m (prior model {result.rms_prior[j]:.3g} N·m)"
        )
    lines.append(f"wrote {out}")
    print("\n".join(lines))
