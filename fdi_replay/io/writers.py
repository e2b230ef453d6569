"""Log writers for simulated joint data: MCAP (ROS 2 CDR), ROS 1 bag, ROS 2 bag folders.

Every format carries the same two topics at the same stamps:

* ``/joint_states`` — ``sensor_msgs/msg/JointState`` with ``name`` and ``position``
  (encoder readings); ``velocity`` and ``effort`` empty; ``header.stamp`` set,
  ``frame_id`` empty;
* ``/joint_commands`` — ``sensor_msgs/msg/JointState`` with ``name`` and ``effort``
  (commanded torques); ``position`` and ``velocity`` empty.

The log (receive) time of each message equals its header stamp. Formats:
``mcap`` (ROS 2 profile, CDR, ``ros2msg`` schemas, zstd chunks with summary and
index, optional metadata records), ``bag`` (ROS 1 v2.0, lz4 chunks),
``ros2`` (rosbag2 folder, sqlite3 storage) and ``ros2-mcap`` (rosbag2 folder, mcap
storage, zstd chunks). The message bytes are made once per format from a
template serialized by rosbags' typestore (only the stamps, sequence numbers and
values differ between messages); the first and last messages are checked
against the typestore's own serializer. Output is atomic: a file is written to
a temporary name and renamed; a bag folder is built beside the target and
renamed over it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from fdi_replay.atomic import atomic_path
from fdi_replay.errors import UsageError
from fdi_replay.naming import is_bag_folder

__all__ = [
    "COMMANDS_TOPIC",
    "FORMATS",
    "JOINT_STATE",
    "STATES_TOPIC",
    "JointLog",
    "LogFormat",
    "format_for_path",
    "serialize_arrays",
    "serialize_messages",
    "write_log",
    "write_mcap",
    "write_ros1_bag",
    "write_ros2_bag",
]

LogFormat = Literal["mcap", "bag", "ros2", "ros2-mcap"]
FORMATS: tuple[LogFormat, ...] = ("mcap", "bag", "ros2", "ros2-mcap")
JOINT_STATE = "sensor_msgs/msg/JointState"
STATES_TOPIC = "/joint_states"
COMMANDS_TOPIC = "/joint_commands"
_LIBRARY = "fdi-replay simulator"


@dataclass(frozen=True)
class JointLog:
    """What a log holds: ``t_ns`` (N,) int64 stamps, ``positions`` and ``efforts`` (N, n)."""

    t_ns: NDArray[np.int64]
    joint_names: tuple[str, ...]
    positions: NDArray[np.float64]
    efforts: NDArray[np.float64]

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        N = self.t_ns.shape[0]
        if self.positions.shape != (N, n) or self.efforts.shape != (N, n):
            raise ValueError("positions and efforts must be (N, n) for N stamps and n joints")
        if N and (np.any(np.diff(self.t_ns) <= 0) or self.t_ns[0] < 0):
            raise ValueError("t_ns must be non-negative and strictly increasing")


def format_for_path(path: str | os.PathLike[str], fmt: str | None = None) -> LogFormat:
    """The log format for an output path: ``.mcap`` → mcap, ``.bag`` → bag, no suffix → ros2.

    An explicit ``fmt`` wins but must not contradict a ``.mcap``/``.bag`` suffix.
    """
    suffix = Path(path).suffix.lower()
    by_suffix: dict[str, LogFormat] = {".mcap": "mcap", ".bag": "bag"}
    if fmt is not None:
        if fmt not in FORMATS:
            raise UsageError(f"unknown log format {fmt!r}; choose one of {', '.join(FORMATS)}")
        if suffix in by_suffix and by_suffix[suffix] != fmt:
            raise UsageError(
                f"{path}: the suffix {suffix} says {by_suffix[suffix]} but --format is {fmt}; "
                "drop the suffix for a bag folder or change --format"
            )
        return fmt
    if suffix in by_suffix:
        return by_suffix[suffix]
    if suffix == "":
        return "ros2"
    raise UsageError(
        f"{path}: cannot tell the log format from the suffix {suffix!r}; use .mcap, .bag, "
        "a folder name without suffix (ROS 2 bag), or --format"
    )


# --- serialization ---------------------------------------------------------------------


def _typestore(ros_version: int) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros_version == 1 else Stores.ROS2_HUMBLE)


def _message(
    ts: Any,
    ros_version: int,
    names: tuple[str, ...],
    *,
    stamp: tuple[int, int],
    seq: int,
    position: NDArray[np.float64],
    effort: NDArray[np.float64],
) -> Any:
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    JS = ts.types[JOINT_STATE]
    hdr_kw: dict[str, Any] = {"stamp": T(sec=stamp[0], nanosec=stamp[1]), "frame_id": ""}
    if ros_version == 1:
        hdr_kw["seq"] = seq
    empty = np.zeros(0, dtype=np.float64)
    return JS(
        header=H(**hdr_kw),
        name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=empty,
        effort=np.asarray(effort, dtype=np.float64),
    )


def _serialize_one(ts: Any, ros_version: int, msg: Any) -> bytes:
    if ros_version == 1:
        return bytes(ts.serialize_ros1(msg, JOINT_STATE))
    return bytes(ts.serialize_cdr(msg, JOINT_STATE))


def _find_once(buf: bytes, pat: bytes, what: str) -> int:
    i = buf.find(pat)
    if i < 0 or buf.find(pat, i + 1) >= 0:  # pragma: no cover - sentinels are unique
        raise RuntimeError(f"cannot locate {what} in the message template")
    return i


def _batch(
    ts: Any, ros_version: int, log: JointLog, field: Literal["position", "effort"]
) -> NDArray[np.uint8]:
    """Serialize N JointState messages with the log's ``field`` values, from one
    template: (N, L) bytes, message k in row k."""
    names, t_ns = log.joint_names, log.t_ns
    values = log.positions if field == "position" else log.efforts
    N, n = values.shape
    s_sec, s_nsec, s_seq = 0x7A3B5C1D, 0x3E2F1A0B, 0x5D4C3B2A
    sentinels = np.array([1.234567891234567e-7 * (i + 3) for i in range(n)])
    pos = sentinels if field == "position" else np.zeros(0)
    eff = sentinels if field == "effort" else np.zeros(0)
    tmpl = _serialize_one(
        ts,
        ros_version,
        _message(
            ts, ros_version, names, stamp=(s_sec, s_nsec), seq=s_seq, position=pos, effort=eff
        ),
    )
    o_sec = _find_once(tmpl, s_sec.to_bytes(4, "little"), "stamp.sec")
    o_nsec = _find_once(tmpl, s_nsec.to_bytes(4, "little"), "stamp.nanosec")
    o_vals = [
        _find_once(tmpl, sentinels[i : i + 1].astype("<f8").tobytes(), field) for i in range(n)
    ]
    o_seq = _find_once(tmpl, s_seq.to_bytes(4, "little"), "seq") if ros_version == 1 else -1

    buf = np.tile(np.frombuffer(tmpl, dtype=np.uint8), (N, 1))
    sec = (t_ns // 1_000_000_000).astype("<u4")
    nsec = (t_ns % 1_000_000_000).astype("<u4")
    buf[:, o_sec : o_sec + 4] = sec.view(np.uint8).reshape(N, 4)
    buf[:, o_nsec : o_nsec + 4] = nsec.view(np.uint8).reshape(N, 4)
    if o_seq >= 0:
        seq = np.arange(N, dtype="<u4")
        buf[:, o_seq : o_seq + 4] = seq.view(np.uint8).reshape(N, 4)
    vals = np.ascontiguousarray(values, dtype="<f8")
    for i, o in enumerate(o_vals):
        buf[:, o : o + 8] = vals[:, i].copy().view(np.uint8).reshape(N, 8)
    # hold the template against the typestore's own serializer at both ends
    for k in {0, N - 1} if N else set():
        stamp = (int(sec[k]), int(nsec[k]))
        v, none = vals[k], np.zeros(0)
        ref = _message(
            ts,
            ros_version,
            names,
            stamp=stamp,
            seq=k,
            position=v if field == "position" else none,
            effort=v if field == "effort" else none,
        )
        if _serialize_one(ts, ros_version, ref) != buf[k].tobytes():  # pragma: no cover
            raise RuntimeError("templated JointState bytes differ from the typestore's")
    return buf


def serialize_arrays(
    log: JointLog, ros_version: int
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """``(/joint_states, /joint_commands)`` messages, CDR (2) or ROS 1 (1): (N, L) bytes
    each, one message a row."""
    if ros_version not in (1, 2):
        raise ValueError("ros_version must be 1 or 2")
    if int(log.t_ns[-1]) // 1_000_000_000 >= 2**31:
        raise UsageError("stamps beyond 2038 do not fit a ROS time; use a smaller start time")
    ts = _typestore(ros_version)
    return _batch(ts, ros_version, log, "position"), _batch(ts, ros_version, log, "effort")


def serialize_messages(log: JointLog, ros_version: int) -> tuple[list[bytes], list[bytes]]:
    """``(/joint_states, /joint_commands)`` message bytes, CDR (2) or ROS 1 (1)."""
    states, commands = serialize_arrays(log, ros_version)
    return [row.tobytes() for row in states], [row.tobytes() for row in commands]


def _msgdef(ros_version: int) -> tuple[str, str]:
    text, digest = _typestore(ros_version).generate_msgdef(JOINT_STATE, ros_version=ros_version)
    return str(text), str(digest)


# --- writers ---------------------------------------------------------------------------


def write_mcap(
    path: str | os.PathLike[str],
    log: JointLog,
    *,
    metadata: Mapping[str, Mapping[str, str]] | None = None,
) -> Path:
    """Write an MCAP file (ROS 2 profile, CDR, zstd chunks, summary and index).

    ``metadata`` maps a metadata record name to its string key/value pairs.
    """
    from mcap.well_known import MessageEncoding, Profile, SchemaEncoding

    from fdi_replay.io.mcap_writer import write_samples

    states, commands = serialize_arrays(log, 2)
    text, _ = _msgdef(2)
    # the file mcap's writer makes, with the messages written as arrays (about 12×
    # faster: a 10-minute log's 1.2 M messages are not 1.2 M Python calls)
    write_samples(
        path,
        schema=(JOINT_STATE, SchemaEncoding.ROS2, text.encode()),
        topics=[(STATES_TOPIC, MessageEncoding.CDR), (COMMANDS_TOPIC, MessageEncoding.CDR)],
        t_ns=log.t_ns,
        payloads=[states, commands],
        profile=Profile.ROS2,
        library=_LIBRARY,
        metadata=metadata,
        chunk_size=256 * 1024,
    )
    return Path(path)


def write_ros1_bag(path: str | os.PathLike[str], log: JointLog) -> Path:
    """Write a ROS 1 bag (v2.0, lz4 chunks) with rosbags."""
    from rosbags.rosbag1 import Writer

    states, commands = serialize_messages(log, 1)
    ts = _typestore(1)
    with atomic_path(path) as tmp:
        tmp.unlink()  # rosbags refuses to overwrite an existing file
        w = Writer(tmp)
        w.set_compression(Writer.CompressionFormat.LZ4)
        _write_pairs(w, ts, log, states, commands)
    return Path(path)


def _write_pairs(
    w: Any, ts: Any, log: JointLog, states: list[bytes], commands: list[bytes]
) -> None:
    """Open a rosbags writer, write each sample's state and command message, close it."""
    w.open()
    try:
        c_s = w.add_connection(STATES_TOPIC, JOINT_STATE, typestore=ts)
        c_c = w.add_connection(COMMANDS_TOPIC, JOINT_STATE, typestore=ts)
        for k, t in enumerate(log.t_ns.tolist()):
            w.write(c_s, t, states[k])
            w.write(c_c, t, commands[k])
    finally:
        w.close()


