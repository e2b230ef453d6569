"""From a log to aligned ``Signals``: topic choice, joint mapping, alignment and quality.

Alignment rule (documented for users):

* The time base is the position samples (or a uniform grid at ``rate_hz``).
  Positions are never invented: a sample is kept only where every robot joint
  was measured with a finite value. On a uniform grid, positions are linearly
  interpolated between two neighbouring measurements, and only where those are
  not separated by a gap (dt > 2× the median period); grid points inside gaps are
  dropped.
* Commands are zero-order held: each sample gets, per joint, the last command
  at or before its time. Samples before the first command are dropped, and so
  are samples whose last command is older than ``max_gap_s`` (or twice the
  command stream's median period, if longer) — a command stream that stops or
  pauses; both are reported.
* ``start_s``/``end_s`` count from the log start (log time) or, with header
  stamps, from the first position stamp.
* Gaps (dt > 2× the median period) are reported one by one; where dt exceeds
  ``max_gap_s`` the signals are split into separate segments so that the
  observers restart instead of integrating across the hole.
"""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fdi_replay import budgets
from fdi_replay.errors import SignalError, TopicError, UsageError
from fdi_replay.io.base import BaseReader, TopicInfo, disk_size
from fdi_replay.io.open import open_log
from fdi_replay.io.table import TIME_COLUMNS, TableReader
from fdi_replay.io.typesys import get_field
from fdi_replay.progress import Progress
from fdi_replay.signals import QualityFinding, Signals

__all__ = [
    "SignalOptions",
    "TopicChoice",
    "choose_command_topic",
    "choose_position_topic",
    "choose_topics",
    "first_joint_names",
    "load_signals",
]

DEFAULT_POSITIONS = "/joint_states"
DEFAULT_COMMANDS = "/joint_commands"
_ARRAY_TYPES = ("Float64MultiArray", "Float32MultiArray")
#: header stamps within this of log time count as the same clock
_CLOCK_TOLERANCE_S = 0.5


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


def _short(t: TopicInfo) -> str:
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
        if fld is not None or _short(topics[pos]) != "JointState":
            raise TopicError(
                f"{reader.path}: position topic {options.position_topic!r} must be a "
                f"sensor_msgs/JointState topic; it is {topics[pos].msgtype}"
            )
    elif DEFAULT_POSITIONS in topics and _short(topics[DEFAULT_POSITIONS]) == "JointState":
        pos = DEFAULT_POSITIONS
    else:
        cands = [n for n, t in topics.items() if _short(t) == "JointState" and t.count]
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
        kind = _short(topics[cmd])
        if fld is None:
            if kind == "JointState":
                fld = "effort"
            elif kind in _ARRAY_TYPES:
                fld = "data"
            else:
                raise TopicError(
                    f"{reader.path}: command topic {cmd!r} is {topics[cmd].msgtype}; give the "
                    f"numeric array field as {cmd}.FIELD"
                )
        return cmd, fld
    if DEFAULT_COMMANDS in topics and topics[DEFAULT_COMMANDS].count:
        kind = _short(topics[DEFAULT_COMMANDS])
        if kind in ("JointState", *_ARRAY_TYPES):
            return DEFAULT_COMMANDS, "effort" if kind == "JointState" else "data"
    cands = [
        n
        for n, t in topics.items()
        if n != pos and t.count and (_short(t) in _ARRAY_TYPES or _short(t) == "JointState")
    ]
    named = [n for n in cands if any(w in n.lower() for w in ("command", "cmd", "effort"))]
    pick = cands if len(cands) == 1 else named
    if len(pick) == 1:
        cmd = pick[0]
        fld = "effort" if _short(topics[cmd]) == "JointState" else "data"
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


# -- streams -----------------------------------------------------------------------------------
@dataclass
class _Stream:
    """One joint's samples: times (ns), values, sorted by time."""

    t: NDArray[np.int64]
    v: NDArray[np.float64]


