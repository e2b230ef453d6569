"""Command-line options for choosing and aligning signals, shared by every subcommand.

``add_signal_arguments(parser)`` adds ``--position-topic``, ``--command-topic``,
``--joints``, ``--joint-map``, ``--command-joints``, ``--time``, ``--start``,
``--end``, ``--rate``, ``--max-gap``, ``--msg-dir``, ``--strict`` and the table
column options; ``signal_options_from_args(args)`` turns them into
:class:`~fdi_replay.io.load.SignalOptions` (UsageError on malformed values).
"""

from __future__ import annotations

import argparse
from typing import Any

from fdi_replay.errors import UsageError
from fdi_replay.io.load import SignalOptions

__all__ = ["add_signal_arguments", "parse_joint_map", "signal_options_from_args"]


def _names(text: str | None, what: str) -> tuple[str, ...] | None:
    if text is None:
        return None
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise UsageError(f"{what} needs a comma-separated list of names, got {text!r}")
    return names


def parse_joint_map(text: str | None) -> dict[str, str]:
    """``robot=log,robot2=log2`` -> {robot: log}."""
    out: dict[str, str] = {}
    if not text:
        return out
    for item in text.split(","):
        robot, sep, log = item.partition("=")
        if not sep or not robot.strip() or not log.strip():
            raise UsageError(f"--joint-map entries are ROBOT_JOINT=LOG_JOINT, got {item!r}")
        out[robot.strip()] = log.strip()
    return out


def add_signal_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the signal-selection options to ``parser``."""
    g = parser.add_argument_group("signals")
    g.add_argument(
        "--position-topic", help="JointState topic with positions (default /joint_states)"
    )
    g.add_argument(
        "--command-topic",
        help="command topic: JointState (effort), Float64MultiArray (data) or /topic.field "
        "(default /joint_commands)",
    )
    g.add_argument("--joints", help="robot joint names in model order, comma-separated")
    g.add_argument("--joint-map", help="robot_joint=log_joint,... when the log names differ")
    g.add_argument(
        "--command-joints", help="robot joints of a Float64MultiArray command's entries, in order"
    )
    g.add_argument(
        "--time",
        dest="time_base",
        choices=("header", "log"),
        default="header",
        help="time base: header stamps (when set) or log (receive) time",
    )
    g.add_argument("--start", type=float, help="start of the window, s from the log start")
    g.add_argument("--end", type=float, help="end of the window, s from the log start")
    g.add_argument("--rate", type=float, help="resample onto a uniform grid at this rate (Hz)")
    g.add_argument(
        "--max-gap",
        type=float,
        default=0.05,
        help="gaps longer than this (s) split the log; observers restart after them",
    )
    g.add_argument("--msg-dir", help="folder of .msg files for custom message types")
    g.add_argument(
        "--strict", action="store_true", help="refuse damaged logs instead of recovering"
    )
    g.add_argument("--time-column", help="CSV/Parquet: time column (s, or ns if named *_ns)")
    g.add_argument("--position-columns", help="CSV/Parquet: position columns in joint order")
    g.add_argument("--command-columns", help="CSV/Parquet: command columns in joint order")


def signal_options_from_args(args: argparse.Namespace) -> SignalOptions:
    """SignalOptions from parsed arguments (missing attributes take the defaults)."""

    def get(name: str, default: Any = None) -> Any:
        return getattr(args, name, default)

    opts = SignalOptions(
        position_topic=get("position_topic"),
        command_topic=get("command_topic"),
        joints=_names(get("joints"), "--joints"),
        joint_map=parse_joint_map(get("joint_map")),
        command_joint_order=_names(get("command_joints"), "--command-joints"),
        time_base=get("time_base", "header"),
        start_s=get("start"),
        end_s=get("end"),
        rate_hz=get("rate"),
        max_gap_s=get("max_gap", 0.05),
        msg_dir=get("msg_dir"),
        strict=bool(get("strict", False)),
        time_column=get("time_column"),
        position_columns=_names(get("position_columns"), "--position-columns"),
        command_columns=_names(get("command_columns"), "--command-columns"),
    )
    opts.validate()
    return opts
