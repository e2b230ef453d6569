"""The signals stage, second step: each robot joint's position and command samples.

A message log gives them from its JointState topic (positions, and efforts when
the commands are a JointState too) or a numeric array field (commands); a
CSV/Parquet table from its columns. Both end in :class:`RawStreams`, which
:func:`fdi_replay.io.align.align` puts on one time base. Each container picks
its way through :meth:`fdi_replay.io.source.Source.read_streams`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

import numpy as np
from numpy.typing import NDArray

from fdi_replay.errors import FdiReplayError, SignalError, UsageError
from fdi_replay.io.choice import (
    SignalOptions,
    choose_command_topic,
    choose_position_topic,
    choose_topics,
    first_joint_names,
    short_type,
)
from fdi_replay.io.source import BaseReader, NoteCallback
from fdi_replay.signals import QualityFinding

if TYPE_CHECKING:  # pandas is imported only when a table is read
    from fdi_replay.io.table import TableReader

__all__ = [
    "RawStreams",
    "Stream",
    "describe_message_signals",
    "describe_table_signals",
    "message_streams",
    "table_streams",
]

#: header stamps within this of log time count as the same clock
_CLOCK_TOLERANCE_S = 0.5


@dataclass
class RawStreams:
    """What a log holds for the robot's joints, before alignment.

    ``t``/``q``/``has_q``: position samples (N,), (N, n), (N, n) in the log's
    order; ``commands``: one stream per joint; ``position_name``/``command_name``
    say where they came from (topic, field or columns).
    """

    joints: tuple[str, ...]
    t: NDArray[np.int64]
    q: NDArray[np.float64]
    has_q: NDArray[np.bool_]
    commands: list[Stream]
    position_name: str
    command_name: str


@dataclass
class Stream:
    """One joint's samples: times (ns), values, sorted by time."""

    t: NDArray[np.int64]
    v: NDArray[np.float64]


def _stream(t: NDArray[np.int64], v: NDArray[np.float64], ok: NDArray[np.bool_]) -> Stream:
    """The samples of one joint where ``ok``; with every sample there, ``t`` itself (the
    joints of one message then share their times, which alignment holds once)."""
    return Stream(t, v) if ok.all() else Stream(t[ok], v[ok])


_T = TypeVar("_T", bound=np.generic)


def _take_columns(a: NDArray[_T], cols: list[int]) -> NDArray[_T]:
    """Columns ``cols`` of the (N, k) array ``a``, C-contiguous: ``a`` itself when they are
    all of its columns in order (the usual log), else a copy. ``a[:, cols]`` would be a
    strided copy, copied once more where the signals are made contiguous."""
    if cols == list(range(a.shape[1])):
        return a
    return np.take(a, cols, axis=1)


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


def message_streams(
    reader: BaseReader,
    options: SignalOptions,
    quality: list[QualityFinding],
    meta: dict[str, object],
    on_note: NoteCallback | None = None,
) -> RawStreams:
    """Streams of the chosen topics; findings go to ``quality``, decoder counts to ``meta``,
    and each note on how a topic was chosen to ``on_note`` as well."""
    choice = choose_topics(reader, options)
    if on_note is not None:
        for note in choice.notes:
            on_note(note)
    quality.extend(QualityFinding("topic_choice", n) for n in choice.notes)
    pos_t, cmd_t = choice.position_topic, choice.command_topic
    js_topics = {pos_t}
    if choice.command_field == "effort" and short_type(reader.topics[cmd_t]) == "JointState":
        js_topics.add(cmd_t)
    # only what the signals use: positions of the one topic, efforts of the other
    fields: dict[str, tuple[str, ...]] = {pos_t: ("position",)}
    if cmd_t in js_topics:
        fields[cmd_t] = (*fields.get(cmd_t, ()), "effort")
    arrays = reader.load_joint_states(js_topics, fast=options.fast, fields=fields)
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
    q = _take_columns(pos.values["position"], cols)
    has_q = _take_columns(pos.has["position"], cols)
    streams: list[Stream] = []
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
            streams.append(_stream(t_c, c.values["effort"][:, col], ok))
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
            streams.append(_stream(t_c, fa.values[:, k], ok))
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
    return RawStreams(joints, t_p, q, has_q, streams, pos_t, f"{cmd_t}.{choice.command_field}")


def _find_column(table_cols: list[str], cands: list[str]) -> str | None:
    return next((c for c in cands if c in table_cols), None)


def table_streams(reader: TableReader, options: SignalOptions) -> RawStreams:
    """Streams of the time, position and command columns (given, or found by name)."""
    from fdi_replay.io.table import TIME_COLUMNS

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
    streams = [Stream(t[order], u[order, k]) for k in range(u.shape[1])]
    return RawStreams(joints, t, q, has, streams, ",".join(pcols), ",".join(ccols))


def describe_message_signals(
    reader: BaseReader, options: SignalOptions, notes: list[str]
) -> dict[str, object]:
    """The topics and joint names an analysis would use (``info``); notes to ``notes``."""
    out: dict[str, object] = {}
    try:
        pos = choose_position_topic(reader, options, notes)
    except FdiReplayError as err:
        out["signals_error"] = str(err)
        return out
    out["positions"] = {"topic": pos, "joints": list(first_joint_names(reader, pos))}
    try:
        cmd, fld = choose_command_topic(reader, options, pos, notes)
    except FdiReplayError as err:
        out["signals_error"] = str(err)
    else:
        cmd_joints: list[str] = []
        if reader.topics[cmd].msgtype.endswith("JointState"):
            cmd_joints = list(first_joint_names(reader, cmd))
        out["commands"] = {"topic": f"{cmd}.{fld}", "joints": cmd_joints}
    return out


def describe_table_signals(reader: TableReader, options: SignalOptions) -> dict[str, object]:
    """The columns and joints an analysis would use (``info``)."""
    out: dict[str, object] = {}
    try:
        raw = table_streams(reader, options)
    except FdiReplayError as err:
        out["signals_error"] = str(err)
        return out
    out["positions"] = {"topic": raw.position_name, "joints": list(raw.joints)}
    out["commands"] = {"topic": raw.command_name, "joints": list(raw.joints)}
    out["time_column"] = options.time_column or reader.time_column
    return out