def _pick_times(
    log_ns: NDArray[np.int64],
    header_ns: NDArray[np.int64],
    base: str,
    topic: str,
    quality: list[QualityFinding],
) -> NDArray[np.int64]:
    if base == "log":
        return log_ns
    have = header_ns != 0
    if have.all():
        return header_ns
    if not have.any():
        quality.append(
            QualityFinding("time_base", f"{topic}: no header stamps set; using log time")
        )
    else:
        quality.append(
            QualityFinding(
                "time_base",
                f"{topic}: header stamps missing in {int((~have).sum())} messages; "
                "using log time for the whole topic",
                count=int((~have).sum()),
            )
        )
    return log_ns


def _robot_joints(options: SignalOptions, log_names: tuple[str, ...]) -> tuple[str, ...]:
    if options.joints:
        return tuple(options.joints)
    inverse = {v: k for k, v in options.joint_map.items()}
    return tuple(inverse.get(n, n) for n in log_names)


def _columns(
    joints: tuple[str, ...],
    options: SignalOptions,
    log_names: tuple[str, ...],
    topic: str,
    what: str,
) -> list[int]:
    index = {n: i for i, n in enumerate(log_names)}
    cols = []
    for j in joints:
        name = options.joint_map.get(j, j)
        if name not in index:
            have = ", ".join(log_names) or "none"
            raise SignalError(
                f"robot joint {j!r} (log name {name!r}) has no {what} in {topic}; the topic "
                f"has joints: {have}; map names with --joint-map {j}=LOG_NAME"
            )
        cols.append(index[name])
    return cols


def load_signals(
    path: str | Path, options: SignalOptions | None = None, *, quiet: bool = False
) -> Signals:
    """Read positions and commands of ``path`` and align them (see the module docstring)."""
    options = options or SignalOptions()
    options.validate()
    try:
        return _load(path, options, quiet)
    except SignalError as err:
        # name the log in every signal problem (the stages below name topic and joint)
        text = str(err)
        if str(path) in text:
            raise
        raise type(err)(f"{path}: {text}") from None


def _load(path: str | Path, options: SignalOptions, quiet: bool) -> Signals:
    quality: list[QualityFinding] = []
    try:
        return _load_into(path, options, quiet, quality)
    except SignalError as err:
        # too little left to analyse: say when the log was damaged, the likely reason
        damage = [f.message for f in quality if f.kind in _DAMAGE]
        if not damage:
            raise
        raise type(err)(f"{err}; the log is damaged: {damage[0]}") from None


#: reader findings that mean bytes of the log were lost
_DAMAGE = ("truncated", "undecodable")


def _load_into(
    path: str | Path, options: SignalOptions, quiet: bool, quality: list[QualityFinding]
) -> Signals:
    with open_log(path, msg_dir=options.msg_dir, strict=options.strict) as reader:
        quality.extend(reader.quality)
        n_open = len(quality)
        meta: dict[str, object] = {
            "path": str(path),
            "format": reader.format,
            "log_start_ns": reader.start_ns,
            "log_end_ns": reader.end_ns,
            "topics": [t.as_dict() for t in reader.topics.values()],
            "time_base": options.time_base,
        }
        if isinstance(reader, TableReader):
            joints, t_p, q, has_q, cmd, pos_name, cmd_name = _table_streams(reader, options)
        else:
            joints, t_p, q, has_q, cmd, pos_name, cmd_name = _log_streams(
                reader, options, quality, meta, quiet
            )
        # damage found while reading (after opening) belongs with the reader's findings
        quality[n_open:n_open] = [f for f in reader.quality if f not in quality]
        origin = reader.start_ns if options.time_base == "log" and reader.start_ns else None
    meta["position_topic"] = pos_name
    meta["command_topic"] = cmd_name
    meta["joint_map"] = {j: options.joint_map.get(j, j) for j in joints}
    return _align(joints, t_p, q, has_q, cmd, options, quality, meta, origin)