def write_ros2_bag(
    path: str | os.PathLike[str],
    log: JointLog,
    *,
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    compress_file: bool = False,
) -> Path:
    """Write a rosbag2 folder (version 9) with sqlite3 or mcap (zstd chunks) storage.

    ``compress_file`` (sqlite3 only) stores the database zstd-compressed as a
    whole (rosbag2 ``compression_mode: file``, ``<name>_0.db3.zstd``), which
    shrinks a 1 kHz joint log about fourfold.
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    states, commands = serialize_messages(log, 2)
    ts = _typestore(2)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with _atomic_dir(path) as tmp:
        w = Writer(tmp, version=9, storage_plugin=plugin)
        if storage == "mcap":
            w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        elif compress_file:
            w.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
        _write_pairs(w, ts, log, states, commands)
    return Path(path)


def write_log(
    path: str | os.PathLike[str],
    log: JointLog,
    fmt: str | None = None,
    *,
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    compress_file: bool = False,
) -> Path:
    """Write ``log`` to ``path`` in ``fmt`` (default: from the suffix, see :func:`format_for_path`).

    ``metadata`` records are stored in MCAP files only; ``compress_file`` applies
    to sqlite3 bag folders (see :func:`write_ros2_bag`).
    """
    kind = format_for_path(path, fmt)
    if kind == "mcap":
        return write_mcap(path, log, metadata=metadata)
    if kind == "bag":
        return write_ros1_bag(path, log)
    if kind == "ros2-mcap":
        return write_ros2_bag(path, log, storage="mcap")
    return write_ros2_bag(path, log, storage="sqlite3", compress_file=compress_file)


@contextlib.contextmanager
def _atomic_dir(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a not-yet-existing folder path beside ``target``; rename it over ``target``.

    An existing ``target`` is replaced only if it is a bag folder (has metadata.yaml).
    """
    target = Path(target)
    if target.exists() and not is_bag_folder(target):
        raise UsageError(f"{target}: exists and is not a ROS 2 bag folder; refusing to replace it")
    target.parent.mkdir(parents=True, exist_ok=True)
    holder = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    tmp = holder / target.name
    try:
        yield tmp
        if target.exists():
            os.replace(target, holder / ".old")
        os.replace(tmp, target)
    finally:
        shutil.rmtree(holder, ignore_errors=True)
