"""Hostile logs: fuzzed sample logs, declared sizes, an atheris run, and Ctrl-C on a long run.

The fuzz tests mutate the stored sample logs (MCAP, ROS 1 bag, ROS 2 sqlite3
bag folder and its storage file) and read them through ``load_signals``: the
result must be signals or an :class:`FdiReplayError` — never another
exception, never a hang (a hard per-example alarm) — over a fixed number of
seeded mutations, with the properties of ``tests/fuzzing.py`` asserted on each.
"""

from __future__ import annotations

import io
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

import numpy as np
import pytest
from clirun import children_get_sigint
from fuzzing import Recipe, mutate, read_checked, snapshot, unzstd
from logfixtures import JS, F64Array, write_mcap, write_ros1_bag

from fdi_replay.errors import FdiReplayError, LogReadError
from fdi_replay.io import load_signals
from fdi_replay.signals import Signals

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
#: seconds for one example at most (a hang)
EXAMPLE_LIMIT_S = 20.0
CORPUS = Path(__file__).resolve().parents[1] / "corpus"
#: the stored samples as they are, and their messages rewritten uncompressed without CRCs
#: (so that edits reach the record and message parsers instead of failing a checksum)
KINDS = ("mcap", "ros1", "ros2-folder", "ros2-db3", "mcap-plain", "mcap-unchunked", "ros1-plain")


class Hang(BaseException):
    """One example ran longer than EXAMPLE_LIMIT_S."""


@contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    def alarm(signum: int, frame: FrameType | None) -> None:
        raise Hang(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _db3_bytes() -> bytes:
    import zstandard

    packed = (SAMPLES / "experiment1_ros2" / "experiment1_ros2.db3.zstd").read_bytes()
    return zstandard.ZstdDecompressor().stream_reader(io.BytesIO(packed)).read()


def _topics_of(sig: Signals, n: int) -> dict[str, list[JS | F64Array]]:
    names = sig.joint_names
    t = sig.t_ns[:n].tolist()
    return {
        "/joint_states": [
            JS(t[k], names, position=tuple(sig.q[k]), stamp_ns=t[k]) for k in range(n)
        ],
        "/joint_commands": [
            JS(t[k], names, effort=tuple(sig.u[k]), stamp_ns=t[k]) for k in range(n)
        ],
    }


#: seeded mutations per kind: the same inputs on every machine, however fast
N_MUTATIONS = 25


@pytest.mark.parametrize("kind", KINDS)
def test_fuzzed_sample_logs_read_or_fail_cleanly(kind: str, tmp_path: Path) -> None:
    """Byte edits, huge declared sizes and cuts, seeded; every read keeps the properties.

    See ``tests/fuzzing.py``: signals that are finite and time-ordered (with a loss
    finding when the log was cut), or one FdiReplayError; no file appears or changes
    beside the log, and the stored samples stay as they are.
    """
    import zstandard

    samples_before = snapshot(SAMPLES)
    recompress = False
    if kind.endswith("-plain") or kind == "mcap-unchunked":
        sig = load_signals(SAMPLES / "experiment1.mcap")
        topics = _topics_of(sig, 1000)
        if kind == "mcap-plain":
            made = write_mcap(
                tmp_path / "src.mcap", topics, compression="none", crcs=False, chunk_size=20_000
            )
        elif kind == "mcap-unchunked":
            made = write_mcap(tmp_path / "src.mcap", topics, chunked=False)
        else:
            made = write_ros1_bag(tmp_path / "src.bag", topics, compression="none")
        base = made.read_bytes()
        made.unlink()
        target = read_path = tmp_path / "case" / f"log{made.suffix}"
    elif kind == "ros2-folder":  # structure-aware: mutate the database, then recompress it
        folder = tmp_path / "case" / "bag"
        shutil.copytree(SAMPLES / "experiment1_ros2", folder)
        target = folder / "experiment1_ros2.db3.zstd"
        base = unzstd(target.read_bytes())
        read_path = folder
        recompress = True
    else:
        source = {"mcap": "experiment1.mcap", "ros1": "experiment1_ros1.bag"}.get(kind)
        base = (SAMPLES / source).read_bytes() if source else _db3_bytes()
        name = "log.mcap" if kind == "mcap" else "log.bag" if source else "x.db3"
        target = read_path = tmp_path / "case" / name
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(zstandard.ZstdCompressor().compress(base) if recompress else base)
    intact = load_signals(read_path).n_samples
    rng = np.random.default_rng(KINDS.index(kind) + 1900)
    outcomes: dict[str, int] = {}
    for k in range(N_MUTATIONS):
        data, cut = mutate(base, rng)
        target.write_bytes(zstandard.ZstdCompressor().compress(data) if recompress else data)
        before = snapshot(target.parent)
        with time_limit(EXAMPLE_LIMIT_S):
            # sqlite keeps no end marker: a cut database may still be whole up to its pages
            got = read_checked(read_path, cut=cut and not kind.startswith("ros2"), intact=intact)
        assert snapshot(target.parent) == before, f"{kind} #{k}: files changed beside the log"
        outcomes[got.kind] = outcomes.get(got.kind, 0) + 1
    print(f"fuzz {kind}: {N_MUTATIONS} mutations, {outcomes}")
    assert sum(outcomes.values()) == N_MUTATIONS
    assert snapshot(SAMPLES) == samples_before


def test_corpus_findings_stay_fixed(tmp_path: Path) -> None:
    """Every stored finding (tests/corpus/*.json) reads cleanly, with a bounded allocation."""
    entries = sorted(CORPUS.glob("*.json"))
    assert entries, "tests/corpus holds the fuzz findings"
    for entry in entries:
        recipe = Recipe.load(entry)
        path = tmp_path / entry.stem / f"input{recipe.suffix}"
        path.parent.mkdir()
        path.write_bytes(recipe.build())
        before = snapshot(path.parent)
        tracemalloc.start()
        try:
            with time_limit(EXAMPLE_LIMIT_S):
                read_checked(path, cut=recipe.cut is not None and recipe.suffix != ".db3")
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert peak < MAX_PEAK, f"{entry.name}: {peak} bytes allocated"
        assert snapshot(path.parent) == before, entry.name


def test_unchunked_mcap_with_a_too_short_message_record_does_not_hang(tmp_path: Path) -> None:
    """Found by fuzzing: a message record shorter than its own fixed fields."""
    base = write_mcap(tmp_path / "ok.mcap", small_topics(), chunked=False).read_bytes()
    p = 8
    while base[p] != 0x05:  # the first Message record
        p += 9 + struct.unpack_from("<Q", base, p + 1)[0]
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(poke(base, p + 1, "<Q", 1))
    with time_limit(EXAMPLE_LIMIT_S), pytest.raises(LogReadError, match="malformed"):
        load_signals(bad)


def test_metadata_yaml_alias_bomb_is_refused_quickly(tmp_path: Path) -> None:
    """Nested YAML aliases stay shared objects; turning one into text would be exponential."""
    folder = tmp_path / "bag"
    shutil.copytree(SAMPLES / "experiment1_ros2", folder)
    levels = ['a0: &a0 ["x.db3", "x.db3", "x.db3", "x.db3", "x.db3", "x.db3", "x.db3"]']
    levels += [f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]" for k in range(1, 9)]
    bomb = "\n".join(f"  {line}" for line in levels)  # 7·9^8 ≈ 3·10^8 names if expanded
    (folder / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n"
        f"{bomb}\n"
        "  storage_identifier: sqlite3\n"
        "  relative_file_paths: *a8\n",
        encoding="utf-8",
    )
    tracemalloc.start()
    try:
        with time_limit(EXAMPLE_LIMIT_S), pytest.raises(LogReadError, match=r"metadata\.yaml"):
            load_signals(folder)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MAX_PEAK


# -- declared sizes are checked before allocation --------------------------------------------
T0 = 1_700_000_000_000_000_000
MAX_PEAK = 200 * 1024 * 1024


def small_topics(n: int = 300) -> dict[str, list[JS | F64Array]]:
    names = ("joint1", "joint2")
    stamps = [T0 + k * 1_000_000 for k in range(n)]
    return {
        "/joint_states": [
            JS(t, names, position=(1e-3 * k, 0.0), stamp_ns=t, frame_id="base")
            for k, t in enumerate(stamps)
        ],
        "/joint_commands": [JS(t, names, effort=(0.01, 0.0), stamp_ns=t) for t in stamps],
    }


def peak_while_reading(path: Path, *, strict: bool = False) -> tuple[str, int]:
    """Read ``path``; return the error's message and the peak traced allocation."""
    from fdi_replay.io import SignalOptions

    tracemalloc.start()
    try:
        with pytest.raises(FdiReplayError) as err:
            load_signals(path, SignalOptions(strict=strict))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return str(err.value), peak


def poke(data: bytes, at: int, fmt: str, value: int) -> bytes:
    out = bytearray(data)
    struct.pack_into(fmt, out, at, value)
    return bytes(out)


def _first_chunk(data: bytes) -> int:
    p = 8
    while data[p] != 0x06:
        p += 9 + struct.unpack_from("<Q", data, p + 1)[0]
    return p


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
@pytest.mark.parametrize("field", ["frame_id length", "name length", "names count", "positions"])
def test_huge_declared_lengths_in_a_message(tmp_path: Path, encoding: str, field: str) -> None:
    base = write_mcap(
        tmp_path / "ok.mcap", small_topics(), compression="none", crcs=False, encoding=encoding
    ).read_bytes()
    frame = base.index(b"base")  # frame_id of the first JointState
    name = base.index(b"joint1", frame)
    positions = base.index(b"joint2", name) + 6
    if encoding == "cdr":  # NUL terminator, then 4-byte alignment from the CDR body start
        positions += 1
        body = frame - 4 - 12 - 4
        positions += (-(positions - body)) % 4
    at = {
        "frame_id length": frame - 4,
        "name length": name - 4,
        "names count": name - 8,
        "positions": positions,
    }[field]
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(poke(base, at, "<I", 0x7FFFFFF0))  # 2 GiB of names or 16 GiB of doubles
    message, peak = peak_while_reading(bad, strict=True)
    assert "bad.mcap" in message and "'/joint_states'" in message
    assert "cannot be decoded" in message and "2147483632" in message
    assert peak < MAX_PEAK
    # without --strict the one corrupt message is skipped, and said so
    sig = load_signals(bad)
    (skipped,) = [f for f in sig.quality if f.kind == "undecodable"]
    assert skipped.count == 1 and "2147483632" in skipped.message
    assert sig.n_samples == 299


@pytest.mark.parametrize("where", ["record length", "chunk size"])
def test_huge_declared_mcap_record_sizes(tmp_path: Path, where: str) -> None:
    base = write_mcap(
        tmp_path / "ok.mcap", small_topics(), compression="none", crcs=False
    ).read_bytes()
    p = _first_chunk(base)
    if where == "record length":
        bad_bytes = poke(base, p + 1, "<Q", 1 << 62)
    else:  # uncompressed_size, after message start and end times
        bad_bytes = poke(base, p + 9 + 16, "<Q", 1 << 40)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bad_bytes)
    message, peak = peak_while_reading(bad)
    assert "bad.mcap" in message
    assert ("corrupt length" in message) if where == "record length" else ("limit" in message)
    assert peak < MAX_PEAK