def _log_streams(
    reader: BaseReader,
    options: SignalOptions,
    quality: list[QualityFinding],
    meta: dict[str, object],
    quiet: bool,
) -> tuple[
    tuple[str, ...],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.bool_],
    list[_Stream],
    str,
    str,
]:
    choice = choose_topics(reader, options)
    if not quiet:
        for note in choice.notes:
            print(f"fdi-replay: {note}", file=sys.stderr)
    quality.extend(QualityFinding("topic_choice", n) for n in choice.notes)
    pos_t, cmd_t = choice.position_topic, choice.command_topic
    js_topics = {pos_t}
    if choice.command_field == "effort" and _short(reader.topics[cmd_t]) == "JointState":
        js_topics.add(cmd_t)
    with Progress(1.0, "read", quiet=quiet) as bar:
        reader.on_progress = lambda frac: bar.update(frac - bar.done)
        try:
            arrays = reader.load_joint_states(js_topics, fast=options.fast)
        finally:
            reader.on_progress = None
    pos = arrays[pos_t]
    meta["decoded_fast"] = sum(a.n_fast for a in arrays.values())
    meta["decoded_generic"] = sum(a.n_generic for a in arrays.values())
    for a in arrays.values():
        if a.n_undecodable:
            quality.append(
                QualityFinding(
                    "undecodable",
                    f"{a.topic}: {a.n_undecodable} messages cannot be decoded and were skipped "
                    f"(first: {a.first_undecodable})",
                    count=a.n_undecodable,
                )
            )
        if a.n_malformed:
            quality.append(
                QualityFinding(
                    "malformed",
                    f"{a.topic}: {a.n_malformed} messages have arrays whose length differs "
                    "from their names; those values were ignored",
                    count=a.n_malformed,
                )
            )
    joints = _robot_joints(options, pos.names)
    cols = _columns(joints, options, pos.names, pos_t, "position")
    t_p = _pick_times(pos.log_ns, pos.header_ns, options.time_base, pos_t, quality)
    q = pos.values["position"][:, cols]
    has_q = pos.has["position"][:, cols]
    streams: list[_Stream] = []
    if cmd_t in arrays:
        c = arrays[cmd_t]
        ccols = _columns(joints, options, c.names, cmd_t, "effort command")
        t_c = _pick_times(c.log_ns, c.header_ns, options.time_base, cmd_t, quality)
        cmd_on_log = t_c is c.log_ns
        for j, col in enumerate(ccols):
            ok = c.has["effort"][:, col]
            if not ok.any():
                raise SignalError(
                    f"{cmd_t}: joint {joints[j]!r} never carries an effort command; "
                    "commands must be in JointState.effort (or use --command-topic TOPIC.FIELD)"
                )
            streams.append(_Stream(t_c[ok], c.values["effort"][ok, col]))
    else:
        fa = reader.load_field(cmd_t, choice.command_field)
        if fa.n_undecodable:
            quality.append(
                QualityFinding(
                    "undecodable",
                    f"{cmd_t}: {fa.n_undecodable} messages cannot be decoded and were skipped "
                    f"(first: {fa.first_undecodable})",
                    count=fa.n_undecodable,
                )
            )
        if fa.log_ns.shape[0] == 0:
            why = f"; first: {fa.first_undecodable}" if fa.first_undecodable else ""
            raise SignalError(
                f"{reader.path}: no usable message on {cmd_t} "
                f"({fa.n_undecodable} cannot be decoded{why})"
            )
        if fa.header_ns.any() and options.time_base == "header":
            t_c = _pick_times(fa.log_ns, fa.header_ns, "header", cmd_t, quality)
        else:
            t_c = fa.log_ns
        cmd_on_log = t_c is fa.log_ns
        order = options.command_joint_order or joints
        if options.command_joint_order is None:
            quality.append(
                QualityFinding(
                    "command_order",
                    f"{cmd_t}.{choice.command_field}: entries taken in the robot's joint "
                    f"order ({', '.join(joints)}); set the command joint order if it differs",
                )
            )
        inverse = {v: k for k, v in options.joint_map.items()}
        order_robot = [inverse.get(n, n) if n not in joints else n for n in order]
        for jname in joints:
            if jname not in order_robot:
                raise SignalError(
                    f"robot joint {jname!r} is not in the command joint order "
                    f"({', '.join(order)}) for {cmd_t}"
                )
            k = order_robot.index(jname)
            ok = fa.lengths > k
            if not ok.any():
                raise SignalError(
                    f"{cmd_t}.{choice.command_field} has at most {int(fa.lengths.max())} entries; "
                    f"joint {jname!r} needs entry {k + 1}"
                )
            streams.append(_Stream(t_c[ok], fa.values[ok, k]))
    if cmd_on_log and t_p is pos.header_ns and pos.n:
        # commands carry only log time: keep positions on header stamps only if both clocks agree
        offset = float(np.median(pos.header_ns - pos.log_ns)) * 1e-9
        if abs(offset) > _CLOCK_TOLERANCE_S:
            t_p = pos.log_ns
            quality.append(
                QualityFinding(
                    "time_base",
                    f"{pos_t}: header stamps are {offset:+.3f} s from log time and the commands "
                    "have only log time; using log time for positions too",
                )
            )
    return joints, t_p, q, has_q, streams, pos_t, f"{cmd_t}.{choice.command_field}"


