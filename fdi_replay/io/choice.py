"""The signals stage, first step: which topics hold the positions and the commands.

:class:`SignalOptions` says how to pick, map and align signals; :func:`choose_topics`
picks the position and command topics of a message log — the one given, the
default name, or the only obvious candidate (with a note saying so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from fdi_replay.errors import TopicError, UsageError
from fdi_replay.io.source import BaseReader, TopicInfo
from fdi_replay.io.typesys import get_field

__all__ = [
    "ARRAY_TYPES",
    "DEFAULT_COMMANDS",
    "DEFAULT_POSITIONS",
    "SignalOptions",
    "TopicChoice",
    "choose_command_topic",
    "choose_position_topic",
    "choose_topics",
    "first_joint_names",
    "short_type",
]

DEFAULT_POSITIONS = "/joint_states"
DEFAULT_COMMANDS = "/joint_commands"
ARRAY_TYPES = ("Float64MultiArray", "Float32MultiArray")


@dataclass
class SignalOptions:
    """How to pick, map and align signals (all optional; defaults suit the simulator's logs).

    ``joints`` are the robot's joint names in model order (default: the names in
    the position topic); ``joint_map`` maps robot joint -> joint name in the log.
    ``command_joint_order`` names the robot joints of a Float64MultiArray command's
    entries (default: ``joints`` in order). ``command_topic`` may be a field path
    ``/topic.field`` for other messages with a numeric array. Tables (CSV/Parquet)
    use ``time_column`` and ``position_columns``/``command_columns`` (robot joint
    order); by default ``time`` and, for joint i (1-based) named j, the first of
    ``pos_meas{i}``, ``{j}_position``, ``q{i}`` and ``tau_con{i}``, ``{j}_effort``,
    ``u{i}`` — so the DFKI Pendubot CSVs load as positions ``pos_meas1/2`` and
    commands ``tau_con1/2``.
    """

    position_topic: str | None = None
    command_topic: str | None = None
    joints: tuple[str, ...] | None = None
    joint_map: dict[str, str] = field(default_factory=dict)
    command_joint_order: tuple[str, ...] | None = None
    time_base: str = "header"
    start_s: float | None = None
    end_s: float | None = None
    rate_hz: float | None = None
    max_gap_s: float = 0.05
    msg_dir: str | Path | None = None
    strict: bool = False
    fast: bool = True
    time_column: str | None = None
    position_columns: tuple[str, ...] | None = None
    command_columns: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        # accept what a TOML config or a caller naturally gives: lists, None for "none"
        jm = self.joint_map or {}
        if isinstance(jm, str):  # "model=log,..." as on the command line
            from fdi_replay.config import parse_joint_map

            jm = parse_joint_map(jm)
        if not isinstance(jm, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in jm.items()
        ):
            raise UsageError("joint_map: expected a table of model joint = log joint names")
        self.joint_map = dict(jm)
        for name in ("joints", "command_joint_order", "position_columns", "command_columns"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, tuple):
                if isinstance(value, str):
                    value = tuple(v.strip() for v in value.split(",") if v.strip())
                setattr(self, name, tuple(value))

    def validate(self) -> None:
        """Raise UsageError for options out of range."""
        for robot, log in self.joint_map.items():
            if not isinstance(robot, str) or not isinstance(log, str):
                raise UsageError(f"joint map entries must be names, got {robot!r}={log!r}")
        if self.time_base not in ("header", "log"):
            raise UsageError(f"--time must be 'header' or 'log', not {self.time_base!r}")
        if self.start_s is not None and self.start_s < 0:
            raise UsageError(f"--start must be >= 0 s, got {self.start_s}")
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise UsageError(f"--start ({self.start_s} s) must come before --end ({self.end_s} s)")
        if self.rate_hz is not None and not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise UsageError(f"--rate must be a positive number of Hz, got {self.rate_hz}")
        if not (self.max_gap_s > 0 and math.isfinite(self.max_gap_s)):
            raise UsageError(f"the gap limit must be a positive number of s, got {self.max_gap_s}")


@dataclass
class TopicChoice:
    """Topics (or columns) that would be used, and why."""

    position_topic: str
    command_topic: str
    command_field: str  # "effort" for JointState, else the field path
    notes: list[str] = field(default_factory=list)


def short_type(t: TopicInfo) -> str:
    """The message type's bare name (``JointState`` for ``sensor_msgs/msg/JointState``)."""
    return t.msgtype.split("/")[-1]


