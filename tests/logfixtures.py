"""Test fixtures: small logs written with the mcap and rosbags writers (tests and fuzzing).

Each writer takes ``{topic: [message, ...]}`` with :class:`JS` (JointState)
or :class:`F64Array` (Float64MultiArray) messages and writes one format:
MCAP (CDR, ROS 1 or JSON encoding; zstd, lz4 or no compression), a ROS 1 bag,
or a ROS 2 bag folder (sqlite3 or mcap storage). These are test fixtures, not
the simulator's writers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["JS", "F64Array", "write_mcap", "write_ros1_bag", "write_ros2_bag"]

JS_TYPE = "sensor_msgs/msg/JointState"
F64_TYPE = "std_msgs/msg/Float64MultiArray"


@dataclass
class JS:
    """A JointState message; ``stamp_ns=None`` leaves the header stamp at zero."""

    log_ns: int
    names: tuple[str, ...]
    position: tuple[float, ...] = ()
    velocity: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()
    stamp_ns: int | None = None
    frame_id: str = ""


@dataclass
class F64Array:
    """A Float64MultiArray message."""

    log_ns: int
    data: tuple[float, ...] = field(default_factory=tuple)


Topics = dict[str, list[JS | F64Array]]


def _store(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def to_message(ts: Any, m: JS | F64Array) -> Any:
    if isinstance(m, F64Array):
        layout = ts.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        return ts.types[F64_TYPE](layout=layout, data=np.asarray(m.data, np.float64))
    stamp = m.stamp_ns or 0
    time_t = ts.types["builtin_interfaces/msg/Time"]
    hdr_fields: dict[str, Any] = {
        "stamp": time_t(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
        "frame_id": m.frame_id,
    }
    if _has_seq(ts):
        hdr_fields["seq"] = 0
    hdr = ts.types["std_msgs/msg/Header"](**hdr_fields)
    return ts.types[JS_TYPE](
        header=hdr,
        name=list(m.names),
        position=np.asarray(m.position, np.float64),
        velocity=np.asarray(m.velocity, np.float64),
        effort=np.asarray(m.effort, np.float64),
    )


def _has_seq(ts: Any) -> bool:
    return any(f[0] == "seq" for f in ts.fielddefs["std_msgs/msg/Header"][1])


def _type_of(msgs: list[JS | F64Array]) -> str:
    return F64_TYPE if msgs and isinstance(msgs[0], F64Array) else JS_TYPE


def _json(m: JS | F64Array) -> bytes:
    if isinstance(m, F64Array):
        d: dict[str, Any] = {"layout": {"dim": [], "data_offset": 0}, "data": list(m.data)}
    else:
        s = m.stamp_ns or 0
        d = {
            "header": {
                "stamp": {"sec": s // 1_000_000_000, "nanosec": s % 1_000_000_000},
                "frame_id": m.frame_id,
            },
            "name": list(m.names),
            "position": list(m.position),
            "velocity": list(m.velocity),
            "effort": list(m.effort),
        }
    return json.dumps(d).encode()


def _ordered(topics: Topics) -> list[tuple[str, JS | F64Array]]:
    out = [(t, m) for t, msgs in topics.items() for m in msgs]
    out.sort(key=lambda x: x[1].log_ns)
    return out


def write_mcap(
    path: str | Path,
    topics: Topics,
    *,
    encoding: str = "cdr",
    compression: str = "zstd",
    chunk_size: int = 1 << 20,
    chunked: bool = True,
    crcs: bool = True,
) -> Path:
    """Write an MCAP file; ``encoding`` is ``cdr``, ``ros1`` or ``json``."""
    from fdi_replay.io.mcap_writer import mcap_file

    path = Path(path)
    ts = _store(encoding == "ros1")
    with mcap_file(
        path, compression=compression, chunk_size=chunk_size, chunked=chunked, crcs=crcs
    ) as w:
        channels = {}
        for topic, msgs in topics.items():
            mtype = _type_of(msgs)
            if encoding == "json":
                sid = w.register_schema(mtype, "jsonschema", b"{}")
            else:
                text, _ = ts.generate_msgdef(mtype, ros_version=1 if encoding == "ros1" else 2)
                enc = "ros1msg" if encoding == "ros1" else "ros2msg"
                sname = mtype.replace("/msg/", "/") if encoding == "ros1" else mtype
                sid = w.register_schema(sname, enc, text.encode())
            channels[topic] = w.register_channel(topic, encoding, sid)
        for topic, m in _ordered(topics):
            if encoding == "json":
                data = _json(m)
            elif encoding == "ros1":
                data = bytes(ts.serialize_ros1(to_message(ts, m), _type_of([m])))
            else:
                data = bytes(ts.serialize_cdr(to_message(ts, m), _type_of([m])))
            w.add_message(channels[topic], log_time=m.log_ns, data=data, publish_time=m.log_ns)
    return path


def write_ros1_bag(
    path: str | Path, topics: Topics, *, compression: str = "none", chunk_size: int = 1 << 20
) -> Path:
    """Write a ROS 1 bag (``compression``: none, bz2 or lz4)."""
    from rosbags.rosbag1 import Writer

    path = Path(path)
    ts = _store(True)
    w = Writer(path)
    w.chunk_threshold = chunk_size
    if compression != "none":
        w.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    with w:
        conns = {t: w.add_connection(t, _type_of(msgs), typestore=ts) for t, msgs in topics.items()}
        for topic, m in _ordered(topics):
            w.write(
                conns[topic], m.log_ns, bytes(ts.serialize_ros1(to_message(ts, m), _type_of([m])))
            )
    return path


def write_ros2_bag(
    path: str | Path, topics: Topics, *, storage: str = "sqlite3", compression: str = "none"
) -> Path:
    """Write a ROS 2 bag folder with sqlite3 or mcap storage (zstd ``file``/``message`` mode)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    path = Path(path)
    ts = _store(False)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    if compression != "none":
        mode = getattr(CompressionMode, compression.upper())
        writer.set_compression(mode, CompressionFormat.ZSTD)
    with writer as w:
        conns = {t: w.add_connection(t, _type_of(msgs), typestore=ts) for t, msgs in topics.items()}
        for topic, m in _ordered(topics):
            w.write(
                conns[topic], m.log_ns, bytes(ts.serialize_cdr(to_message(ts, m), _type_of([m])))
            )
    return path