def _find_column(table_cols: list[str], cands: list[str]) -> str | None:
    return next((c for c in cands if c in table_cols), None)


def _table_streams(
    reader: TableReader, options: SignalOptions
) -> tuple[
    tuple[str, ...],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.bool_],
    list[_Stream],
    str,
    str,
]:
    tab = reader.table
    cols = [str(c) for c in tab.columns]
    tcol = options.time_column or reader.time_column
    if tcol is None or tcol not in cols:
        raise SignalError(
            f"{reader.path}: no time column (tried {', '.join(TIME_COLUMNS)}); columns: "
            f"{', '.join(cols)}; set the time column"
        )
    joints = tuple(options.joints) if options.joints else None
    if joints is None:
        n = len(options.position_columns) if options.position_columns else 0
        while not options.position_columns and _find_column(
            cols, [f"pos_meas{n + 1}", f"q{n + 1}"]
        ):
            n += 1
        joints = tuple(f"joint{i + 1}" for i in range(n))
    if not joints:
        raise SignalError(
            f"{reader.path}: cannot tell which columns hold joint positions; columns: "
            f"{', '.join(cols)}; set the position and command columns"
        )

    def pick(given: tuple[str, ...] | None, what: str, pats: list[str]) -> list[str]:
        assert joints is not None
        if given is not None:
            if len(given) != len(joints):
                raise UsageError(
                    f"{len(given)} {what} columns given for {len(joints)} joints "
                    f"({', '.join(joints)})"
                )
            missing = [c for c in given if c not in cols]
            if missing:
                raise SignalError(
                    f"{reader.path}: column {missing[0]!r} not in the table; "
                    f"columns: {', '.join(cols)}"
                )
            return list(given)
        out = []
        for i, j in enumerate(joints, start=1):
            c = _find_column(cols, [p.format(i=i, j=j) for p in pats])
            if c is None:
                raise SignalError(
                    f"{reader.path}: no {what} column for joint {j!r} (tried "
                    f"{', '.join(p.format(i=i, j=j) for p in pats)}); columns: {', '.join(cols)}"
                )
            out.append(c)
        return out

    pcols = pick(
        options.position_columns,
        "position",
        ["pos_meas{i}", "{j}_position", "position_{j}", "q{i}", "pos{i}"],
    )
    ccols = pick(
        options.command_columns,
        "command",
        ["tau_con{i}", "{j}_effort", "effort_{j}", "u{i}", "tau{i}", "cmd{i}"],
    )
    try:
        t = reader.time_ns(tcol)
        tab = reader.table
        q = tab[pcols].to_numpy(dtype=np.float64)
        u = tab[ccols].to_numpy(dtype=np.float64)
    except (ValueError, TypeError) as err:
        raise SignalError(
            f"{reader.path}: a time/position/command column is not numeric ({err})"
        ) from None
    has = np.ones(q.shape, bool)
    order = np.argsort(t, kind="stable")
    streams = [_Stream(t[order], u[order, k]) for k in range(u.shape[1])]
    return joints, t, q, has, streams, ",".join(pcols), ",".join(ccols)


