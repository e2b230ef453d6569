"""Builders of small hostile files and a CLI runner under a memory limit (issue 18 tests).

Each builder writes a crafted file from the format's specification (MCAP records,
ROS 1 bag records, rosbag2 folders) so the tests do not depend on a writer that
refuses to produce nonsense. :func:`run_limited` runs the CLI in a child process
(forked warm by :mod:`clirun`) with its address space capped (``RLIMIT_AS``) and a
timeout.
"""

from __future__ import annotations

import struct
import subprocess
from pathlib import Path

from clirun import run_cli

MEMORY_LIMIT = 2 << 30  # bytes of address space the CLI may use in these tests
TIMEOUT_S = 90.0  # a generous bound on a shared machine; each case ends in seconds

MCAP_MAGIC = b"\x89MCAP0\r\n"


def run_limited(
    argv: list[str], *, env: dict[str, str] | None = None, timeout: float = TIMEOUT_S
) -> subprocess.CompletedProcess[str]:
    """``fdi-replay ARGV`` in a child process under :data:`MEMORY_LIMIT` and ``timeout``."""
    return run_cli(argv, env=env, timeout=timeout, memory_limit=MEMORY_LIMIT)


def assert_clean(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Exit 0, or exit 2 with exactly one ``fdi-replay: error:`` line; no traceback.

    Returns the error line ("" on exit 0); every needle must be in it.
    """
    text = proc.stdout + proc.stderr
    assert "Traceback" not in text, text[-3000:]
    assert proc.returncode in (0, 2), (proc.returncode, proc.stderr[-3000:])
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("fdi-replay: error:")]
    if proc.returncode == 0:
        assert not errors, proc.stderr
        return ""
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and len(errors) == 1, proc.stderr[-3000:]
    for needle in needles:
        assert needle in errors[0], (needle, errors[0])
    return errors[0]


def assert_refused(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Exit 2 with one error line holding every needle."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-2000:], proc.stderr[-3000:])
    return assert_clean(proc, *needles)


# -- MCAP records ------------------------------------------------------------------------------
def record(op: int, content: bytes) -> bytes:
    """One MCAP record: opcode, u64 length, content."""
    return bytes([op]) + struct.pack("<Q", len(content)) + content


def s32(text: str | bytes) -> bytes:
    """A u32-length-prefixed string."""
    raw = text.encode() if isinstance(text, str) else text
    return struct.pack("<I", len(raw)) + raw


def mcap_header() -> bytes:
    return record(0x01, s32("") + s32("hostile"))


def mcap_schema(sid: int, name: str, encoding: str, data: bytes) -> bytes:
    return record(0x03, struct.pack("<H", sid) + s32(name) + s32(encoding) + s32(data))


def mcap_channel(cid: int, sid: int, topic: str, encoding: str) -> bytes:
    return record(0x04, struct.pack("<HH", cid, sid) + s32(topic) + s32(encoding) + s32(b""))


def mcap_message(cid: int, log_ns: int, data: bytes, seq: int = 0) -> bytes:
    return record(0x05, struct.pack("<HIQQ", cid, seq, log_ns, log_ns) + data)


def mcap_chunk(records: bytes, compression: str = "zstd") -> bytes:
    """A Chunk record holding ``records`` (compressed with zstd or stored)."""
    if compression == "zstd":
        import zstandard

        data = zstandard.ZstdCompressor(level=3).compress(records)
    else:
        data = records
    content = struct.pack("<QQQI", 0, 0, len(records), 0) + s32(compression)
    content += struct.pack("<Q", len(data)) + data
    return record(0x06, content)


def mcap_file(body: bytes) -> bytes:
    """Magic, header, ``body``, data end, an empty footer (no summary), magic."""
    footer = record(0x02, struct.pack("<QQI", 0, 0, 0))
    return (
        MCAP_MAGIC + mcap_header() + body + record(0x0F, struct.pack("<I", 0)) + footer + MCAP_MAGIC
    )


def write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# -- ROS 1 bag records -------------------------------------------------------------------------
def bag_record(fields: dict[str, bytes], data: bytes) -> bytes:
    """One ROS 1 bag record: u32 header length, ``name=value`` fields, u32 data length, data."""
    head = b"".join(struct.pack("<I", len(k) + 1 + len(v)) + k.encode() + b"=" + v
                    for k, v in fields.items())  # fmt: skip
    return struct.pack("<I", len(head)) + head + struct.pack("<I", len(data)) + data


def bag_file(chunks: list[tuple[bytes, int, str]]) -> bytes:
    """A bag v2.0 without index (index_pos 0) holding ``(data, size, compression)`` chunks."""
    header = bag_record(
        {
            "op": b"\x03",
            "index_pos": struct.pack("<Q", 0),
            "conn_count": struct.pack("<I", 0),
            "chunk_count": struct.pack("<I", len(chunks)),
        },
        b"",
    )
    pad = 4096 - len(header) - 4  # the bag header record fills 4096 bytes
    header = header[:-4] + struct.pack("<I", pad) + b" " * pad
    body = b"".join(
        bag_record(
            {"op": b"\x05", "compression": comp.encode(), "size": struct.pack("<I", size)}, data
        )
        for data, size, comp in chunks
    )
    return b"#ROSBAG V2.0\n" + header + body


# -- ROS 2 bags --------------------------------------------------------------------------------
def zstd_zeros(n_bytes: int) -> bytes:
    """One zstd frame of ``n_bytes`` zeros, compressed as a stream (never held whole)."""
    import io

    import zstandard

    out = io.BytesIO()
    w = zstandard.ZstdCompressor(level=3).stream_writer(out, closefd=False)
    block = bytes(1 << 20)
    for _ in range(n_bytes >> 20):
        w.write(block)
    w.flush(zstandard.FLUSH_FRAME)
    return out.getvalue()


def ros2_metadata(files: list[str], *, storage: str = "sqlite3", mode: str = "") -> str:
    """A minimal rosbag2 metadata.yaml listing ``files``."""
    lines = [
        "rosbag2_bagfile_information:",
        "  version: 5",
        f"  storage_identifier: {storage}",
        f"  compression_format: {'zstd' if mode else ''!r}",
        f"  compression_mode: {mode!r}",
        "  relative_file_paths:",
        *[f"  - {f}" for f in files],
    ]
    return "\n".join(lines) + "\n"


def sqlite_bag(path: Path, rows: list[tuple[int, int, bytes]], *, view: str = "",
               topic_id: object = 1) -> Path:  # fmt: skip
    """A rosbag2 .db3 with /joint_states (JointState, cdr) and ``(topic_id, ns, data)`` rows.

    ``view`` replaces the messages table by ``CREATE VIEW messages AS <view>``.
    """
    import sqlite3

    db = sqlite3.connect(path)
    db.execute("CREATE TABLE topics(id, name TEXT, type TEXT, serialization_format TEXT)")
    db.execute(
        "INSERT INTO topics VALUES (?, '/joint_states', 'sensor_msgs/msg/JointState', 'cdr')",
        (topic_id,),
    )
    if view:
        db.execute(f"CREATE VIEW messages AS {view}")
    else:
        db.execute(
            "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, "
            "timestamp INTEGER, data BLOB)"
        )
        db.executemany("INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)", rows)
    db.commit()
    db.close()
    return path


def mcap_without_summary(data: bytes) -> bytes:
    """An MCAP file's bytes with its footer pointing at no summary (readers must scan)."""
    b = bytearray(data)
    footer = len(b) - 8 - 29
    assert b[footer] == 0x02  # the footer record
    struct.pack_into("<QQ", b, footer + 9, 0, 0)  # summary start = summary offset start = 0
    return bytes(b)
