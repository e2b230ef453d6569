"""Command-line options shared by the commands, defined once.

Every command that reads a log takes the same reading options
(:func:`add_reading_arguments`), and every command that prints progress or
writes files spells ``-q/--quiet`` and ``-o/--out`` the same way
(:func:`add_quiet_argument`, :func:`add_out_argument`). Their defaults are
``argparse.SUPPRESS`` so that a value in a ``--config`` file is only overridden
by an option actually given; :func:`reading_values` converts what was given.
:class:`HelpFormatter` prints a default only where the help text states none.
"""

from __future__ import annotations

import argparse
from typing import Any

from fdi_replay.errors import UsageError

__all__ = [
    "READING_OPTIONS",
    "HelpFormatter",
    "add_out_argument",
    "add_quiet_argument",
    "add_reading_arguments",
    "reading_values",
    "robot_help",
    "say_note",
]

_S = argparse.SUPPRESS

#: dests of the shared reading options (``Settings`` field names)
READING_OPTIONS = (
    "position_topic",
    "command_topic",
    "joints",
    "joint_map",
    "time",
    "start",
    "end",
    "msg_dir",
    "strict",
)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions as written; ``(default: X)`` appended only where the help has no default."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or not action.option_strings
            or default in (None, False, _S, "")
            or isinstance(default, list | tuple)
        ):
            return text
        return f"{text} (default: %(default)s)"


def robot_help(default: str = "pendubot") -> str:
    """The help of ``--robot``: every built-in name, robot TOML and URDF files."""
    try:
        from fdi_replay.robots.loader import builtin_names

        names = ", ".join(builtin_names())
    except ImportError:  # pragma: no cover - a stage being rebuilt
        names = "pendubot, dfki_pendubot, panda"
    return (
        f"robot model: a built-in ({names}; panda needs the urdf extra), a robot TOML "
        f"file (planar 2R, see fdi_replay/robots/loader.py) or a URDF file (urdf extra, "
        f"Pinocchio) (default: {default})"
    )


def add_reading_arguments(
    parser: argparse.ArgumentParser,
    *,
    window: bool = True,
    title: str = "reading the log",
) -> argparse._ArgumentGroup:
    """Add the reading options; ``window=False`` leaves out joints, time base and start/end."""
    g = parser.add_argument_group(title)
    g.add_argument(
        "--position-topic",
        dest="position_topic",
        metavar="TOPIC",
        default=_S,
        help="topic with joint positions (sensor_msgs/JointState) (default: found "
        "automatically, /joint_states first)",
    )
    g.add_argument(
        "--command-topic",
        dest="command_topic",
        metavar="TOPIC",
        default=_S,
        help="topic with commanded torques: JointState (effort), Float64MultiArray (data) or "
        "/topic.field (default: found automatically, /joint_commands first)",
    )
    if window:
        g.add_argument(
            "--joints",
            metavar="LIST",
            default=_S,
            help="the log's joint names for the model's joints, in model order, comma "
            "separated (default: the log uses the model's joint names)",
        )
        g.add_argument(
            "--joint-map",
            dest="joint_map",
            metavar="MODEL=LOG,...",
            default=_S,
            help="which log joint is which model joint, e.g. joint1=shoulder (default: same names)",
        )
        g.add_argument(
            "--time",
            choices=("header", "log"),
            default=_S,
            help="time stamps from the message header or the recorder's log time (default: header)",
        )
        g.add_argument(
            "--start",
            metavar="S",
            default=_S,
            help="use the log from S seconds (default: its start)",
        )
        g.add_argument(
            "--end", metavar="S", default=_S, help="use the log up to S seconds (default: its end)"
        )
    g.add_argument(
        "--msg-dir",
        dest="msg_dir",
        metavar="DIR",
        default=_S,
        help="folder of .msg files for custom message types the log does not define "
        "(default: none)",
    )
    g.add_argument(
        "--strict",
        action="store_true",
        default=_S,
        help="refuse damaged logs instead of using what was recovered (default: off)",
    )
    return g


def add_quiet_argument(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    what: str = "no progress bar on stderr",
) -> None:
    """``-q/--quiet``."""
    parser.add_argument(
        "-q", "--quiet", action="store_true", default=_S, help=f"{what} (default: off)"
    )


def add_out_argument(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    *,
    metavar: str,
    help: str,
    required: bool = False,
) -> None:
    """``-o/--out`` (``dest="out"``); ``help`` states the default, if any."""
    parser.add_argument(
        "-o",
        "--out",
        dest="out",
        metavar=metavar,
        required=required,
        default=None if required else _S,
        help=help,
    )


def _float(option: str, value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{option}: expected a number, got {value!r}") from None


def reading_values(args: argparse.Namespace) -> dict[str, Any]:
    """The reading options given on the command line, converted (``Settings`` field names)."""
    from fdi_replay.config import parse_joint_map

    got = vars(args)
    out: dict[str, Any] = {}
    for key in READING_OPTIONS:
        if key not in got:
            continue
        value = got[key]
        if key == "joint_map":
            value = parse_joint_map(value)
        elif key == "joints":
            value = tuple(x.strip() for x in str(value).split(",") if x.strip())
            if not value:
                raise UsageError(
                    f"--joints needs a comma-separated list of names, got {got[key]!r}"
                )
        elif key in ("start", "end"):
            value = _float(f"--{key}", value)
        out[key] = value
    return out


def say_note(note: str) -> None:
    """A reader's note (how a topic was chosen) on stderr, as every command prints it."""
    import sys

    print(f"fdi-replay: {note}", file=sys.stderr)