# -- alignment ---------------------------------------------------------------------------------
def _hold(
    stream: _Stream, t: NDArray[np.int64], max_gap_ns: int
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    """Zero-order hold of ``stream`` at ``t``: (values, before-first, stale) masks."""
    idx = np.searchsorted(stream.t, t, side="right") - 1
    before = idx < 0
    if stream.t.shape[0] > 2:  # a slow command stream is not stale between its own samples
        max_gap_ns = max(max_gap_ns, int(2 * np.median(np.diff(stream.t))))
    idx_c = np.clip(idx, 0, max(stream.t.shape[0] - 1, 0))
    vals = stream.v[idx_c] if stream.t.shape[0] else np.full(t.shape, np.nan)
    stale = ~before & ((t - stream.t[idx_c]) > max_gap_ns) if stream.t.shape[0] else ~before
    return vals, before, stale


def _rel(t: int, t0: int) -> float:
    return (t - t0) * 1e-9


def _align(  # noqa: PLR0917
    joints: tuple[str, ...],
    t_raw: NDArray[np.int64],
    q_raw: NDArray[np.float64],
    has_q: NDArray[np.bool_],
    commands: list[_Stream],
    options: SignalOptions,
    quality: list[QualityFinding],
    meta: dict[str, object],
    origin: int | None,
) -> Signals:
    if t_raw.shape[0] == 0:
        raise SignalError("the position topic holds no samples")
    t0_raw = int(t_raw.min())
    base0 = origin if origin is not None else t0_raw
    findings: list[tuple[str, str, int | None, int | None, int]] = []  # times absolute ns
    # order and duplicates
    d = np.diff(t_raw)
    n_back = int((d < 0).sum())
    order = np.argsort(t_raw, kind="stable")
    if n_back:
        steps = np.flatnonzero(d < 0)
        largest = int(-d[steps].min())
        findings.append(
            (
                "non_monotonic",
                f"time stamps go backwards {n_back} times (clock steps back by up to "
                f"{largest * 1e-9:.4f} s, first at {_rel(int(t_raw[steps[0]]), base0):.3f} s "
                "from the start); samples sorted by time",
                int(t_raw[steps[0] + 1]),
                int(t_raw[steps[-1] + 1]),
                n_back,
            )
        )
    t = t_raw[order]
    q = q_raw[order]
    hq = has_q[order]
    dup = np.zeros(t.shape, bool)
    dup[1:] = t[1:] == t[:-1]
    if dup.any():
        findings.append(
            (
                "duplicate",
                f"{int(dup.sum())} samples repeat the previous time stamp; dropped",
                int(t[dup][0]),
                int(t[dup][-1]),
                int(dup.sum()),
            )
        )
    missing = ~hq.all(axis=1)
    if missing.any():
        which = [joints[j] for j in range(len(joints)) if (~hq[:, j]).any()]
        findings.append(
            (
                "joint_missing",
                f"{int(missing.sum())} position messages lack joint(s) "
                f"{', '.join(which)}; those samples dropped",
                int(t[missing][0]),
                int(t[missing][-1]),
                int(missing.sum()),
            )
        )
    bad = hq.all(axis=1) & ~np.isfinite(q).all(axis=1)
    if bad.any():
        findings.append(
            (
                "nan",
                f"{int(bad.sum())} position samples hold NaN/Inf; dropped",
                int(t[bad][0]),
                int(t[bad][-1]),
                int(bad.sum()),
            )
        )
    keep = ~dup & ~missing & ~bad
    for j, s in enumerate(commands):
        nonfinite = ~np.isfinite(s.v)
        if nonfinite.any():
            findings.append(
                (
                    "nan",
                    f"{int(nonfinite.sum())} commands of joint {joints[j]} hold NaN/Inf; "
                    "ignored (previous command held)",
                    int(s.t[nonfinite][0]),
                    int(s.t[nonfinite][-1]),
                    int(nonfinite.sum()),
                )
            )
            commands[j] = _Stream(s.t[~nonfinite], s.v[~nonfinite])
        o = np.argsort(commands[j].t, kind="stable")
        commands[j] = _Stream(commands[j].t[o], commands[j].v[o])
    # time window (seconds from the log start)
    if options.start_s is not None:
        keep &= t >= base0 + round(options.start_s * 1e9)
    if options.end_s is not None:
        keep &= t <= base0 + round(options.end_s * 1e9)
    n_usable = int((~dup & ~missing & ~bad).sum())
    t, q = t[keep], q[keep]
    if t.shape[0] < 2:
        span = f"positions span 0 to {_rel(int(t_raw.max()), base0):.3f} s"
        windowed = options.start_s is not None or options.end_s is not None
        if windowed and n_usable >= 2:
            lo = "start" if options.start_s is None else f"{options.start_s:g}"
            hi = "end" if options.end_s is None else f"{options.end_s:g}"
            raise SignalError(
                f"only {t.shape[0]} position samples in the window {lo}..{hi} s, but the "
                f"{span}; choose --start/--end inside that"
            )
        rest = (
            " (the rest have NaN/Inf, missing joints or repeated stamps)"
            if n_usable < t_raw.shape[0]
            else ""
        )
        raise SignalError(
            f"only {n_usable} usable position samples of {t_raw.shape[0]}{rest}; need at "
            f"least 2; {span}"
        )
    # gaps in the measured positions
    dt = np.diff(t)
    med = float(np.median(dt)) if dt.size else 0.0
    gap_limit = 2.0 * med
    max_gap_ns = round(options.max_gap_s * 1e9)
    # resample to a uniform grid if asked
    if options.rate_hz is not None:
        step = 1e9 / options.rate_hz
        n_grid = int((t[-1] - t[0]) / step) + 1
        log_path = Path(str(meta.get("path", "")))
        budgets.check(  # before the grid is allocated: one late sample makes a huge span
            "samples",
            n_grid,
            disk_size(log_path),
            f"{log_path}: --rate {options.rate_hz:g} Hz over {(t[-1] - t[0]) * 1e-9:.6g} s",
        )
        grid = t[0] + np.round(np.arange(0, (t[-1] - t[0]) / step + 1e-9) * step).astype(np.int64)
        hi = np.clip(np.searchsorted(t, grid, side="right"), 1, t.shape[0] - 1)
        lo = hi - 1
        exact = t[lo] == grid
        span = (t[hi] - t[lo]).astype(np.float64)
        inside = (span <= gap_limit) | exact
        w = np.where(span > 0, (grid - t[lo]) / np.where(span > 0, span, 1.0), 0.0)
        qg = q[lo] + w[:, None] * (q[hi] - q[lo])
        n_out = int((~inside).sum())
        if n_out:
            findings.append(
                (
                    "resample",
                    f"{n_out} grid points at {options.rate_hz:g} Hz fall in gaps of the "
                    "position samples; not filled",
                    None,
                    None,
                    n_out,
                )
            )
        t, q = grid[inside], qg[inside]
    # commands: zero-order hold per joint
    u = np.empty((t.shape[0], len(joints)))
    drop_before = np.zeros(t.shape, bool)
    drop_stale = np.zeros(t.shape, bool)
    for j, s in enumerate(commands):
        if s.t.shape[0] == 0:
            raise SignalError(f"no finite commands for joint {joints[j]!r}")
        vals, before, stale = _hold(s, t, max_gap_ns)
        u[:, j] = vals
        drop_before |= before
        drop_stale |= stale
    if drop_before.any():
        findings.append(
            (
                "before_first_command",
                f"{int(drop_before.sum())} samples before the first command "
                f"({_rel(int(t[drop_before][-1]), int(t[0])):.3f} s) dropped",
                int(t[drop_before][0]),
                int(t[drop_before][-1]),
                int(drop_before.sum()),
            )
        )
    stale_only = drop_stale & ~drop_before
    if stale_only.any():
        findings.append(
            (
                "stale_command",
                f"{int(stale_only.sum())} samples whose last command is older "
                f"than {options.max_gap_s:g} s (command stream paused or ended) dropped",
                int(t[stale_only][0]),
                int(t[stale_only][-1]),
                int(stale_only.sum()),
            )
        )
    ok = ~drop_before & ~drop_stale
    t, q, u = t[ok], q[ok], u[ok]
    if t.shape[0] < 2:
        raise SignalError(
            "fewer than 2 samples have both positions and a current command; check that the "
            "command topic overlaps the positions in time"
        )
    # gaps and segments on the final time base
    dt = np.diff(t)
    med = float(np.median(dt))
    gaps = np.flatnonzero(dt > 2.0 * med)
    for g in gaps.tolist():
        findings.append(
            (
                "gap",
                f"gap of {dt[g] * 1e-9:.4f} s ({dt[g] / med:.1f}× the median period)",
                int(t[g]),
                int(t[g + 1]),
                1,
            )
        )
    cuts = np.flatnonzero(dt > max_gap_ns) + 1
    bounds = [0, *cuts.tolist(), int(t.shape[0])]
    segments = [(a, b) for a, b in itertools.pairwise(bounds) if b > a]
    if len(segments) > 1:
        findings.append(
            (
                "segments",
                f"{len(segments)} segments: observers restart after each gap longer "
                f"than {options.max_gap_s:g} s",
                None,
                None,
                len(segments),
            )
        )
    rate = 1e9 / med if med > 0 else float("nan")
    jitter = float(np.std(dt)) * 1e-9
    findings.append(
        (
            "rate",
            f"median rate {rate:.2f} Hz, jitter (std of dt) {jitter * 1e3:.3f} ms, "
            f"longest dt {float(dt.max()) * 1e-9 * 1e3:.3f} ms",
            None,
            None,
            int(t.shape[0]),
        )
    )
    t_first = int(t[0])
    for kind, msg, a, b, n in findings:
        quality.append(
            QualityFinding(
                kind,
                msg,
                None if a is None else _rel(a, t_first),
                None if b is None else _rel(b, t_first),
                n,
            )
        )
    meta.update(
        {
            "duration_s": _rel(int(t[-1]), t_first),
            "rate_hz": rate,
            "jitter_s": jitter,
            "start_ns": t_first,
            "end_ns": int(t[-1]),
            "n_samples": int(t.shape[0]),
        }
    )
    return Signals(
        t_ns=np.ascontiguousarray(t, dtype=np.int64),
        q=np.ascontiguousarray(q, dtype=np.float64),
        u=np.ascontiguousarray(u, dtype=np.float64),
        joint_names=tuple(joints),
        segments=segments,
        quality=quality,
        meta=meta,
    )


def first_joint_names(reader: BaseReader, topic: str) -> tuple[str, ...]:
    """Joint names of the first message of a JointState topic (for ``info``)."""
    for m in reader.messages([topic]):
        msg = reader.decode(topic, m.data)
        return tuple(str(n) for n in get_field(msg, "name"))
    return ()