def _ros1_record(data: bytes, op: bytes, start: int = 0) -> tuple[int, int]:
    """(offset, header length) of the first record with ``op`` at or after ``start``."""
    i = data.index(b"op=" + op, start)
    for at in range(i - 4, max(i - 300, 0), -1):
        hlen = struct.unpack_from("<I", data, at)[0]
        if 8 <= hlen < 300 and b"op=" + op in data[at + 4 : at + 4 + hlen]:
            return at, hlen
    raise AssertionError("record not found")


def _unindexed(data: bytes) -> bytes:
    i = data.index(b"index_pos=") + len(b"index_pos=")
    return poke(data, i, "<Q", 0)


@pytest.mark.parametrize("indexed", [True, False])
@pytest.mark.parametrize("where", ["chunk header", "chunk data", "chunk size", "message data"])
def test_huge_declared_ros1_record_lengths(tmp_path: Path, where: str, indexed: bool) -> None:
    base = write_ros1_bag(tmp_path / "ok.bag", small_topics(), compression="none").read_bytes()
    chunk, hlen = _ros1_record(base, b"\x05")
    if where == "chunk header":
        at = chunk
    elif where == "chunk data":
        at = chunk + 4 + hlen
    elif where == "chunk size":
        at = base.index(b"size=", chunk) + len(b"size=")
    else:
        msg, mlen = _ros1_record(base, b"\x02", chunk + 4 + hlen)
        at = msg + 4 + mlen
    bad_bytes = poke(base, at, "<I", 0xFFFFFFF0)  # 4 GiB
    bad = tmp_path / "bad.bag"
    bad.write_bytes(bad_bytes if indexed else _unindexed(bad_bytes))
    tracemalloc.start()
    try:
        try:
            sig = load_signals(bad)
        except FdiReplayError as err:
            assert "bad.bag" in str(err)
        else:  # a linear scan stops at the impossible length: the loss is reported
            assert not indexed
            assert any(f.kind == "truncated" for f in sig.quality)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MAX_PEAK