def _split_field(reader: BaseReader, spec: str) -> tuple[str, str | None]:
    if spec in reader.topics:
        return spec, None
    slash = spec.rfind("/")
    dot = spec.find(".", slash + 1)
    if dot > 0 and spec[:dot] in reader.topics:
        return spec[:dot], spec[dot + 1 :]
    have = ", ".join(sorted(reader.topics)) or "none"
    raise TopicError(f"{reader.path}: topic {spec!r} not in the log; it has: {have}")


def choose_topics(reader: BaseReader, options: SignalOptions) -> TopicChoice:
    """Pick the position and command topics (explicit, default, or the obvious one)."""
    notes: list[str] = []
    pos = choose_position_topic(reader, options, notes)
    cmd, fld = choose_command_topic(reader, options, pos, notes)
    return TopicChoice(pos, cmd, fld, notes)


def choose_position_topic(reader: BaseReader, options: SignalOptions, notes: list[str]) -> str:
    """The JointState topic with positions; a note is added when it was guessed."""
    topics = reader.topics
    listing = ", ".join(f"{n} ({t.msgtype})" for n, t in sorted(topics.items())) or "none"
    if options.position_topic:
        pos, fld = _split_field(reader, options.position_topic)
        if fld is not None or short_type(topics[pos]) != "JointState":
            raise TopicError(
                f"{reader.path}: position topic {options.position_topic!r} must be a "
                f"sensor_msgs/JointState topic; it is {topics[pos].msgtype}"
            )
    elif DEFAULT_POSITIONS in topics and short_type(topics[DEFAULT_POSITIONS]) == "JointState":
        pos = DEFAULT_POSITIONS
    else:
        cands = [n for n, t in topics.items() if short_type(t) == "JointState" and t.count]
        named = [n for n in cands if "state" in n.lower()]
        if len(cands) == 1 or len(named) == 1:
            pos = cands[0] if len(cands) == 1 else named[0]
            notes.append(f"using {pos} as positions (no {DEFAULT_POSITIONS})")
        elif not cands:
            raise TopicError(f"{reader.path}: no JointState topic for positions; topics: {listing}")
        else:
            raise TopicError(
                f"{reader.path}: several JointState topics could hold positions "
                f"({', '.join(sorted(cands))}); choose one with --position-topic"
            )
    return pos


def choose_command_topic(
    reader: BaseReader, options: SignalOptions, pos: str, notes: list[str]
) -> tuple[str, str]:
    """(topic, field) of the commanded torques; a note is added when it was guessed."""
    topics = reader.topics
    listing = ", ".join(f"{n} ({t.msgtype})" for n, t in sorted(topics.items())) or "none"
    if options.command_topic:
        cmd, fld = _split_field(reader, options.command_topic)
        kind = short_type(topics[cmd])
        if fld is None:
            if kind == "JointState":
                fld = "effort"
            elif kind in ARRAY_TYPES:
                fld = "data"
            else:
                raise TopicError(
                    f"{reader.path}: command topic {cmd!r} is {topics[cmd].msgtype}; give the "
                    f"numeric array field as {cmd}.FIELD"
                )
        return cmd, fld
    if DEFAULT_COMMANDS in topics and topics[DEFAULT_COMMANDS].count:
        kind = short_type(topics[DEFAULT_COMMANDS])
        if kind in ("JointState", *ARRAY_TYPES):
            return DEFAULT_COMMANDS, "effort" if kind == "JointState" else "data"
    cands = [
        n
        for n, t in topics.items()
        if n != pos and t.count and (short_type(t) in ARRAY_TYPES or short_type(t) == "JointState")
    ]
    named = [n for n in cands if any(w in n.lower() for w in ("command", "cmd", "effort"))]
    pick = cands if len(cands) == 1 else named
    if len(pick) == 1:
        cmd = pick[0]
        fld = "effort" if short_type(topics[cmd]) == "JointState" else "data"
        notes.append(f"using {cmd}.{fld} as commanded torques (no {DEFAULT_COMMANDS})")
        return cmd, fld
    if not cands:
        raise TopicError(
            f"{reader.path}: no command topic ({DEFAULT_COMMANDS} or a JointState/"
            f"Float64MultiArray topic); topics: {listing}; pass --command-topic"
        )
    raise TopicError(
        f"{reader.path}: several topics could hold commands ({', '.join(sorted(cands))}); "
        "choose one with --command-topic"
    )


def first_joint_names(reader: BaseReader, topic: str) -> tuple[str, ...]:
    """Joint names of the first message of a JointState topic (for ``info``)."""
    m = reader.first_message(topic)
    if m is None:
        return ()
    return tuple(str(n) for n in get_field(reader.decode(topic, m.data), "name"))
