"""Benchmark: bulk JointState loading vs. mcap's reader + rosbags' deserialize_cdr.

Writes a two-joint 1 kHz log (positions on /joint_states, efforts on
/joint_commands, zstd chunks, with summary) into a temporary folder with the
mcap writer, then, in the same process, times

* baseline: ``mcap.reader.make_reader(...).iter_messages()`` + rosbags
  ``deserialize_cdr`` for every message, collecting positions/efforts;
* fdi-replay: ``open_log(path).load_joint_states([...])`` (NumPy fast path),

checks both give the same arrays and prints both rates, the ratio and the peak
memory (ru_maxrss). Usage: ``python benchmarks/bench_io.py [--minutes 10]``.
"""

from __future__ import annotations

import argparse
import resource
import struct
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def write_log(path: Path, n: int) -> None:
    """``n`` samples: 2n messages, CDR built from a rosbags-serialized template."""
    from mcap.writer import CompressionType, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    js = ts.types["sensor_msgs/msg/JointState"]
    hdr = ts.types["std_msgs/msg/Header"]
    stamp = ts.types["builtin_interfaces/msg/Time"]
    empty = np.empty(0)

    def template(pos: bool) -> tuple[bytearray, int]:
        v = np.array([1.0, 2.0])
        m = js(
            header=hdr(stamp=stamp(sec=0, nanosec=0), frame_id=""),
            name=["joint1", "joint2"],
            position=v if pos else empty,
            velocity=empty,
            effort=empty if pos else v,
        )
        raw = bytearray(ts.serialize_cdr(m, "sensor_msgs/msg/JointState"))
        return raw, bytes(raw).index(struct.pack("<2d", 1.0, 2.0))

    msgdef, _ = ts.generate_msgdef("sensor_msgs/msg/JointState", ros_version=2)
    tpl_p, off_p = template(True)
    tpl_c, off_c = template(False)
    t0 = 1_700_000_000_000_000_000
    with open(path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start()
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", msgdef.encode())
        cp = w.register_channel("/joint_states", "cdr", sid)
        cc = w.register_channel("/joint_commands", "cdr", sid)
        for k in range(n):
            t = t0 + k * 1_000_000
            s = k * 1e-3
            for tpl, off, ch, a, b in (
                (tpl_p, off_p, cp, np.sin(s), np.cos(s)),
                (tpl_c, off_c, cc, 0.1 * np.sin(s), -0.05),
            ):
                struct.pack_into("<iI", tpl, 4, t // 1_000_000_000, t % 1_000_000_000)
                struct.pack_into("<2d", tpl, off, a, b)
                w.add_message(ch, log_time=t, data=bytes(tpl), publish_time=t)
        w.finish()  # type: ignore[no-untyped-call]


def baseline(path: Path) -> tuple[int, np.ndarray, np.ndarray]:
    """Iterate with mcap's reader and decode every message with rosbags."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    pos: list[np.ndarray] = []
    eff: list[np.ndarray] = []
    n = 0
    with open(path, "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages(
            topics=["/joint_states", "/joint_commands"], log_time_order=False
        ):
            msg: Any = ts.deserialize_cdr(message.data, "sensor_msgs/msg/JointState")
            (pos if channel.topic == "/joint_states" else eff).append(
                msg.position if channel.topic == "/joint_states" else msg.effort
            )
            n += 1
    return n, np.array(pos), np.array(eff)


def fast(path: Path) -> tuple[int, np.ndarray, np.ndarray]:
    """fdi-replay's bulk loader."""
    from fdi_replay.io import open_log

    with open_log(path) as r:
        a = r.load_joint_states(["/joint_states", "/joint_commands"])
    p, c = a["/joint_states"], a["/joint_commands"]
    return p.n + c.n, p.values["position"], c.values["effort"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="log length at 1 kHz")
    args = ap.parse_args()
    n = int(args.minutes * 60 * 1000)
    with tempfile.TemporaryDirectory() as tmp:
        warm = Path(tmp) / "warm.mcap"
        write_log(warm, 2000)
        fast(warm)  # compile/load the numba scanner outside the timing
        path = Path(tmp) / "bench.mcap"
        t = time.perf_counter()
        write_log(path, n)
        print(
            f"wrote {2 * n} messages ({path.stat().st_size / 1e6:.1f} MB) "
            f"in {time.perf_counter() - t:.1f} s"
        )
        t = time.perf_counter()
        n_fast, p_fast, c_fast = fast(path)
        t_fast = time.perf_counter() - t
        rss_fast = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        t = time.perf_counter()
        n_base, p_base, c_base = baseline(path)
        t_base = time.perf_counter() - t
    same = n_fast == n_base and np.array_equal(p_fast, p_base) and np.array_equal(c_fast, c_base)
    print(
        f"baseline (mcap reader + rosbags deserialize_cdr): {n_base / t_base:12,.0f} msg/s "
        f"({t_base:.2f} s)"
    )
    print(
        f"fdi-replay bulk loader:                           {n_fast / t_fast:12,.0f} msg/s "
        f"({t_fast:.2f} s)"
    )
    print(
        f"speed-up: {t_base / t_fast:.1f}x   identical arrays: {same}   "
        f"peak RSS after bulk load: {rss_fast:.0f} MB"
    )
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
