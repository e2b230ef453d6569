"""Command-line options for choosing and aligning signals, shared by every subcommand.

``add_signal_arguments(parser)`` adds the commands' shared reading options
(defined once, in :mod:`fdi_replay.cli.options`) plus ``--command-joints``,
``--rate``, ``--max-gap`` and the table column options;
``signal_options_from_args(args)`` turns them into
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
    """Add the shared reading options (:mod:`fdi_replay.cli.options`) and the finer ones."""
    from fdi_replay.cli.options import add_reading_arguments

    g = add_reading_arguments(parser, title="signals")
    g.add_argument(
        "--command-joints",
        metavar="LIST",
        help="robot joints of a Float64MultiArray command's entries, in order",
    )
    g.add_argument("--rate", type=float, metavar="HZ", help="resample onto a uniform grid at HZ")
    g.add_argument(
        "--max-gap",
        type=float,
        metavar="S",
        default=0.05,
        help="gaps longer than S split the log; observers restart after them",
    )
    g.add_argument(
        "--time-column", metavar="NAME", help="CSV/Parquet: time column (s, or ns if *_ns)"
    )
    g.add_argument(
        "--position-columns", metavar="LIST", help="CSV/Parquet: position columns in joint order"
    )
    g.add_argument(
        "--command-columns", metavar="LIST", help="CSV/Parquet: command columns in joint order"
    )


def signal_options_from_args(args: argparse.Namespace) -> SignalOptions:
    """SignalOptions from parsed arguments (missing attributes take the defaults)."""

    def get(name: str, default: Any = None) -> Any:
        return getattr(args, name, default)

    from fdi_replay.cli.options import reading_values

    given = reading_values(args)
    opts = SignalOptions(
        position_topic=given.get("position_topic"),
        command_topic=given.get("command_topic"),
        joints=given.get("joints"),
        joint_map=given.get("joint_map", {}),
        command_joint_order=_names(get("command_joints"), "--command-joints"),
        time_base=given.get("time") or "header",
        start_s=given.get("start"),
        end_s=given.get("end"),
        rate_hz=get("rate"),
        max_gap_s=get("max_gap", 0.05),
        msg_dir=given.get("msg_dir"),
        strict=bool(given.get("strict", False)),
        time_column=get("time_column"),
        position_columns=_names(get("position_columns"), "--position-columns"),
        command_columns=_names(get("command_columns"), "--command-columns"),
    )
    opts.validate()
    return opts
