"""Issue 7 end to end: every bad input through the real CLI gives one clear line.

Each case builds a damaged or unusual log in a temporary folder (from the stored
sample logs or with the test writers) and runs ``fdi-replay LOG ...`` — in
process through :func:`fdi_replay.cli.main`, and once per case family as a
subprocess (``python -m fdi_replay``). An error case must exit non-zero with
exactly one stderr line ``fdi-replay: error: ...`` that names the file, topic or
joint and says what is wrong; a recoverable case must succeed and state the
damage in the report and in ``<stem>.events.json``. No traceback, ever.
"""

from __future__ import annotations

import html
import json
import os
import shutil
import struct
import subprocess
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from clirun import run_cli
from hostile import mcap_without_summary
from logfixtures import JS, F64Array, write_mcap

from fdi_replay.cli import main
from fdi_replay.io import load_signals
from fdi_replay.signals import Signals

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
MCAP = SAMPLES / "experiment1.mcap"
BAG = SAMPLES / "experiment1_ros1.bag"
ROS2 = SAMPLES / "experiment1_ros2"
N_SHORT = 1500  # samples (1.5 s at 1 kHz) of the hand-made logs


# -- damaging the stored sample logs ---------------------------------------------------------
def mcap_chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, total length) of the top-level chunk records of an MCAP file."""
    out, p = [], 8
    while p + 9 <= len(data):
        op, length = data[p], struct.unpack_from("<Q", data, p + 1)[0]
        if op == 0x06:
            out.append((p, 9 + length))
        if op == 0x0F:  # data end
            break
        p += 9 + length
    return out


def cut_mcap(data: bytes) -> tuple[bytes, int]:
    """The file cut half-way through its third chunk, and the offset of that chunk."""
    off, length = mcap_chunks(data)[2]
    return data[: off + length // 2], off


def bag_without_index(data: bytes) -> bytes:
    b = bytearray(data)
    i = b.index(b"index_pos=") + len(b"index_pos=")
    struct.pack_into("<Q", b, i, 0)
    return bytes(b)


# -- hand-made logs from the sample's signals ------------------------------------------------
@pytest.fixture(scope="module")
def base() -> Signals:
    """The first 1.5 s of experiment 1 (positions and commands as recorded)."""
    return load_signals(MCAP)


def js_topics(
    sig: Signals,
    n: int = N_SHORT,
    names: tuple[str, ...] = ("joint1", "joint2"),
    cmd_range: tuple[int, int] | None = None,
) -> dict[str, list[JS | F64Array]]:
    t = sig.t_ns[:n]
    pos: list[JS | F64Array] = [
        JS(int(t[k]), names, position=tuple(sig.q[k]), stamp_ns=int(t[k])) for k in range(n)
    ]
    a, b = cmd_range or (0, n)
    cmd: list[JS | F64Array] = [
        JS(int(t[k]), names, effort=tuple(sig.u[k]), stamp_ns=int(t[k])) for k in range(a, b)
    ]
    return {"/joint_states": pos, "/joint_commands": cmd}


def gap_and_clock_log(sig: Signals, path: Path) -> Path:
    """A repeated stamp, a stamp stepping back 0.3 s, a NaN sample and a 0.1 s gap."""
    topics = js_topics(sig)
    pos = topics["/joint_states"]
    assert isinstance(pos[300], JS) and isinstance(pos[299], JS)
    pos[300].stamp_ns = pos[299].stamp_ns  # repeats the previous stamp
    jump = pos[900]
    assert isinstance(jump, JS) and jump.stamp_ns is not None
    jump.stamp_ns -= 300_000_000  # the clock steps back 0.3 s for one message
    bad = pos[400]
    assert isinstance(bad, JS)
    bad.position = (float("nan"), bad.position[1])
    del pos[1000:1100]  # 0.1 s of positions lost
    return write_mcap(path, topics)


# -- the cases -------------------------------------------------------------------------------
Build = Callable[[Path, Signals], Path]


@dataclass
class Case:
    """One bad input: how to build it, extra options, and what the error line must say."""

    family: str
    build: Build
    args: list[str] = field(default_factory=list)
    needles: tuple[str, ...] = ()
    args_fn: Callable[[Path], list[str]] | None = None


def _copy(src: Path) -> Build:
    def build(tmp: Path, sig: Signals) -> Path:
        return src

    return build


def _bytes(name: str, make: Callable[[], bytes]) -> Build:
    def build(tmp: Path, sig: Signals) -> Path:
        p = tmp / name
        p.write_bytes(make())
        return p

    return build


def _noise() -> bytes:
    return np.random.default_rng(7).integers(0, 256, 4096, dtype=np.uint8).tobytes()


def _missing(tmp: Path, sig: Signals) -> Path:
    return tmp / "nowhere.mcap"


def _not_a_bag(tmp: Path, sig: Signals) -> Path:
    d = tmp / "holiday_photos"
    d.mkdir()
    (d / "beach.jpg").write_bytes(b"\xff\xd8\xff")
    return d


def _ros2_without_metadata(tmp: Path, sig: Signals) -> Path:
    d = tmp / "bag_nometa"
    shutil.copytree(ROS2, d)
    os.remove(d / "metadata.yaml")
    return d


def _crc(tmp: Path, sig: Signals) -> Path:
    b = bytearray(MCAP.read_bytes())
    off, _ = mcap_chunks(bytes(b))[1]
    b[off + 9 + 24] ^= 0x5A  # the chunk's uncompressed_crc field (after 3 u64s)
    p = tmp / "badcrc.mcap"
    p.write_bytes(bytes(b))
    return p


def _corrupt_zstd(tmp: Path, sig: Signals) -> Path:
    b = bytearray(MCAP.read_bytes())
    off, length = mcap_chunks(bytes(b))[1]
    b[off + length // 2] ^= 0xFF  # inside the compressed records
    p = tmp / "badzstd.mcap"
    p.write_bytes(bytes(b))
    return p


def _writer(name: str, make: Callable[[Signals], dict[str, list[JS | F64Array]]]) -> Build:
    def build(tmp: Path, sig: Signals) -> Path:
        return write_mcap(tmp / name, make(sig))

    return build


def _only_arrays(sig: Signals) -> dict[str, list[JS | F64Array]]:
    t = sig.t_ns[:200]
    return {"/telemetry": [F64Array(int(t[k]), tuple(sig.q[k])) for k in range(200)]}


def _nan_everywhere(sig: Signals) -> dict[str, list[JS | F64Array]]:
    topics = js_topics(sig, n=200)
    for m in topics["/joint_states"]:
        assert isinstance(m, JS)
        m.position = (float("inf"), float("nan"))
    return topics


def _robot(text: str) -> Callable[[Path], list[str]]:
    def args(tmp: Path) -> list[str]:
        p = tmp / "arm.toml"
        p.write_text(text, encoding="utf-8")
        return ["--robot", str(p)]

    return args


def _config(text: str) -> Callable[[Path], list[str]]:
    def args(tmp: Path) -> list[str]:
        p = tmp / "settings.toml"
        p.write_text(text, encoding="utf-8")
        return ["--config", str(p)]

    return args


_EXP1 = _copy(MCAP)
ERRORS: dict[str, Case] = {
    "missing-file": Case("open", _missing, needles=("nowhere.mcap", "no such file")),
    "directory-not-a-bag": Case("open", _not_a_bag, needles=("holiday_photos", "not a ROS 2 bag")),
    "empty-mcap": Case("open", _bytes("empty.mcap", bytes), needles=("empty.mcap", "0 bytes")),
    "empty-bag": Case("open", _bytes("empty.bag", bytes), needles=("empty.bag", "0 bytes")),
    "random-mcap": Case(
        "open", _bytes("noise.mcap", _noise), needles=("noise.mcap", "not a recognised log")
    ),
    "random-bag": Case(
        "open", _bytes("noise.bag", _noise), needles=("noise.bag", "not a recognised log")
    ),
    "cut-mcap-strict": Case(
        "damage",
        _bytes("cut.mcap", lambda: cut_mcap(MCAP.read_bytes())[0]),
        ["--strict"],
        ("cut.mcap", "cut off at byte", "without --strict"),
    ),
    "chunk-crc": Case("damage", _crc, needles=("badcrc.mcap", "record at byte", "CRC")),
    "chunk-corrupt": Case(
        "damage", _corrupt_zstd, needles=("badzstd.mcap", "record at byte", "corrupt")
    ),
    "cut-bag-strict": Case(
        "damage",
        _bytes("cut.bag", lambda: bag_without_index(BAG.read_bytes())[: BAG.stat().st_size // 2]),
        ["--strict"],
        ("cut.bag", "cut off at byte", "without --strict"),
    ),
    "ros2-without-metadata": Case(
        "ros2", _ros2_without_metadata, needles=("bag_nometa", "no metadata.yaml", "zstd -d")
    ),
    "position-topic-missing": Case(
        "topics",
        _EXP1,
        ["--position-topic", "/arm/joint_states"],
        (
            "experiment1.mcap",
            "'/arm/joint_states' not in the log",
            "/joint_commands, /joint_states",
        ),
    ),
    "command-topic-missing": Case(
        "topics",
        _EXP1,
        ["--command-topic", "/arm/torques"],
        ("experiment1.mcap", "'/arm/torques' not in the log", "/joint_commands, /joint_states"),
    ),
    "no-jointstate-topic": Case(
        "topics",
        _writer("telemetry.mcap", _only_arrays),
        needles=("telemetry.mcap", "no JointState topic", "/telemetry (std_msgs/msg/Float64"),
    ),
    "joints-option-unknown": Case(
        "joints",
        _EXP1,
        ["--joints", "shoulder,elbow"],
        ("experiment1.mcap", "'shoulder'", "/joint_states", "joint1, joint2", "--joint-map"),
    ),
    "log-joint-names-differ": Case(
        "joints",
        _writer("named.mcap", lambda s: js_topics(s, names=("shoulder", "elbow"))),
        needles=("named.mcap", "joint1", "shoulder, elbow"),
    ),
    "nan-everywhere": Case(
        "signals",
        _writer("allnan.mcap", _nan_everywhere),
        needles=("allnan.mcap", "only 0 usable position samples of 200", "NaN/Inf"),
    ),
    "too-few-samples": Case(
        "signals",
        _writer("short.mcap", lambda s: js_topics(s, n=60)),
        needles=("short.mcap", "only 60 usable samples", "need more than 0.105 s"),
    ),
    "commands-only-at-the-end": Case(
        "signals",
        _writer("latecmd.mcap", lambda s: js_topics(s, cmd_range=(N_SHORT - 40, N_SHORT))),
        needles=("latecmd.mcap", "before the first command", "need more than"),
    ),
    "commands-never-overlap": Case(
        "signals",
        _writer("nooverlap.mcap", lambda s: js_topics(s, n=1000, cmd_range=(999, 1000))),
        needles=("nooverlap.mcap", "fewer than 2 samples", "command topic overlaps"),
    ),
    "negative-K": Case("options", _EXP1, ["--K", "-5"], ("--K", "> 0", "-5")),
    "zero-K": Case("options", _EXP1, ["--K", "50,0"], ("--K", "> 0")),
    "K-per-joint-count": Case("options", _EXP1, ["--K", "1,2,3"], ("--K", "3 values", "2 joints")),
    "negative-gamma": Case("options", _EXP1, ["--gamma", "-0.01"], ("--gamma", ">= 0")),
    "negative-gamma-p": Case("options", _EXP1, ["--gamma-p", "-1"], ("--gamma-p",)),
    "negative-threshold": Case("options", _EXP1, ["--threshold", "-0.1"], ("--threshold", "> 0")),
    "nan-threshold": Case("options", _EXP1, ["--threshold", "nan"], ("--threshold",)),
    "start-after-end": Case(
        "options", _EXP1, ["--start", "4", "--end", "2"], ("--start 4", "--end 2")
    ),
    "negative-start": Case("options", _EXP1, ["--start", "-1"], ("--start", ">= 0")),
    "start-beyond-log": Case(
        "options", _EXP1, ["--start", "100"], ("experiment1.mcap", "100..end", "span 0 to 6.0")
    ),
    "negative-rate": Case("options", _EXP1, ["--rate", "-100"], ("--rate", "positive")),
    "bad-calibrate": Case("options", _EXP1, ["--calibrate", "3:1"], ("--calibrate", "start < end")),
    "bad-theta0-scale": Case("options", _EXP1, ["--theta0-scale", "0"], ("--theta0-scale",)),
    "config-syntax": Case(
        "config",
        _EXP1,
        needles=("settings.toml", "line 2", "'K'"),
        args_fn=_config('scheme = "nominal"\nK = [50,\n'),
    ),
    "config-bad-value": Case(
        "config",
        _EXP1,
        needles=("settings.toml", "line 3", "'threshold'", "expected a number"),
        args_fn=_config('scheme = "nominal"\n\nthreshold = "high"\n'),
    ),
    "config-out-of-range": Case(
        "config",
        _EXP1,
        needles=("settings.toml", "line 2", "'K'", "--K must be > 0"),
        args_fn=_config('scheme = "nominal"\nK = -50.0\n'),
    ),
    "config-start-after-end": Case(
        "config",
        _EXP1,
        needles=("settings.toml", "line 1", "'start'", "not before --end 2"),
        args_fn=_config("start = 4.0\nend = 2.0\n"),
    ),
    "config-unknown-key": Case(
        "config",
        _EXP1,
        needles=("settings.toml", "line 1", "'thresold'", "did you mean 'threshold'"),
        args_fn=_config("thresold = 0.03\n"),
    ),
    "config-missing": Case(
        "config",
        _EXP1,
        ["--config", "/nonexistent/fdi.toml"],
        ("/nonexistent/fdi.toml", "no such file"),
    ),
    "robot-syntax": Case(
        "robot",
        _EXP1,
        needles=("arm.toml:2", "not valid TOML", "key 'name'"),
        args_fn=_robot("[robot]\nname = \n"),
    ),
    "robot-bad-value": Case(
        "robot",
        _EXP1,
        needles=("arm.toml:6", "physical.d1", "finite number"),
        args_fn=_robot("[robot]\n[physical]\nm1 = 0.2\nm2 = 0.1\nl1 = 0.1\nd1 = 'x'\n"),
    ),
    "robot-unknown-key": Case(
        "robot",
        _EXP1,
        needles=("arm.toml:2", "robot.wheels", "unknown key"),
        args_fn=_robot("[robot]\nwheels = 3\n"),
    ),
}


def argv_of(case: Case, tmp: Path, sig: Signals) -> list[str]:
    log = case.build(tmp, sig)
    extra = case.args_fn(tmp) if case.args_fn is not None else []
    return [str(log), *case.args, *extra, "--out", str(tmp / "out"), "-q"]


def assert_one_error_line(rc: int, out: str, err: str, needles: tuple[str, ...]) -> str:
    assert rc != 0
    assert rc == 2
    assert "Traceback" not in out + err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("fdi-replay: error: ")
    for needle in needles:
        assert needle in line, (needle, line)
    return line


@pytest.mark.parametrize("name", list(ERRORS))
def test_bad_input_in_process(
    name: str, tmp_path: Path, base: Signals, capsys: pytest.CaptureFixture[str]
) -> None:
    case = ERRORS[name]
    rc = main(argv_of(case, tmp_path, base))
    cap = capsys.readouterr()
    assert_one_error_line(rc, cap.out, cap.err, case.needles)
    assert not (tmp_path / "out").exists()  # nothing written for a refused input


def _first_of_each_family() -> list[str]:
    seen: dict[str, str] = {}
    for name, case in ERRORS.items():
        seen.setdefault(case.family, name)
    return list(seen.values())


def run_subprocess(argv: list[str]) -> subprocess.CompletedProcess[str]:
    """The CLI in a child process of its own (forked warm: :mod:`clirun`)."""
    return run_cli(argv, timeout=120)


@pytest.mark.parametrize("name", _first_of_each_family())
def test_bad_input_as_a_subprocess(name: str, tmp_path: Path, base: Signals) -> None:
    case = ERRORS[name]
    proc = run_subprocess(argv_of(case, tmp_path, base))
    assert_one_error_line(proc.returncode, proc.stdout, proc.stderr, case.needles)


# -- recoverable damage: analysed, and stated in the report and the JSON ---------------------
def run_ok(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    rc = main(argv)
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "Traceback" not in cap.out + cap.err
    return cap.out


def outputs(out: Path, stem: str) -> tuple[dict[str, object], str]:
    doc = json.loads((out / f"{stem}.events.json").read_text(encoding="utf-8"))
    page = (out / f"{stem}.html").read_text(encoding="utf-8")
    return doc, page


def quality_section(page: str) -> str:
    start = page.index("<section id='quality'>")
    return page[start : page.index("</section>", start)]


def findings_list(doc: dict[str, object]) -> list[dict[str, object]]:
    quality = doc["quality"]
    assert isinstance(quality, list)
    return quality


def findings(doc: dict[str, object]) -> dict[str, dict[str, object]]:
    return {str(f["kind"]): f for f in findings_list(doc)}


def assert_reported_in_both(doc: dict[str, object], page: str, kinds: list[str]) -> None:
    section = quality_section(page)
    got = findings(doc)
    for kind in kinds:
        assert kind in got, (kind, sorted(got))
        assert html.escape(str(got[kind]["message"]), quote=True) in section, kind


FMT = ["--format", "html,json"]


def test_truncated_mcap_is_recovered_and_the_loss_reported(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data, chunk_at = cut_mcap(MCAP.read_bytes())
    log = tmp_path / "powerloss.mcap"
    log.write_bytes(data)
    out = tmp_path / "out"
    stdout = run_ok([str(log), *FMT, "--out", str(out)], capsys)
    doc, page = outputs(out, "powerloss")
    assert_reported_in_both(doc, page, ["truncated", "no_summary"])
    trunc = findings(doc)["truncated"]
    # everything before the cut chunk is read, the rest is lost, both in bytes
    assert f"recovered {chunk_at} of {len(data)} bytes" in str(trunc["message"])
    assert trunc["count"] == len(data) - chunk_at
    assert "not clean" in quality_section(page)
    assert "data quality:" in stdout and "cut off" in stdout
    # the recovered part is what was analysed: two whole chunks of the 6 s run
    full = load_signals(MCAP)
    recovered = load_signals(log)
    assert 0 < recovered.n_samples < full.n_samples
    np.testing.assert_array_equal(recovered.q, full.q[: recovered.n_samples])


def test_mcap_without_summary_and_bag_without_index_are_scanned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "nosummary.mcap").write_bytes(mcap_without_summary(MCAP.read_bytes()))
    (tmp_path / "noindex.bag").write_bytes(bag_without_index(BAG.read_bytes()))
    out = tmp_path / "out"
    reference = load_signals(MCAP)
    for stem, kind in (("nosummary", "no_summary"), ("noindex", "no_index")):
        suffix = ".mcap" if stem == "nosummary" else ".bag"
        run_ok([str(tmp_path / f"{stem}{suffix}"), *FMT, "--out", str(out)], capsys)
        doc, page = outputs(out, stem)
        assert_reported_in_both(doc, page, [kind])
        # a linear scan reads every message: the whole run is analysed
        sig = load_signals(tmp_path / f"{stem}{suffix}")
        assert sig.n_samples == reference.n_samples


def test_gap_clock_step_duplicate_and_nan_are_reported(
    tmp_path: Path, base: Signals, capsys: pytest.CaptureFixture[str]
) -> None:
    log = gap_and_clock_log(base, tmp_path / "glitchy.mcap")
    out = tmp_path / "out"
    stdout = run_ok([str(log), *FMT, "--out", str(out)], capsys)
    doc, page = outputs(out, "glitchy")
    kinds = ["non_monotonic", "duplicate", "nan", "gap", "segments"]
    assert_reported_in_both(doc, page, kinds)
    got = findings(doc)
    # message 900 stepped back 0.3 s: one step back into it, then forward again
    assert got["non_monotonic"]["count"] == 1
    # from message 899 (0.899 s) back to 0.900 − 0.3 s: a step of 0.299 s
    assert "back by up to 0.2990 s" in str(got["non_monotonic"]["message"])
    # it lands on the stamp of message 600: a repeat, like message 300
    assert got["duplicate"]["count"] == 2
    assert got["nan"]["count"] == 1
    gap = got["gap"]
    # positions 1000..1099 missing: the gap runs from sample 999 to 1100 (1 kHz)
    assert float(gap["end_s"]) - float(gap["start_s"]) == pytest.approx(0.101, abs=1e-6)  # type: ignore[arg-type]
    assert "0.1010 s" in str(gap["message"])
    assert got["segments"]["count"] == 2
    assert "data quality: 5 finding(s)" in stdout


def test_command_starting_late_and_ending_early_is_reported(
    tmp_path: Path, base: Signals, capsys: pytest.CaptureFixture[str]
) -> None:
    log = write_mcap(tmp_path / "partial.mcap", js_topics(base, cmd_range=(300, 1200)))
    out = tmp_path / "out"
    run_ok([str(log), *FMT, "--out", str(out)], capsys)
    doc, page = outputs(out, "partial")
    assert_reported_in_both(doc, page, ["before_first_command", "stale_command"])
    got = findings(doc)
    assert got["before_first_command"]["count"] == 300
    # a held command counts for max_gap_s = 50 ms after the last one (sample 1199)
    assert got["stale_command"]["count"] == N_SHORT - 1200 - 50


def test_isolated_nan_samples_are_dropped_and_reported(
    tmp_path: Path, base: Signals, capsys: pytest.CaptureFixture[str]
) -> None:
    topics = js_topics(base)
    for k, value in ((100, float("nan")), (700, float("inf")), (701, float("-inf"))):
        m = topics["/joint_states"][k]
        assert isinstance(m, JS)
        m.position = (m.position[0], value)
    cmd = topics["/joint_commands"][500]
    assert isinstance(cmd, JS)
    cmd.effort = (float("nan"), cmd.effort[1])
    log = write_mcap(tmp_path / "nan.mcap", topics)
    out = tmp_path / "out"
    run_ok([str(log), *FMT, "--out", str(out)], capsys)
    doc, page = outputs(out, "nan")
    section = quality_section(page)
    msgs = [str(f["message"]) for f in findings_list(doc) if f["kind"] == "nan"]
    assert "3 position samples hold NaN/Inf; dropped" in msgs
    assert any("1 commands of joint joint1 hold NaN/Inf" in text for text in msgs)
    for text in msgs:
        assert html.escape(text, quote=True) in section


def test_one_corrupt_message_is_skipped_and_reported_strict_refuses(
    tmp_path: Path, base: Signals, capsys: pytest.CaptureFixture[str]
) -> None:
    src = write_mcap(tmp_path / "src.mcap", js_topics(base), compression="none", crcs=False)
    data = bytearray(src.read_bytes())
    # the names count of one JointState in the middle: 2 → 2^31 − 16
    at = data.index(b"joint1", len(data) // 2) - 8
    assert struct.unpack_from("<I", data, at)[0] == 2
    struct.pack_into("<I", data, at, 0x7FFFFFF0)
    log = tmp_path / "onebad.mcap"
    log.write_bytes(bytes(data))
    out = tmp_path / "out"
    run_ok([str(log), *FMT, "--out", str(out)], capsys)
    doc, page = outputs(out, "onebad")
    assert_reported_in_both(doc, page, ["undecodable"])
    assert findings(doc)["undecodable"]["count"] == 1
    rc = main([str(log), "--strict", "-q"])
    cap = capsys.readouterr()
    assert_one_error_line(rc, cap.out, cap.err, ("onebad.mcap", "cannot be decoded"))


def test_recovered_log_as_a_subprocess(tmp_path: Path) -> None:
    """The recoverable family through ``python -m fdi_replay``: exit 0, damage in the JSON."""
    data, chunk_at = cut_mcap(MCAP.read_bytes())
    log = tmp_path / "cut.mcap"
    log.write_bytes(data)
    proc = run_subprocess([str(log), "--format", "json", "--out", str(tmp_path / "out")])
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert f"recovered {chunk_at} of {len(data)} bytes" in proc.stdout  # the summary line
    doc = json.loads((tmp_path / "out" / "cut.events.json").read_text(encoding="utf-8"))
    assert findings(doc)["truncated"]["count"] == len(data) - chunk_at


def test_one_corrupt_float64multiarray_command_is_skipped_and_reported(
    tmp_path: Path, base: Signals, capsys: pytest.CaptureFixture[str]
) -> None:
    """A numeric command topic (``/topic.field``) skips a corrupt message like JointState."""
    topics = js_topics(base)
    marker = 12345.678
    cmds: list[JS | F64Array] = []
    for k, m in enumerate(topics.pop("/joint_commands")):
        assert isinstance(m, JS)
        cmds.append(F64Array(m.log_ns, (marker, marker) if k == N_SHORT // 2 else m.effort))
    topics["/arm/cmd"] = cmds
    src = write_mcap(tmp_path / "src.mcap", topics, compression="none", crcs=False)
    data = bytearray(src.read_bytes())
    at = data.index(struct.pack("<d", marker))
    count_at = next(
        p for p in range(at - 4, at - 12, -1) if struct.unpack_from("<I", data, p)[0] == 2
    )
    struct.pack_into("<I", data, count_at, 0x7FFFFFF0)  # the data count: 2 → 2^31 − 16
    log = tmp_path / "f64bad.mcap"
    log.write_bytes(bytes(data))
    out = tmp_path / "out"
    argv = [str(log), "--command-topic", "/arm/cmd.data", *FMT, "--out", str(out)]
    run_ok(argv, capsys)
    doc, page = outputs(out, "f64bad")
    assert_reported_in_both(doc, page, ["undecodable"])
    assert findings(doc)["undecodable"]["count"] == 1
    rc = main([*argv[:3], "--strict", "-q"])
    cap = capsys.readouterr()
    assert_one_error_line(rc, cap.out, cap.err, ("f64bad.mcap", "/arm/cmd"))