def test_corrupt_record_length_mid_file_is_reported_and_strict_refuses(tmp_path: Path) -> None:
    """An intact summary but a damaged chunk length: the chunks before it are analysed."""
    data = (SAMPLES / "experiment1.mcap").read_bytes()
    p, chunks = 8, []
    while data[p] != 0x0F:
        if data[p] == 0x06:
            chunks.append(p)
        p += 9 + struct.unpack_from("<Q", data, p + 1)[0]
    bad = tmp_path / "midcut.mcap"
    bad.write_bytes(poke(data, chunks[2] + 1, "<Q", 1 << 50))
    sig = load_signals(bad)
    (lost,) = [f for f in sig.quality if f.kind == "truncated"]
    assert f"recovered {chunks[2]} of {len(data)} bytes" in lost.message
    assert "corrupt length" in lost.message and lost.count == len(data) - chunks[2]
    full = load_signals(SAMPLES / "experiment1.mcap")
    assert 0 < sig.n_samples < full.n_samples
    with pytest.raises(LogReadError, match=r"corrupt length.*without --strict"):
        from fdi_replay.io import SignalOptions

        load_signals(bad, SignalOptions(strict=True))


# -- atheris (coverage-guided), when it is installed ------------------------------------------
@pytest.mark.slow
def test_atheris_harness_runs_clean(tmp_path: Path) -> None:
    pytest.importorskip("atheris")
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "fuzz_atheris.py"),
            "-runs=60",  # a fixed number of inputs, whatever the machine's speed
            "-timeout=20",
            "-seed=7",
            f"-artifact_prefix={tmp_path}/",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Done 60 runs" in proc.stderr
    # every input went through the properties of tests/fuzzing.py
    counts = [ln for ln in proc.stderr.splitlines() if ln.startswith("fuzz_atheris: ")]
    assert counts and int(counts[-1].split()[1]) == 60, proc.stderr[-2000:]
    assert not list(tmp_path.glob("crash-*")) and not list(tmp_path.glob("oom-*"))


# -- Ctrl-C on a real long run ----------------------------------------------------------------
@pytest.mark.slow
def test_sigint_stops_a_long_real_run_promptly(tmp_path: Path) -> None:
    """No stand-in: a 5-minute log analysed by ``python -m fdi_replay``, interrupted mid-run."""
    import numpy as np

    from fdi_replay.io.writers import JointLog, write_log

    n = 300_000  # 5 min at 1 kHz: reading, three observers and the report take several s
    t_ns = T0 + np.arange(n, dtype=np.int64) * 1_000_000
    s = np.arange(n) * 1e-3
    q = np.stack([0.5 * np.sin(s), 0.3 * np.cos(0.7 * s)], axis=1)
    u = np.stack([0.2 * np.sin(s), 0.1 * np.cos(s)], axis=1)
    joints = ("joint1", "joint2")
    log = write_log(tmp_path / "l.mcap", JointLog(t_ns, joints, positions=q, efforts=u))
    out = tmp_path / "out"
    out.mkdir()
    old = out / "l.html"
    old.write_text("<html>the earlier report</html>\n", encoding="utf-8")
    argv = [sys.executable, "-m", "fdi_replay", str(log), "--report", "--scheme", "all"]
    with children_get_sigint():  # the Ctrl-C reaches it even when the suite runs in the background
        proc = subprocess.Popen(
            [*argv, "--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    time.sleep(3.0)  # reading and observers under way (the whole run takes longer)
    assert proc.poll() is None, proc.communicate()
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    waited = time.monotonic() - sent
    assert proc.returncode == 130, stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert lines == ["fdi-replay: interrupted"]
    assert "Traceback" not in stdout + stderr
    assert old.read_text(encoding="utf-8") == "<html>the earlier report</html>\n"
    assert [p.name for p in out.iterdir()] == ["l.html"]
    print(f"stopped {waited:.2f} s after SIGINT")
