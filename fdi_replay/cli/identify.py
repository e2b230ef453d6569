"""``fdi-replay identify HEALTHY_LOG... -o my_robot.toml``: identify the robot from healthy logs.

The method is :mod:`fdi_replay.identify` (profile: :mod:`fdi_replay.identify.profile`;
window least squares: :mod:`fdi_replay.identify.core`). The output is a robot file
the other commands take (``fdi-replay LOG --robot my_robot.toml``); ``--report DIR``
adds an HTML page with the fit and the coefficients against the prior.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from fdi_replay.cli.options import (
    add_out_argument,
    add_quiet_argument,
    add_reading_arguments,
    reading_values,
    robot_help,
    say_note,
)
from fdi_replay.errors import ModelError, UsageError

if TYPE_CHECKING:
    from fdi_replay.identify import Identification
    from fdi_replay.io import SignalOptions
    from fdi_replay.robots.base import RobotModel

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fdi-replay identify``."""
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
    from fdi_replay.identify import IdentifySettings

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
    from fdi_replay.config import Settings
    from fdi_replay.io import SignalOptions
    from fdi_replay.pipeline import joint_map_for

    given = reading_values(args)
    joints = tuple(model.joint_names)
    names = Settings(
        joints=given.get("joints"), joint_map=given.get("joint_map", {})
    )  # the analysis's own --joints/--joint-map rules
    return SignalOptions(
        position_topic=given.get("position_topic"),
        command_topic=given.get("command_topic"),
        joints=joints,
        joint_map=joint_map_for(names, joints),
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
    from fdi_replay.identify import (
        IdentifySettings,
        identified_model,
        identify_signals,
        load_prior,
        write_robot_file,
    )
    from fdi_replay.io import load_signals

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
    quiet = bool(getattr(args, "quiet", False))
    if args.method == "profile":
        return _run_profile(args, prior, out)
    if len(args.log) != 1:
        raise UsageError("identify --method window takes one log; use --method profile for several")
    args.log = args.log[0]
    signals = load_signals(
        args.log, _signal_options(args, prior), on_note=None if quiet else say_note
    )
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
    from fdi_replay.identify import profile_logs, write_profile
    from fdi_replay.identify.profile import ProfileSettings
    from fdi_replay.robots.planar2r import PlanarTwoR

    if not isinstance(prior, PlanarTwoR):  # before the settings, as the library checks
        raise ModelError(f"identify: a profile needs a planar 2R prior, not {prior.name}")
    s = ProfileSettings(K=args.K, margin=args.margin)
    s.check()
    p, logs = profile_logs(
        args.log,
        prior,
        s,
        _signal_options(args, prior),
        on_note=None if getattr(args, "quiet", False) else say_note,
    )
    prov = {"prior": str(args.robot)}
    for k, path in enumerate(args.log):
        prov[f"log{k + 1}_sha256"] = _sha256(Path(path))
    write_profile(out, p, prov)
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
